"""Physical parameters of a simulator, sampled per episode: which model fields, which elements, what range.

A parameter is a label with one or more model fields, the elements it touches (name patterns, or
all) and a range. Its value is one number per episode, shared by all the elements it touches: a
factor on the nominal value (``mode: scale``, the default; ``log_uniform`` draws the factor
log-uniformly) or an offset (``mode: add``). :class:`Dynamics` keeps a copy of every field it
touches as the env was built and writes ``nominal op value`` from that copy each time, so samples
never accumulate (gymnasium-robotics' reset restores ``data``, not ``model``).

MuJoCo envs: fields of ``mjModel`` (``body_mass``, ``geom_friction``, ``dof_damping``,
``actuator_gear``, ``opt.gravity``, ...); geoms also match their body's name, so ``names: table0``
finds Fetch's unnamed table geom. ``geom_friction`` is a geom's own coefficient: MuJoCo gives a contact
the element-wise larger friction of its two geoms (when their ``geom_priority`` is equal), so scaling one
geom's friction below that of the geoms it touches does not change those contacts (Fetch's object0 and
table0 at 1.0 against the fingers' 1.0: factors below 1 leave the grasp as it was). lfd logs a warning
once per parameter when a range reaches below such a partner. ``contact: own`` on a friction parameter
is the way out: lfd raises the touched geoms' ``geom_priority`` above every other geom's whenever it
writes a sample, and MuJoCo then takes a contact's parameters from its higher-priority geom, so the
sampled friction is the contact's. It takes all of them: those contacts' condim, solref and solimp become
these geoms' own too (Fetch's object against the fingers: condim 3 instead of their 4), so the model
differs from the nominal one even at a factor of 1; ``apply(None)`` restores the nominal priorities, and
lfd logs once which partners' values it overrides. Two ``own`` geoms touching each other (object0 and
table0) keep MuJoCo's rule between them: the larger of their two sampled frictions; so ``own`` on every geom
(Hopper's friction), or on geoms that touch nothing, changes nothing, and lfd says so. Classic-control
envs: their physical constants (CartPole's ``force_mag``, ``length``, ``masspole``, ...), with derived
constants recomputed.
"""

from __future__ import annotations

import fnmatch
import logging
from dataclasses import dataclass
from typing import Any, Optional

import gymnasium as gym
import numpy as np

from lfd.errors import LfdError

log = logging.getLogger("lfd")
_WARNED: set = set()  # friction parameters already warned about (one line per parameter, not per env)

# model field -> (the element kind it is indexed by (None: a global option), values must stay >= 0)
MUJOCO_FIELDS = {
    "body_mass": ("body", True), "body_inertia": ("body", True), "geom_friction": ("geom", True),
    "dof_damping": ("dof", True), "dof_armature": ("dof", True), "dof_frictionloss": ("dof", True),
    "jnt_stiffness": ("joint", True), "actuator_gear": ("actuator", False), "actuator_gainprm": ("actuator", False),
    "opt.gravity": (None, False), "opt.timestep": (None, True), "opt.wind": (None, False),
    # visuals (rendered frames only)
    "light_pos": ("light", False), "light_diffuse": ("light", True), "geom_rgba": ("geom", True),
    "cam_pos": ("camera", False),
}
MODES = ("scale", "add", "log_uniform")
CONTACTS = ("max", "own")  # whose parameters a friction parameter's contacts take: MuJoCo's rule, or its geoms' own


def check_contact(key: str, contact: str) -> None:
    """A contact rule (``key``: where it was given) is one of CONTACTS, or one line saying what each means."""
    if contact not in CONTACTS:
        raise LfdError(f"{key} must be max (MuJoCo's rule: a contact takes the larger friction of its two geoms) "
                       f"or own (the parameter's geoms' friction governs their contacts), got '{contact}'")


PLURAL = {"body": "bodies", "dof": "dofs (by joint name)"}


