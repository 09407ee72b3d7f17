"""How a trained policy holds up when the simulator's physics change: `lfd eval <run> robustness=...`.

Two kinds of study, both on the run's own evaluation seeds with the deterministic policy (unless
``deterministic=false``):

* a grid over one or two parameters, ``robustness=body_mass:0.25:2:8,friction:0.2:1.4:8`` (each
  entry ``<param>:<low>:<high>:<points>``, the values a linspace). Every cell pins the parameters
  and plays the same episodes from the same seeds, so cells differ in nothing but the parameters.
  A parameter is a label of the run's env.dynamics (Hopper's ``density``), a model field
  (``body_mass``, every element scaled) or a classic-control constant (CartPole's ``force_mag``).
* ``robustness=packer``: the three test conditions of Packer et al. 2018 (Default: nominal;
  Random: the R ranges; Extreme: the E ranges with R cut out), every episode drawing its
  parameters from its evaluation seed; ranges in :mod:`lfd.envs.randomise.packer`.

Each study writes ``robustness[_packer][-k].json`` (axes or conditions, per-cell results, the run,
its checkpoint step, the command), a Markdown table beside it and, for grids, a heatmap (a line
plot for one parameter) of return and, where the env reports it, success.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from lfd.envs.randomise.dynamics import MUJOCO_FIELDS, Param, parse_params
from lfd.errors import LfdError

PACKER = "packer"
MAX_AXES = 2  # a table and a heatmap can show two; a third would be a sweep of heatmaps
ALIASES = {"friction": "geom_friction", "mass": "body_mass"}  # used where the env has no label of that name
VISUAL_FIELDS = ("light_pos", "light_diffuse", "geom_rgba", "cam_pos")  # change frames, not physics
GRID_SYNTAX = "<param>:<low>:<high>:<points>, e.g. robustness=body_mass:0.5:2:8,friction:0.2:1.4:8"
RESULT_KEYS = ("return_mean", "return_std", "success_rate", "length_mean", "unstable_episodes", "returns")


# ------------------------------------------------------------------------------------ parsing
@dataclass(frozen=True)
class Axis:
    """One grid parameter as the user typed it."""

    name: str
    low: float
    high: float
    points: int

    @property
    def values(self) -> np.ndarray:
        return np.linspace(self.low, self.high, self.points)


def parse_robustness(text: str) -> str | list[Axis]:
    """'packer', or the grid's axes; malformed text is an LfdError naming the bad entry."""
    text = str(text).strip()
    if text == PACKER:
        return PACKER
    entries = [e.strip() for e in text.split(",")]
    if not text or not all(entries):
        raise LfdError(f"robustness= needs 'packer' or one or two grid entries {GRID_SYNTAX}")
    if len(entries) > MAX_AXES:
        raise LfdError(f"robustness grids take one or two parameters, got {len(entries)} ({', '.join(entries)})")
    axes = [parse_axis(e) for e in entries]
    if len({a.name for a in axes}) < len(axes):
        raise LfdError(f"robustness: parameter '{axes[0].name}' is given twice")
    return axes


def parse_axis(entry: str) -> Axis:
    parts = entry.split(":")
    if len(parts) != 4 or not parts[0]:
        raise LfdError(f"robustness entry '{entry}' must be {GRID_SYNTAX}")
    try:
        low, high = float(parts[1]), float(parts[2])
        points = int(parts[3])
    except ValueError:
        raise LfdError(f"robustness entry '{entry}': low and high must be numbers and points a whole "
                       f"number ({GRID_SYNTAX})") from None
    if not (np.isfinite(low) and np.isfinite(high)):
        raise LfdError(f"robustness entry '{entry}': low and high must be finite")
    if points < 2:
        raise LfdError(f"robustness entry '{entry}': points must be >= 2 (a linspace from low to high), got {points}")
    if low > high:
        raise LfdError(f"robustness entry '{entry}': low {low:g} > high {high:g}")
    return Axis(parts[0], low, high, points)


# ------------------------------------------------------------------------ resolving parameters
def run_labels(run_cfg) -> dict[str, Param]:
    """The labelled parameters the run's config defines: its randomisation.params, then env.dynamics."""
    labels = {p.label: p for p in parse_params(dict(run_cfg.env.dynamics), "env.dynamics")}
    labels.update({p.label: p for p in parse_params(dict(run_cfg.randomisation.params), "randomisation.params")})
    return labels


