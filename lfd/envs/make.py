"""Environment construction: one place that turns the ``env`` config into gymnasium envs.

Training always runs on a vector env (``env.num_envs`` copies, sync or async) with same-step
autoreset, so the final observation of an episode arrives with the step that ended it. Goal-dict
envs (Fetch) keep their dict; :func:`policy_input` concatenates ``observation`` and
``desired_goal`` for the networks, so algorithms that do not use goals see a flat vector.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import re
import sys
from dataclasses import dataclass
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from lfd.errors import LfdError

GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")


def _import_mujoco() -> None:
    """mujoco sets up its GL backend at import: a MUJOCO_GL that cannot work fails right there."""
    try:
        import mujoco  # noqa: F401
    except Exception as exc:  # PyOpenGL raises AttributeError, ImportError, ... depending on backend
        gl = os.environ.get("MUJOCO_GL", "unset")
        raise LfdError(f"mujoco cannot start with MUJOCO_GL={gl} ({exc.__class__.__name__}: {exc}); "
                       "no such GL library here: use MUJOCO_GL=egl, or unset it when not rendering") from None


def register_robotics() -> None:
    """Register gymnasium-robotics (Fetch); gymnasium 1.x no longer does this by plugin."""
    if "FetchReach-v4" in gym.registry:
        return
    _import_mujoco()
    # gymnasium_robotics prints an unrelated Adroit notice to stderr on import; keep the CLI clean.
    with contextlib.redirect_stderr(io.StringIO()):
        import gymnasium_robotics
    gym.register_envs(gymnasium_robotics)


def slug(text: str) -> str:
    """A run-directory-safe name for an env id: 'LunarLanderContinuous-v3' -> 'lunarlandercontinuous-v3'."""
    return re.sub(r"[^a-z0-9_.-]+", "_", str(text).lower())


def _make_one(env_id: str, kwargs: dict, max_episode_steps: Optional[int], render_mode=None,
              randomise: Optional[dict] = None, index: int = 0, noisy_tv: Optional[tuple] = None,
              pixels: Optional[dict] = None, frames: Optional[dict] = None) -> gym.Env:
    if frames is not None and pixels is None:  # a rendered frame in info beside the state (lfd.envs.frames)
        from lfd.envs.frames import RenderFrame, frame_render_kwargs

        register_robotics()
        kwargs = {**kwargs, **frame_render_kwargs(env_id, frames)}
        env = RenderFrame(_make_plain(env_id, kwargs, max_episode_steps, "rgb_array"), **frames)
    elif pixels is not None:  # env.obs=pixels (lfd.envs.pixels): rendered frames, innermost
        from lfd.envs.pixels import PixelObservation, check_pixels_env, render_kwargs

        register_robotics()
        check_pixels_env(env_id)
        extra = render_kwargs(pixels, env_id)
        kwargs = {**kwargs, **{k: v for k, v in extra.items() if k != "render_mode"}}
        env = PixelObservation(_make_plain(env_id, kwargs, max_episode_steps, extra["render_mode"]), **pixels)
    else:
        env = _make_plain(env_id, kwargs, max_episode_steps, render_mode)
    if noisy_tv is not None:  # env.noisy_tv's (mode, dims): lfd.envs.noisy_tv, inside the randomisation
        from lfd.envs.noisy_tv import NoisyTV

        env = NoisyTV(env, *noisy_tv)
    if randomise is not None:  # the randomisation group's wrapper (lfd.envs.randomise), outermost
        from lfd.envs.randomise import RandomisedEnv

        env = RandomisedEnv(env, index=index, **randomise)
    return env


def _make_plain(env_id: str, kwargs: dict, max_episode_steps: Optional[int], render_mode=None) -> gym.Env:
    register_robotics()
    extra = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    try:
        env = gym.make(env_id, render_mode=render_mode, **extra, **kwargs)
    except gym.error.NameNotFound as exc:
        raise LfdError(f"gymnasium does not know env id '{env_id}' ({exc})") from None
    except gym.error.DependencyNotInstalled as exc:
        if "box2d" in str(exc).lower():  # gymnasium's own advice (swig) is not needed with lfd's extra
            raise LfdError(f"env '{env_id}' needs Box2D: pip install -e \".[box2d]\"") from None
        raise LfdError(f"cannot make env '{env_id}': {exc}") from None
    except gym.error.Error as exc:
        raise LfdError(f"cannot make env '{env_id}': {exc}") from None
    except TypeError as exc:
        raise LfdError(f"cannot make env '{env_id}' with env.kwargs={kwargs}: {exc}") from None
    except ImportError as exc:  # 'module:Env-v0' names a module to import first; it may not exist
        raise LfdError(f"cannot make env '{env_id}': importing its module failed "
                       f"({exc.__class__.__name__}: {str(exc).splitlines()[0] if str(exc) else exc})") from None
    if max_episode_steps is None and env.spec is not None and env.spec.max_episode_steps is None:
        _warn_no_time_limit(env_id)
    if isinstance(env.observation_space, gym.spaces.Dict) and is_goal_space(env.observation_space):
        return env
    if not isinstance(env.observation_space, gym.spaces.Box):  # Dict, Tuple; Discrete (FrozenLake) one-hot
        env = gym.wrappers.FlattenObservation(env)
    return env


@functools.lru_cache(maxsize=None)  # once per env id and process, not once per vector env copy
def _warn_no_time_limit(env_id: str) -> None:
    """An env registered without a TimeLimit (CliffWalking-v1) can run an episode forever: an
    evaluation of a policy that never reaches the goal would never return."""
    import logging

    logging.getLogger("lfd").warning("env %s has no time limit (gymnasium registers none): an episode that never "
                                     "ends stalls training and evaluation; set env.max_episode_steps=<N>", env_id)


def check_saved_env_id(env_id, source) -> None:
    """Refuse an env id read from disk (a checkpoint's meta.json, a run's config.yaml) that would
    make gym.make import a module: 'evilmod:Pendulum-v1' imports evilmod, from the working
    directory too. Loading a run must never run code the user did not name on the command line;
    an id already registered, or whose module is already imported, imports nothing new."""
    env_id = str(env_id)
    if ":" not in env_id or env_id in gym.registry:
        return
    module = env_id.split(":", 1)[0]
    if module in sys.modules:
        return
    raise LfdError(f"{source} names env id '{env_id}', which would import the module '{module}'; lfd imports "
                   f"no module named only on disk (to trust it, resume with env.id={env_id} on the command line)")


def is_goal_space(space: gym.Space) -> bool:
    """A goal dict HER and :func:`policy_input` can use: ``observation``, ``achieved_goal`` and
    ``desired_goal``, each a Box. Nested goals (FrankaKitchen-v1's are dicts of tasks) are not:
    such envs are flattened into one vector like any other dict observation."""
    return (isinstance(space, gym.spaces.Dict)
            and all(isinstance(space.spaces.get(k), gym.spaces.Box) for k in GOAL_KEYS))


def is_pixel_space(space: gym.Space) -> bool:
    """Image observations: a uint8 Box of rank 3 (channels first, as env.obs=pixels makes them)."""
    return isinstance(space, gym.spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3


def randomise_args(randomisation, env_cfg, active: bool = True, adr=None, log_path=None) -> Optional[dict]:
    """The RandomisedEnv arguments for a randomisation config, or None when it changes nothing."""
    from lfd.envs.randomise import dynamics_params, is_active

    if not is_active(randomisation):
        return None
    return {"cfg": randomisation, "params": dynamics_params(randomisation, env_cfg), "adr": adr, "active": active,
            "log_path": log_path}


def make_env(env_cfg, render_mode=None, randomise: Optional[dict] = None, frames: Optional[dict] = None) -> gym.Env:
    """A single env (evaluation, video); ``randomise``: :func:`randomise_args`, or None for the plain env;
    ``frames``: :func:`lfd.envs.frames.frame_args`, a rendered frame in ``info["frame"]`` (state observations)."""
    from lfd.envs.noisy_tv import noisy_tv_args
    from lfd.envs.pixels import pixels_args

    return _make_one(env_cfg.id, dict(env_cfg.kwargs), env_cfg.max_episode_steps, render_mode, randomise,
                     noisy_tv=noisy_tv_args(env_cfg), pixels=pixels_args(env_cfg), frames=frames)


def make_vec_env(env_cfg, randomise: Optional[dict] = None, frames: Optional[dict] = None) -> gym.vector.VectorEnv:
    """``env.num_envs`` copies with same-step autoreset; async runs one process per copy."""
    if env_cfg.num_envs < 1:
        raise LfdError(f"env.num_envs must be >= 1, got {env_cfg.num_envs}")
    if randomise is not None and randomise["adr"] is not None and env_cfg.vector_mode != "sync":
        raise LfdError("randomisation=adr needs env.vector_mode=sync (the envs share one set of ADR ranges)")
    # Fail here, in this process, with a clear message, rather than inside a worker.
    probe = make_env(env_cfg, randomise=None if randomise is None else {**randomise, "log_path": None}, frames=frames)
    probe.close()
    from lfd.envs.noisy_tv import noisy_tv_args
    from lfd.envs.pixels import pixels_args

    fns = [functools.partial(_make_one, env_cfg.id, dict(env_cfg.kwargs), env_cfg.max_episode_steps, None, randomise, i,
                             noisy_tv_args(env_cfg), pixels_args(env_cfg), frames) for i in range(env_cfg.num_envs)]
    kwargs = {"autoreset_mode": AutoresetMode.SAME_STEP}
    if env_cfg.vector_mode == "sync":
        return gym.vector.SyncVectorEnv(fns, **kwargs)
    if env_cfg.vector_mode == "async":
        return gym.vector.AsyncVectorEnv(fns, context="spawn", **kwargs)
    raise LfdError(f"unknown env.vector_mode '{env_cfg.vector_mode}'; valid: async, sync")


def state_dim_of(env) -> int:
    """The size of the state vector a pixel env puts in info["state"] (its ``state_space``), 0 if it has none."""
    try:
        space = env.get_wrapper_attr("state_space") if hasattr(env, "get_wrapper_attr") else None
    except AttributeError:
        space = None
    return int(np.prod(space.shape)) if isinstance(space, gym.spaces.Box) else 0


@dataclass(frozen=True)
class EnvSpec:
    """The sizes an algorithm needs, read off the env at run time (never written in YAML)."""

    obs_dim: int  # size of the policy input (observation + desired goal for goal envs)
    act_dim: int
    action_low: np.ndarray
    action_high: np.ndarray
    discrete: bool
    goal: bool  # a goal dict with compute_reward: HER can relabel it
    obs_shape: tuple  # the raw observation (the 'observation' entry for goal envs); pixels: (C, H, W)
    goal_dim: int
    # image observations (env.obs=pixels: a uint8 (C, H, W) Box): replay keeps them uint8, networks need
    # model=cnn, and obs_dim (C * H * W) is not an MLP's input size
    pixels: bool = False
    # the env's state vector beside the frames (env.obs=pixels: PixelObservation's state_space, info["state"]):
    # what an asymmetric critic reads (algo.asymmetric); 0 where there is none
    state_dim: int = 0
    # env.pixels.proprio=true: the proprioceptive vector's size (the observation dict's 'proprio'), else 0
    proprio_dim: int = 0

    @staticmethod
    def of(env: gym.Env | gym.vector.VectorEnv) -> "EnvSpec":
        obs_space = getattr(env, "single_observation_space", env.observation_space)
        act_space = getattr(env, "single_action_space", env.action_space)
        goal = is_goal_space(obs_space)
        # a dict with 'observation': a goal env, or pixels with proprio ({observation: frames, proprio})
        keyed = isinstance(obs_space, gym.spaces.Dict) and "observation" in obs_space.spaces
        proprio_dim = int(np.prod(obs_space["proprio"].shape)) if keyed and "proprio" in obs_space.spaces else 0
        if goal:
            obs_shape = obs_space["observation"].shape
            goal_dim = int(np.prod(obs_space["desired_goal"].shape))
        elif keyed:
            obs_shape, goal_dim = obs_space["observation"].shape, 0
        else:
            obs_shape = obs_space.shape if obs_space.shape else (1,)
            goal_dim = 0
        discrete = isinstance(act_space, gym.spaces.Discrete)
        if discrete:
            act_dim, low, high = int(act_space.n), np.zeros(1), np.zeros(1)
        elif isinstance(act_space, gym.spaces.Box):
            act_dim = int(np.prod(act_space.shape))
            low, high = act_space.low.astype(np.float64), act_space.high.astype(np.float64)
        else:
            raise LfdError(f"unsupported action space {act_space}")
        pixels = is_pixel_space(obs_space["observation"] if keyed else obs_space)
        return EnvSpec(int(np.prod(obs_shape)) + proprio_dim + goal_dim, act_dim, low, high, discrete, goal,
                       tuple(obs_shape), goal_dim, pixels, state_dim_of(env) if pixels else 0, proprio_dim)

    # -- pixels: the policy input is [frames, flattened (C * H * W); proprio; desired goal], or the frames
    # (C, H, W) alone where nothing sits beside them. The vectors are what the normaliser sees, never frames.
    @property
    def image_size(self) -> int:
        """The frames' share of the policy input (C * H * W), 0 for vector observations."""
        return int(np.prod(self.obs_shape)) if self.pixels else 0

    @property
    def vector_dim(self) -> int:
        """What sits beside the frames in a pixel policy input (proprio, then the desired goal)."""
        return self.proprio_dim + self.goal_dim

    @property
    def normalized_dim(self) -> int:
        """The width of what the input normaliser sees: the vectors beside the frames, or the whole input."""
        return self.vector_dim if self.pixels else self.obs_dim

    def normalizer_input(self, x: np.ndarray) -> np.ndarray:
        """The part of policy inputs ``x`` (n, ...) the normaliser tracks: all of it, or the vectors beside frames."""
        if not self.pixels:
            return x
        x = np.asarray(x)
        return x.reshape(len(x), -1)[:, self.image_size:]

    @property
    def obs_dtype(self) -> type:
        """What replay stores observations as: uint8 frames for pixels, float32 otherwise."""
        return np.uint8 if self.pixels else np.float32

    @property
    def stored_act_dim(self) -> int:
        """Width of an action in replay: the index for discrete actions, the vector otherwise."""
        return 1 if self.discrete else self.act_dim

    def to_stored_action(self, env_action) -> np.ndarray:
        """An env action as replay stores it: in [-1, 1] units, or the index as a float in a (.., 1) array."""
        if self.discrete:
            return np.asarray(env_action, dtype=np.float32)[..., None]
        return self.to_unit_action(env_action)

    def to_env_action(self, action: np.ndarray) -> np.ndarray:
        """Map the networks' actions to the env: [-1, 1] to the Box bounds, or (.., 1) indices to ints."""
        if self.discrete:  # one env's action as an int: toy-text envs (FrozenLake) index dicts with it
            index = np.asarray(action)[..., 0].astype(np.int64)
            return int(index) if index.ndim == 0 else index
        return self.action_low + (np.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (self.action_high - self.action_low)

    def to_unit_action(self, env_action: np.ndarray) -> np.ndarray:
        return 2.0 * (env_action - self.action_low) / (self.action_high - self.action_low) - 1.0


def policy_input(obs: Any) -> np.ndarray:
    """The networks' input: the observation, with the desired goal appended for goal envs. Pixel dicts
    (env.obs=pixels on goal envs, or with proprio): the frames flattened, then proprio, then the goal."""
    if isinstance(obs, dict):
        observation = np.asarray(obs["observation"])
        if observation.dtype == np.uint8:  # frames (.., C, H, W): flattened, the vectors follow
            observation = observation.reshape(*observation.shape[:-3], -1)
        parts = [observation] + [np.asarray(obs[k]) for k in ("proprio", "desired_goal") if k in obs]
        return np.concatenate(parts, axis=-1).astype(np.float32)
    return np.asarray(obs, dtype=np.float32)


def describe_space(space: gym.Space) -> dict:
    """A JSON description of a space, kept in checkpoints' meta.json."""
    if isinstance(space, gym.spaces.Dict):
        return {"type": "Dict", "spaces": {k: describe_space(v) for k, v in space.spaces.items()}}
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n)}
    if isinstance(space, gym.spaces.Box):
        low, high = float(np.min(space.low)), float(np.max(space.high))
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),  # JSON has no inf
                "low": low if np.isfinite(low) else None, "high": high if np.isfinite(high) else None}
    return {"type": type(space).__name__}
