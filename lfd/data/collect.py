"""Demo collection: roll out an expert through the episode runner and keep Minari episode buffers.

Each step's ``infos`` carry the simulator state of the observation it belongs to
(:mod:`lfd.envs.sim_state`), so a trainer can reset the simulator to any demonstrated state. With
``video=true`` they also carry ``frames``: the rendered frame of every observation, uint8
``(T + 1, H, W, 3)`` (Minari stores infos as plain HDF5 datasets: uint8 stays uint8, no float copy),
which ``reward=video`` reads (:mod:`lfd.data.video`). A pixel env's (``env.obs=pixels``) infos also carry
``state_vector``: its ``info["state"]`` per observation, float32 ``(T + 1, state_dim)`` (100 bytes a step for
Fetch's 25 numbers), what an asymmetric critic reads on demo rows (:class:`lfd.data.demos.Demos`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import gymnasium as gym
import numpy as np

from lfd.envs.episode import run_episode
from lfd.errors import LfdError

FRAMES_KEY = "frames"  # the episode infos' key of its rendered frames (video=true)
STATE_VECTOR_KEY = "state_vector"  # ... and of a pixel env's info["state"] per observation (not simulator state)


@dataclass
class CollectStats:
    episodes: int = 0
    attempts: int = 0
    steps: int = 0
    returns: list = field(default_factory=list)
    successes: list = field(default_factory=list)  # of every attempt, kept or not
    seconds: float = 0.0


def collect(env: gym.Env, act: Callable, episodes: int, seed: int, success_only: bool,
            max_attempts: Optional[int] = None, progress: Optional[Callable[[CollectStats], None]] = None,
            frames: bool = False):
    """Minari episode buffers from ``act``; episodes that fail are dropped when ``success_only``."""
    from minari.data_collector.episode_buffer import EpisodeBuffer

    stats, buffers = CollectStats(), []
    max_attempts = max_attempts or 10 * episodes
    t0 = time.perf_counter()
    while len(buffers) < episodes:
        if stats.attempts >= max_attempts:
            raise LfdError(f"only {len(buffers)} of {episodes} episodes succeeded in {stats.attempts} attempts; "
                           "the expert is too weak for this env (or use success_only=false)")
        ep_seed = seed + stats.attempts
        episode = run_episode(env, act, ep_seed, record_states=True, record_frames=frames)
        success = episode.success
        stats.attempts += 1
        if success is not None:
            stats.successes.append(success)
        if success_only and success is not None and success < 1.0:
            continue
        infos = episode.state_arrays()
        if frames:
            infos[FRAMES_KEY] = np.stack(episode.obs_frames).astype(np.uint8)
        if episode.info_states:
            infos[STATE_VECTOR_KEY] = np.stack(episode.info_states).astype(np.float32)
        buffers.append(EpisodeBuffer(id=len(buffers), seed=ep_seed, observations=episode.observation_arrays(),
                                     actions=np.stack(episode.actions), rewards=episode.rewards,
                                     terminations=episode.terminations, truncations=episode.truncations,
                                     infos=infos))
        stats.episodes += 1
        stats.steps += episode.length
        stats.returns.append(episode.total_reward)
        if progress is not None:
            progress(stats)
    stats.seconds = time.perf_counter() - t0
    return buffers, stats
