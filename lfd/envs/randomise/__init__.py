"""Domain randomisation (the `randomisation` config group) as one gymnasium wrapper.

:class:`RandomisedEnv` wraps each env a run makes. At every reset it restores the nominal model,
draws the episode's parameters (uniformly over their ranges, or from :class:`~lfd.envs.randomise.adr.ADR`'s
current ranges) and writes them into the simulator; every step it perturbs the action on its way
in and the observation on its way out (noise, bias, latency, dropped frames, sticky actions, gain
error). Each episode's parameters are appended to ``<run>/randomisation.jsonl`` and, with
``randomisation.observe=true``, to the observation. A sample that makes the simulator unstable (a
non-finite observation or reward) ends the episode at once: the step is reported truncated with
``info["randomisation_unstable"]``, and the loops keep it out of learning.
"""

from __future__ import annotations

import json
from collections import deque
from pathlib import Path
from typing import Optional

import gymnasium as gym
import numpy as np

from lfd.envs.pixels import pixel_wrapper
from lfd.envs.randomise.adr import ADR
from lfd.envs.randomise.dynamics import Dynamics, Param, parse_params
from lfd.errors import LfdError

UNSTABLE = "randomisation_unstable"


def is_active(cfg) -> bool:
    """Whether a randomisation config changes anything at all."""
    if cfg is None:
        return False
    o, a = cfg.observation, cfg.action
    return bool(cfg.dynamics or cfg.adr is not None or cfg.observe or cfg.visual or o.noise_std or o.bias_std
                or o.latency or o.drop_prob or a.noise_std or a.latency or a.repeat_prob or a.gain_error)


def dynamics_params(cfg, env_cfg) -> list[Param]:
    """The parameters dynamics/ADR randomise: randomisation.params, or else the env's env.dynamics."""
    if not (cfg.dynamics or cfg.adr is not None):
        return []
    spec, where = (cfg.params, "randomisation.params") if cfg.params else (env_cfg.dynamics, "env.dynamics")
    params = parse_params(dict(spec), where)
    if not params:
        raise LfdError(f"randomisation={cfg.name} has no parameters for env {env_cfg.name}: set "
                       "randomisation.params.<label>=[low,high] (e.g. randomisation.params.body_mass=[0.5,1.5])")
    return params


