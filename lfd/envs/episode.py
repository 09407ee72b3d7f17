"""The one episode runner: evaluation, demo collection and DAgger all roll out episodes through it.

``act(obs) -> action`` is the seam shared by learned policies, scripted experts and mixtures of
the two (DAgger), so every caller sees the same reset, step and bookkeeping.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import gymnasium as gym
import numpy as np

from lfd.envs.sim_state import sim_state


@dataclass
class Episode:
    observations: list  # T + 1 raw observations (dicts for goal envs)
    actions: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    terminations: list = field(default_factory=list)
    truncations: list = field(default_factory=list)
    states: Optional[list] = None  # T + 1 simulator states (record_states=True), None entries where unknown
    frames: list = field(default_factory=list)  # one rendered frame per step (render=...)
    # T + 1 frames of the observations (record_frames=True: info["frame"] of a lfd.envs.frames.RenderFrame env)
    obs_frames: list = field(default_factory=list)
    # T + 1 state vectors of the observations (record_states=True on a pixel env: its info["state"], what an
    # asymmetric critic reads; lfd.envs.pixels), empty where the info has none
    info_states: list = field(default_factory=list)
    last_info: dict = field(default_factory=dict)

    @property
    def total_reward(self) -> float:
        return sum(self.rewards)  # in order, as a float: what the env paid

    @property
    def length(self) -> int:
        return len(self.actions)

    @property
    def success(self) -> Optional[float]:
        """The env's ``is_success`` at the last step, or None for envs that do not report it."""
        return float(self.last_info["is_success"]) if "is_success" in self.last_info else None

    def observation_arrays(self):
        """The observations stacked: an array, or a dict of arrays for goal envs."""
        if isinstance(self.observations[0], dict):
            return {k: np.stack([o[k] for o in self.observations]) for k in self.observations[0]}
        return np.stack(self.observations)

    def state_arrays(self) -> dict:
        """The simulator states stacked per key ({} where the env has none)."""
        if not self.states or self.states[0] is None:
            return {}
        return {k: np.stack([s[k] for s in self.states]) for k in self.states[0]}


def run_episode(env: gym.Env, act: Callable, seed: int, reset: Optional[Callable] = None,
                record_states: bool = False, render: Optional[Callable] = None, record_frames: bool = False) -> Episode:
    """One episode from ``env.reset(seed=seed)``; ``reset()`` (if given) runs first, e.g. to clear a
    recurrent policy's history; ``render(env)`` (if given) is called after each step; ``record_frames``
    keeps the frame a RenderFrame env puts in the info of the reset and of every step."""
    obs, info = env.reset(seed=seed)
    if reset is not None:
        reset()
    episode = Episode([obs], states=[sim_state(env)] if record_states else None)
    if record_frames:
        episode.obs_frames.append(info["frame"])
    if record_states and "state" in info:
        episode.info_states.append(np.asarray(info["state"], dtype=np.float32))
    done = False
    while not done:
        action = act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        episode.observations.append(obs)
        episode.actions.append(np.asarray(action))
        episode.rewards.append(float(reward))
        episode.terminations.append(bool(terminated))
        episode.truncations.append(bool(truncated))
        if record_states:
            episode.states.append(sim_state(env))
        if render is not None:
            episode.frames.append(render(env))
        if record_frames:
            episode.obs_frames.append(info["frame"])
        if episode.info_states:
            episode.info_states.append(np.asarray(info["state"], dtype=np.float32))
        episode.last_info = info
        done = terminated or truncated
    return episode
