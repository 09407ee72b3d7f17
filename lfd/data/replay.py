"""Replay = storage + sampler.

:class:`ReplayStorage` is a ring buffer laid out ``(rows, num_envs, ...)`` so that each env's
episode occupies consecutive rows: HER can then find "a later state of the same episode" by row
arithmetic. Samplers turn storage into :class:`Batch` objects; the uniform and HER samplers live
here, and demo-mixing or prioritised samplers plug in with the same ``sample(batch_size)`` seam.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
import torch

from lfd.errors import LfdError, one_of


@dataclass
class Batch:
    """A typed batch of transitions. Observations are raw policy inputs (obs ++ desired goal)."""

    obs: torch.Tensor
    action: torch.Tensor  # in the networks' [-1, 1] units
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor  # 1.0 where the episode really ended: no bootstrapping
    weight: Optional[torch.Tensor] = None  # importance weights (prioritised samplers)
    index: Optional[np.ndarray] = None  # where the samples came from, for priority updates
    demo: Optional[torch.Tensor] = None  # 1.0 for rows drawn from demonstrations (demo-mix samplers)
    discount: Optional[torch.Tensor] = None  # gamma^k for k-step targets (None: the algo's gamma)
    # An n-step view of the same rows beside the 1-step one (DQfD's J_n uses both).
    n_reward: Optional[torch.Tensor] = None
    n_next_obs: Optional[torch.Tensor] = None
    n_terminated: Optional[torch.Tensor] = None
    n_discount: Optional[torch.Tensor] = None


class ReplayStorage:
    """Transitions from ``num_envs`` envs stepped together, with episode boundaries.

    Fields: ``obs`` and ``next_obs`` (the observation, without goal), ``action``, ``reward``,
    ``terminated``; goal envs add ``desired_goal`` and ``next_achieved_goal``. ``ep_start`` and
    ``ep_end`` hold each transition's episode bounds as unwrapped row counters (``ep_end`` is -1
    while the episode is still running).
    """

    def __init__(self, capacity: int, num_envs: int, obs_shape: tuple, act_dim: int, goal_dim: int = 0):
        if capacity < num_envs:
            raise LfdError(f"algo.replay.capacity ({capacity}) must be at least env.num_envs ({num_envs})")
        self.rows = capacity // num_envs
        self.num_envs = num_envs
        self.goal_dim = goal_dim
        shape = (self.rows, num_envs)
        # np.zeros maps pages lazily: a large capacity costs memory only as it fills.
        self.fields: dict[str, np.ndarray] = {
            "obs": np.zeros(shape + tuple(obs_shape), np.float32),
            "next_obs": np.zeros(shape + tuple(obs_shape), np.float32),
            "action": np.zeros(shape + (act_dim,), np.float32),
            "reward": np.zeros(shape, np.float32),
            "terminated": np.zeros(shape, np.float32),
        }
        if goal_dim:
            self.fields["desired_goal"] = np.zeros(shape + (goal_dim,), np.float32)
            self.fields["next_achieved_goal"] = np.zeros(shape + (goal_dim,), np.float32)
        self.ep_start = np.zeros(shape, np.int64)
        self.ep_end = np.full(shape, -1, np.int64)
        self.current_start = np.zeros(num_envs, np.int64)
        self.rows_written = 0  # unwrapped: the next row to write is rows_written % rows

    def __len__(self) -> int:
        return min(self.rows_written, self.rows) * self.num_envs

    @property
    def oldest_row(self) -> int:
        return max(0, self.rows_written - self.rows)

    def add(self, obs: dict, done: np.ndarray) -> None:
        """Write one row (a transition per env). ``done`` marks episodes that ended (either way)."""
        row = self.rows_written % self.rows
        for key, value in obs.items():
            self.fields[key][row] = value
        self.ep_start[row] = self.current_start
        self.ep_end[row] = -1
        self.rows_written += 1
        for env in np.flatnonzero(done):
            self._end_episode(env)

    def _end_episode(self, env: int) -> None:
        start = max(int(self.current_start[env]), self.oldest_row)
        self.ep_end[np.arange(start, self.rows_written) % self.rows, env] = self.rows_written
        self.current_start[env] = self.rows_written

    def close_episodes(self) -> None:
        """End every running episode at the newest row (used on resume: env state is not saved)."""
        for env in range(self.num_envs):
            if self.current_start[env] < self.rows_written:
                self._end_episode(env)

    def sample_rows(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Uniform (unwrapped row, env) pairs over what is stored."""
        if self.rows_written == 0:
            raise LfdError("cannot sample from an empty replay buffer")
        rows = rng.integers(self.oldest_row, self.rows_written, size=n)
        envs = rng.integers(0, self.num_envs, size=n)
        return rows, envs

    def episode_end(self, rows: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """Exclusive episode end per sample; a running episode ends, for now, at the newest row."""
        end = self.ep_end[rows % self.rows, envs]
        return np.where(end < 0, self.rows_written, end)

    # -- checkpoints: only the filled part, as tensors (loadable with weights_only=True)
    def state_dict(self) -> dict:
        filled = min(self.rows_written, self.rows)
        state = {k: torch.from_numpy(v[:filled].copy()) for k, v in self.fields.items()}
        state.update(ep_start=torch.from_numpy(self.ep_start[:filled].copy()),
                     ep_end=torch.from_numpy(self.ep_end[:filled].copy()),
                     current_start=torch.from_numpy(self.current_start.copy()),
                     rows_written=torch.tensor(self.rows_written), rows=torch.tensor(self.rows))
        return state

    def load_state_dict(self, state: dict) -> None:
        if int(state["rows"]) != self.rows or state["obs"].shape[1:] != self.fields["obs"].shape[1:]:
            raise LfdError("the checkpoint's replay buffer has another shape than this run's "
                           "(capacity, num_envs or observation size changed)")
        filled = state["obs"].shape[0]
        for key, value in self.fields.items():
            value[:filled] = state[key].numpy()
        self.ep_start[:filled] = state["ep_start"].numpy()
        self.ep_end[:filled] = state["ep_end"].numpy()
        self.current_start[:] = state["current_start"].numpy()
        self.rows_written = int(state["rows_written"])


def _to_batch(storage: ReplayStorage, rows: np.ndarray, envs: np.ndarray, goal: Optional[np.ndarray],
              reward: Optional[np.ndarray], device: torch.device) -> Batch:
    f, pos = storage.fields, rows % storage.rows
    obs, next_obs = f["obs"][pos, envs], f["next_obs"][pos, envs]
    if goal is not None:
        obs = np.concatenate([obs.reshape(len(pos), -1), goal], axis=1)
        next_obs = np.concatenate([next_obs.reshape(len(pos), -1), goal], axis=1)
    if reward is None:
        reward = f["reward"][pos, envs]

    def t(x):
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(device)

    return Batch(obs=t(obs), action=t(f["action"][pos, envs]), reward=t(reward), next_obs=t(next_obs),
                 terminated=t(f["terminated"][pos, envs]), index=np.stack([rows, envs]))


def n_step_targets(batch: Batch, storage: ReplayStorage, rows: np.ndarray, envs: np.ndarray, n: int,
                   gamma: float, device, attach: bool = False) -> None:
    """Turn a batch of 1-step transitions into n-step ones, in place (``attach``: put the n-step
    view in the ``n_*`` fields and keep the 1-step one).

    reward = sum_{j<k} gamma^j r_{t+j}, next_obs = s_{t+k}, terminated = terminated_{t+k-1},
    discount = gamma^k, where k <= n stops early at a termination or at the episode's end (a
    truncation, where the last next_obs is the true final observation and bootstrapping goes on).
    """
    f, R = storage.fields, storage.rows
    end = storage.episode_end(rows, envs)
    reward = f["reward"][rows % R, envs].astype(np.float64)
    last, k = rows.copy(), np.ones(len(rows))
    alive = f["terminated"][rows % R, envs] == 0
    for j in range(1, n):
        step = rows + j
        ok = alive & (step < end)
        reward = reward + np.where(ok, gamma ** j * f["reward"][step % R, envs], 0.0)
        last = np.where(ok, step, last)
        k = np.where(ok, j + 1, k)
        alive = ok & (f["terminated"][step % R, envs] == 0)
    obs_part = f["next_obs"][last % R, envs].reshape(len(rows), -1)
    goal_part = batch.next_obs[:, obs_part.shape[1]:].cpu().numpy()
    t = lambda x: torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(device)  # noqa: E731
    values = (t(reward), t(np.concatenate([obs_part, goal_part], axis=1)), t(f["terminated"][last % R, envs]),
              t(gamma ** k))
    if attach:
        batch.n_reward, batch.n_next_obs, batch.n_terminated, batch.n_discount = values
    else:
        batch.reward, batch.next_obs, batch.terminated, batch.discount = values


def add_n_step_views(batch: Batch, storage: ReplayStorage, rows: np.ndarray, envs: np.ndarray, n_step: int,
                     extra_n_step: int, gamma: float, device) -> Batch:
    """The sampler's n-step settings applied to a fresh 1-step batch: ``n_step`` > 1 replaces its
    targets, ``extra_n_step`` > 1 attaches a second view beside them (DQfD's and DDPGfD's J_n)."""
    if n_step > 1:
        n_step_targets(batch, storage, rows, envs, n_step, gamma, device)
    if extra_n_step > 1:
        n_step_targets(batch, storage, rows, envs, extra_n_step, gamma, device, attach=True)
    return batch


class UniformSampler:
    """Every stored transition equally likely, with the reward it was stored with (n-step optional)."""

    def __init__(self, storage: ReplayStorage, rng: np.random.Generator, device="cpu", n_step: int = 1,
                 gamma: float = 0.99, extra_n_step: int = 0):
        self.storage, self.rng, self.device = storage, rng, torch.device(device)
        self.n_step, self.gamma, self.extra_n_step = n_step, gamma, extra_n_step

    def sample(self, batch_size: int) -> Batch:
        rows, envs = self.storage.sample_rows(self.rng, batch_size)
        goal = None
        if self.storage.goal_dim:
            goal = self.storage.fields["desired_goal"][rows % self.storage.rows, envs]
        batch = _to_batch(self.storage, rows, envs, goal, None, self.device)
        return add_n_step_views(batch, self.storage, rows, envs, self.n_step, self.extra_n_step, self.gamma,
                                self.device)


HER_STRATEGIES = ("future", "final", "episode")


class HerSampler:
    """Hindsight experience replay (Andrychowicz et al. 2017) as a sampler, relabelling at sample time.

    A fraction ``k / (k + 1)`` of each batch gets its desired goal replaced by a goal achieved in
    the same episode: a later one (``future``), the last one (``final``) or any (``episode``).
    Rewards of the whole batch are recomputed with the env's ``compute_reward(achieved, goal, info)``
    (Fetch ignores ``info``), so stored and relabelled transitions follow one reward function.
    """

    def __init__(self, storage: ReplayStorage, rng: np.random.Generator, compute_reward: Callable,
                 strategy: str = "future", k: int = 4, device="cpu"):
        if not storage.goal_dim:
            raise LfdError("HER needs a goal-conditioned env (a dict observation with achieved and "
                           "desired goals); this env has none: use an algo without _her")
        if strategy not in HER_STRATEGIES:
            raise one_of("algo.replay.her_strategy", strategy, HER_STRATEGIES)
        if k < 0:
            raise LfdError(f"algo.replay.her_k must be >= 0, got {k}")
        self.storage, self.rng, self.compute_reward = storage, rng, compute_reward
        self.strategy, self.relabel_prob, self.device = strategy, k / (k + 1.0), torch.device(device)

    def relabelled_goals(self, rows: np.ndarray, envs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Goals for a batch, and the mask of which were relabelled."""
        s = self.storage
        goal = s.fields["desired_goal"][rows % s.rows, envs].copy()
        relabel = self.rng.random(len(rows)) < self.relabel_prob
        r_rows, r_envs = rows[relabel], envs[relabel]
        end = s.episode_end(r_rows, r_envs)
        if self.strategy == "future":  # a state at or after t: the achieved goal after step t' >= t
            source = self.rng.integers(r_rows, end)
        elif self.strategy == "final":
            source = end - 1
        else:  # episode: any step of the same episode still in storage
            start = np.maximum(s.ep_start[r_rows % s.rows, r_envs], s.oldest_row)
            source = self.rng.integers(start, end)
        goal[relabel] = s.fields["next_achieved_goal"][source % s.rows, r_envs]
        return goal, relabel

    def sample(self, batch_size: int) -> Batch:
        s = self.storage
        rows, envs = s.sample_rows(self.rng, batch_size)
        goal, _ = self.relabelled_goals(rows, envs)
        achieved = s.fields["next_achieved_goal"][rows % s.rows, envs]
        reward = np.asarray(self.compute_reward(achieved, goal, {}), dtype=np.float32)
        return _to_batch(s, rows, envs, goal, reward, self.device)


def concat_batches(parts: list[Batch]) -> Batch:
    """One batch from several, row-wise; tensor fields that every part has are kept."""
    joined = {f.name: torch.cat([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(Batch)
              if all(isinstance(getattr(p, f.name), torch.Tensor) for p in parts)}
    return Batch(**joined)


class DemoMixSampler:
    """A fixed share of every batch from demonstrations, the rest from the agent's own replay.

    Nair et al. (2018) drew 128 of each 1024 transitions from a separate demo buffer that is never
    overwritten. Both parts use their own sampler (so demo transitions get HER relabelling too)
    and the batch carries a ``demo`` mask for the behaviour-cloning term.
    """

    def __init__(self, replay_sampler, demo_sampler, demo_share: float):
        if not 0.0 < demo_share < 1.0:
            raise LfdError(f"algo.demo_share must be in (0, 1), got {demo_share}")
        self.replay, self.demos, self.demo_share = replay_sampler, demo_sampler, demo_share

    def sample(self, batch_size: int) -> Batch:
        n_demo = max(1, int(round(self.demo_share * batch_size)))
        own = self.replay.sample(batch_size - n_demo)
        batch = concat_batches([own, self.demos.sample(n_demo)])
        batch.demo = torch.cat([torch.zeros(batch_size - n_demo), torch.ones(n_demo)]).to(own.obs.device)
        return batch

    def sample_demos(self, batch_size: int) -> Batch:
        """Demo rows only (pre-training before interaction)."""
        batch = self.demos.sample(batch_size)
        batch.demo = torch.ones_like(batch.reward)
        return batch


def demo_storage(demos, spec) -> ReplayStorage:
    """Demonstrations as a replay storage of their own (one env, episodes in order, never evicted)."""
    storage = ReplayStorage(len(demos), 1, spec.obs_shape, spec.stored_act_dim, spec.goal_dim)
    obs_dim = int(np.prod(spec.obs_shape))
    for sl in demos.episode_slices():
        for t in range(sl.start, sl.stop):
            row = {"obs": demos.obs[t, :obs_dim][None], "next_obs": demos.next_obs[t, :obs_dim][None],
                   "action": spec.to_stored_action(demos.actions[t])[None], "reward": demos.rewards[t:t + 1],
                   "terminated": demos.terminations[t:t + 1]}
            if spec.goal_dim:
                row["desired_goal"] = demos.obs[t, obs_dim:][None]
                row["next_achieved_goal"] = demos.next_achieved_goal[t][None]
            storage.add(row, np.array([t == sl.stop - 1]))
    return storage