def _classic_fields() -> dict:
    """Each classic-control env's physical constants (instance attributes its step reads)."""
    from gymnasium.envs.classic_control import AcrobotEnv, CartPoleEnv, MountainCarEnv, PendulumEnv
    from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv

    return {CartPoleEnv: ("gravity", "masscart", "masspole", "length", "force_mag"),
            PendulumEnv: ("g", "m", "l", "max_torque"),
            AcrobotEnv: ("LINK_LENGTH_1", "LINK_LENGTH_2", "LINK_MASS_1", "LINK_MASS_2", "LINK_COM_POS_1",
                         "LINK_COM_POS_2", "LINK_MOI"),
            MountainCarEnv: ("force", "gravity"), Continuous_MountainCarEnv: ("power",)}


@dataclass(frozen=True)
class Param:
    label: str
    fields: tuple[str, ...]
    names: Optional[tuple[str, ...]]  # element name patterns; None: every element
    low: float
    high: float
    mode: str = "scale"
    exclude: Optional[tuple[float, float]] = None  # an inner interval never sampled (Packer's extreme ranges)
    contact: str = "max"  # geom_friction only: "own" raises its geoms' priority (see the module's docstring)

    @property
    def nominal(self) -> float:
        """The value that leaves the model as built."""
        return 0.0 if self.mode == "add" else 1.0

    def sample(self, rng: np.random.Generator, low: float | None = None, high: float | None = None) -> float:
        lo, hi = (self.low if low is None else low), (self.high if high is None else high)
        if self.exclude is not None:  # uniform over [lo, a) U (b, hi]
            a, b = self.exclude
            u = rng.uniform(0.0, (a - lo) + (hi - b))
            return float(lo + u if u < a - lo else b + (u - (a - lo)))
        if self.mode == "log_uniform":
            return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        return float(rng.uniform(lo, hi))


def parse_params(spec: dict[str, Any], where: str = "randomisation.params") -> list[Param]:
    """Config entries -> Params. ``label: [low, high]`` is shorthand for a factor on field ``label``."""
    out = []
    for label, value in (spec or {}).items():
        key = f"{where}.{label}"
        if isinstance(value, (list, tuple)):
            value = {"range": list(value)}
        if not isinstance(value, dict):
            raise LfdError(f"{key} must be [low, high] or {{field: ..., range: [low, high], ...}}, got {value!r}")
        unknown = set(value) - {"field", "names", "range", "mode", "exclude", "contact"}
        if unknown:
            raise LfdError(f"{key}: unknown entries {sorted(unknown)}; valid: field, names, range, mode, exclude, "
                           "contact")
        fields = value.get("field", label)
        fields = tuple(fields) if isinstance(fields, (list, tuple)) else (str(fields),)
        names = value.get("names")
        names = None if names is None else tuple(names) if isinstance(names, (list, tuple)) else (str(names),)
        rng = value.get("range")
        if not isinstance(rng, (list, tuple)) or len(rng) != 2:
            raise LfdError(f"{key}.range must be [low, high], got {rng!r}")
        low, high = float(rng[0]), float(rng[1])
        if not low <= high:
            raise LfdError(f"{key}.range [{low:g}, {high:g}]: low > high")
        mode = str(value.get("mode", "scale"))
        if mode not in MODES:
            raise LfdError(f"{key}.mode must be one of {', '.join(MODES)}, got '{mode}'")
        if mode == "log_uniform" and low <= 0:
            raise LfdError(f"{key}.range [{low:g}, {high:g}]: log_uniform needs low > 0")
        exclude = value.get("exclude")
        if exclude is not None:
            exclude = (float(exclude[0]), float(exclude[1]))
            if not low <= exclude[0] <= exclude[1] <= high:
                raise LfdError(f"{key}.exclude {list(exclude)} must lie inside range [{low:g}, {high:g}]")
        contact = str(value.get("contact", "max"))
        check_contact(f"{key}.contact", contact)
        if contact == "own" and "geom_friction" not in fields:
            raise LfdError(f"{key}.contact=own applies to geom_friction parameters; this one sets {', '.join(fields)}")
        out.append(Param(label, fields, names, low, high, mode, exclude, contact))
    return out


