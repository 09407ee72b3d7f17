"""(observation, expert action) data for imitation: demos, or states labelled by an expert (DAgger).

Observations are policy inputs (goal envs: observation ++ desired goal); actions are in the
networks' [-1, 1] units, or (N, 1) float indices for discrete actions. With ``window > 1`` a sample is the last ``window`` observations of its
episode, padded at the start by repeating the first observation. :class:`SubgoalData` (algo=hbc)
adds each step's future observations: the subgoal ``horizon`` steps ahead and a goal j <= horizon
steps ahead, both clipped at the episode's last stored observation.

Pixel data (``vectors`` given: BC from pixel demos) keeps the frames uint8 (N, C, H, W), as row indices into
the demos' one copy of them (:class:`lfd.data.demos.FrameRows`), and the vectors beside them (N, v) float32;
a batch casts only its rows to float, as the policy input (frames, or [frames flattened, vectors]:
lfd.envs.make.policy_input's layout).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from lfd.data.demos import FrameRows


@dataclass
class BCBatch:
    obs: torch.Tensor  # (B, obs_dim), or (B, window, obs_dim) for recurrent policies
    action: torch.Tensor  # (B, act_dim) in [-1, 1], or (B, 1) float indices for discrete actions


@dataclass
class HBCBatch(BCBatch):
    subgoal: torch.Tensor  # (B, obs_dim): the observation `horizon` steps ahead (the cVAE's target)
    goal: torch.Tensor  # (B, obs_dim): the observation j in [1, horizon] steps ahead (the low level's goal)


class SupervisedData:
    def __init__(self, obs: np.ndarray, actions: np.ndarray, episode_starts: np.ndarray, window: int = 1,
                 vectors: np.ndarray | None = None):
        self.vectors = None if vectors is None else np.asarray(vectors, dtype=np.float32)
        if isinstance(obs, FrameRows):  # pixel demos' frames stay shared: a batch copies only its rows
            if obs.dtype != np.uint8:
                raise TypeError(f"pixel frames are stored as uint8, not {obs.dtype}")
            self.obs = obs
        else:
            self.obs = np.asarray(obs, dtype=np.uint8 if self.vectors is not None else np.float32)
        self.actions = np.asarray(actions, dtype=np.float32)
        self.window = window
        # For each step, the index of its episode's first step (windows stop there).
        starts = np.zeros(len(self.obs), dtype=np.int64)
        bounds = list(episode_starts) + [len(self.obs)]
        for s, e in zip(bounds[:-1], bounds[1:]):
            starts[s:e] = s
        self.starts = starts
        self.num_episodes = len(episode_starts)

    def __len__(self) -> int:
        return len(self.obs)

    def extend(self, obs: np.ndarray, actions: np.ndarray) -> None:
        """Append one episode (DAgger's aggregation)."""
        start = len(self.obs)
        self.obs = np.concatenate([self.obs, np.asarray(obs, dtype=np.float32)])
        self.actions = np.concatenate([self.actions, np.asarray(actions, dtype=np.float32)])
        self.starts = np.concatenate([self.starts, np.full(len(obs), start, dtype=np.int64)])
        self.num_episodes += 1

    def batch(self, index: np.ndarray, device="cpu") -> BCBatch:
        if self.vectors is not None:  # pixels: uint8 rows to the device, float there
            obs = torch.from_numpy(np.ascontiguousarray(self.obs[index])).to(device).float()
            if self.vectors.shape[1]:
                obs = torch.cat([obs.flatten(1), torch.from_numpy(self.vectors[index]).to(device)], dim=1)
            return BCBatch(obs, torch.from_numpy(self.actions[index]).to(device))
        if self.window > 1:
            offsets = np.arange(-self.window + 1, 1)
            rows = np.maximum(index[:, None] + offsets[None, :], self.starts[index][:, None])
            obs = self.obs[rows]
        else:
            obs = self.obs[index]
        return BCBatch(torch.from_numpy(obs).to(device), torch.from_numpy(self.actions[index]).to(device))

    def sample(self, rng: np.random.Generator, batch_size: int, device="cpu") -> BCBatch:
        return self.batch(rng.integers(0, len(self.obs), size=batch_size), device)

    def all(self, device="cpu") -> BCBatch:
        return self.batch(np.arange(len(self.obs)), device)


class SubgoalData(SupervisedData):
    """Steps with their future observations (HBC): ``subgoal`` is s_{t+k} (k = ``horizon``), ``goal``
    s_{t+j} with j drawn uniformly from 1..k per sample (the distances the low level meets while it
    heads to a subgoal proposed k steps apart); both stop at the episode's last stored observation.
    ``all()`` (the held-out check) uses j = k, so it is deterministic."""

    def __init__(self, obs: np.ndarray, actions: np.ndarray, episode_starts: np.ndarray, horizon: int):
        super().__init__(obs, actions, episode_starts)
        self.horizon = horizon
        bounds = list(episode_starts) + [len(self.obs)]
        ends = np.zeros(len(self.obs), dtype=np.int64)
        for s, e in zip(bounds[:-1], bounds[1:]):
            ends[s:e] = e - 1
        self.ends = ends

    def extend(self, obs: np.ndarray, actions: np.ndarray) -> None:
        raise NotImplementedError("SubgoalData holds a fixed dataset")

    def batch(self, index: np.ndarray, device="cpu", ahead: np.ndarray | None = None) -> HBCBatch:
        ahead = np.full(len(index), self.horizon) if ahead is None else ahead
        far = np.minimum(index + self.horizon, self.ends[index])
        near = np.minimum(index + ahead, self.ends[index])

        def t(x):
            return torch.from_numpy(x).to(device)

        return HBCBatch(t(self.obs[index]), t(self.actions[index]), t(self.obs[far]), t(self.obs[near]))

    def sample(self, rng: np.random.Generator, batch_size: int, device="cpu") -> HBCBatch:
        index = rng.integers(0, len(self.obs), size=batch_size)
        return self.batch(index, device, rng.integers(1, self.horizon + 1, size=batch_size))


def split_episodes(demos, spec, holdout_fraction: float, rng: np.random.Generator, window: int,
                   horizon: int | None = None):
    """Train and held-out sets by whole episodes (steps of one episode are strongly correlated);
    with ``horizon``, :class:`SubgoalData` (algo=hbc) instead of windows."""
    slices = demos.episode_slices()
    n_hold = int(round(holdout_fraction * len(slices)))
    if holdout_fraction > 0 and len(slices) >= 2:
        n_hold = max(1, n_hold)
    n_hold = min(n_hold, len(slices) - 1)
    order = rng.permutation(len(slices))
    hold, train = sorted(order[:n_hold]), sorted(order[n_hold:])

    def take(ids):
        if not ids:
            return None
        if isinstance(demos.obs, FrameRows):  # pixels: the split's rows index the demos' one copy of the frames
            obs = FrameRows(demos.obs.frames, np.concatenate([demos.obs.rows[slices[i]] for i in ids]))
        else:
            obs = np.concatenate([demos.obs[slices[i]] for i in ids])
        act = np.concatenate([demos.actions[slices[i]] for i in ids])
        starts = np.cumsum([0] + [slices[i].stop - slices[i].start for i in ids[:-1]])
        if horizon is not None:
            return SubgoalData(obs, spec.to_stored_action(act), starts, horizon)
        vectors = np.concatenate([demos.vectors[slices[i]] for i in ids]) if demos.pixels else None
        return SupervisedData(obs, spec.to_stored_action(act), starts, window, vectors)

    return take(train), take(hold)
