"""Infinite-horizon discrete-time LQR about a setpoint.

Kalman (1960), "Contributions to the theory of optimal control"; in discrete time e.g. Anderson &
Moore (1990), "Optimal Control: Linear Quadratic Methods", ch. 2. Linearise one env step of the
known dynamics at the setpoint (x*, u*): dx' = A dx + B du (lfd/dynamics: the MuJoCo simulator's
Jacobians, Pendulum-v1's analytic ones). Minimising sum_t dx'Q dx + du'R du over an infinite
horizon gives the constant feedback

    P = Q + A'PA - A'PB (R + B'PB)^-1 B'PA     (the discrete algebraic Riccati equation)
    K = (R + B'PB)^-1 B'PA,   u = u* - K (x - x*)

(P by scipy.linalg.solve_discrete_are; x - x* in the model's tangent space), clipped to the action
bounds. K, x* and u* are what a checkpoint holds: `lfd eval` acts with them without linearising again.
"""

from __future__ import annotations

import logging

import numpy as np
import torch

from lfd.algos.planning import Planner, build_cost
from lfd.errors import LfdError

log = logging.getLogger("lfd")


def lqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, P) of the infinite-horizon discrete-time LQR for x' = A x + B u, cost x'Qx + u'Ru."""
    from scipy.linalg import solve_discrete_are

    try:
        p = solve_discrete_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise LfdError(f"LQR: the Riccati equation has no stabilising solution at this setpoint "
                       f"((A, B) not stabilisable, or Q, R unsuitable): {str(exc).splitlines()[0]}") from None
    k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    return k, p


class LQR(Planner):
    def __init__(self, cfg, dynamics):
        super().__init__(cfg, dynamics)
        self.cost = build_cost(cfg, dynamics)  # sizes checked here: one line before the run starts
        self.gain = None  # K: computed on first use, or loaded from a checkpoint
        self.x_star, self.u_star = self.cost.x_star, self.cost.u_star
        self.a = self.b = None

    def solve(self) -> None:
        """Linearise at (x*, u*) and solve the Riccati equation for K."""
        self.a, self.b = self.dynamics.linearise(self.x_star, self.u_star)
        self.gain, _ = lqr_gain(self.a, self.b, self.cost.Q, self.cost.R)
        radius = float(np.max(np.abs(np.linalg.eigvals(self.a - self.b @ self.gain))))
        log.info("lqr: K = %s; closed-loop spectral radius of A - BK %.4f (< 1: the linear model is stabilised)",
                 np.round(self.gain, 4).tolist(), radius)

    def plan(self, x: np.ndarray) -> np.ndarray:
        if self.gain is None:
            self.solve()
        return self.u_star - self.gain @ self.dynamics.difference(x, self.x_star)

    def describe(self) -> str:
        return f"lqr on {self.dynamics.env_id}: {self.cost.describe()}"

    def state_dict(self) -> dict:
        if self.gain is None:
            self.solve()
        state = {"K": self.gain, "x_star": self.x_star, "u_star": self.u_star, "A": self.a, "B": self.b}
        return {k: torch.as_tensor(v, dtype=torch.float64) for k, v in state.items() if v is not None}

    def load_state_dict(self, state: dict) -> None:
        n, m = self.dynamics.tangent_size, self.dynamics.action_size
        shapes = {"K": (m, n), "x_star": (self.dynamics.state_size,), "u_star": (m,)}
        for key, shape in shapes.items():
            if tuple(state[key].shape) != shape:
                raise ValueError(f"lqr {key} has shape {tuple(state[key].shape)}; "
                                 f"{self.dynamics.env_id} needs {shape}")
        self.gain, self.x_star, self.u_star = (state[k].numpy().astype(np.float64) for k in ("K", "x_star", "u_star"))
        self.a = state["A"].numpy() if "A" in state else None
        self.b = state["B"].numpy() if "B" in state else None
