"""On-policy data: one rollout of ``n_steps`` steps from each of ``num_envs`` envs, and GAE.

The loop fills a :class:`Rollout` step by step (arrays shaped (T, num_envs, ...)); the reward
the policy learns from is set afterwards (the task's, a discriminator's, or a mix), and
:func:`gae` turns it into advantages and returns. Updates see a flat :class:`RolloutBatch`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch


@dataclass
class RolloutBatch:
    """Flat (T * num_envs) tensors an on-policy update consumes."""

    obs: torch.Tensor
    action: torch.Tensor
    log_prob: torch.Tensor  # log pi_old(a|s) at sampling time
    value: torch.Tensor  # V_old(s)
    advantage: torch.Tensor
    ret: torch.Tensor  # advantage + value: the value network's regression target

    def __len__(self) -> int:
        return self.obs.shape[0]

    def take(self, idx: torch.Tensor) -> "RolloutBatch":
        return RolloutBatch(*(getattr(self, f)[idx] for f in ("obs", "action", "log_prob", "value", "advantage", "ret")))


class Rollout:
    def __init__(self, steps: int, num_envs: int, obs_dim: int, act_dim: int):
        shape = (steps, num_envs)
        self.obs = np.zeros(shape + (obs_dim,), np.float32)  # policy inputs
        self.next_obs = np.zeros(shape + (obs_dim,), np.float32)  # the true next obs, final ones included
        self.action = np.zeros(shape + (act_dim,), np.float32)  # as sampled (unclipped)
        self.log_prob = np.zeros(shape, np.float32)
        self.value = np.zeros(shape, np.float32)
        self.task_reward = np.zeros(shape, np.float32)
        self.terminated = np.zeros(shape, np.float32)
        self.done = np.zeros(shape, np.float32)  # terminated or truncated: the episode ends here
        self.reward: Optional[np.ndarray] = None  # what the policy learns from; set after collection
        # reward values fixed as each step was collected (reward=video's), name -> (T, num_envs)
        self.collected: dict[str, np.ndarray] = {}
        self.t = 0

    def add(self, obs, action, log_prob, value, reward, next_obs, terminated, done, collected=None) -> None:
        t = self.t
        self.obs[t], self.action[t], self.log_prob[t], self.value[t] = obs, action, log_prob, value
        self.task_reward[t], self.next_obs[t], self.terminated[t], self.done[t] = reward, next_obs, terminated, done
        for name, values in (collected or {}).items():
            if name not in self.collected:
                self.collected[name] = np.zeros(self.task_reward.shape, np.float32)
            self.collected[name][t] = values
        self.t += 1

    def flat(self, name: str) -> np.ndarray:
        x = getattr(self, name)
        return x.reshape((-1,) + x.shape[2:])


def gae(reward: np.ndarray, value: np.ndarray, next_value: np.ndarray, terminated: np.ndarray, done: np.ndarray,
        gamma: float, lam: float) -> np.ndarray:
    """Generalised advantage estimation (Schulman et al. 2016), arrays (T, num_envs).

    ``next_value[t]`` is V(s_{t+1}) of the true next state, so a truncated episode bootstraps
    from its final observation and a terminated one from nothing; the lambda-sum stops at
    every episode end.
    """
    adv = np.zeros_like(reward)
    running = np.zeros(reward.shape[1], np.float32)
    for t in reversed(range(reward.shape[0])):
        delta = reward[t] + gamma * (1.0 - terminated[t]) * next_value[t] - value[t]
        running = delta + gamma * lam * (1.0 - done[t]) * running
        adv[t] = running
    return adv
