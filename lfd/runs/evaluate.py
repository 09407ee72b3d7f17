"""Evaluation: N episodes of a policy on a single env, with fixed episode seeds.

Episode i of every evaluation starts from ``reset(seed=seed + i)``, so successive evaluations in a
run compare the policy on the same start states and the learning curve is not reset noise.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from lfd.envs.episode import run_episode
from lfd.envs.randomise import UNSTABLE
from lfd.errors import LfdError


def evaluate(policy, env, episodes: int, seed: int, deterministic: bool = True,
             video_path: Optional[Path] = None, fps: int = 25) -> dict:
    returns, lengths, successes, frames, unstable = [], [], [], [], 0
    for i in range(episodes):
        episode = run_episode(env, lambda obs: policy.act(obs, deterministic), seed + i,
                              reset=getattr(policy, "reset", None), render=_render if video_path is not None else None)
        returns.append(episode.total_reward)
        lengths.append(episode.length)
        frames.extend(episode.frames)
        if episode.success is not None:
            successes.append(episode.success)
        unstable += bool(episode.last_info.get(UNSTABLE))  # a randomised sample the simulator could not take
    result = {"episodes": episodes, "return_mean": float(np.mean(returns)),
              "return_std": float(np.std(returns)), "length_mean": float(np.mean(lengths)),
              "success_rate": float(np.mean(successes)) if successes else None,
              "returns": [round(r, 4) for r in returns]}
    if unstable:
        result["unstable_episodes"] = unstable
    if video_path is not None:
        write_video(video_path, frames, fps)
        result["video"] = str(video_path)
    return result


def _render(env) -> np.ndarray:
    import contextlib
    import io

    from gymnasium.error import DependencyNotInstalled

    error = None
    # A viewer whose GL context failed also raises in its __del__ when the exception is freed
    # (gymnasium's OffScreenViewer); that second report goes to the discarded buffer.
    with contextlib.redirect_stderr(io.StringIO()):
        try:
            frame = env.render()
        except DependencyNotInstalled:  # gymnasium draws its classic-control envs with pygame, not MuJoCo's GL
            error = "pygame"
        except Exception as exc:  # mujoco raises plain Exceptions when no GL context can be made
            error = f"{exc}".strip().rstrip(".")
    if error == "pygame":
        raise LfdError(f"cannot render {env.spec.id if env.spec else 'this env'}: gymnasium draws it with pygame, "
                       "which is not installed: pip install \"gymnasium[classic_control]\", or run without video=true")
    if error is not None:
        raise LfdError(f"cannot render offscreen (MUJOCO_GL={_gl()}): {error}; "
                       "install EGL or OSMesa, or run without video=true")
    if frame is None:
        raise LfdError("the env returned no frame: it does not support render_mode='rgb_array'")
    return frame


def _gl() -> str:
    import os

    return os.environ.get("MUJOCO_GL", "unset")


def write_video(path: Path, frames: list, fps: int) -> None:
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(str(path), fps=fps, codec="libx264", macro_block_size=1) as writer:
        for frame in frames:
            writer.append_data(frame)
