"""On-policy data: one rollout of ``n_steps`` steps from each of ``num_envs`` envs, and GAE.

The loop fills a :class:`Rollout` step by step (arrays shaped (T, num_envs, ...)); the reward
the policy learns from is set afterwards (the task's, a discriminator's, or a mix), and
:func:`gae` turns it into advantages and returns. Updates see a flat :class:`RolloutBatch`.

Pixel observations (``frame_shape`` given): ``obs`` and ``next_obs`` keep the frames as uint8
(T, num_envs, C, H, W), and ``vector``/``next_vector`` the float32 vectors beside them (proprio, desired
goal; width 0 where there are none), so a rollout of 2048 x 8 stacks of 9 x 84 x 84 frames is 2 x 1.0 GB,
not 4 x that; the update casts each minibatch to float (:meth:`RolloutBatch.inputs`).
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
    # pixels: obs holds uint8 frames (N, C, H, W) and this the float vectors beside them (N, v), None: no pixels
    vector: Optional[torch.Tensor] = None
    # the intrinsic value head's regression target (reward.intrinsic.value_head=separate), None: no such head
    ret_int: Optional[torch.Tensor] = None

    FIELDS = ("obs", "action", "log_prob", "value", "advantage", "ret")

    def __len__(self) -> int:
        return self.obs.shape[0]

    def take(self, idx: torch.Tensor) -> "RolloutBatch":
        return RolloutBatch(*(getattr(self, f)[idx] for f in self.FIELDS),
                            vector=None if self.vector is None else self.vector[idx],
                            ret_int=None if self.ret_int is None else self.ret_int[idx])

    def inputs(self, idx: Optional[torch.Tensor] = None) -> torch.Tensor:
        """The policy inputs of rows ``idx`` (all: None) as float32: the observations, or for pixels the
        frames (B, C, H, W), flattened with the vectors after them where there are any (lfd.envs.make)."""
        obs = self.obs if idx is None else self.obs[idx]
        if self.vector is None:
            return obs
        frames = obs.float()
        if self.vector.shape[-1] == 0:
            return frames
        return torch.cat([frames.flatten(1), self.vector if idx is None else self.vector[idx]], dim=1)


class Rollout:
    def __init__(self, steps: int, num_envs: int, obs_dim: int, act_dim: int, frame_shape: Optional[tuple] = None,
                 vector_dim: int = 0):
        shape = (steps, num_envs)
        self.frame_shape = None if frame_shape is None else tuple(int(x) for x in frame_shape)
        if self.frame_shape is None:
            self.obs = np.zeros(shape + (obs_dim,), np.float32)  # policy inputs
            self.next_obs = np.zeros(shape + (obs_dim,), np.float32)  # the true next obs, final ones included
            self.vector = self.next_vector = None
        else:  # pixels: uint8 frames, and the vectors beside them
            self.obs = np.zeros(shape + self.frame_shape, np.uint8)
            self.next_obs = np.zeros(shape + self.frame_shape, np.uint8)
            self.vector = np.zeros(shape + (vector_dim,), np.float32)
            self.next_vector = np.zeros(shape + (vector_dim,), np.float32)
        self.action = np.zeros(shape + (act_dim,), np.float32)  # as sampled (unclipped)
        self.log_prob = np.zeros(shape, np.float32)
        self.value = np.zeros(shape, np.float32)
        self.task_reward = np.zeros(shape, np.float32)
        self.terminated = np.zeros(shape, np.float32)
        self.done = np.zeros(shape, np.float32)  # terminated or truncated: the episode ends here
        self.reward: Optional[np.ndarray] = None  # what the policy learns from; set after collection
        # the part of `reward` that is the (weighted) exploration bonus, set with it where there is one: a
        # separate intrinsic value head learns it apart (lfd.loops.on_policy)
        self.intrinsic_reward: Optional[np.ndarray] = None
        # reward values fixed as each step was collected (reward=video's), name -> (T, num_envs)
        self.collected: dict[str, np.ndarray] = {}
        self.t = 0

    def add(self, obs, action, log_prob, value, reward, next_obs, terminated, done, collected=None) -> None:
        t = self.t
        if self.frame_shape is not None:  # policy inputs (float32, integer-valued frames) back to uint8 + vectors
            (self.obs[t], self.vector[t]), (self.next_obs[t], self.next_vector[t]) = (
                self._split(obs), self._split(next_obs))
        else:
            self.obs[t], self.next_obs[t] = obs, next_obs
        self.action[t], self.log_prob[t], self.value[t] = action, log_prob, value
        self.task_reward[t], self.terminated[t], self.done[t] = reward, terminated, done
        for name, values in (collected or {}).items():
            if name not in self.collected:
                self.collected[name] = np.zeros(self.task_reward.shape, np.float32)
            self.collected[name][t] = values
        self.t += 1

    def _split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel policy inputs (n, C, H, W) or (n, C*H*W + v) as (uint8 frames, float vectors)."""
        x = np.asarray(x)
        n, size = x.shape[0], int(np.prod(self.frame_shape))
        flat = x.reshape(n, -1)
        return flat[:, :size].reshape((n,) + self.frame_shape).astype(np.uint8), flat[:, size:]

    def flat(self, name: str) -> np.ndarray:
        x = getattr(self, name)
        return x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:])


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


def stream_gae(reward: np.ndarray, value: np.ndarray, last_value: np.ndarray, gamma: float, lam: float) -> np.ndarray:
    """GAE of a non-episodic reward (an exploration bonus's, Burda et al. 2018), arrays (T, num_envs) along
    each env's stream of states: no episode end stops the return, so a step's successor is the next row's
    state (after an episode's end, the reset's first state), and the last row's is ``last_value`` (num_envs,),
    V of the state the stream goes on from."""
    next_value = np.concatenate([value[1:], np.asarray(last_value, value.dtype)[None]], axis=0)
    never = np.zeros_like(reward)
    return gae(reward, value, next_value, never, never, gamma, lam)
