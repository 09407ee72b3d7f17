"""n-step returns computed from replay storage at sample time (cut at terminations and episode ends)."""

from __future__ import annotations

import numpy as np
import torch

from lfd.data.storage import Batch, ReplayStorage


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
    t = lambda x: torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(device)  # noqa: E731
    if storage.obs_dtype == np.uint8:
        next_obs = _pixel_next_obs(batch, storage, last, envs, device)
    else:
        obs_part = f["next_obs"][last % R, envs].reshape(len(rows), -1)
        goal_part = batch.next_obs[:, obs_part.shape[1]:].cpu().numpy()
        next_obs = t(np.concatenate([obs_part, goal_part], axis=1))
    values = (t(reward), next_obs, t(f["terminated"][last % R, envs]), t(gamma ** k))
    if attach:
        batch.n_reward, batch.n_next_obs, batch.n_terminated, batch.n_discount = values
    else:
        batch.reward, batch.next_obs, batch.terminated, batch.discount = values


def _pixel_next_obs(batch: Batch, storage: ReplayStorage, last: np.ndarray, envs: np.ndarray, device) -> torch.Tensor:
    """s_{t+k} as :func:`to_batch` lays pixels out: the frames (B, C, H, W), or flattened with the vectors
    beside them (proprio at t+k, then the goal the 1-step batch carries, relabelled or not)."""
    frames = torch.from_numpy(np.ascontiguousarray(storage.next_obs_at(last, envs))).to(device).float()
    if batch.next_obs.dim() == frames.dim():
        return frames
    image = frames[0].numel()
    vectors = [batch.next_obs[:, image:]]
    if "next_proprio" in storage.fields:
        proprio = storage.fields["next_proprio"][last % storage.rows, envs]
        vectors = [torch.from_numpy(proprio.astype(np.float32)).to(device), batch.next_obs[:, image + proprio.shape[1]:]]
    return torch.cat([frames.flatten(1), *vectors], dim=1)


def add_n_step_views(batch: Batch, storage: ReplayStorage, rows: np.ndarray, envs: np.ndarray, n_step: int,
                     extra_n_step: int, gamma: float, device) -> Batch:
    """The sampler's n-step settings applied to a fresh 1-step batch: ``n_step`` > 1 replaces its
    targets, ``extra_n_step`` > 1 attaches a second view beside them (DQfD's and DDPGfD's J_n)."""
    if n_step > 1:
        n_step_targets(batch, storage, rows, envs, n_step, gamma, device)
    if extra_n_step > 1:
        n_step_targets(batch, storage, rows, envs, extra_n_step, gamma, device, attach=True)
    return batch
