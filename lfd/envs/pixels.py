"""Pixel observations (``env.obs=pixels``): rendered frames instead of the state vector.

:class:`PixelObservation` wraps a gymnasium MuJoCo env made with ``render_mode="rgb_array"`` and the
frame size (``env.pixels.width``, ``height``, ``camera``: gymnasium's ``MujocoEnv`` takes them as
``gym.make`` kwargs, see :func:`render_kwargs`). Every reset and step renders one frame with
MuJoCo's offscreen renderer and returns the last ``frame_stack`` frames stacked on the channel
axis: a uint8 array ``(C * frame_stack, H, W)``, channels first, C = 3 (RGB) or 1 (grayscale),
oldest frame first. A reset fills the whole stack with its first frame. The env's own state vector
stays in ``info["state"]`` (for asymmetric critics and for debugging; the networks do not see it).

Goal envs (gymnasium-robotics' MuJoCo robot envs: Fetch) keep their dict: ``observation`` becomes the
frames, ``achieved_goal`` and ``desired_goal`` stay the env's vectors (HER relabels and recomputes
rewards from them as with state), and ``info["state"]`` is the env's own ``observation`` vector. The
goal marker (the ``target*`` sites Fetch draws at the desired goal) is hidden from the frames: the goal
reaches the networks as the vector beside the image, and HER relabels that vector, which a drawn marker
would contradict. Fetch's default camera (``env.pixels.camera=null``) is the model's fixed
``external_camera_0``, in front of the table looking down at it: gripper, table and object fill the
frame (the env's default free camera, 2.5 m away, shows the whole robot at a few pixels wide).

``env.pixels.proprio=true`` adds a small proprioceptive vector beside the frames, making the
observation a dict ``{observation: frames, proprio: vector}`` (goal envs: ``proprio`` beside their
three keys); :func:`lfd.envs.make.policy_input` concatenates frames, proprio and desired goal, and
the networks read the vectors next to the image features. What it is: for gymnasium MuJoCo envs the
generalised velocities ``data.qvel`` (what joint encoders' rates and an IMU measure; positions are in
the frames), for Fetch the gripper's own fields of its observation (``grip_pos``, ``gripper_state``,
``grip_velp``, ``gripper_vel``: 10 numbers, the whole observation of FetchReach).

Rendering needs an OpenGL backend without a display: ``MUJOCO_GL=egl`` (NVIDIA's driver or Mesa's
libEGL) or ``MUJOCO_GL=osmesa`` (software, slow). A renderer that cannot start is one line naming both.

Not supported yet (one line each): envs that are neither gymnasium MuJoCo envs nor gymnasium-robotics
MuJoCo robot envs (classic control, Box2D, the mazes), and proprio on robot envs other than Fetch.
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


def _robot_env_class():
    try:
        from gymnasium_robotics.envs.robot_env import MujocoRobotEnv
    except Exception:  # pragma: no cover - gymnasium-robotics is a dependency
        return None
    return MujocoRobotEnv


def check_pixels_env(env_id: str) -> None:
    """Refuse env.obs=pixels where lfd cannot render it yet: envs that are not MuJoCo envs (one line)."""
    from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

    cls = _entry_class(env_id)
    if cls is None:
        return  # decided on the made env (PixelObservation)
    robot = _robot_env_class()
    if robot is not None and issubclass(cls, robot):
        return
    try:
        from gymnasium_robotics.core import GoalEnv
    except Exception:  # pragma: no cover - gymnasium-robotics is a dependency
        GoalEnv = ()
    if GoalEnv and issubclass(cls, GoalEnv):
        raise LfdError(f"env.obs=pixels renders goal envs that are gymnasium-robotics MuJoCo robot envs (Fetch); "
                       f"{env_id} ({cls.__name__}) is not one, which is not supported yet: use env.obs=state")
    if not issubclass(cls, MujocoEnv):
        raise LfdError(f"env.obs=pixels renders gymnasium MuJoCo envs (InvertedPendulum, HalfCheetah, ...) and Fetch; "
                       f"{env_id} ({cls.__name__}) is not one, which is not supported yet: use env.obs=state")


def render_kwargs(args: dict, env_id: Optional[str] = None) -> dict:
    """What gym.make gives the env to render frames of this size (the camera is checked later). A
    gymnasium MujocoEnv takes the camera as ``camera_name``; gymnasium-robotics' robot envs (Fetch) take
    no camera argument, so :class:`PixelObservation` points their renderer at it instead."""
    kwargs = {"render_mode": "rgb_array", "width": args["width"], "height": args["height"]}
    cls, robot = (_entry_class(env_id) if env_id else None), _robot_env_class()
    if args["camera"] is not None and not (cls is not None and robot is not None and issubclass(cls, robot)):
        kwargs["camera_name"] = str(args["camera"])
    return kwargs


# Robot envs whose model has a camera that frames the workspace better than the free default (see above).
DEFAULT_ROBOT_CAMERA = "external_camera_0"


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


def fetch_proprio_indices(obs_dim: int) -> Optional[np.ndarray]:
    """The gripper's own entries of a Fetch observation (10 for Reach, 25 with an object), None otherwise."""
    from lfd.rewards.adversarial.inputs import FETCH_OBJECT_FIELDS, FETCH_REACH_FIELDS

    fields = {10: FETCH_REACH_FIELDS, 25: FETCH_OBJECT_FIELDS}.get(int(obs_dim))
    if fields is None:
        return None
    names = ("grip_pos", "gripper_state", "grip_velp", "gripper_vel")
    return np.concatenate([np.arange(*fields[name]) for name in names])