class RandomisedEnv(gym.Wrapper):
    """One env under a randomisation config (see the module docstring).

    ``active=False`` keeps the nominal env (evaluation, unless randomisation.evaluate) while still
    giving the same observation space (the nominal factors are appended when ``observe``).
    :meth:`fix` pins the parameters to given values for every following episode (robustness grids,
    demo-state resets). ``stream`` keeps a second wrapper on the same env (lfd eval's hidden
    parameters) from drawing the very numbers this one draws from the same reset seed.
    """

    def __init__(self, env: gym.Env, cfg, params: list[Param], adr: Optional[ADR] = None, active: bool = True,
                 log_path: Optional[Path] = None, index: int = 0, stream: int = 0):
        super().__init__(env)
        self.cfg, self.params, self.adr, self.active = cfg, params, adr, active
        self.log_path, self.index, self.stream = log_path, index, stream
        self.dynamics = Dynamics(env, params) if params else None
        visual = {k: v for k, v in dict(cfg.visual or {}).items() if k != "contrast"}  # contrast acts on frames
        self.visual = Dynamics(env, parse_params(visual, "randomisation.visual")) if visual else None
        self.values = np.array([p.nominal for p in params], dtype=np.float64)
        self.fixed: Optional[np.ndarray] = None
        self.pin = None
        self.rng = np.random.default_rng()
        self.episode = 0
        self.contrast_range = (cfg.visual or {}).get("contrast")  # randomisation.visual.contrast: [low, high] or None
        self.contrast = None  # this episode's contrast factor, or None
        self._check_spaces()
        pixels = pixel_wrapper(env)
        if pixels is not None and self.contrast_range is not None:
            pixels.frame_filter = self._contrast_frame  # env.obs=pixels: the frames the agent sees get it too
        if cfg.observe and params:
            self.observation_space = _with_extra(env.observation_space, len(params))

    def _check_spaces(self) -> None:
        o, a = self.cfg.observation, self.cfg.action
        obs_space = self.env.observation_space
        inner = obs_space["observation"] if isinstance(obs_space, gym.spaces.Dict) else obs_space
        if (o.noise_std or o.bias_std) and not isinstance(inner, gym.spaces.Box):
            raise LfdError(f"randomisation.observation noise needs Box observations, not {inner}")
        discrete = isinstance(self.env.action_space, gym.spaces.Discrete)
        if discrete and (a.noise_std or a.gain_error):
            raise LfdError("randomisation.action.noise_std and gain_error need continuous actions; "
                           "on discrete actions use latency or repeat_prob")

    # ----------------------------------------------------------------------------- parameters
    def fix(self, values) -> None:
        """Use these parameter values (a dict label -> value, or a vector) for every following episode; None: sample again."""
        if values is None:
            self.fixed = None
            return
        if isinstance(values, dict):
            unknown = set(values) - {p.label for p in self.params}
            if unknown:
                raise LfdError(f"unknown randomisation parameter(s) {sorted(unknown)}; this env's: "
                               f"{', '.join(p.label for p in self.params) or 'none'}")
            values = [values.get(p.label, p.nominal) for p in self.params]
        self.fixed = np.asarray(values, dtype=np.float64)

    def set_values(self, values: np.ndarray) -> None:
        """Write these parameter values into the simulator now, for the running episode (a demo-state
        reset or a replay restores the parameters its state was recorded under)."""
        if len(values) != len(self.params):
            raise LfdError(f"recorded randomisation parameters have {len(values)} values; this env randomises "
                           f"{len(self.params)} ({', '.join(p.label for p in self.params)})")
        self.values = np.asarray(values, dtype=np.float64).copy()
        self.dynamics.apply(self.values)
        self._log({"env": self.index, "episode": self.episode, "params": self.parameters(), "restored": True})

    def _draw(self) -> np.ndarray:
        self.pin = None
        if self.fixed is not None:
            return self.fixed.copy()
        if not self.active or not self.params:
            return np.array([p.nominal for p in self.params], dtype=np.float64)
        if self.adr is not None:
            values, self.pin = self.adr.sample(self.rng)
            return values
        return np.array([p.sample(self.rng) for p in self.params], dtype=np.float64)

    def parameters(self) -> dict:
        return {p.label: float(v) for p, v in zip(self.params, self.values)}

    # ------------------------------------------------------------------------------- episodes
    def reset(self, *, seed=None, options=None):
        if seed is not None:  # the same seed, the same parameters; another seed, others
            self.rng = np.random.default_rng([int(seed), 0x5EED] + ([self.stream] if self.stream else []))
        self.values = self._draw()
        if self.dynamics is not None:
            self.dynamics.apply(self.values)
        if self.visual is not None:
            self.visual.apply(np.array([p.sample(self.rng) for p in self.visual.params]) if self.active else None)
        self.contrast = (float(self.rng.uniform(*self.contrast_range))
                         if self.contrast_range is not None and self.active else None)
        obs, info = self.env.reset(seed=seed, options=options)  # (a pixel env renders its first frame here)
        self.episode += 1
        self.ep_return, self.last_good = 0.0, obs
        self._reset_signals(obs)
        if self.params:
            info["randomisation"] = self.values.copy()
            self._log({"env": self.index, "episode": self.episode, "params": self.parameters(),
                       **({"boundary": f"{self.params[self.pin[0]].label}:{('low', 'high')[self.pin[1]]}"}
                          if self.pin is not None else {})})
        return self._observe(obs), info

    def restart_from(self, obs):
        """The episode restarts at a restored state (a demo-state reset) whose raw observation is ``obs``: the
        latency and dropped-frame memories start from it, not from the discarded reset's, and the observation
        the agent gets is perturbed (and extended with the factors) as every other. The episode's noise bias and
        gain stay; it no longer tests an ADR boundary (a start part-way through a demo is easier than the
        boundary's episodes, and its parameters may be the demo's), so it reports to no buffer."""
        o = self.cfg.observation
        self.pin = None
        self.ep_return, self.last_good, self.seen = 0.0, obs, obs
        if self.obs_queue is not None:
            self.obs_queue = deque([obs] * (o.latency + 1), maxlen=o.latency + 1)
        zero = self._zero_action()
        if self.act_queue is not None:
            self.act_queue = deque([zero] * len(self.act_queue), maxlen=len(self.act_queue))
        self.applied = zero
        return self._observe(obs)

    def _zero_action(self):
        """What the latency pipe and a first sticky step execute before the agent's first action: zeros, or action 0."""
        space = self.env.action_space
        return np.zeros(space.shape, dtype=space.dtype) if isinstance(space, gym.spaces.Box) else 0

    def _reset_signals(self, obs) -> None:
        o, a = self.cfg.observation, self.cfg.action
        shape = np.shape(obs["observation"] if isinstance(obs, dict) else obs)
        self.bias = self.rng.normal(0.0, o.bias_std, shape) if (self.active and o.bias_std) else None
        self.obs_queue = deque([obs] * (o.latency + 1), maxlen=o.latency + 1) if self.active and o.latency else None
        self.seen = obs
        space = self.env.action_space
        if isinstance(space, gym.spaces.Box):
            self.gain = self.rng.uniform(1 - a.gain_error, 1 + a.gain_error, space.shape) if self.active and a.gain_error else None
        else:
            self.gain = None
        zero = self._zero_action()
        self.act_queue = deque([zero] * a.latency, maxlen=a.latency) if self.active and a.latency else None
        self.applied = zero

    def _mujoco_warnings(self) -> int:
        """MuJoCo's count of non-finite or huge positions, velocities, accelerations: on one it resets the simulation by itself (no NaN
        ever reaches the observation), so a blown-up sample must be caught by this counter."""
        data = getattr(self.env.unwrapped, "data", None)
        if data is None or not hasattr(data, "warning"):
            return 0
        import mujoco

        w = mujoco.mjtWarning
        return sum(int(data.warning[k].number) for k in (w.mjWARN_BADQACC, w.mjWARN_BADQVEL, w.mjWARN_BADQPOS))

    def step(self, action):
        action = self._perturb_action(action)
        warnings = self._mujoco_warnings()
        obs, reward, terminated, truncated, info = self.env.step(action)
        blew_up = self._mujoco_warnings() > warnings
        if blew_up or not _finite(obs) or not np.isfinite(reward):  # an unstable sample: end here, learn nothing from it
            info = {**info, UNSTABLE: True}
            self._log({"env": self.index, "episode": self.episode, "unstable": True, "params": self.parameters()})
            return self._observe(self.last_good, perturb=False), 0.0, False, True, info
        self.last_good = obs
        self.ep_return += float(reward)
        if (terminated or truncated) and self.adr is not None and self.pin is not None:
            metric = float(info.get("is_success", 0.0)) if self.adr.cfg.metric == "success" else self.ep_return
            self.adr.report(self.pin, metric)
        return self._observe(obs), reward, terminated, truncated, info

    # ---------------------------------------------------------------------------- perturbations
    def _perturb_action(self, action):
        a = self.cfg.action
        if not self.active:
            return action
        space = self.env.action_space
        if self.act_queue is not None:  # the agent's action enters the pipe; the one of `latency` steps ago leaves it
            oldest = self.act_queue[0]
            self.act_queue.append(action)
            action = oldest
        if a.repeat_prob and self.rng.random() < a.repeat_prob:
            # sticky actions (Machado et al. 2018): the env executes last step's executed action again, as it was
            # (its gain and noise already applied: not compounded into gain^k, noise summed over k repeats)
            return self.applied
        if isinstance(space, gym.spaces.Box):
            action = np.asarray(action, dtype=np.float64)
            if self.gain is not None:
                action = action * self.gain
            if a.noise_std:
                action = action + self.rng.normal(0.0, a.noise_std * (space.high - space.low) / 2.0)
            action = np.clip(action, space.low, space.high).astype(space.dtype)
        self.applied = action
        return action

    def _observe(self, obs, perturb: bool = True):
        o = self.cfg.observation
        if self.active and perturb:
            if self.obs_queue is not None:  # the observation of `latency` steps ago
                self.obs_queue.append(obs)
                obs = self.obs_queue[0]
            if o.drop_prob and self.rng.random() < o.drop_prob:
                obs = self.seen  # a dropped frame: the last one seen, again
            self.seen = obs
            if o.noise_std or self.bias is not None:
                obs = _map_inner(obs, lambda x: x + (self.bias if self.bias is not None else 0.0)
                                 + (self.rng.normal(0.0, o.noise_std, x.shape) if o.noise_std else 0.0))
        if self.cfg.observe and self.params:
            extra = self.values.astype(np.float32)
            obs = _map_inner(obs, lambda x: np.concatenate([np.asarray(x, dtype=np.float32).reshape(-1), extra]))
        return obs

    def render(self):
        frame = self.env.render()
        return frame if frame is None else self._contrast_frame(frame)

    def _contrast_frame(self, frame: np.ndarray) -> np.ndarray:
        """An (H, W, C) frame with this episode's contrast: every channel scaled about its mean."""
        if self.contrast is None:
            return frame
        mean = frame.mean(axis=(0, 1), keepdims=True)
        return np.clip(mean + (frame - mean) * self.contrast, 0, 255).astype(frame.dtype)

    def _log(self, row: dict) -> None:
        if self.log_path is not None and self.active:
            with open(self.log_path, "a") as f:  # one short line per append: safe from several processes
                f.write(json.dumps(row) + "\n")


def _finite(obs) -> bool:
    if isinstance(obs, dict):
        return all(_finite(v) for v in obs.values())
    return bool(np.all(np.isfinite(np.asarray(obs, dtype=np.float64))))


def _map_inner(obs, fn):
    """Apply ``fn`` to the observation vector (a goal dict's 'observation' entry; goals stay exact)."""
    if isinstance(obs, dict):
        return {**obs, "observation": fn(obs["observation"])}
    return fn(obs)


def _with_extra(space: gym.Space, n: int) -> gym.Space:
    def widen(box: gym.spaces.Box) -> gym.spaces.Box:
        low = np.concatenate([box.low.reshape(-1), np.full(n, -np.inf)]).astype(np.float32)
        high = np.concatenate([box.high.reshape(-1), np.full(n, np.inf)]).astype(np.float32)
        return gym.spaces.Box(low, high, dtype=np.float32)

    if isinstance(space, gym.spaces.Dict):
        return gym.spaces.Dict({**space.spaces, "observation": widen(space["observation"])})
    if not isinstance(space, gym.spaces.Box):
        raise LfdError(f"randomisation.observe needs Box observations, not {space}")
    return widen(space)
