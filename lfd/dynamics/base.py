"""What a planner asks of a dynamics model: the seam between planners (lfd/algos/lqr.py, ilqr.py)
and the models they plan with (the simulator itself today; learned models later).

A model works on a *planning state* ``x`` (a 1-D float64 array) and env-unit actions ``u`` (the
env's own action space, clipped to its bounds). Deviations between states live in a tangent
space of size ``tangent_size`` (``difference``): for hinge and slide joints it is plain
subtraction, for angles that wrap (Pendulum) or free joints (quaternions) it is not, and the
Jacobians ``A = d x' / d dx`` and ``B = d x' / d u`` are taken in that tangent space.
"""

from __future__ import annotations

import numpy as np


def env_identity(env, fallback: str) -> tuple[str, dict]:
    """(gymnasium id, the keyword arguments it was made with) of ``env``; (``fallback``, {}) for an env
    made without a spec. The kwargs can change an env's reward (Reacher's weights), which a planner
    scoring plans with the env's own reward must follow."""
    spec = env.spec
    return (spec.id, dict(spec.kwargs)) if spec is not None else (fallback, {})


class Dynamics:
    """x' = f(x, u) for one env step, its Jacobians, and how to read x off the env being acted in."""

    state_size: int  # len(x)
    tangent_size: int  # len(difference(x, y)): the size of A's rows and columns
    position_size: int  # the tangent's first coordinates are positions (then velocities, then the rest)
    action_size: int
    action_low: np.ndarray  # the env's action bounds: every action a planner sends is inside them
    action_high: np.ndarray
    dt: float  # seconds per env step
    env_id: str
    env_kwargs: dict  # what the env was made with (gymnasium.make's kwargs)
    state_names: str  # what x holds, for messages, e.g. "(qpos, qvel)"
    learned = False  # a model fitted on the run's transitions (lfd/dynamics/learned.py): one shared by all envs

    def read_state(self, env, obs) -> np.ndarray:
        """The planning state of ``env`` now (a known model reads the simulator; a learned one, ``obs``)."""
        raise NotImplementedError

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def linearise(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of one env step at (x, u), in the tangent space."""
        raise NotImplementedError

    def default_setpoint(self) -> np.ndarray:
        """The state a setpoint controller holds when the config names none."""
        raise NotImplementedError

    def physical_parameters(self, env) -> np.ndarray | None:
        """What a model that is told the system's parameters (dynamics=gn: its bodies' masses) reads off
        ``env`` now, for the transitions it learns from (a learned model's ``fit(..., params=rows)``)
        and the predictions it plans with (:meth:`assume`); None for a model that is not told them
        (every other one)."""
        return None

    def assume(self, params: np.ndarray) -> None:
        """Predict for the system ``params`` describes (as :meth:`physical_parameters` gave them)."""

    def reward_weights(self):
        """The env's reward as a quadratic cost, (Q diagonal, R diagonal, x*, u*) with -reward =
        dx'Q dx + du'R du, where lfd knows it from (s, a); None otherwise."""
        return None

    # ------------------------------------------------------------ defaults built on the above
    def difference(self, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """x - ref in the tangent space (rows of the same shape: one state or a batch)."""
        return x - ref

    def clip_action(self, u: np.ndarray) -> np.ndarray:
        return np.clip(u, self.action_low, self.action_high)

    def rollout(self, x0: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """States x_0 .. x_T under actions u_0 .. u_{T-1}: shape (T + 1, state_size)."""
        states = np.empty((len(actions) + 1, self.state_size))
        states[0] = x0
        for t, u in enumerate(actions):
            states[t + 1] = self.step(states[t], u)
        return states

    def linearise_trajectory(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A_t, B_t along a trajectory: shapes (T, n, n) and (T, n, m), n the tangent size."""
        pairs = [self.linearise(x, u) for x, u in zip(states[:-1], actions)]
        return np.stack([a for a, _ in pairs]), np.stack([b for _, b in pairs])
