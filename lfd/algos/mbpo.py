"""MBPO: SAC on short branched rollouts of a learned model.

Janner, Fu, Zhang & Levine (2019), "When to Trust Your Model: Model-Based Policy Optimization". The
policy learner is lfd's SAC, unchanged; what MBPO adds is where its batches come from:

- the model (``dynamics=ensemble``, lfd/dynamics/learned.py: PETS' probabilistic ensemble, held-out
  split, early stopping, elites) is fitted on D_env, the real replay, every ``algo.model_train_every``
  env steps;
- every ``algo.rollout_every`` env steps, ``algo.rollout_batch`` start states are drawn from D_env and
  rolled out k steps with the current policy through the model (each row, each step, a random elite:
  TS1; next state and reward sampled from that elite's Gaussian), the transitions going to D_model, a
  ring sized for ``algo.model_retain_epochs`` epochs of rollouts; k follows the paper's linear schedule
  ``algo.rollout_length = [start_step, end_step, k_min, k_max]``;
- SAC's batches draw ``algo.real_ratio`` of their rows from D_env, the rest from D_model.

Short rollouts are the point of the paper: the model's error compounds with k, so MBPO branches many
short rollouts from real states rather than simulating whole episodes. Rows stop where lfd knows the
env's termination from s' (lfd/envs/known.py: the healthy checks of InvertedPendulum and Hopper);
elsewhere rollouts run their k steps (no learned termination). A row's reward is the env's own where
lfd knows it from (s, a, s') (``algo.reward=auto``, lfd/envs/known.py again: InvertedPendulum's row
that terminates pays 0, as the env does), else the model's learned reward head. This module holds
those parts; the loop that drives them is lfd/loops/mbpo.py.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from lfd.data.storage import Batch, concat_batches
from lfd.envs.known import KNOWN_REWARDS, TERMINATIONS, known_reward
from lfd.errors import LfdError, one_of

TERMINATION_MODES = ("auto", "none")


def termination_for(mode: str, env_id: str, env_kwargs: dict | None = None):
    """The rollouts' termination function (None: rows never terminate) and what it is, for the log; for an
    env made with ``env_kwargs`` (Hopper's healthy ranges and terminate_when_unhealthy)."""
    if mode not in TERMINATION_MODES:
        raise one_of("algo.termination", mode, TERMINATION_MODES)
    if mode == "auto" and env_id in TERMINATIONS:
        done = TERMINATIONS[env_id](dict(env_kwargs or {}))
        if done is None:
            return None, f"none ({env_id} made with terminate_when_unhealthy=False never terminates)"
        return done, f"{env_id}'s own termination (from s')"
    return None, "none (rollouts run k steps)"


REWARD_SOURCES = ("auto", "known", "learned")


def step_reward(env_id: str, env_kwargs: dict, action_low, action_high):
    """A model row's reward from (s, a, s') where lfd knows the env's reward (lfd.envs.known's :func:`known_reward`:
    InvertedPendulum's healthy reward, Pendulum's, Reacher's), as ``reward(obs, unit_action, next_obs)
    -> (R,)`` with actions in the networks' [-1, 1] units; and what it is. None where lfd does not know it."""
    known = known_reward(env_id, env_kwargs)
    if known is None:
        return None
    trajectory_reward, description = known
    low = torch.as_tensor(np.asarray(action_low), dtype=torch.float32)
    high = torch.as_tensor(np.asarray(action_high), dtype=torch.float32)

    def reward(obs: torch.Tensor, unit_action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        env_action = low + (unit_action + 1.0) * 0.5 * (high - low)
        # each row a one-step "plan": states (R, 1 particle, 2 steps, n), plans (R, 1 step, m)
        return trajectory_reward(torch.stack([obs, next_obs], 1)[:, None], env_action[:, None]).reshape(-1)

    return reward, description


def reward_for(source: str, env_id: str, env_kwargs: dict, action_low, action_high):
    """The model rows' reward function (None: the model's learned reward head) and what it is, for the log."""
    if source not in REWARD_SOURCES:
        raise one_of("algo.reward", source, REWARD_SOURCES)
    known = step_reward(env_id, env_kwargs, action_low, action_high) if source != "learned" else None
    if source == "known" and known is None:
        raise LfdError(f"algo.reward=known: lfd cannot compute {env_id}'s reward from (s, a, s'); it knows "
                       f"{', '.join(KNOWN_REWARDS)}: use algo.reward=learned (the model's reward head)")
    return known if known is not None else (None, "the model's learned reward head")


def rollout_length(schedule, step: int) -> int:
    """The paper's schedule: k_min until start_step, linear to k_max at end_step, k_max after."""
    start, end, k_min, k_max = schedule
    if step <= start or end <= start:
        return int(k_min if step <= start else k_max)
    fraction = min((step - start) / (end - start), 1.0)
    return int(math.floor(k_min + fraction * (k_max - k_min)))


def check_schedule(schedule) -> None:
    if len(schedule) != 4:
        raise LfdError(f"algo.rollout_length is [start_step, end_step, k_min, k_max], got {list(schedule)}")
    start, end, k_min, k_max = schedule
    if start < 0 or end < start or k_min < 1 or k_max < 1:
        raise LfdError(f"algo.rollout_length {list(schedule)}: needs 0 <= start_step <= end_step and k_min, k_max >= 1")


@torch.no_grad()
def model_rollouts(model, act, start: torch.Tensor, steps: int, terminated_fn=None,
                   generator: torch.Generator | None = None, reward_fn=None) -> dict:
    """Roll ``start`` (R, n) ``steps`` steps through ``model`` with actions ``act(obs) -> [-1, 1] units``.

    Each step draws a new elite per row (TS1) and samples s' and r from it; with ``reward_fn`` (a known
    reward, :func:`reward_for`) r is that function of (s, a, s') instead. A row that terminates
    (``terminated_fn``) or leaves the finite numbers is stored with that step and not continued.
    Returns flat arrays obs, action, reward, next_obs, terminated (all steps' rows together) and the
    mean number of steps a row ran (``mean_length``)."""
    parts = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated")}
    state, alive, lengths = start, torch.ones(len(start), dtype=torch.bool), torch.zeros(len(start))
    for _ in range(steps):
        if not alive.any():
            break
        obs = state[alive]
        action = act(obs).float()
        assignment = model.new_assignment(len(obs), generator)
        next_obs, reward = model.propagate(obs, action, assignment, generator, sample_reward=reward_fn is None)
        if reward_fn is not None:
            reward = reward_fn(obs, action, next_obs)
        finite = torch.isfinite(next_obs).all(-1) & torch.isfinite(reward)
        done = terminated_fn(next_obs) if terminated_fn is not None else torch.zeros(len(obs), dtype=torch.bool)
        keep = finite  # a diverged prediction teaches nothing: dropped, and its row stops
        for key, value in (("obs", obs), ("action", action), ("reward", reward), ("next_obs", next_obs),
                           ("terminated", done.float())):
            parts[key].append(value[keep])
        lengths[alive] += 1
        rows = alive.nonzero(as_tuple=True)[0]
        alive[rows[~finite | done]] = False
        state = state.clone()
        state[rows[keep]] = next_obs[keep]
    out = {k: torch.cat(v).numpy() if v else np.zeros((0,)) for k, v in parts.items()}
    out["mean_length"] = float(lengths.mean()) if len(lengths) else 0.0
    return out


class ModelBuffer:
    """D_model: a flat ring of model transitions (no episodes: rollouts are a few steps from real states).
    Of its ``capacity`` rows it keeps (samples from) the newest ``keep``, which :meth:`set_keep` changes with the
    rollout length; a row once dropped stays dropped when ``keep`` grows again, as in MBPO's resized buffer."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.capacity = self.keep = capacity
        self.fields = {"obs": np.zeros((capacity, obs_dim), np.float32),
                       "next_obs": np.zeros((capacity, obs_dim), np.float32),
                       "action": np.zeros((capacity, act_dim), np.float32),
                       "reward": np.zeros(capacity, np.float32), "terminated": np.zeros(capacity, np.float32)}
        self.written = 0  # unwrapped: the next row is written % capacity
        self.first_kept = 0  # unwrapped index of the oldest row kept

    def __len__(self) -> int:
        return self.written - self.first_kept

    def set_keep(self, rows: int) -> None:
        self.keep = max(1, min(int(rows), self.capacity))
        self.first_kept = max(self.first_kept, self.written - self.keep)

    def add(self, rows: dict) -> None:
        n = len(rows["obs"])
        if n == 0:
            return
        if n > self.capacity:  # more than fits: only the newest rows stay
            rows, n = {k: rows[k][-self.capacity:] for k in self.fields}, self.capacity
        index = (self.written + np.arange(n)) % self.capacity
        for key, value in self.fields.items():
            value[index] = rows[key]
        self.written += n
        self.first_kept = max(self.first_kept, self.written - self.keep)

    def sample(self, rng: np.random.Generator, n: int, device) -> Batch:
        index = rng.integers(0, len(self), size=n)
        if len(self) < self.capacity:  # (a full ring: every row is kept, in any order)
            index = (self.first_kept + index) % self.capacity

        def t(key):
            return torch.from_numpy(np.ascontiguousarray(self.fields[key][index])).to(device)

        return Batch(obs=t("obs"), action=t("action"), reward=t("reward"), next_obs=t("next_obs"),
                     terminated=t("terminated"))


class MixedSampler:
    """SAC's batches: ``real_ratio`` of the rows from D_env (its own sampler), the rest from D_model.
    Until D_model has rows, batches are all real. ``model_share`` is the last batch's model fraction."""

    def __init__(self, real_sampler, model_buffer: ModelBuffer, real_ratio: float, rng: np.random.Generator,
                 device):
        if not 0.0 <= real_ratio <= 1.0:
            raise LfdError(f"algo.real_ratio must be in [0, 1], got {real_ratio}")
        self.real, self.model, self.real_ratio, self.rng = real_sampler, model_buffer, real_ratio, rng
        self.device = torch.device(device)
        self.model_share = 0.0

    def sample(self, batch_size: int) -> Batch:
        n_real = batch_size if len(self.model) == 0 else int(round(self.real_ratio * batch_size))
        parts = []
        if n_real > 0:
            parts.append(self.real.sample(n_real))
        if n_real < batch_size:
            parts.append(self.model.sample(self.rng, batch_size - n_real, self.device))
        self.model_share = 1.0 - n_real / batch_size
        if len(parts) == 1:
            batch = parts[0]
            batch.index = None if n_real == 0 else batch.index
            return batch
        return concat_batches(parts)  # (index is dropped: priorities are not kept for model rows)
