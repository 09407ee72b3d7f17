"""iLQR as model-predictive control.

Li & Todorov (2004), "Iterative linear quadratic regulator design for nonlinear biological movement
systems"; the regularisation and line search of Tassa, Erez & Todorov (2012), "Synthesis and
stabilization of complex behaviors through online trajectory optimization". One solve, from x_0 and
a guess of the controls u_0 .. u_{T-1}:

1. roll the controls out on the model; linearise it along the trajectory (A_t, B_t) and take the
   cost's derivatives (l_x, l_u, l_xx, l_uu);
2. backward pass, t = T-1 .. 0, from V_x, V_xx of the terminal cost:
       Q_x = l_x + A'V_x,  Q_u = l_u + B'V_x,  Q_xx = l_xx + A'V_xx A,
       Q_uu = l_uu + B'(V_xx + mu I)B,  Q_ux = B'(V_xx + mu I)A          (Tassa et al., eq. 10)
       k = -Q_uu^-1 Q_u,  K = -Q_uu^-1 Q_ux,  and V_x, V_xx from Q with the unregularised terms;
   a Q_uu that is not positive definite raises mu and the pass starts again;
3. forward pass: u_t = clip(u_t + alpha k_t + K_t (x_t^new - x_t)) on the model, alpha = 1, 1/2, ...
   until the cost falls; then mu shrinks, and if no alpha lowers it mu grows (mu's schedule:
   Delta <- max(Delta_0, Delta Delta_0), mu <- max(mu_min, mu Delta), and the converse);
4. stop when the relative improvement or the largest control change is below the tolerance, when
   mu passes mu_max, or after the iteration budget. Only steps that lower the cost are taken, so
   the cost falls monotonically over the iterations.

Controls stay inside the action bounds: the backward pass clamps each step k_t to them and gives
clamped controls no feedback (Tassa, Mansard & Todorov 2014, one clamping round rather than their
projected Newton QP), and the forward pass clips what the feedback adds. MPC: every env step plans ``horizon`` steps from the true state,
warm-started by the last plan shifted one step (its last control repeated), and acts with the
first control; ``iterations`` bounds the work per step (``first_iterations`` for an episode's first).

On a learned model (``dynamics=ensemble|mlp|gn|residual``) iLQR learns it as PETS does
(:class:`lfd.algos.planning.LearnsModel`): ``algo.random_steps`` random steps, then a refit on all
transitions every ``algo.train_every``; it plans on the elites' mean prediction and its autograd
Jacobians, from the observation.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from lfd.algos.planning import LearnsModel, Planner, build_cost


@dataclass
class Solution:
    states: np.ndarray  # (T + 1, state_size)
    actions: np.ndarray  # (T, action_size)
    costs: list = field(default_factory=list)  # the cost before the first iteration, then after each accepted step
    iterations: int = 0  # backward passes that ended in a forward pass (accepted or not)
    converged: bool = False


class Regularisation:
    """mu and its schedule (Tassa et al. 2012, section II.F)."""

    def __init__(self, cfg):
        self.cfg, self.mu, self.delta = cfg, float(cfg.mu_init), 1.0

    def increase(self) -> bool:
        """Raise mu; False once it passes mu_max (no descent direction left at this point)."""
        factor = self.cfg.mu_factor
        self.delta = max(factor, self.delta * factor)
        self.mu = max(self.cfg.mu_min, self.mu * self.delta)
        return self.mu <= self.cfg.mu_max

    def decrease(self) -> None:
        factor = self.cfg.mu_factor
        self.delta = min(1.0 / factor, self.delta / factor)
        self.mu = self.mu * self.delta if self.mu * self.delta > self.cfg.mu_min else 0.0


def backward_pass(a, b, lx, lu, lxx, luu, mu: float, room_below, room_above):
    """Feedforward k (T, m) and feedback K (T, m, n) of one backward pass, or None when a
    regularised Q_uu is not positive definite. The cost's derivatives: l_x (T + 1, n) and l_xx
    (T + 1, n, n), the terminal cost's last; l_u (T, m), l_uu (T, m, m). ``room_below``/``room_above``
    (T, m): how far each control may move before it leaves the action bounds (see :func:`box_step`)."""
    steps, n, m = b.shape
    k, gains = np.empty((steps, m)), np.empty((steps, m, n))
    vx, vxx = lx[-1], lxx[-1]
    for t in range(steps - 1, -1, -1):
        at, bt = a[t], b[t]
        vxx_a, vxx_b = vxx @ at, vxx @ bt
        qx = lx[t] + at.T @ vx
        qu = lu[t] + bt.T @ vx
        qxx = lxx[t] + at.T @ vxx_a
        quu = luu[t] + bt.T @ vxx_b
        qux = bt.T @ vxx_a
        # V_xx + mu I: a penalty on moving the states, not the controls (Tassa et al. 2012, eq. 10)
        quu_reg = quu + mu * (bt.T @ bt)
        qux_reg = qux + mu * (bt.T @ at)
        try:
            np.linalg.cholesky(quu_reg)
        except np.linalg.LinAlgError:
            return None
        kt, kk = box_step(quu_reg, qu, qux_reg, room_below[t], room_above[t])
        k[t], gains[t] = kt, kk
        vx = qx + kk.T @ quu @ kt + kk.T @ qu + qux.T @ kt
        vxx = qxx + kk.T @ quu @ kk + kk.T @ qux + qux.T @ kk
        vxx = 0.5 * (vxx + vxx.T)
    return k, gains


def box_step(quu, qu, qux, below, above):
    """k = argmin 0.5 k'Q_uu k + Q_u'k within below <= k <= above, and K, after Tassa, Mansard &
    Todorov (2014, "Control-limited differential dynamic programming"): controls the unconstrained
    step would push out of bounds are clamped, the free ones re-solved with those fixed, and the
    clamped ones get no feedback (their K rows are 0: a small change of state leaves them at the bound).
    One clamping round: exact for one action, an approximation of their projected Newton QP beyond."""
    k = -np.linalg.solve(quu, qu)
    clamped = (k < below) | (k > above)
    if not clamped.any():
        return k, -np.linalg.solve(quu, qux)
    free = ~clamped
    k = np.clip(k, below, above)
    gains = np.zeros_like(qux)
    if free.any():
        q_ff = quu[np.ix_(free, free)]
        k[free] = -np.linalg.solve(q_ff, qu[free] + quu[np.ix_(free, clamped)] @ k[clamped])
        k[free] = np.clip(k[free], below[free], above[free])
        gains[free] = -np.linalg.solve(q_ff, qux[free])
    return k, gains


def forward_pass(dynamics, x0, states, actions, k, gains, alpha: float):
    """The new trajectory from x0 with u_t = clip(u_t + alpha k_t + K_t (x_t^new - x_t))."""
    new_states = np.empty_like(states)
    new_actions = np.empty_like(actions)
    new_states[0] = x0
    for t in range(len(actions)):
        u = actions[t] + alpha * k[t] + gains[t] @ dynamics.difference(new_states[t], states[t])
        new_actions[t] = dynamics.clip_action(u)
        new_states[t + 1] = dynamics.step(new_states[t], new_actions[t])
    return new_states, new_actions


def solve(dynamics, cost, x0: np.ndarray, actions: np.ndarray, cfg, max_iterations: int) -> Solution:
    """iLQR from x0 and the initial controls ``actions`` (T, m); see the module docstring."""
    actions = dynamics.clip_action(np.asarray(actions, dtype=np.float64))
    states = dynamics.rollout(x0, actions)
    total = cost.total(states, actions)
    out = Solution(states, actions, [total])
    reg = Regularisation(cfg)
    span = np.max(dynamics.action_high - dynamics.action_low)
    while out.iterations < max_iterations:
        a, b = dynamics.linearise_trajectory(states, actions)
        derivatives = cost.derivatives(states, actions)
        room = (dynamics.action_low - actions, dynamics.action_high - actions)
        pass_ = backward_pass(a, b, *derivatives, reg.mu, *room)
        while pass_ is None:  # Q_uu not positive definite: more regularisation
            if not reg.increase():
                return out
            pass_ = backward_pass(a, b, *derivatives, reg.mu, *room)
        out.iterations += 1
        k, gains = pass_
        accepted, alpha = None, 1.0
        for step in range(cfg.line_search_steps):
            alpha = 0.5 ** step
            new_states, new_actions = forward_pass(dynamics, x0, states, actions, k, gains, alpha)
            new_total = cost.total(new_states, new_actions)
            if new_total < total:
                accepted = (new_states, new_actions, new_total)
                break
        if accepted is None:
            if not reg.increase():
                out.converged = True  # no step lowers the cost even at a tiny step size: a local minimum
                return out
            continue
        change = float(np.max(np.abs(accepted[1] - actions))) / span if span > 0 else 0.0
        improvement = (total - accepted[2]) / max(abs(total), 1e-12)
        states, actions, total = accepted
        out.states, out.actions = states, actions
        out.costs.append(total)
        reg.decrease()
        # Converged when the full step changes little; a small gain from a shortened step says only
        # that the quadratic model was poor there, not that the plan is near a minimum.
        if alpha == 1.0 and (improvement < cfg.tolerance or change < cfg.tolerance):
            out.converged = True
            return out
    return out


class ILQR(LearnsModel, Planner):
    def __init__(self, cfg, dynamics):
        super().__init__(cfg, dynamics)
        self.cost = build_cost(cfg, dynamics, cfg.terminal_weight)
        self.last_plan = None  # the previous step's controls, to warm-start from
        self.learns = dynamics.learned  # a learned model: the planning loop feeds it transitions
        if self.learns:
            self.start_learning(cfg)

    def reset(self) -> None:
        self.last_plan = None

    def initial_plan(self) -> np.ndarray:
        """An episode's first guess: u* at every step."""
        return np.tile(self.dynamics.clip_action(self.cost.u_star), (self.cfg.horizon, 1))

    def plan(self, x: np.ndarray) -> np.ndarray:
        if self.last_plan is None:
            guess, budget = self.initial_plan(), self.cfg.first_iterations
        else:  # the last plan, one step on: its tail repeats its last control
            guess, budget = np.concatenate([self.last_plan[1:], self.last_plan[-1:]]), self.cfg.iterations
        solution = solve(self.dynamics, self.cost, x, guess, self.cfg, budget)
        self.last_plan = solution.actions
        self.metrics = {"iterations": solution.iterations, "cost_before": solution.costs[0],
                        "cost_after": solution.costs[-1]}
        return solution.actions[0]

    def spawn(self, dynamics) -> "ILQR":
        """Another env's planner; on a learned model it shares this one's model and data (as PETS')."""
        if not self.learns:
            return super().spawn(dynamics)
        other = copy.copy(self)
        other.reset()
        return other

    def state_dict(self) -> dict:
        return self.learning_state() if self.learns else {}

    def load_state_dict(self, state: dict) -> None:
        if self.learns:
            self.load_learning_state(state)

    def describe(self) -> str:
        return (f"ilqr on {self.dynamics.env_id}: horizon {self.cfg.horizon} steps "
                f"({self.cfg.horizon * self.dynamics.dt:.2f} s), {self.cost.describe()}, "
                f"terminal weight {self.cfg.terminal_weight}"
                + (f"; learning its model: {self.dynamics.describe()}" if self.learns else ""))