def model_fields(env) -> tuple[str, ...]:
    """The fields a grid may scale: a MuJoCo env's physical model fields, or a classic env's constants."""
    from lfd.envs.randomise.dynamics import _classic_fields

    inner = env.unwrapped
    if getattr(inner, "model", None) is not None and hasattr(inner.model, "body_mass"):
        return tuple(f for f in MUJOCO_FIELDS if f not in VISUAL_FIELDS)
    return next((fields for cls, fields in _classic_fields().items() if isinstance(inner, cls)), ())


def resolve_axis(axis: Axis, labels: dict[str, Param], fields: tuple[str, ...], env_id: str) -> Param:
    """The Param a grid axis sets: a label (its fields, names and mode), a field, or an alias of one."""
    if axis.name in labels:
        return Param(axis.name, labels[axis.name].fields, labels[axis.name].names, axis.low, axis.high,
                     "add" if labels[axis.name].mode == "add" else "scale", contact=labels[axis.name].contact)
    field = axis.name if axis.name in fields else ALIASES.get(axis.name)
    if field in fields:
        return Param(axis.name, (field,), None, axis.low, axis.high)
    aliases = [a for a, f in ALIASES.items() if f in fields and a not in labels]
    raise LfdError(f"robustness: {env_id} has no parameter '{axis.name}'; its labels: "
                   f"{', '.join(labels) or 'none'}; its fields: {', '.join(fields) or 'none'}"
                   + (f"; aliases: {', '.join(f'{a} ({ALIASES[a]})' for a in aliases)}" if aliases else ""))


def check_disjoint(params: list[Param]) -> None:
    """Two axes writing one field would overwrite each other: the grid would show only one of them."""
    if len(params) == 2 and set(params[0].fields) & set(params[1].fields):
        shared = sorted(set(params[0].fields) & set(params[1].fields))
        raise LfdError(f"robustness: {params[0].label} and {params[1].label} both change {', '.join(shared)}; "
                       "grid over parameters that touch different fields")


def describe(p: Param) -> dict:
    return {"label": p.label, "fields": list(p.fields), "names": None if p.names is None else list(p.names),
            "low": p.low, "high": p.high, "mode": p.mode, "exclude": None if p.exclude is None else list(p.exclude), "contact": p.contact}


# ------------------------------------------------------------------------------------ studies
@dataclass
class Study:
    """What every study needs from `lfd eval`: the run, how to evaluate, and where to write."""

    run_cfg: object  # the run's typed TrainConfig
    checkpoint: Path
    meta: dict
    load_policy: Callable  # env -> Policy (spaces checked against the checkpoint)
    episodes: int
    seed: int
    deterministic: bool
    out_dir: Path
    command: str
    progress: Optional[Callable[[str], None]] = None
    contact: Optional[str] = None  # max | own for every friction parameter; None: each parameter's own

    def with_contact(self, params: list[Param]) -> list[Param]:
        """``params`` with this study's contact rule on their friction (geom_friction) parameters. A rule
        given for a study with no friction parameter would change nothing: refused."""
        if self.contact is None:
            return params
        if not any("geom_friction" in p.fields for p in params):
            shown = ", ".join(f"{p.label} ({'/'.join(p.fields)})" for p in params)
            raise LfdError(f"contact={self.contact} applies to friction (geom_friction) parameters; "
                           f"this study's are {shown}")
        return [dataclasses.replace(p, contact=self.contact) if "geom_friction" in p.fields else p for p in params]

    def evaluate(self, policy, env) -> dict:
        from lfd.runs.evaluate import evaluate

        result = evaluate(policy, env, self.episodes, self.seed, self.deterministic)
        result.setdefault("unstable_episodes", 0)
        return {k: result[k] for k in RESULT_KEYS}

    def header(self, kind: str) -> dict:
        m = self.meta
        return {"kind": kind, "run": str(run_dir_of(self.checkpoint)), "checkpoint": str(self.checkpoint),
                "step": m["step"], "algo": m["algo"], "env_id": m["env_id"], "command": self.command,
                "episodes": self.episodes, "seed": self.seed, "deterministic": self.deterministic,
                "contact": self.contact}

    def say(self, line: str) -> None:
        if self.progress is not None:
            self.progress(line)


def run_dir_of(checkpoint: Path) -> Path:
    return checkpoint.parent.parent if checkpoint.parent.name == "checkpoints" else checkpoint


def run_study(study: Study, spec: str) -> dict:
    """Parse ``robustness=`` and run the grid or the preset it names; returns the written record."""
    parsed = parse_robustness(spec)
    return run_packer(study) if parsed == PACKER else run_grid(study, parsed)