def _names(model, kind: str) -> list[str]:
    import mujoco

    obj = {"body": mujoco.mjtObj.mjOBJ_BODY, "geom": mujoco.mjtObj.mjOBJ_GEOM, "joint": mujoco.mjtObj.mjOBJ_JOINT,
           "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR, "light": mujoco.mjtObj.mjOBJ_LIGHT,
           "camera": mujoco.mjtObj.mjOBJ_CAMERA}
    name = lambda t, i: mujoco.mj_id2name(model, obj[t], i)  # noqa: E731
    if kind == "dof":  # a dof is named by its joint
        return [name("joint", int(j)) or f"dof{i}" for i, j in enumerate(model.dof_jntid)]
    count = {"body": model.nbody, "geom": model.ngeom, "joint": model.njnt, "actuator": model.nu,
             "light": model.nlight, "camera": model.ncam}[kind]
    out = []
    for i in range(count):
        n = name(kind, i)
        if n is None and kind == "actuator" and model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT:
            n = name("joint", int(model.actuator_trnid[i, 0]))  # Hopper's actuators are named by their joints
        out.append(n or f"{kind}{i}")
    return out


def _bodies_of(model, geoms: np.ndarray, shown: int = 4) -> str:
    """The bodies these geoms belong to, sorted, the first ``shown`` named (the warnings' partner list)."""
    bodies = _names(model, "body")
    names = sorted({bodies[int(model.geom_bodyid[i])] for i in geoms})
    return ", ".join(names[:shown]) + (", ..." if len(names) > shown else "")


