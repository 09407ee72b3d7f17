"""Demonstrations as the trainers see them: :class:`Demos` (flattened transitions of the chosen
episodes, with episode boundaries and simulator states) and :func:`load_demos`.

Storage is Minari (:mod:`lfd.data.minari_io`); collection is :mod:`lfd.data.collect`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import gymnasium as gym
import numpy as np

from lfd.data.collect import FRAMES_KEY
from lfd.data.minari_io import check_spaces, minari_root, open_dataset
from lfd.envs.make import is_goal_space, policy_input
from lfd.envs.sim_state import has_states
from lfd.errors import LfdError


@dataclass
class Demos:
    """Demonstration transitions, flattened across the chosen episodes (policy inputs as the
    networks see them, actions in the env's units), with episode boundaries and sim states."""

    dataset_id: str
    episode_ids: list
    obs: np.ndarray  # (N, obs_dim): observation ++ desired goal for goal envs
    actions: np.ndarray  # (N, act_dim) or (N,) for discrete actions
    rewards: np.ndarray
    next_obs: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    episode_starts: np.ndarray  # index into the arrays where each episode begins
    next_achieved_goal: Optional[np.ndarray] = None  # goal envs: (N, goal_dim), for HER on demos
    raw_obs: Optional[dict] = None  # goal envs: the dict entries, each (N + episodes, ...) incl. final obs
    states: Optional[dict] = None  # simulator states per observation (N + episodes rows)

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def num_episodes(self) -> int:
        return len(self.episode_ids)

    def episode_slices(self) -> list[slice]:
        ends = list(self.episode_starts[1:]) + [len(self)]
        return [slice(int(s), int(e)) for s, e in zip(self.episode_starts, ends)]

    def tensors(self, spec, device) -> dict:
        """The transitions as float tensors: obs, action (as replay stores it), next_obs, terminated."""
        import torch

        def t(x):
            return torch.as_tensor(np.asarray(x, dtype=np.float32), device=device)

        return {"obs": t(self.obs), "action": t(spec.to_stored_action(self.actions)), "next_obs": t(self.next_obs),
                "terminated": t(self.terminations)}


def load_demos(dataset_id: str, env: gym.Env, episodes: Optional[int] = None, seed: int = 0,
               root: Optional[str] = None) -> Demos:
    """A reproducible subset of ``episodes`` episodes (chosen by ``seed``), checked against ``env``."""
    root_path = minari_root(root)
    dataset = open_dataset(dataset_id, root_path)
    check_spaces(dataset, env, dataset_id)
    total = dataset.total_episodes
    if episodes is not None and episodes > total:
        raise LfdError(f"dataset {dataset_id} has {total} episodes; demos.episodes={episodes} asks for more")
    if episodes is not None and episodes < 1:
        raise LfdError(f"demos.episodes must be >= 1, got {episodes}")
    ids = sorted(np.random.default_rng(seed).choice(total, size=episodes, replace=False).tolist()) \
        if episodes is not None else list(range(total))
    try:
        eps = list(dataset.iterate_episodes(episode_indices=ids))
    except Exception as exc:
        raise LfdError(f"dataset {dataset_id} is corrupt or unreadable ({exc.__class__.__name__})") from None
    goal = is_goal_space(env.observation_space)
    obs, nxt, acts, rews, terms, truncs, starts, raw, states, ach = [], [], [], [], [], [], [], [], [], []
    n = 0
    for ep in eps:
        flat = policy_input(ep.observations)
        obs.append(flat[:-1])
        nxt.append(flat[1:])
        acts.append(np.asarray(ep.actions))
        rews.append(np.asarray(ep.rewards, dtype=np.float32))
        terms.append(np.asarray(ep.terminations, dtype=np.float32))
        truncs.append(np.asarray(ep.truncations, dtype=np.float32))
        starts.append(n)
        n += len(ep.actions)
        if goal:
            raw.append(ep.observations)
            ach.append(np.asarray(ep.observations["achieved_goal"][1:], dtype=np.float32))
        if has_states(ep.infos):  # (a demo video's frames are not simulator state)
            states.append({k: v for k, v in ep.infos.items() if k != FRAMES_KEY})
    cat = lambda items: {k: np.concatenate([i[k] for i in items]) for k in items[0]} if items else None  # noqa: E731
    return Demos(dataset_id, ids, np.concatenate(obs).astype(np.float32), np.concatenate(acts),
                 np.concatenate(rews), np.concatenate(nxt).astype(np.float32), np.concatenate(terms),
                 np.concatenate(truncs), np.asarray(starts), np.concatenate(ach) if ach else None, cat(raw),
                 cat(states))