def run_grid(study: Study, axes: list[Axis]) -> dict:
    from lfd.envs.make import make_env
    from lfd.envs.randomise.evaluation import build_eval_env
    from lfd.eval_run import reserve_result_file

    cfg = study.run_cfg
    probe = make_env(cfg.env)  # which fields this env has, before any file is written
    fields = model_fields(probe)
    probe.close()
    params = study.with_contact([resolve_axis(a, run_labels(cfg), fields, cfg.env.id) for a in axes])
    check_disjoint(params)
    ev = build_eval_env(cfg, params)
    try:
        policy = study.load_policy(ev.env)
        json_path = reserve_result_file(study.out_dir, "robustness")
        try:
            cells = grid_cells(study, ev, policy, axes, params)
        except BaseException:  # no empty record left behind
            json_path.unlink(missing_ok=True)
            raise
    finally:
        ev.close()
    shape = [a.points for a in axes]
    record = {**study.header("grid"),
              "axes": [{**describe(p), "param": a.name, "values": [float(v) for v in a.values]}
                       for a, p in zip(axes, params)],
              "cells": cells,
              "return_mean": np.reshape([c["return_mean"] for c in cells], shape).tolist(),
              "success_rate": (np.reshape([c["success_rate"] for c in cells], shape).tolist()
                               if cells[0]["success_rate"] is not None else None)}
    return write_record(record, json_path, grid_table(record), plot=plot_grid)


def grid_cells(study: Study, ev, policy, axes: list[Axis], params: list[Param]) -> list[dict]:
    """Every cell of the grid: pin its values, evaluate, read back what the simulator held."""
    cells, count = [], int(np.prod([a.points for a in axes]))
    for n, index in enumerate(np.ndindex(*(a.points for a in axes)), start=1):
        values = {p.label: float(a.values[i]) for p, a, i in zip(params, axes, index)}
        ev.fix(values)
        result = study.evaluate(policy, ev.env)
        cells.append({"index": list(index), "values": values,
                      "measured": {k: round(float(v), 6) for k, v in ev.read_back().items()}, **result})
        study.say(f"cell {n}/{count} {' '.join(f'{k}={v:.4g}' for k, v in values.items())}: "
                  f"return {result['return_mean']:.4g}")
    return cells


def run_packer(study: Study) -> dict:
    from lfd.envs.randomise.evaluation import build_eval_env
    from lfd.envs.randomise.packer import PACKER_RANGES, family, packer_params
    from lfd.eval_run import reserve_result_file

    cfg = study.run_cfg
    if packer_params(cfg.env.id, "R") is None:
        raise LfdError(f"robustness=packer has presets for {', '.join(PACKER_RANGES)} (Packer et al. 2018); "
                       f"this run's env is {cfg.env.id}: grid its parameters instead "
                       "(robustness=<param>:<low>:<high>:<points>)")
    conditions = (("Default", []), ("Random", study.with_contact(packer_params(cfg.env.id, "R"))),
                  ("Extreme", study.with_contact(packer_params(cfg.env.id, "E"))))
    json_path = reserve_result_file(study.out_dir, "robustness_packer")
    rows, policy = [], None
    try:
        for name, params in conditions:
            ev = build_eval_env(cfg, params)
            try:
                policy = policy or study.load_policy(ev.env)  # one policy: every condition has the same spaces
                result = study.evaluate(policy, ev.env)
            finally:
                ev.close()
            rows.append({"condition": name, "params": [describe(p) for p in params], **result})
            study.say(f"{name}: return {result['return_mean']:.4g}")
    except BaseException:
        json_path.unlink(missing_ok=True)
        raise
    record = {**study.header("packer"), "preset": family(cfg.env.id), "trained_on": trained_on(cfg), "rows": rows}
    return write_record(record, json_path, packer_table(record))


def trained_on(cfg) -> str:
    """The run's training regime in Packer et al.'s terms: D (nominal), R (their R ranges), or other."""
    from lfd.envs.randomise import dynamics_params
    from lfd.envs.randomise.packer import packer_params

    r = cfg.randomisation
    if r.adr is not None:
        return "ADR"
    if not r.dynamics:
        return "D"
    theirs = {(frozenset(p.fields), p.low, p.high) for p in packer_params(cfg.env.id, "R")}
    ours = {(frozenset(p.fields), p.low, p.high) for p in dynamics_params(r, cfg.env) if p.names is None}
    return "R" if ours == theirs else "randomised (own ranges)"