class Dynamics:
    """Writes sampled parameter values into one env's simulator; ``apply(None)`` restores the nominal model."""

    def __init__(self, env: gym.Env, params: list[Param]):
        self.params = params
        self.env = env.unwrapped
        self.mujoco = getattr(self.env, "model", None) is not None and hasattr(self.env.model, "body_mass")
        self.targets: list[list[tuple]] = []  # per param: (getter, field, index) per field
        self.nominal: dict[str, Any] = {}
        self.own_contacts: Optional[np.ndarray] = None  # geoms whose parameters govern their contacts (contact: own)
        if self.mujoco:
            for p in params:
                self.targets.append([self._mujoco_target(p, f) for f in p.fields])
            self._prepare_own_contacts()
        else:
            known = next((f for cls, f in _classic_fields().items() if isinstance(self.env, cls)), None)
            if known is None:
                raise LfdError(f"dynamics randomisation needs a MuJoCo env or a classic-control env with known "
                               f"constants (CartPole, Pendulum, Acrobot, MountainCar); {type(self.env).__name__} is neither")
            for p in params:
                for f in p.fields:
                    if f not in known:
                        raise LfdError(f"randomisation parameter '{p.label}': {type(self.env).__name__} has no constant "
                                       f"'{f}'; it has: {', '.join(known)}")
                    self.nominal[f] = float(getattr(self.env, f))
                    self._check_sign(p, f, np.array([self.nominal[f]]), True)
                self.targets.append([(None, f, None) for f in p.fields])

    # ---------------------------------------------------------------------------- MuJoCo fields
    def _array(self, field: str) -> np.ndarray:
        model = self.env.model
        return np.asarray(getattr(model.opt, field[4:]) if field.startswith("opt.") else getattr(model, field))

    def _write(self, field: str, value: np.ndarray) -> None:
        if field.startswith("opt.") and np.ndim(getattr(self.env.model.opt, field[4:])) == 0:
            setattr(self.env.model.opt, field[4:], float(value))  # a scalar option (timestep): no view to write into
        else:
            self._array(field)[...] = value

    def _mujoco_target(self, p: Param, field: str) -> tuple:
        if field not in MUJOCO_FIELDS:
            raise LfdError(f"randomisation parameter '{p.label}': '{field}' is not a model field lfd randomises; "
                           f"valid: {', '.join(MUJOCO_FIELDS)}")
        kind, non_negative = MUJOCO_FIELDS[field]
        if field not in self.nominal:
            self.nominal[field] = np.array(self._array(field), dtype=np.float64, copy=True)
        if kind is None:
            if p.names is not None:
                raise LfdError(f"randomisation parameter '{p.label}': {field} is global, it takes no names")
            index = None
        else:
            names = _names(self.env.model, kind)
            parents = _names(self.env.model, "body") if kind == "geom" else None
            hit = []
            for i, n in enumerate(names):
                candidates = [n] + ([parents[int(self.env.model.geom_bodyid[i])]] if parents else [])
                if p.names is None or any(fnmatch.fnmatchcase(c, pat) for c in candidates for pat in p.names):
                    hit.append(i)
            env_id = self.env.spec.id if self.env.spec else type(self.env).__name__
            if not names:
                raise LfdError(f"randomisation parameter '{p.label}': {env_id} has no {PLURAL.get(kind, kind + 's')} "
                               f"for {field}")
            if not hit:
                shown = sorted(set(names + (parents or [])))
                raise LfdError(f"randomisation parameter '{p.label}': names {list(p.names)} match no {kind} of "
                               f"{self.env.spec.id if self.env.spec else type(self.env).__name__}; its {PLURAL.get(kind, kind + 's')}: "
                               f"{', '.join(shown[:40])}{', ...' if len(shown) > 40 else ''}")
            index = np.asarray(hit)
        nominal = self.nominal[field] if index is None else self.nominal[field][index]
        self._check_sign(p, field, np.asarray(nominal), non_negative)
        if field == "geom_friction" and p.contact == "own":
            own = np.arange(self.env.model.ngeom) if index is None else index
            self.own_contacts = own if self.own_contacts is None else np.union1d(self.own_contacts, own)
        elif field == "geom_friction" and index is not None:
            self._warn_if_friction_is_masked(p, index)
        return field, index

    def _prepare_own_contacts(self) -> None:
        """contact: own: the priority its geoms get while a sample is written (above every other geom's), and
        one line naming the partners whose condim, solref or solimp those contacts no longer take."""
        if self.own_contacts is None:
            return
        model, own = self.env.model, self.own_contacts
        self.nominal["geom_priority"] = np.array(model.geom_priority, copy=True)
        self.raised_priority = int(self.nominal["geom_priority"].max()) + 1
        others = np.setdiff1d(np.arange(model.ngeom), own)
        collides = lambda o: any((model.geom_contype[o] & model.geom_conaffinity[g]) or  # noqa: E731
                                 (model.geom_contype[g] & model.geom_conaffinity[o]) for g in own)
        others = np.array([o for o in others if collides(o)], dtype=int)
        key = ("contact-own-moot", tuple(own.tolist()))
        if not len(others) and key not in _WARNED:  # raised, they touch only each other: priorities stay equal
            _WARNED.add(key)
            log.warning("randomisation contact: own changes nothing here: its %d geoms can touch no geom outside "
                        "them, and a contact between two of them still takes the larger friction (MuJoCo's rule); "
                        "name the geoms whose friction should govern (names:)", len(own))
        differs = lambda field: np.array([not np.allclose(getattr(model, field)[o], getattr(model, field)[own])  # noqa: E731
                                          for o in others], dtype=bool)
        overridden = others[differs("geom_condim") | differs("geom_solref") | differs("geom_solimp")]
        key = ("contact-own", tuple(own.tolist()))
        if len(overridden) and key not in _WARNED:
            _WARNED.add(key)
            log.warning("randomisation contact: own: the contacts of %d geoms now take their own condim, solref and "
                        "solimp too, where %d geoms they can touch had different ones (of bodies %s): the model differs "
                        "from the nominal one even at factor 1", len(own), len(overridden), _bodies_of(model, overridden))

    def _warn_if_friction_is_masked(self, p: Param, index: np.ndarray) -> None:
        """MuJoCo's contact friction is the larger of the two geoms' (equal priority): lowering these geoms'
        friction is masked in their contacts with any other geom of equal or higher priority whose sliding
        friction is at least theirs."""
        own = float(self.nominal["geom_friction"][index, 0].min())
        lowest = own + p.low if p.mode == "add" else own * p.low
        if lowest >= own or p.label in _WARNED:
            return
        model = self.env.model
        others = np.setdiff1d(np.arange(model.ngeom), index)
        masking = others[(model.geom_priority[others] >= int(np.max(model.geom_priority[index])))
                         & (model.geom_friction[others, 0] >= own)]
        if len(masking):
            _WARNED.add(p.label)
            log.warning("randomisation parameter '%s': MuJoCo gives a contact the larger friction of its two geoms, "
                        "so values below %.3g do not lower its contacts with %d geoms of friction >= %.3g (of bodies "
                        "%s); contact: own on it makes its friction its contacts'", p.label, own, len(masking), own,
                        _bodies_of(model, masking))

    def _check_sign(self, p: Param, field: str, nominal: np.ndarray, non_negative: bool) -> None:
        if not non_negative:
            return
        lowest = p.low if p.mode != "add" else float(np.min(nominal)) + p.low
        if p.mode != "add" and p.low < 0 or p.mode == "add" and lowest < 0:
            raise LfdError(f"randomisation parameter '{p.label}': range [{p.low:g}, {p.high:g}] ({p.mode}) would make "
                           f"{field} negative")

    # ------------------------------------------------------------------------------ applying
    def apply(self, values: Optional[np.ndarray]) -> None:
        """Restore every touched field to its nominal value, then write ``values`` (None: nominal)."""
        if self.mujoco:
            written = {field: nominal.copy() for field, nominal in self.nominal.items()}
            if values is not None:
                for p, targets, v in zip(self.params, self.targets, values):
                    for field, index in targets:
                        base, sel = self.nominal[field], Ellipsis if index is None else index
                        written[field][sel] = base[sel] + v if p.mode == "add" else base[sel] * v
                if self.own_contacts is not None:  # their own friction is their contacts' (contact: own)
                    written["geom_priority"][self.own_contacts] = self.raised_priority
            for field, value in written.items():
                self._write(field, value)
            import mujoco

            mujoco.mj_setConst(self.env.model, self.env.data)  # derived quantities (subtree masses, ...)
            return
        for field, nominal in self.nominal.items():
            setattr(self.env, field, nominal)
        if values is not None:
            for p, targets, v in zip(self.params, self.targets, values):
                for _, field, _ in targets:
                    setattr(self.env, field, self.nominal[field] + v if p.mode == "add" else self.nominal[field] * v)
        if hasattr(self.env, "polemass_length"):  # CartPole caches two derived constants
            self.env.total_mass = self.env.masspole + self.env.masscart
            self.env.polemass_length = self.env.masspole * self.env.length

    def read_back(self) -> np.ndarray:
        """Each parameter's value as the simulator holds it now, read from its first field (the mean
        factor, or offset, over the elements it touches whose nominal value is non-zero): what a
        robustness grid records as proof that a value reached the model."""
        out = []
        for p, targets in zip(self.params, self.targets):
            if self.mujoco:
                field, index = targets[0]
                sel = slice(None) if index is None else index
                live = np.atleast_1d(self._array(field))[sel].astype(np.float64).ravel()
                base = np.atleast_1d(self.nominal[field])[sel].astype(np.float64).ravel()
            else:
                field = targets[0][1]
                live, base = np.array([float(getattr(self.env, field))]), np.array([self.nominal[field]])
            if p.mode == "add":
                out.append(float(np.mean(live - base)))
            else:
                nonzero = base != 0
                out.append(float(np.mean(live[nonzero] / base[nonzero])) if nonzero.any() else float("nan"))
        return np.array(out)

    def current(self, field: str):
        """The live value of a field (tests; the robustness grid's record)."""
        return np.array(self._array(field)) if self.mujoco else getattr(self.env, field)
