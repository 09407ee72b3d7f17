"""Demo videos: the frames ``reward=video`` imitates, as one uint8 array ``(T, H, W, 3)``.

A video is read from one of

- a Minari dataset collected with ``lfd demos collect ... video=true``: one episode's
  ``infos["frames"]`` (one frame per observation, T + 1 of them). Only the frames are read: a video
  dataset's actions and states are never used, so any dataset with frames is a "video" dataset;
- an ``.npy`` file holding the array, or an ``.npz`` whose first array (or one named ``frames``) is it;
- an ``.mp4`` (or any video imageio's ffmpeg plugin reads; imageio is a dependency of lfd).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from lfd.errors import LfdError

FILE_SUFFIXES = (".npy", ".npz", ".mp4", ".avi", ".webm", ".mkv", ".gif")


def is_video_file(source: str) -> bool:
    return str(source).lower().endswith(FILE_SUFFIXES) or "/" in str(source) and Path(source).is_file()


def load_video(source: Optional[str], root: Optional[str] = None, episode: int = 0) -> np.ndarray:
    """The demo video's frames, uint8 (T, H, W, 3), from a dataset id or a file (one line on failure)."""
    if not source:
        raise LfdError("reward=video imitates a demo video: give reward.video=<dataset id with frames, or a "
                       ".npy/.npz/.mp4 file of (T, H, W, 3) frames> (collect one with `lfd demos collect ... video=true`)")
    frames = _read_file(Path(source).expanduser()) if is_video_file(source) else _read_dataset(source, root, episode)
    return check_frames(frames, str(source))


def check_frames(frames, source: str) -> np.ndarray:
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise LfdError(f"reward.video={source}: frames must be an array (T, H, W, 3), got shape {frames.shape}")
    if len(frames) < 2:
        raise LfdError(f"reward.video={source}: a video needs at least 2 frames, got {len(frames)}")
    if frames.dtype != np.uint8:
        if np.issubdtype(frames.dtype, np.floating) and frames.max(initial=0) <= 1.0:
            frames = frames * 255.0  # floats in [0, 1]
        frames = np.clip(np.round(frames), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(frames)


def _read_file(path: Path) -> np.ndarray:
    if not path.is_file():
        raise LfdError(f"reward.video={path}: no such file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            return np.load(path, allow_pickle=False)
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as archive:
                if not archive.files:
                    raise LfdError(f"reward.video={path}: the archive holds no arrays")
                return archive["frames" if "frames" in archive.files else archive.files[0]]
        import imageio.v2 as imageio

        return np.stack(imageio.mimread(path, memtest=False))[..., :3]
    except LfdError:
        raise
    except Exception as exc:  # a damaged or foreign file: numpy, zipfile and imageio raise many types
        raise LfdError(f"reward.video={path}: cannot read it ({exc.__class__.__name__}: "
                       f"{str(exc).splitlines()[0][:160] if str(exc) else ''})") from None


def _read_dataset(dataset_id: str, root: Optional[str], episode: int) -> np.ndarray:
    from lfd.data.collect import FRAMES_KEY
    from lfd.data.minari_io import minari_root, open_dataset, read_episodes

    dataset = open_dataset(dataset_id, minari_root(root))
    if not 0 <= episode < dataset.total_episodes:
        raise LfdError(f"reward.episode={episode}: dataset {dataset_id} has episodes 0..{dataset.total_episodes - 1}")
    (ep,) = read_episodes(dataset, dataset_id, [episode])
    if not ep.infos or FRAMES_KEY not in ep.infos:
        raise LfdError(f"dataset {dataset_id} has no frames (reward=video needs a demo video): collect one with "
                       "`lfd demos collect env=<env> video=true`, or give reward.video=<a .npy/.npz/.mp4 file>")
    return ep.infos[FRAMES_KEY]


def resize_frames(frames: np.ndarray, height: int, width: int) -> np.ndarray:
    """Frames (T, H, W, C) uint8 resized by area averaging (downscaling) or bilinearly (upscaling)."""
    import torch
    import torch.nn.functional as F

    if frames.shape[1:3] == (height, width):
        return frames
    x = torch.from_numpy(frames).permute(0, 3, 1, 2).float()
    down = height <= frames.shape[1] and width <= frames.shape[2]
    y = F.interpolate(x, size=(height, width), mode="area" if down else "bilinear",
                      **({} if down else {"align_corners": False}))
    return y.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous().numpy()
