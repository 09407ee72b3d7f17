"""Residual physics (``dynamics=residual``): the nominal simulator plus a learned correction.

    x' = f_sim(x, u) + g_theta(x, u)

The analytical half, ``f_sim``, is the MuJoCo simulator as ``dynamics=true`` steps it (one env step =
``frame_skip`` mj_steps, ctrl held: :class:`~lfd.dynamics.mujoco_sim.MujocoDynamics`), but on a model
built afresh from the env's spec: the env *as shipped*, so it never sees what the real env's
randomisation (``randomisation=dynamics``) or any other edit changed. The learned half, ``g_theta``, is
trained on the real transitions (x, u, x') to predict what the simulator gets wrong, x' - f_sim(x, u).
It is :class:`~lfd.dynamics.learned.LearnedDynamics` reused whole (one deterministic MLP: input and
target standardisation, a held-out split, early stopping, a reward head), fitted on the rows
(x, u, r, x + (x' - f_sim(x, u))) so that the "state change" it learns is exactly the residual.

- Zeng, Song, Lee, Rodriguez & Funkhouser (2019), "TossingBot: Learning to Throw Arbitrary Objects
  with Residual Physics": a learned residual on top of a ballistic model's prediction.
- Ajay, Wu, Fazeli, Bauza, Kaelbling, Tenenbaum & Rodriguez (2018), "Augmenting Physical Simulators
  with Stochastic Neural Networks": a simulator's next state corrected by a network.

The correction starts at zero: until the first fit (and through the head's zero initialisation) the
model predicts exactly the simulator, so a planner begins from the physics and the data only ever
corrects it.

**The state.** The simulator needs its own state to step, so the model plans on the simulator state
x = (qpos, qvel), read from the env (``read_state``, as ``dynamics=true`` does); the real env is the
same MuJoCo env with other parameters, so its state reads the same way. The planning loop records
*observations* (lfd/loops/planning.py), so the model needs envs whose observation *is* that state:
InvertedPendulum-v5's is (obs = (qpos, qvel)); HalfCheetah, Hopper, Walker2d and Swimmer's are with
``exclude_current_positions_from_observation=False``. It also needs hinge and slide joints only
(nq = nv, no actuator activations), so that the tangent space is the coordinates and Jacobians add.
Other envs get a one-line error.

**Jacobians** (``linearise``): the simulator's own (MujocoDynamics.linearise: mjd_transitionFD or
finite differences of the env step) plus autograd Jacobians of g, A = A_sim + dg/dx, B = B_sim + dg/du.

**Propagation** (``rollout_batch``, PETS' seam): f_sim and g are both deterministic, so every
particle of a candidate follows the same path; it is computed once per candidate and repeated
(``algo.particles=1`` loses nothing). The reward is the correction model's learned reward head, or
the env's own where PETS knows it (InvertedPendulum: its observation is this state).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from lfd.dynamics.base import Dynamics, env_identity
from lfd.errors import LfdError


def nominal_simulator(env, cfg):
    """The MuJoCo simulator of ``env`` as shipped: a fresh env from its spec, so the model never shares
    the (possibly randomised) MjModel of the env being acted in."""
    from lfd.dynamics import _is_mujoco_env
    from lfd.dynamics.mujoco_sim import MujocoDynamics

    unwrapped = env.unwrapped
    env_id, _ = env_identity(env, type(unwrapped).__name__)
    if not _is_mujoco_env(unwrapped) or unwrapped.spec is None:
        raise LfdError(f"dynamics=residual corrects a known simulator: lfd has none of {env_id}; it knows "
                       "gymnasium's MuJoCo envs (InvertedPendulum-v5, HalfCheetah-v5, ...)")
    shipped = gym.make(unwrapped.spec)  # the spec carries the env's kwargs, not lfd's wrappers
    model = MujocoDynamics(shipped, cfg.fd_eps, cfg.fd_centered)
    _check_observation_is_state(shipped, model, env_id)
    return model


def _check_observation_is_state(shipped, model, env_id: str) -> None:
    """The model learns from observations and plans on simulator states: they must be the same vector."""
    m = model.model
    obs, _ = shipped.reset(seed=0)
    data = shipped.unwrapped.data
    state = np.concatenate([data.qpos, data.qvel])
    same = np.shape(obs) == state.shape and np.allclose(obs, state, atol=1e-6)
    if not same or m.na or m.nq != m.nv:
        raise LfdError(f"dynamics=residual plans on the simulator state (qpos, qvel) and learns it from the "
                       f"observation: {env_id}'s observation is not that state (InvertedPendulum-v5's is; "
                       "HalfCheetah/Hopper/Walker2d/Swimmer's with "
                       "+env.kwargs.exclude_current_positions_from_observation=false)")


class ResidualPhysicsDynamics(Dynamics):
    """f_sim + g_theta; see the module docstring."""

    learned = True  # fitted on the run's transitions by algo=pets, one model shared by every env

    def __init__(self, cfg, env):
        from lfd.dynamics.learned import LearnedDynamics

        self.cfg = cfg
        self.sim = nominal_simulator(env, cfg)
        for name in ("state_size", "tangent_size", "position_size", "action_size", "action_low", "action_high",
                     "dt", "env_id", "env_kwargs", "state_names"):
            setattr(self, name, getattr(self.sim, name))
        self.correction = LearnedDynamics(cfg, env, state_size=self.state_size)
        _zero_head(self.correction.net)

    @property
    def fitted(self) -> bool:
        return self.correction.fitted

    @property
    def reward_scored(self) -> bool:
        """The correction's: whether its held-out score counts the reward (see LearnedDynamics)."""
        return self.correction.reward_scored

    @reward_scored.setter
    def reward_scored(self, value: bool) -> None:
        self.correction.reward_scored = value

    # ------------------------------------------------------------------------ the Dynamics seam
    def read_state(self, env, obs) -> np.ndarray:
        return self.sim.read_state(env, obs)

    def default_setpoint(self) -> np.ndarray:
        return self.sim.default_setpoint()

    def difference(self, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        return self.sim.difference(x, ref)

    @torch.no_grad()
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        u = self.clip_action(u)
        correction, _ = self.corrections(torch.as_tensor(x, dtype=torch.float32)[None],
                                         torch.as_tensor(u, dtype=torch.float32)[None])
        return self.sim.step(x, u) + correction[0].double().numpy()

    def linearise(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The simulator's Jacobians plus autograd Jacobians of the correction."""
        u = self.clip_action(u)
        a, b = self.sim.linearise(x, u)
        if not self.fitted:
            return a, b
        xs, us = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(u, dtype=torch.float32)
        da, db = torch.autograd.functional.jacobian(lambda s, v: self.corrections(s[None], v[None])[0][0], (xs, us))
        return a + da.double().numpy(), b + db.double().numpy()

    # ---------------------------------------------------------------------------- predictions
    def corrections(self, states: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """g_theta(x, u) and the learned reward, (B, n) and (B,); both zero before the first fit."""
        if not self.fitted:
            return torch.zeros_like(states), torch.zeros(len(states))
        mean, _ = self.correction.forward_members(states, actions)
        mean = mean[self.correction.elites].mean(0)
        return mean[:, :-1], mean[:, -1]

    def simulate(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """f_sim on every row (float64): one env step of the nominal simulator each."""
        actions = self.clip_action(np.asarray(actions, dtype=np.float64))
        return np.stack([self.sim.step(x, u) for x, u in zip(np.asarray(states, dtype=np.float64), actions)])

    def predict(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x' = f_sim(x, u) + g(x, u) and the learned reward, for rows of states and actions."""
        with torch.no_grad():
            correction, reward = self.corrections(torch.as_tensor(states, dtype=torch.float32),
                                                  torch.as_tensor(self.clip_action(actions), dtype=torch.float32))
        return self.simulate(states, actions) + correction.double().numpy(), reward.double().numpy()

    @torch.no_grad()
    def rollout_batch(self, x0: np.ndarray, plans: torch.Tensor, particles: int,
                      generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Every candidate plan (C, T, m) from x0: states (C, P, T + 1, n), learned rewards (C, P, T).
        Deterministic: each candidate is rolled out once and its particles are copies."""
        candidates, steps, _ = plans.shape
        actions = plans.double().numpy()
        state = np.repeat(np.asarray(x0, dtype=np.float64)[None], candidates, 0)
        states, rewards = [state], []
        for t in range(steps):
            state, reward = self.predict(state, actions[:, t])
            states.append(state)
            rewards.append(reward)
        states = torch.as_tensor(np.stack(states, 1), dtype=torch.float32)  # (C, T + 1, n)
        rewards = torch.as_tensor(np.stack(rewards, 1), dtype=torch.float32)
        return (states[:, None].expand(-1, particles, -1, -1), rewards[:, None].expand(-1, particles, -1))

    # ------------------------------------------------------------------------------- training
    def fit(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
            generator: torch.Generator | None = None) -> dict:
        """Fit g on x' - f_sim(x, u) (the correction model's own fit: splits, normalisation, early
        stopping); adds the simulator's own one-step MSE on the same rows for comparison."""
        states, next_states = np.asarray(obs, dtype=np.float64), np.asarray(next_obs, dtype=np.float64)
        residual = next_states - self.simulate(states, actions)
        # the correction model learns "next - state": give it next = state + residual
        metrics = self.correction.fit(states, np.asarray(actions, dtype=np.float64), np.asarray(rewards),
                                      states + residual, generator)
        metrics["model_sim_mse"] = float((residual ** 2).mean())  # what the simulator alone gets wrong
        return metrics

    # ----------------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict:
        return self.correction.state_dict()  # the simulator is rebuilt from the env's spec

    def load_state_dict(self, state: dict) -> None:
        self.correction.load_state_dict(state)

    def describe(self) -> str:
        return (f"residual physics: the nominal MuJoCo simulator + a learned correction "
                f"({self.cfg.layers}x{self.cfg.hidden} MLP)")


def _zero_head(net) -> None:
    """The correction's output layer at zero, so training starts from the simulator's own prediction."""
    with torch.no_grad():
        net.head.weight.zero_()
        net.head.bias.zero_()
