"""A rendered frame beside the state observation: what ``lfd demos collect video=true`` records and
what ``reward=video`` compares with the demo video when the policy observes states (``env.obs=state``).

:class:`RenderFrame` wraps an env made with ``render_mode="rgb_array"`` at the frame size
(:func:`frame_render_kwargs`: gymnasium MuJoCo envs and gymnasium-robotics' Fetch envs both take
``width``/``height`` as ``gym.make`` kwargs) and puts one uint8 frame ``(H, W, 3)`` into
``info["frame"]`` at every reset and step. The observation is untouched: the policy still sees the
state. (``env.obs=pixels`` makes the frames the observation itself: :mod:`lfd.envs.pixels`.)
"""

from __future__ import annotations

from typing import Optional

import gymnasium as gym
import numpy as np

from lfd.errors import LfdError

FRAME_KEY = "frame"  # info key of the frame of the observation a reset or step returned


def frame_args(width: int, height: int, camera: Optional[str] = None) -> dict:
    """The frame settings as plain values, checked."""
    for key, value in (("width", width), ("height", height)):
        if int(value) < 1:
            raise LfdError(f"frame {key} must be >= 1, got {value}")
    return {"width": int(width), "height": int(height), "camera": None if camera is None else str(camera)}


def frame_render_kwargs(env_id: str, frames: dict) -> dict:
    """What gym.make needs to render frames of this size: width/height (MuJoCo and Fetch envs), and the
    camera by name for gymnasium MuJoCo envs (Fetch envs render from their one default view)."""
    from lfd.envs.pixels import _entry_class

    kwargs = {"width": frames["width"], "height": frames["height"]}
    if frames["camera"] is not None:
        from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

        cls = _entry_class(env_id)
        if cls is not None and not issubclass(cls, MujocoEnv):
            raise LfdError(f"a frame camera ({frames['camera']}) can be named on gymnasium MuJoCo envs only; {env_id} "
                           "renders from its default view: leave the camera null")
        kwargs["camera_name"] = frames["camera"]
    return kwargs


class RenderFrame(gym.Wrapper):
    """The observation unchanged; ``info["frame"]``: the rendered frame of it, uint8 (H, W, 3)."""

    def __init__(self, env: gym.Env, width: int, height: int, camera: Optional[str] = None):
        super().__init__(env)
        if env.unwrapped.render_mode != "rgb_array":
            raise LfdError(f"RenderFrame needs the env made with render_mode='rgb_array', not "
                           f"{env.unwrapped.render_mode!r}")
        self.width, self.height, self.camera = int(width), int(height), camera

    def render_frame(self) -> np.ndarray:
        from lfd.envs.pixels import renderer_error

        try:
            frame = self.env.render()
        except LfdError:
            raise
        except Exception as exc:  # GL context creation: EGL/OSMesa missing
            raise renderer_error(exc) from None
        if frame is None:
            raise LfdError("the env rendered no frame (render_mode='rgb_array' returned None)")
        frame = np.ascontiguousarray(np.asarray(frame)[..., :3], dtype=np.uint8)
        if frame.shape[:2] != (self.height, self.width):
            raise LfdError(f"the env rendered {frame.shape[1]}x{frame.shape[0]} frames, not the {self.width}x"
                           f"{self.height} asked for (env.kwargs must not set width/height)")
        return frame

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, {**info, FRAME_KEY: self.render_frame()}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, FRAME_KEY: self.render_frame()}