class PixelObservation(gym.Wrapper):
    """Stacked uint8 frames ``(C * frame_stack, H, W)`` as the observation (goal envs: as its ``observation``
    entry; with ``proprio``: beside a proprioceptive vector in a dict); the state in ``info["state"]``."""

    def __init__(self, env: gym.Env, width: int = 84, height: int = 84, camera: Optional[str] = None,
                 frame_stack: int = 3, grayscale: bool = False, proprio: bool = False):
        super().__init__(env)
        from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

        from lfd.envs.make import is_goal_space

        name = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
        base = env.unwrapped
        robot = _robot_env_class()
        self.robot = robot is not None and isinstance(base, robot)
        self.goal = is_goal_space(env.observation_space)
        if isinstance(env.observation_space, gym.spaces.Dict) and not (self.goal and self.robot):
            raise LfdError(f"env.obs=pixels renders dict-observation envs only as gymnasium-robotics goal envs "
                           f"(Fetch); {name} is not one, which is not supported yet: use env.obs=state")
        if not (self.robot or isinstance(base, MujocoEnv)):
            raise LfdError(f"env.obs=pixels renders gymnasium MuJoCo envs and Fetch; {name} ({type(base).__name__}) "
                           "is not one, which is not supported yet: use env.obs=state")
        if base.render_mode != "rgb_array":
            raise LfdError(f"PixelObservation needs the env made with render_mode='rgb_array', not {base.render_mode!r}")
        names = camera_names(base.model)
        if camera is None and self.robot and DEFAULT_ROBOT_CAMERA in names:
            camera = DEFAULT_ROBOT_CAMERA
        if camera is not None and str(camera) not in names:
            listed = ", ".join(names) if names else "none: only the default camera (env.pixels.camera=null)"
            raise LfdError(f"env.pixels.camera={camera}: {name}'s model has no such camera; its cameras: {listed}")
        if self.robot:
            self._point_robot_camera(base, camera)
        self.camera = camera
        self.state_space = env.observation_space["observation"] if self.goal else env.observation_space
        self.proprio_index = self._proprio_index(name, base) if proprio else None
        self.frame_stack, self.grayscale = int(frame_stack), bool(grayscale)
        self.width, self.height = int(width), int(height)
        # (H, W, 3) uint8 -> the same, on every rendered frame before it is stacked: randomisation=visual's
        # contrast (lfd.envs.randomise installs it); None renders frames as they are
        self.frame_filter = None
        channels = 1 if self.grayscale else 3
        frames = gym.spaces.Box(0, 255, (channels * self.frame_stack, self.height, self.width), dtype=np.uint8)
        if self.goal or proprio:
            spaces = {"observation": frames}
            if proprio:
                size = base.model.nv if self.proprio_index is None else len(self.proprio_index)
                spaces["proprio"] = gym.spaces.Box(-np.inf, np.inf, (int(size),), dtype=np.float64)
            if self.goal:
                spaces.update(achieved_goal=env.observation_space["achieved_goal"],
                              desired_goal=env.observation_space["desired_goal"])
            self.observation_space = gym.spaces.Dict(spaces)
        else:
            self.observation_space = frames
        self.proprio = bool(proprio)
        self._frames: deque = deque(maxlen=self.frame_stack)
        self.state_observation = None  # the env's own observation (the state, or its goal dict) of the last reset/step

    def _point_robot_camera(self, base, camera: Optional[str]) -> None:
        """Robot envs: render from ``camera`` (their constructor takes none), with the goal markers hidden."""
        import mujoco

        if camera is not None:
            base.mujoco_renderer.camera_id = mujoco.mj_name2id(base.model, mujoco.mjtObj.mjOBJ_CAMERA, str(camera))
        for i in range(base.model.nsite):
            if (mujoco.mj_id2name(base.model, mujoco.mjtObj.mjOBJ_SITE, i) or "").startswith("target"):
                base.model.site_rgba[i, 3] = 0.0  # the desired goal's marker: the goal is the vector, not a dot

    def _proprio_index(self, name: str, base) -> Optional[np.ndarray]:
        """Which entries of a robot env's observation are proprio (None: qvel of a MujocoEnv)."""
        if not self.robot:
            return None
        index = fetch_proprio_indices(int(np.prod(self.state_space.shape)))
        if index is None:
            raise LfdError(f"env.pixels.proprio=true knows the gripper's entries of Fetch observations (10 or 25 "
                           f"numbers); {name}'s observation has {int(np.prod(self.state_space.shape))}, which is not "
                           "supported yet: use env.pixels.proprio=false")
        return index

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
        if self.frame_filter is not None:
            frame = self.frame_filter(frame)
        if frame.shape[:2] != (self.height, self.width):
            raise LfdError(f"env.obs=pixels: the env rendered {frame.shape[1]}x{frame.shape[0]} frames, not the "
                           f"{self.width}x{self.height} asked for (env.kwargs must not set width/height)")
        if self.grayscale:
            frame = (frame[..., :3].astype(np.float32) @ _LUMA).round().clip(0, 255).astype(np.uint8)[None]
        else:
            frame = np.ascontiguousarray(frame[..., :3].transpose(2, 0, 1))
        return frame

    def _observation(self, raw):
        """The frames (a dict with proprio and goals where there are any) and the state for info."""
        frames = np.concatenate(list(self._frames), axis=0)
        state = np.asarray(raw["observation"] if self.goal else raw)
        if not (self.goal or self.proprio):
            return frames, state
        obs = {"observation": frames}
        if self.proprio:
            obs["proprio"] = (np.array(self.env.unwrapped.data.qvel, dtype=np.float64) if self.proprio_index is None
                              else state[self.proprio_index].astype(np.float64))
        if self.goal:
            obs.update(achieved_goal=raw["achieved_goal"], desired_goal=raw["desired_goal"])
        return obs, state

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        raw, info = self.env.reset(seed=seed, options=options)
        obs, state = self.restart_from(raw)
        return obs, {**info, "state": state}

    def restart_from(self, raw):
        """The observation and state of an episode starting where the simulator is, whose own observation is
        ``raw`` (a reset, or a demo-state reset: lfd.loops.demo_resets): one frame rendered there fills the
        stack, so the episode's frames are those of its first state."""
        self.state_observation = raw  # what a state expert acts on (lfd demos collect env.obs=pixels)
        frame = self.render_frame()
        for _ in range(self.frame_stack):
            self._frames.append(frame)
        return self._observation(raw)

    def step(self, action):
        raw, reward, terminated, truncated, info = self.env.step(action)
        self.state_observation = raw
        self._frames.append(self.render_frame())
        obs, state = self._observation(raw)
        return obs, reward, terminated, truncated, {**info, "state": state}


def pixel_wrapper(env: gym.Env) -> Optional[PixelObservation]:
    """The PixelObservation wrapper (env.obs=pixels) under ``env``, or None."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, PixelObservation):
            return env
        env = env.env
    return None
