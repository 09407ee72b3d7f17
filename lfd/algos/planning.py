"""What the planners (lqr.py, ilqr.py) share: the cost they minimise and the planner seam.

A planner acts on a planning state ``x`` (read off the env by its dynamics model, lfd/dynamics)
and returns an action in the env's units, inside its bounds. It owns a model (one per env it acts
in), a cost, and what a checkpoint must hold to rebuild it (``state_dict``). The planning loop
(lfd/loops/planning.py) and ``lfd eval`` see it through :class:`lfd.policy.PlanningPolicy`.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from lfd.errors import LfdError

COSTS = ("auto", "quadratic", "reward")


class QuadraticCost:
    """l(x, u) = dx'Q dx + du'R du with dx = difference(x, x*) (the model's tangent space) and
    du = u - u*; the final state of a plan costs terminal_weight dx'Q dx. Q and R are diagonal."""

    def __init__(self, q: np.ndarray, r: np.ndarray, x_star: np.ndarray, u_star: np.ndarray, difference,
                 terminal_weight: float = 1.0, source: str = "quadratic"):
        self.q, self.r = np.asarray(q, dtype=np.float64), np.asarray(r, dtype=np.float64)
        self.x_star, self.u_star = np.asarray(x_star, dtype=np.float64), np.asarray(u_star, dtype=np.float64)
        self.difference, self.terminal_weight, self.source = difference, float(terminal_weight), source

    @property
    def Q(self) -> np.ndarray:
        return np.diag(self.q)

    @property
    def R(self) -> np.ndarray:
        return np.diag(self.r)

    def total(self, states: np.ndarray, actions: np.ndarray) -> float:
        """The cost of a plan: its T stage costs and the terminal cost of x_T."""
        dx = self.difference(states, self.x_star)
        du = actions - self.u_star
        stage = float(np.sum(dx[:-1] ** 2 * self.q) + np.sum(du ** 2 * self.r))
        return stage + self.terminal_weight * float(np.sum(dx[-1] ** 2 * self.q))

    def derivatives(self, states: np.ndarray, actions: np.ndarray):
        """l_x (T + 1, n) and l_xx (T + 1, n, n), the last rows the terminal cost's; l_u (T, m) and
        l_uu (T, m, m); l_ux is zero."""
        steps = len(actions)
        dx = self.difference(states, self.x_star)
        weight = np.ones(steps + 1)
        weight[-1] = self.terminal_weight
        lx = 2.0 * dx * self.q * weight[:, None]
        lxx = 2.0 * weight[:, None, None] * self.Q
        lu = 2.0 * (actions - self.u_star) * self.r
        return lx, lu, lxx, np.broadcast_to(2.0 * self.R, (steps,) + self.R.shape)

    def describe(self) -> str:
        weights = f"Q=diag{np.round(self.q, 4).tolist()}, R=diag{np.round(self.r, 4).tolist()}"
        target = f"x*={np.round(self.x_star, 4).tolist()}, u*={np.round(self.u_star, 4).tolist()}"
        return f"{self.source} cost dx'Q dx + du'R du ({weights}; {target})"


def build_cost(cfg, dynamics, terminal_weight: float = 1.0) -> QuadraticCost:
    """The cost ``cfg.cost`` names (see PlannerConfig.cost), checked against the model's sizes."""
    if cfg.cost not in COSTS:
        raise LfdError(f"unknown algo.cost '{cfg.cost}'; valid: {', '.join(COSTS)}")
    known, source = reward_quadratic(dynamics)
    if cfg.cost == "reward" and known is None:
        raise LfdError(f"algo.cost=reward: lfd cannot compute {dynamics.env_id}'s reward from (s, a); "
                       "use algo.cost=quadratic")
    if cfg.cost == "reward" or (cfg.cost == "auto" and known is not None):
        given = [k for k in ("setpoint", "action_setpoint", "state_weights", "action_weights") if getattr(cfg, k)]
        if given:
            raise LfdError(f"algo.{given[0]} sets the quadratic cost, but algo.cost={cfg.cost} plans with "
                           f"{dynamics.env_id}'s own reward: add algo.cost=quadratic")
        q, r, x_star, u_star = known
        return QuadraticCost(q, r, x_star, u_star, dynamics.difference, terminal_weight, source=source)
    x_star = _sized(cfg.setpoint, dynamics.state_size, "algo.setpoint", dynamics,
                    f"the planning state {dynamics.state_names}")
    x_star = dynamics.default_setpoint() if x_star is None else x_star
    n, m = dynamics.tangent_size, dynamics.action_size
    q = _sized(cfg.state_weights, n, "algo.state_weights", dynamics, f"the tangent of {dynamics.state_names}")
    q = default_state_weights(dynamics) if q is None else q
    r = _sized(cfg.action_weights, m, "algo.action_weights", dynamics, "an action")
    r = np.full(m, 0.01) if r is None else r
    if np.any(q < 0) or np.any(r <= 0):
        raise LfdError("algo.state_weights must be >= 0 and algo.action_weights > 0 (R must be positive definite)")
    u_star = _sized(cfg.action_setpoint, m, "algo.action_setpoint", dynamics, "an action")
    u_star = holding_action(dynamics, x_star) if u_star is None else u_star
    return QuadraticCost(q, r, x_star, u_star, dynamics.difference, terminal_weight)


def reward_quadratic(dynamics):
    """The env's -reward as a quadratic cost, ((Q diag, R diag, x*, u*), what it is), or (None, None):
    the model's own (``reward_weights``: Pendulum-v1's is exact), or, for a learned model of Reacher-v5
    (its planning state is the observation, whose last two entries are fingertip - target), the reward
    with its distance squared, w_dist ||fingertip - target||^2 + w_ctrl ||a||^2 (iLQR needs a quadratic;
    the env pays the distance itself), with the weights the env was made with."""
    known = dynamics.reward_weights()
    if known is not None:
        return known, f"{dynamics.env_id}'s -reward as a"
    if dynamics.learned and dynamics.env_id == "Reacher-v5" and dynamics.state_size == 10:
        kwargs = dynamics.env_kwargs
        q = np.zeros(10)
        q[8:10] = float(kwargs.get("reward_dist_weight", 1.0))
        r = np.full(dynamics.action_size, float(kwargs.get("reward_control_weight", 1.0)))
        return (q, r, np.zeros(10), np.zeros(dynamics.action_size)), \
            "Reacher-v5's -reward with its distance squared, as a"
    return None, None


def default_state_weights(dynamics) -> np.ndarray:
    """1 per position, 0.1 per velocity (and per activation): positions matter, velocities damp."""
    q = np.full(dynamics.tangent_size, 0.1)
    q[:dynamics.position_size] = 1.0
    return q


def _sized(values, size: int, key: str, dynamics, what: str):
    if values is None:
        return None
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (size,):
        raise LfdError(f"{key} has {values.size} value{'s' if values.size != 1 else ''}; {what} of "
                       f"{dynamics.env_id} has {size}")
    return values


def holding_action(dynamics, x_star: np.ndarray) -> np.ndarray:
    """The action that keeps x* where it is, in least squares: one Gauss-Newton step on
    f(x*, u) - x* from u = 0 (0 itself at a rest equilibrium, e.g. an upright pendulum)."""
    u0 = dynamics.clip_action(np.zeros(dynamics.action_size))
    if dynamics.learned:  # not fitted yet when the cost is built: no equilibrium to read
        return u0
    _, b = dynamics.linearise(x_star, u0)
    drift = dynamics.difference(dynamics.step(x_star, u0), x_star)
    if not np.any(drift):
        return u0
    return dynamics.clip_action(u0 - np.linalg.lstsq(b, drift, rcond=None)[0])


class Planner:
    """The seam of every planner: ``act(x)``, ``reset()``, the last act's ``metrics``, a checkpoint's state."""

    def __init__(self, cfg, dynamics):
        self.cfg, self.dynamics = cfg, dynamics
        self.metrics: dict = {}

    def reset(self) -> None:
        """A new episode starts (planners that warm-start forget their last plan)."""

    def act(self, x: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        u = self.dynamics.clip_action(self.plan(np.asarray(x, dtype=np.float64)))
        self.metrics["plan_ms"] = 1000.0 * (time.perf_counter() - start)
        return u

    def plan(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def spawn(self, dynamics) -> "Planner":
        """The same planner (its checkpointed state included) acting in another env, through ``dynamics``."""
        other = type(self)(self.cfg, dynamics)
        other.load_state_dict(self.state_dict())
        return other

    def describe(self) -> str:
        return f"{self.cfg.name} on {self.dynamics.env_id}"

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


class TransitionData:
    """Every transition the run has collected, as growing arrays (the model is refitted on all of them),
    and, for a model told the system's parameters (dynamics=gn), the parameters each was made with."""

    FIELDS = ("obs", "action", "reward", "next_obs", "params")

    def __init__(self):
        self.chunks = {k: [] for k in self.FIELDS}
        self.size = 0

    def add(self, obs, action, reward, next_obs, params=None) -> None:
        for key, value in zip(self.FIELDS, (obs, action, reward, next_obs, params)):
            if value is not None:
                self.chunks[key].append(np.asarray(value, dtype=np.float32))
        self.size += len(obs)

    def arrays(self) -> dict:
        """Each field's rows; ``params`` only where some were recorded, and then for every transition."""
        out = {k: np.concatenate(v) if v else np.zeros((0,)) for k, v in self.chunks.items() if k != "params"}
        if self.chunks["params"]:
            params = np.concatenate(self.chunks["params"])
            if len(params) != self.size:
                raise LfdError(f"the run's model data has physical parameters for {len(params)} of its {self.size} "
                               "transitions (a checkpoint from before dynamics.masses=env?): train it with "
                               "dynamics.masses=nominal")
            out["params"] = params
        return out

    def state_dict(self) -> dict:
        return {k: torch.as_tensor(v) for k, v in self.arrays().items()} if self.size else {}

    def load_state_dict(self, state: dict) -> None:
        self.chunks = {k: [state[k].numpy()] if k in state else [] for k in self.FIELDS}
        self.size = len(state["obs"]) if "obs" in state else 0


class LearnsModel:
    """What a planner on a learned model (``dynamics.learned``: algo=pets, algo=ilqr on dynamics=ensemble
    and the like) adds to the planner seam: every transition kept (``record``, called by the planning
    loop), and the model refitted on all of them once ``cfg.random_steps`` random steps are in, then
    every ``cfg.train_every`` env steps (``fit_due`` / ``fit``); the model and the data go into
    checkpoints (``learning_state``)."""

    learns = True  # the planning loop records transitions and calls fit (lfd/loops/planning.py)

    def start_learning(self, cfg) -> None:
        self.data = TransitionData()
        self.next_fit = cfg.random_steps if cfg.random_steps > 0 else cfg.train_every

    def record(self, obs, action, reward, next_obs, params=None) -> None:
        """Transitions (rows), with the physical parameters of the env each came from where the model
        is told them (``params``, rows; see Dynamics.physical_parameters)."""
        self.data.add(obs, action, reward, next_obs, params)

    def fit_due(self, step: int) -> bool:
        return step >= self.next_fit and self.data.size > 0

    def fit(self, step: int) -> dict:
        """Refit the model on all data; the next fit is train_every steps on."""
        data = self.data.arrays()
        # only a model told the system's parameters takes them (``fit(..., params=)``: dynamics=gn)
        told = {"params": data["params"]} if "params" in data else {}
        metrics = self.dynamics.fit(data["obs"], data["action"], data["reward"], data["next_obs"], **told)
        self.next_fit = step + self.cfg.train_every
        return metrics

    def learning_state(self) -> dict:
        return {"model": self.dynamics.state_dict(), "data": self.data.state_dict(),
                "next_fit": torch.tensor(self.next_fit)}

    def load_learning_state(self, state: dict) -> None:
        self.dynamics.load_state_dict(state["model"])
        self.data.load_state_dict(state["data"])
        self.next_fit = int(state["next_fit"])
