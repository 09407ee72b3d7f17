"""Pixel observations (``env.obs=pixels``): rendered frames instead of the state vector.

:class:`PixelObservation` wraps a gymnasium MuJoCo env made with ``render_mode="rgb_array"`` and the
frame size (``env.pixels.width``, ``height``, ``camera``: gymnasium's ``MujocoEnv`` takes them as
``gym.make`` kwargs, see :func:`render_kwargs`). Every reset and step renders one frame with
MuJoCo's offscreen renderer and returns the last ``frame_stack`` frames stacked on the channel
axis: a uint8 array ``(C * frame_stack, H, W)``, channels first, C = 3 (RGB) or 1 (grayscale),
oldest frame first. A reset fills the whole stack with its first frame. The env's own state vector
stays in ``info["state"]`` (for asymmetric critics and for debugging; the networks do not see it).

Rendering needs an OpenGL backend without a display: ``MUJOCO_GL=egl`` (NVIDIA's driver or Mesa's
libEGL) or ``MUJOCO_GL=osmesa`` (software, slow). A renderer that cannot start is one line naming both.

Not supported yet (one line each): goal (Fetch, dict) envs, envs that are not gymnasium MuJoCo envs
(classic control, Box2D), and ``env.pixels.proprio=true`` (the state beside the frames: it would make
the observation a Dict).
"""

from __future__ import annotations

import os
from collections import deque
from typing import Optional

import gymnasium as gym
import numpy as np

from lfd.errors import LfdError

OBS_MODES = ("state", "pixels")
# ITU-R BT.601 luma weights, as OpenCV's and PIL's RGB -> L
_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


def obs_mode(env_cfg) -> str:
    """``env.obs`` checked (configs made without the key, e.g. in tests, are ``state``)."""
    from lfd.errors import one_of

    mode = str(getattr(env_cfg, "obs", "state") or "state").strip().lower()
    if mode not in OBS_MODES:
        raise one_of("env.obs", mode, OBS_MODES)
    return mode


def pixels_args(env_cfg) -> Optional[dict]:
    """The ``env.pixels`` settings as plain values, or None for ``env.obs=state``."""
    if obs_mode(env_cfg) != "pixels":
        return None
    p = getattr(env_cfg, "pixels", None)
    get = (lambda key, default: getattr(p, key, default)) if p is not None else (lambda key, default: default)
    args = {"width": int(get("width", 84)), "height": int(get("height", 84)), "camera": get("camera", None),
            "frame_stack": int(get("frame_stack", 3)), "grayscale": bool(get("grayscale", False)),
            "proprio": bool(get("proprio", False))}
    for key in ("width", "height", "frame_stack"):
        if args[key] < 1:
            raise LfdError(f"env.pixels.{key} must be >= 1, got {args[key]}")
    if args["proprio"]:
        raise LfdError("env.pixels.proprio=true (the state vector beside the frames) is not supported yet; the state "
                       "is in info['state'] but the networks see the frames only: use env.pixels.proprio=false")
    return args


