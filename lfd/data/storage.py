"""Replay storage: a ring buffer of transitions from ``num_envs`` envs, and the typed Batch samplers make.

:class:`ReplayStorage` is laid out ``(rows, num_envs, ...)`` so that each env's episode occupies
consecutive rows: HER can then find "a later state of the same episode" by row arithmetic.
Samplers (``samplers.py``, ``priority.py``) turn storage into :class:`Batch` objects.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch

from lfd.errors import LfdError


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
    # A residual policy's base action (lfd/algos/residual.py) at obs, next_obs and n_next_obs, in
    # [-1, 1] units, for the goal each row carries (relabelled or not); None without a residual.
    base_action: Optional[torch.Tensor] = None
    next_base_action: Optional[torch.Tensor] = None
    n_next_base_action: Optional[torch.Tensor] = None
    # The env's state vector at obs and next_obs (env.obs=pixels with algo.asymmetric: what the critics read;
    # next_state is the final state where an episode ended); None where replay keeps no state.
    state: Optional[torch.Tensor] = None
    next_state: Optional[torch.Tensor] = None
    # A reward term's value fixed when the transition was collected (reward=video: it depends on the
    # episode's progress); None where replay keeps none
    collected_reward: Optional[torch.Tensor] = None


class ReplayStorage:
    """Transitions from ``num_envs`` envs stepped together, with episode boundaries.

    Fields: ``obs`` and ``next_obs`` (the observation, without goal), ``action``, ``reward``,
    ``terminated``; goal envs add ``desired_goal`` and ``next_achieved_goal``. ``ep_start`` and
    ``ep_end`` hold each transition's episode bounds as unwrapped row counters (``ep_end`` is -1
    while the episode is still running).

    ``obs_dtype`` is what ``obs`` and ``next_obs`` are stored as: float32 for state vectors, uint8 for
    pixel frames (``env.obs=pixels``), which :func:`to_batch` turns into float32 only for the sampled
    rows. Memory: 84x84 frames stacked 3 (9 x 84 x 84 uint8) are 63,504 bytes per observation, so
    obs + next_obs cost 12.7 GB per 100k transitions (50.8 GB as float32); storing each frame once
    and sharing it between the stacks of obs and next_obs (not done: episode ends, the ring's
    wrap-around and n-step views need care) would be about 2.1 GB (one 3 x 84 x 84 frame per transition).

    ``state_dim`` > 0 adds float32 ``state`` and ``next_state`` fields: the env's state vector beside
    pixel frames, for an asymmetric critic (``algo.asymmetric``); ``next_state`` is the state of
    ``next_obs``, the final one where an episode ended (not the autoreset's).

    ``proprio_dim`` > 0 adds float32 ``proprio`` and ``next_proprio`` (env.pixels.proprio=true: the vector
    beside the frames), which batches put between the frames and the goal.

    ``scalars`` names extra float32 per-transition fields (``collected_reward``: reward=video's value,
    fixed when the transition was collected).
    """

    def __init__(self, capacity: int, num_envs: int, obs_shape: tuple, act_dim: int, goal_dim: int = 0,
                 obs_dtype=np.float32, state_dim: int = 0, proprio_dim: int = 0, scalars: tuple = ()):
        if capacity < num_envs:
            raise LfdError(f"algo.replay.capacity ({capacity}) must be at least env.num_envs ({num_envs})")
        self.rows = capacity // num_envs
        self.num_envs = num_envs
        self.goal_dim = goal_dim
        shape = (self.rows, num_envs)
        self.obs_dtype = np.dtype(obs_dtype)
        # np.zeros maps pages lazily: a large capacity costs memory only as it fills, where the OS lets a
        # process reserve it (frames at a large capacity can exceed what it lets reserve: one line then)
        try:
            obs_fields = {key: np.zeros(shape + tuple(obs_shape), self.obs_dtype) for key in ("obs", "next_obs")}
        except MemoryError:
            need = 2 * self.rows * num_envs * int(np.prod(obs_shape)) * self.obs_dtype.itemsize / 2**30
            raise LfdError(f"replay: obs and next_obs at algo.replay.capacity={capacity} need {need:.1f} GiB, more "
                           "than this machine lets the process reserve: lower algo.replay.capacity (or, for pixels, "
                           "env.pixels.width/height/frame_stack)") from None
        self.fields: dict[str, np.ndarray] = {
            **obs_fields,
            "action": np.zeros(shape + (act_dim,), np.float32),
            "reward": np.zeros(shape, np.float32),
            "terminated": np.zeros(shape, np.float32),
        }
        if goal_dim:
            self.fields["desired_goal"] = np.zeros(shape + (goal_dim,), np.float32)
            self.fields["next_achieved_goal"] = np.zeros(shape + (goal_dim,), np.float32)
        if state_dim:
            self.fields["state"] = np.zeros(shape + (state_dim,), np.float32)
            self.fields["next_state"] = np.zeros(shape + (state_dim,), np.float32)
        if proprio_dim:
            self.fields["proprio"] = np.zeros(shape + (proprio_dim,), np.float32)
            self.fields["next_proprio"] = np.zeros(shape + (proprio_dim,), np.float32)
        for name in scalars:
            self.fields[name] = np.zeros(shape, np.float32)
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

    def prefill(self, rows: dict) -> int:
        """Write transitions that came before the run (demos seeding D_env), flat (N, ...) per field, as
        closed blocks: env column e gets the e-th of ``num_envs`` equal contiguous parts (a remainder
        of fewer than ``num_envs`` rows is dropped). Returns the rows written, N rounded down.
        Only for an empty storage; the block's bounds are one episode per column (1-step uniform
        sampling, MBPO's, reads no episode bounds)."""
        if self.rows_written:
            raise LfdError("prefill writes into an empty replay buffer only")
        per_env = len(rows["obs"]) // self.num_envs
        if per_env > self.rows:
            raise LfdError(f"{per_env * self.num_envs} demo transitions do not fit algo.replay.capacity "
                           f"({self.rows * self.num_envs}): raise it or use fewer demos.episodes")
        for key, value in rows.items():
            block = np.asarray(value)[:per_env * self.num_envs]
            self.fields[key][:per_env] = block.reshape(self.num_envs, per_env, *block.shape[1:]).swapaxes(0, 1)
        self.ep_start[:per_env] = 0
        self.ep_end[:per_env] = per_env
        self.rows_written = per_env
        self.current_start[:] = per_env
        return per_env * self.num_envs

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
        saved_dtype = np.dtype(str(state["obs"].dtype).removeprefix("torch."))
        if saved_dtype != self.obs_dtype:
            raise LfdError(f"the checkpoint's replay buffer stores observations as {saved_dtype}, this run as "
                           f"{self.obs_dtype} (env.obs changed)")
        missing = [key for key in self.fields if key not in state]
        if missing:
            raise LfdError(f"the checkpoint's replay buffer has no {', '.join(missing)} (this run stores them: "
                           "algo.asymmetric, env.pixels.proprio or the env changed)")
        filled = state["obs"].shape[0]
        for key, value in self.fields.items():
            value[:filled] = state[key].numpy()
        self.ep_start[:filled] = state["ep_start"].numpy()
        self.ep_end[:filled] = state["ep_end"].numpy()
        self.current_start[:] = state["current_start"].numpy()
        self.rows_written = int(state["rows_written"])


def to_batch(storage: ReplayStorage, rows: np.ndarray, envs: np.ndarray, goal: Optional[np.ndarray],
             reward: Optional[np.ndarray], device: torch.device) -> Batch:
    """Policy inputs of the rows: obs ++ goal; pixel frames flattened first where vectors (proprio, the goal)
    follow them, or kept (B, C, H, W) where none do (``lfd.envs.make.EnvSpec.image_size``)."""
    f, pos = storage.fields, rows % storage.rows
    obs, next_obs = f["obs"][pos, envs], f["next_obs"][pos, envs]
    if reward is None:
        reward = f["reward"][pos, envs]

    def t(x):
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(device)

    vectors = [[f["proprio"][pos, envs]], [f["next_proprio"][pos, envs]]] if "proprio" in f else [[], []]
    if goal is not None:
        vectors[0].append(goal)
        vectors[1].append(goal)
    if storage.obs_dtype == np.uint8:  # pixels: uint8 rows go to the device, float32 only there
        obs_t, next_obs_t = (torch.from_numpy(np.ascontiguousarray(x)).to(device).float() for x in (obs, next_obs))
        if vectors[0]:  # the vectors beside the frames, joined on the device
            obs_t, next_obs_t = (torch.cat([x.flatten(1), t(np.concatenate(v, axis=1))], dim=1)
                                 for x, v in zip((obs_t, next_obs_t), vectors))
    else:
        if vectors[0]:
            obs, next_obs = (np.concatenate([x.reshape(len(pos), -1), *v], axis=1)
                             for x, v in zip((obs, next_obs), vectors))
        obs_t, next_obs_t = t(obs), t(next_obs)
    # algo.asymmetric's critic input, and reward=video's value fixed at collection
    states = {k: t(f[k][pos, envs]) for k in ("state", "next_state", "collected_reward") if k in f}
    return Batch(obs=obs_t, action=t(f["action"][pos, envs]), reward=t(reward), next_obs=next_obs_t,
                 terminated=t(f["terminated"][pos, envs]), index=np.stack([rows, envs]), **states)


def concat_batches(parts: list[Batch]) -> Batch:
    """One batch from several, row-wise; tensor fields that every part has are kept."""
    joined = {f.name: torch.cat([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(Batch)
              if all(isinstance(getattr(p, f.name), torch.Tensor) for p in parts)}
    return Batch(**joined)
