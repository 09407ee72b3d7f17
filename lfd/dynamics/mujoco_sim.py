"""The MuJoCo simulator as a known model (``dynamics=true`` on gymnasium's MuJoCo envs).

One env step of a gymnasium ``MujocoEnv`` is ``frame_skip`` calls of ``mj_step`` with ``data.ctrl``
held at the action (``do_simulation``); the model here takes exactly that step, on its own
``MjData`` sharing the env's ``MjModel`` (so the planner never disturbs the env it acts in, and a
randomised model's current parameters are the ones it plans with). The planning state is
x = (qpos, qvel, act) of size nq + nv + na; its tangent space (MuJoCo's 2 nv + na) is the same
coordinates for hinge and slide joints.

Jacobians, in MuJoCo's tangent space, by one of two routes that give the same matrices (one-sided in the
feasible direction for a control at its bound, in both):

- ``mujoco.mjd_transitionFD`` where the model's integrator allows it (Euler, implicit,
  implicitfast: HalfCheetah, Pusher). It linearises one ``mj_step``; the env step chains the
  ``frame_skip`` substeps it takes, A_env = A_k ... A_1 and B_env = sum_i (A_k ... A_{i+1}) B_i, the
  chain rule of the composed map with each A_i, B_i taken at the substep's own state (at an
  equilibrium all A_i are equal: A_env = A^k, B_env = sum_i A^i B). Chaining the substeps rather
  than differencing the whole step keeps MuJoCo's own treatment of the solver's warm start.
- Centred finite differences of the env step itself (``frame_skip`` mj_steps from a perturbed
  state, the warm start held fixed) where it does not: ``mjd_transitionFD`` refuses the RK4
  integrator, which most gymnasium MuJoCo envs use, the inverted pendulums among them.
  Perturbations are tangent vectors (``mj_integratePos``, ``mj_differentiatePos``), so free and
  ball joints' quaternions stay on their manifold. The cost is that of the first route:
  2 (2 nv + na + nu) env steps.

tests/test_lqr.py checks both against finite differences of the real env step.

Rollouts for a sampling planner (``rollout_batch``: algo=pets dynamics=true, PETS with a perfect model)
run every candidate plan in C through ``mujoco.rollout``, each action held for ``frame_skip`` mj_steps.
The simulator is deterministic, so a candidate's particles are copies. PETS scores them with the env's
own reward, which lfd computes from the observation: so this is offered only where the observation is
the planning state itself (``observes_state``: InvertedPendulum's (qpos, qvel)).
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from lfd.dynamics.base import Dynamics, env_identity


class MujocoDynamics(Dynamics):
    def __init__(self, env, fd_eps: float = 1e-6, fd_centered: bool = True):
        import mujoco

        self._mj = mujoco
        unwrapped = env.unwrapped
        self.model = unwrapped.model
        self.data = mujoco.MjData(self.model)  # scratch: rollouts and differences happen here
        self.frame_skip = int(unwrapped.frame_skip)
        self.fd_eps, self.fd_centered = float(fd_eps), bool(fd_centered)
        m = self.model
        self.nq, self.nv, self.na = m.nq, m.nv, m.na
        self.state_size = m.nq + m.nv + m.na
        self.tangent_size = 2 * m.nv + m.na
        self.position_size = m.nv
        self.action_size = m.nu
        self.action_low = np.asarray(env.action_space.low, dtype=np.float64)
        self.action_high = np.asarray(env.action_space.high, dtype=np.float64)
        self.dt = float(m.opt.timestep * self.frame_skip)
        self.env_id, self.env_kwargs = env_identity(env, type(unwrapped).__name__)
        self.state_names = "(qpos, qvel" + (", act)" if m.na else ")")
        self._init_state = np.concatenate([unwrapped.init_qpos, unwrapped.init_qvel, np.zeros(m.na)])
        self._a = np.zeros((self.tangent_size, self.tangent_size))  # mjd_transitionFD's outputs
        self._b = np.zeros((self.tangent_size, self.action_size))
        self._env = env  # for observes_state, asked only by a planner that needs it (PETS)

    def read_state(self, env, obs) -> np.ndarray:
        return simulator_state(env.unwrapped.data)

    def default_setpoint(self) -> np.ndarray:
        return self._init_state.copy()  # the env's initial qpos, qvel: upright for the inverted pendulums

    def _load(self, x: np.ndarray, u: np.ndarray) -> None:
        d, nq, nv = self.data, self.nq, self.nv
        d.qpos[:] = x[:nq]
        d.qvel[:] = x[nq:nq + nv]
        d.act[:] = x[nq + nv:]
        d.ctrl[:] = u

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        self._load(x, self.clip_action(u))
        self._mj.mj_step(self.model, self.data, nstep=self.frame_skip)
        return simulator_state(self.data)

    @functools.cached_property
    def observes_state(self) -> bool:
        """Whether the env's observation is this model's planning state (see :func:`observes_state`)."""
        return observes_state(self._env)

    @torch.no_grad()
    def rollout_batch(self, x0: np.ndarray, plans: torch.Tensor, particles: int,
                      generator: torch.Generator | None = None) -> tuple[torch.Tensor, None]:
        """Every candidate plan (C, T, m) from x0 on the simulator: states (C, P, T + 1, n), the P particles
        copies (it is deterministic); no rewards (PETS scores the states with the env's reward)."""
        from mujoco import rollout

        mj, k = self._mj, self.frame_skip
        candidates, steps, _ = plans.shape
        self._load(np.asarray(x0, dtype=np.float64), np.zeros(self.action_size))
        spec = mj.mjtState.mjSTATE_FULLPHYSICS
        start = np.empty(mj.mj_stateSize(self.model, spec))
        mj.mj_getState(self.model, self.data, start, spec)
        controls = np.clip(plans.double().numpy(), self.action_low, self.action_high).repeat(k, axis=1)
        out, _ = rollout.rollout(self.model, self.data, initial_state=start[None], control=controls)
        # FULLPHYSICS is (time, qpos, qvel, act, ...): the planning state after each env step's last mj_step
        after = out[:, k - 1::k, 1:1 + self.state_size]
        states = np.concatenate([np.broadcast_to(np.asarray(x0, dtype=np.float64), (candidates, 1, self.state_size)),
                                 after], axis=1)
        states = torch.as_tensor(states, dtype=torch.float32)
        return states[:, None].expand(-1, particles, -1, -1), None

    def describe(self) -> str:
        return f"the MuJoCo simulator itself ({self.frame_skip} mj_steps of {self.model.opt.timestep:g} s per env step)"

    @property
    def uses_transition_fd(self) -> bool:
        """Whether mjd_transitionFD can linearise this model's mj_step (it refuses RK4)."""
        return self.model.opt.integrator != self._mj.mjtIntegrator.mjINT_RK4

    def linearise(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = self.clip_action(u)
        return self._chain_transition_fd(x, u) if self.uses_transition_fd else self._difference_env_step(x, u)

    def _chain_transition_fd(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mj = self._mj
        self._load(x, u)
        a_env, b_env = np.eye(self.tangent_size), np.zeros((self.tangent_size, self.action_size))
        for _ in range(self.frame_skip):
            mj.mjd_transitionFD(self.model, self.data, self.fd_eps, self.fd_centered, self._a, self._b, None, None)
            a_env = self._a @ a_env
            b_env = self._a @ b_env + self._b
            mj.mj_step(self.model, self.data)  # on to the next substep's state (ctrl held)
        return a_env, b_env

    def _difference_env_step(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        eps, centred = self.fd_eps, self.fd_centered
        self._load(x, u)
        self._mj.mj_forward(self.model, self.data)
        warm = self.data.qacc_warmstart.copy()  # every perturbed step starts the solver from the same guess

        def step_from(dx, du):
            self.data.qacc_warmstart[:] = warm
            return self.step(self._perturbed(x, dx), u + du)

        n, m = self.tangent_size, self.action_size
        low, high = np.broadcast_to(self.action_low, (m,)), np.broadcast_to(self.action_high, (m,))
        base = None
        columns = []
        for i in range(n + m):  # one column of [A B] per tangent direction and per action
            delta = np.zeros(n + m)
            delta[i] = eps
            # an action at its bound: one-sided, inside the bounds, as mjd_transitionFD does at ctrl limits (a
            # centred difference would clip u + eps back to u and halve that column of B)
            up = i < n or u[i - n] + eps <= high[i - n]
            down = i < n or u[i - n] - eps >= low[i - n]
            if centred and up and down:
                plus, minus, width = step_from(delta[:n], delta[n:]), step_from(-delta[:n], -delta[n:]), 2 * eps
            else:
                if base is None:
                    base = step_from(np.zeros(n), np.zeros(m))
                plus, minus, width = (step_from(delta[:n], delta[n:]), base, eps) if up else \
                    (base, step_from(-delta[:n], -delta[n:]), eps)
            columns.append(self.difference(plus, minus) / width)
        jac = np.stack(columns, axis=1)
        return jac[:, :n], jac[:, n:]

    def _perturbed(self, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """x moved by the tangent vector dx."""
        if self.nq == self.nv:
            return x + dx
        nq, nv = self.nq, self.nv
        qpos = x[:nq].copy()
        self._mj.mj_integratePos(self.model, qpos, dx[:nv], 1.0)
        return np.concatenate([qpos, x[nq:] + dx[nv:]])

    def difference(self, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        if self.nq == self.nv:  # hinge and slide joints only: the tangent space is the coordinates
            return x - ref
        if x.ndim > 1:
            return np.stack([self.difference(xi, ri) for xi, ri in zip(x, np.broadcast_to(ref, x.shape))])
        nq, nv = self.nq, self.nv
        dq = np.zeros(nv)
        self._mj.mj_differentiatePos(self.model, dq, 1.0, ref[:nq], x[:nq])  # quaternions on their manifold
        return np.concatenate([dq, x[nq:] - ref[nq:]])


def simulator_state(data) -> np.ndarray:
    """The planning state x = (qpos, qvel, act) of an mjData, as a new array."""
    return np.concatenate([data.qpos, data.qvel, data.act])


def observes_state(env) -> bool:
    """Whether ``env``'s observation is its simulator state (qpos, qvel, act), checked on a moved state:
    the env's state is set a little off its initial one, observed, and put back."""
    import mujoco

    unwrapped = env.unwrapped
    if not hasattr(unwrapped, "_get_obs"):
        return False
    m, d = unwrapped.model, unwrapped.data
    saved = d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.qacc_warmstart.copy()
    rng = np.random.default_rng(0)
    try:
        d.qpos[:] = unwrapped.init_qpos + rng.uniform(-0.01, 0.01, m.nq)
        d.qvel[:] = unwrapped.init_qvel + rng.uniform(-0.01, 0.01, m.nv)
        mujoco.mj_forward(m, d)
        obs = np.asarray(unwrapped._get_obs(), dtype=np.float64).reshape(-1)
        state = simulator_state(d)
        return obs.shape == state.shape and bool(np.allclose(obs, state))
    finally:
        d.qpos[:], d.qvel[:], d.act[:], d.qacc_warmstart[:] = saved
        mujoco.mj_forward(m, d)


def random_segments(env, segments: int, length: int, seed: int, first_reset_seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Held-out data for judging a model of ``env``: ``segments`` runs of ``length`` uniform random
    actions, each from the reset state of seed ``first_reset_seed + i``, stepping the unwrapped env
    (no time limit or termination: a fallen pole is still physics to predict). Returns states
    (S, length + 1, nq + nv) as [qpos, qvel] and actions (S, length, m)."""
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    states, actions = [], []
    for i in range(segments):
        env.reset(seed=first_reset_seed + i)
        data = env.unwrapped.data
        us = rng.uniform(low, high, (length, len(low)))
        path = [np.concatenate([data.qpos, data.qvel])]
        for u in us:
            env.unwrapped.step(u)
            path.append(np.concatenate([data.qpos, data.qvel]))
        states.append(path)
        actions.append(us)
    return np.array(states), np.array(actions)