# ------------------------------------------------------------------------------------- output
def write_record(record: dict, json_path: Path, table: tuple, plot: Optional[Callable] = None) -> dict:
    """The json, the Markdown table beside it and the plot (if any); the record names its files."""
    record["files"] = {"json": str(json_path), "md": str(json_path.with_suffix(".md"))}
    if plot is not None:
        record["files"]["png"] = str(json_path.with_suffix(".png"))
        plot(record, json_path.with_suffix(".png"))
    title, header, rows = table
    json_path.with_suffix(".md").write_text(markdown(title, header, rows, record))
    json_path.write_text(json.dumps(record, indent=2))
    record["table"] = table
    return record


def _score(mean: float, std: float, success: Optional[float]) -> str:
    return f"{mean:.4g} ± {std:.3g}" + ("" if success is None else f" ({success:.0%})")


def grid_table(record: dict) -> tuple[str, list[str], list[list[str]]]:
    """(title, header, rows): one row per value for one axis; a matrix of cells for two."""
    axes, cells = record["axes"], record["cells"]
    unit = "return mean ± std" + (" (success)" if cells[0]["success_rate"] is not None else "")
    title = f"robustness: {record['algo']} on {record['env_id']} (step {record['step']}), {unit}"
    fmt = lambda c: _score(c["return_mean"], c["return_std"], c["success_rate"])  # noqa: E731
    if len(axes) == 1:
        return title, [axes[0]["param"], unit], [[f"{v:.4g}", fmt(c)] for v, c in zip(axes[0]["values"], cells)]
    first, second = axes
    header = [f"{first['param']} \\ {second['param']}"] + [f"{v:.4g}" for v in second["values"]]
    width = len(second["values"])
    rows = [[f"{v:.4g}"] + [fmt(c) for c in cells[i * width:(i + 1) * width]] for i, v in enumerate(first["values"])]
    return title, header, rows


def packer_table(record: dict) -> tuple[str, list[str], list[list[str]]]:
    """Their table's layout: the training regime, then Default, Random and Extreme test results."""
    title = (f"Packer et al. 2018 protocol: {record['algo']} on {record['env_id']} (step {record['step']}), "
             f"return mean ± std (success), {record['episodes']} episodes per condition")
    header = ["trained on"] + [f"{r['condition']} ({r['condition'][0]})" for r in record["rows"]]
    row = [record["trained_on"]] + [_score(r["return_mean"], r["return_std"], r["success_rate"])
                                    for r in record["rows"]]
    return title, header, [row]


def markdown(title: str, header: list[str], rows: list[list[str]], record: dict) -> str:
    lines = [f"# {title}", "", f"`{record['command']}`", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def plot_grid(record: dict, path: Path) -> None:
    """A heatmap per metric (return, and success where reported); a line plot for one parameter."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on a server, and none wanted on a laptop
    import matplotlib.pyplot as plt

    metrics = [("return_mean", "return")] + ([("success_rate", "success rate")] if record["success_rate"] else [])
    fig, panels = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 4.2), squeeze=False)
    axes = record["axes"]
    for panel, (key, name) in zip(panels[0], metrics):
        values = np.asarray(record[key], dtype=float)
        if len(axes) == 1:
            _line(panel, axes[0], values, [c["return_std"] for c in record["cells"]] if key == "return_mean" else None)
            panel.set_ylabel(name)
        else:
            _heatmap(fig, panel, axes, values, name)
        panel.set_title(name)
    fig.suptitle(f"{record['algo']} on {record['env_id']}, step {record['step']} "
                 f"({record['episodes']} episodes per cell)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _line(panel, axis: dict, values: np.ndarray, std) -> None:
    x = np.asarray(axis["values"])
    panel.plot(x, values, marker="o")
    if std is not None:
        panel.fill_between(x, values - np.asarray(std), values + np.asarray(std), alpha=0.2)
    panel.axvline(1.0 if axis["mode"] != "add" else 0.0, color="grey", linestyle=":", linewidth=1)  # nominal
    panel.set_xlabel(axis["param"])


def _heatmap(fig, panel, axes: list[dict], values: np.ndarray, name: str) -> None:
    image = panel.imshow(values, origin="lower", aspect="auto", cmap="viridis")
    fig.colorbar(image, ax=panel, label=name)
    panel.set_xticks(range(len(axes[1]["values"])), [f"{v:.3g}" for v in axes[1]["values"]], rotation=45)
    panel.set_yticks(range(len(axes[0]["values"])), [f"{v:.3g}" for v in axes[0]["values"]])
    panel.set_xlabel(axes[1]["param"])
    panel.set_ylabel(axes[0]["param"])
    if values.size <= 100:  # numbers stay legible up to 10 x 10
        for (i, j), v in np.ndenumerate(values):
            panel.text(j, i, f"{v:.3g}", ha="center", va="center", color="white", fontsize=7)