def _entry_class(env_id: str):
    """The class behind a registered env id, without making the env (None if it is a function or unknown)."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        return None  # gym.make says what is wrong with the id
    entry = spec.entry_point
    if isinstance(entry, str):
        try:
            entry = gym.envs.registration.load_env_creator(entry)
        except Exception:
            return None
    return entry if isinstance(entry, type) else None


def check_pixels_env(env_id: str) -> None:
    """Refuse env.obs=pixels where lfd cannot render it yet: goal envs and non-MuJoCo envs (one line)."""
    from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

    cls = _entry_class(env_id)
    if cls is None:
        return  # decided on the made env (check_made_env)
    try:
        from gymnasium_robotics.core import GoalEnv
    except Exception:  # pragma: no cover - gymnasium-robotics is a dependency
        GoalEnv = ()
    if GoalEnv and issubclass(cls, GoalEnv):
        raise LfdError(f"env.obs=pixels on a goal env ({env_id}) is not supported yet: goal (Fetch) envs keep "
                       "their dict of state, achieved and desired goals; use env.obs=state")
    if not issubclass(cls, MujocoEnv):
        raise LfdError(f"env.obs=pixels renders gymnasium MuJoCo envs (InvertedPendulum, HalfCheetah, ...); {env_id} "
                       f"({cls.__name__}) is not one, which is not supported yet: use env.obs=state")


def render_kwargs(args: dict) -> dict:
    """What gym.make gives a gymnasium MujocoEnv to render frames of this size (the camera is checked later)."""
    kwargs = {"render_mode": "rgb_array", "width": args["width"], "height": args["height"]}
    if args["camera"] is not None:
        kwargs["camera_name"] = str(args["camera"])
    return kwargs


def camera_names(model) -> list[str]:
    import mujoco

    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) or f"<unnamed {i}>" for i in range(model.ncam)]


def renderer_error(exc: BaseException) -> LfdError:
    gl = os.environ.get("MUJOCO_GL", "unset")
    first = str(exc).splitlines()[0] if str(exc) else ""
    return LfdError(f"env.obs=pixels: MuJoCo's offscreen renderer cannot start with MUJOCO_GL={gl} "
                    f"({exc.__class__.__name__}: {first}); headless rendering needs MUJOCO_GL=egl (NVIDIA driver or "
                    "Mesa's libEGL: apt install libegl1 libgl1) or MUJOCO_GL=osmesa (software: apt install "
                    "libosmesa6), and PyOpenGL")


class PixelObservation(gym.Wrapper):
    """Stacked uint8 frames ``(C * frame_stack, H, W)`` as the observation; the state in ``info["state"]``."""

    def __init__(self, env: gym.Env, width: int = 84, height: int = 84, camera: Optional[str] = None,
                 frame_stack: int = 3, grayscale: bool = False, proprio: bool = False):
        super().__init__(env)
        from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

        name = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
        base = env.unwrapped
        if isinstance(env.observation_space, gym.spaces.Dict):
            raise LfdError(f"env.obs=pixels on a goal env ({name}) is not supported yet: use env.obs=state")
        if not isinstance(base, MujocoEnv):
            raise LfdError(f"env.obs=pixels renders gymnasium MuJoCo envs; {name} ({type(base).__name__}) is not one, "
                           "which is not supported yet: use env.obs=state")
        if proprio:
            raise LfdError("env.pixels.proprio=true is not supported yet: use env.pixels.proprio=false")
        if base.render_mode != "rgb_array":
            raise LfdError(f"PixelObservation needs the env made with render_mode='rgb_array', not {base.render_mode!r}")
        if camera is not None:
            names = camera_names(base.model)
            if str(camera) not in names:
                listed = ", ".join(names) if names else "none: only the default camera (env.pixels.camera=null)"
                raise LfdError(f"env.pixels.camera={camera}: {name}'s model has no such camera; its cameras: {listed}")
        self.frame_stack, self.grayscale = int(frame_stack), bool(grayscale)
        self.width, self.height = int(width), int(height)
        channels = 1 if self.grayscale else 3
        self.observation_space = gym.spaces.Box(0, 255, (channels * self.frame_stack, self.height, self.width),
                                                dtype=np.uint8)
        self.state_space = env.observation_space
        self._frames: deque = deque(maxlen=self.frame_stack)

    def render_frame(self) -> np.ndarray:
        """One frame, channels first: (3, H, W) or (1, H, W), uint8."""
        try:
            frame = self.env.render()
        except LfdError:
            raise
        except Exception as exc:  # GL context creation: EGL/OSMesa missing, no display for glfw, ...
            raise renderer_error(exc) from None
        if frame is None:
            raise LfdError("env.obs=pixels: the env rendered no frame (render_mode='rgb_array' returned None)")
        frame = np.asarray(frame)
        if frame.shape[:2] != (self.height, self.width):
            raise LfdError(f"env.obs=pixels: the env rendered {frame.shape[1]}x{frame.shape[0]} frames, not the "
                           f"{self.width}x{self.height} asked for (env.kwargs must not set width/height)")
        if self.grayscale:
            frame = (frame[..., :3].astype(np.float32) @ _LUMA).round().clip(0, 255).astype(np.uint8)[None]
        else:
            frame = np.ascontiguousarray(frame[..., :3].transpose(2, 0, 1))
        return frame

    def _observation(self) -> np.ndarray:
        return np.concatenate(list(self._frames), axis=0)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        state, info = self.env.reset(seed=seed, options=options)
        frame = self.render_frame()
        for _ in range(self.frame_stack):
            self._frames.append(frame)
        return self._observation(), {**info, "state": np.asarray(state)}

    def step(self, action):
        state, reward, terminated, truncated, info = self.env.step(action)
        self._frames.append(self.render_frame())
        return self._observation(), reward, terminated, truncated, {**info, "state": np.asarray(state)}
