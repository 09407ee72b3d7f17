"""The noisy-TV probe (``env.noisy_tv``): observation channels of pure noise, for testing exploration.

A "noisy TV" (Burda et al. 2018, "Large-Scale Study of Curiosity-Driven Learning") is a source of
unpredictable observations that a novelty- or prediction-error bonus keeps finding interesting
while it teaches nothing about the task. :class:`NoisyTV` appends ``env.noisy_tv_dims`` channels to
a flat Box observation: i.i.d. uniform noise in [-1, 1] while the TV is on, zeros while it is off.

Modes (``env.noisy_tv``):

- ``off`` (also ``false``): no wrapper, the env as it is.
- ``always``: the TV is on at every step (and at reset).
- ``action``: the agent switches it on, one step at a time, with one extra action. A
  ``Discrete(n)`` space becomes ``Discrete(n + 1)``: action ``n`` turns the TV on and, since no action
  is a universal no-op, the env repeats the previous env action (action 0, i.e. ``start``, at an
  episode's first step). A 1-D Box gets one more dimension in [-1, 1]; a value > 0 turns the TV on
  and the env gets the other dimensions. Off at reset.

Every step's and reset's ``info["tv_on"]`` says whether the TV was on in the observation returned;
the training loops log the share of steps it was on as ``train/tv_on_fraction``. The noise comes
from the wrapper's own generator, seeded from the seed of ``reset(seed=...)`` (lfd seeds every
training and evaluation reset it starts), so a run reproduces; the env's own RNG is not touched.
Goal (Dict) observations and non-flat observations are refused (one line).
"""

from __future__ import annotations

from typing import Optional

import gymnasium as gym
import numpy as np

from lfd.errors import LfdError, one_of

NOISY_TV_MODES = ("off", "always", "action")
_OFF_ALIASES = ("off", "false", "none", "")
_SEED_TAG = 0x7E1E  # the noise's stream differs from anything else seeded with the same seed


def noisy_tv_mode(value) -> str:
    """``env.noisy_tv`` as one of NOISY_TV_MODES (false, False, none and off all mean off)."""
    mode = "off" if value is None or value is False else str(value).strip().lower()
    mode = "off" if mode in _OFF_ALIASES else mode
    if mode not in NOISY_TV_MODES:
        raise one_of("env.noisy_tv", str(value), NOISY_TV_MODES)
    return mode


def noisy_tv_args(env_cfg) -> Optional[tuple[str, int]]:
    """(mode, dims) for :class:`NoisyTV` from an env config, or None when the TV is off."""
    mode = noisy_tv_mode(getattr(env_cfg, "noisy_tv", "off"))
    return None if mode == "off" else (mode, int(getattr(env_cfg, "noisy_tv_dims", 4)))


class NoisyTV(gym.Wrapper):
    def __init__(self, env: gym.Env, mode: str = "always", dims: int = 4):
        super().__init__(env)
        self.mode, self.dims = noisy_tv_mode(mode), int(dims)
        name = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
        if self.mode == "off":
            raise LfdError("NoisyTV needs mode always or action (off: do not wrap the env)")
        if self.dims < 1:
            raise LfdError(f"env.noisy_tv_dims must be >= 1, got {self.dims}")
        space = env.observation_space
        if isinstance(space, gym.spaces.Dict):
            raise LfdError(f"env.noisy_tv={self.mode} appends channels to a flat observation; {name} has a dict "
                           "(goal) observation, which it does not support: use env.noisy_tv=off")
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise LfdError(f"env.noisy_tv={self.mode} appends channels to a flat Box observation; {name} has {space}")
        dtype = np.result_type(space.dtype, np.float32)
        self.observation_space = gym.spaces.Box(
            np.concatenate([space.low.astype(dtype), -np.ones(self.dims, dtype)]),
            np.concatenate([space.high.astype(dtype), np.ones(self.dims, dtype)]), dtype=dtype)
        self.discrete = isinstance(env.action_space, gym.spaces.Discrete)
        if self.mode == "action":
            act = env.action_space
            if self.discrete:
                self.tv_action = int(act.start + act.n)
                self.action_space = gym.spaces.Discrete(int(act.n) + 1, start=int(act.start))
            elif isinstance(act, gym.spaces.Box) and len(act.shape) == 1:
                self.action_space = gym.spaces.Box(np.append(act.low, -1.0).astype(act.dtype),
                                                   np.append(act.high, 1.0).astype(act.dtype), dtype=act.dtype)
            else:
                raise LfdError(f"env.noisy_tv=action adds an action to a Discrete or flat Box action space; {name} "
                               f"has {act}")
        self._rng = np.random.default_rng()  # reseeded by every reset(seed=...)
        self._previous = int(getattr(env.action_space, "start", 0))

    def _observe(self, obs, on: bool) -> np.ndarray:
        channels = self._rng.uniform(-1.0, 1.0, self.dims) if on else np.zeros(self.dims)
        return np.concatenate([np.asarray(obs, self.observation_space.dtype),
                               channels.astype(self.observation_space.dtype)])

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), _SEED_TAG])
        self._previous = int(getattr(self.env.action_space, "start", 0))
        on = self.mode == "always"
        return self._observe(obs, on), {**info, "tv_on": on}

    def step(self, action):
        on = self.mode == "always"
        if self.mode == "action":
            if self.discrete:
                action = int(np.asarray(action).item())
                if action == self.tv_action:
                    on, action = True, self._previous
                self._previous = action
            else:
                action = np.asarray(action)
                on, action = bool(action[-1] > 0), action[:-1]
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._observe(obs, on), reward, terminated, truncated, {**info, "tv_on": on}


def tv_on_this_step(info: dict, done: np.ndarray) -> Optional[np.ndarray]:
    """Which vector-env copies had the TV on in this step's observation, or None without a TV. For an
    env whose episode ended, the step's info is in ``final_info`` (``info`` holds the reset's)."""
    if "tv_on" not in info:
        return None
    on = np.asarray(info["tv_on"], dtype=bool).copy()
    final = info.get("final_info", {})
    if done.any() and "tv_on" in final:
        on[done] = np.asarray(final["tv_on"], dtype=bool)[done]
    return on
