"""(observation, expert action) data for imitation: demos, or states labelled by an expert (DAgger).

Observations are policy inputs (goal envs: observation ++ desired goal); actions are in the
networks' [-1, 1] units, or (N, 1) float indices for discrete actions. With ``window > 1`` a sample is the last ``window`` observations of its
episode, padded at the start by repeating the first observation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class BCBatch:
    obs: torch.Tensor  # (B, obs_dim), or (B, window, obs_dim) for recurrent policies
    action: torch.Tensor  # (B, act_dim) in [-1, 1], or (B, 1) float indices for discrete actions


class SupervisedData:
    def __init__(self, obs: np.ndarray, actions: np.ndarray, episode_starts: np.ndarray, window: int = 1):
        self.obs = np.asarray(obs, dtype=np.float32)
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


def split_episodes(demos, spec, holdout_fraction: float, rng: np.random.Generator, window: int):
    """Train and held-out sets by whole episodes (steps of one episode are strongly correlated)."""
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
        obs = np.concatenate([demos.obs[slices[i]] for i in ids])
        act = np.concatenate([demos.actions[slices[i]] for i in ids])
        starts = np.cumsum([0] + [slices[i].stop - slices[i].start for i in ids[:-1]])
        return SupervisedData(obs, spec.to_stored_action(act), starts, window)

    return take(train), take(hold)
