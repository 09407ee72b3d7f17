"""Checkpoints: ``<run>/checkpoints/step_<n>/`` plus a ``latest`` pointer, written atomically.

A checkpoint directory holds ``state.pt`` (networks, optimisers, normaliser, RNG states, counters),
optionally ``replay.pt``, and ``meta.json`` (lfd version, algo, env id, spaces, step, config hash).
Everything is plain tensors and containers: loading uses ``torch.load(weights_only=True)`` and
unpickles no code. A checkpoint is written into a temporary directory and renamed into place, and
``latest`` is replaced with ``os.replace``, so a crash mid-write leaves the previous checkpoint and
pointer intact. Only the newest checkpoint keeps the replay buffer (it is by far the largest part).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from typing import Optional

import torch

from lfd.errors import LfdError

STEP_DIR = re.compile(r"^step_(\d+)$")


def write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_checkpoint(ckpt_root: Path, step: int, state: dict, meta: dict,
                    replay: Optional[dict] = None, keep: int = 3) -> Path:
    final = ckpt_root / f"step_{step}"
    tmp = ckpt_root / f".step_{step}.tmp"
    try:
        ckpt_root.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        torch.save(state, tmp / "state.pt")
        if replay is not None:
            torch.save(replay, tmp / "replay.pt")
        (tmp / "meta.json").write_text(json.dumps({**meta, "step": step}, indent=2))
        if final.exists():  # the same step saved twice (e.g. an interrupt right after a periodic save)
            shutil.rmtree(final)
        os.replace(tmp, final)
        write_atomic(ckpt_root / "latest", final.name + "\n")
    # A full disk, a quota, a directory gone read-only: one line, and no half-written directory.
    # (torch.save reports a failed write on a full disk as a RuntimeError from its zip writer.)
    except (OSError, RuntimeError) as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        text = str(exc).strip().splitlines() or [type(exc).__name__]
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else text[0][:200]
        raise LfdError(f"cannot write checkpoint {final}: {reason}; the previous checkpoint is kept") from None
    _prune(ckpt_root, keep, newest=final)
    return final


def remove_partial_checkpoints(ckpt_root: Path) -> None:
    """Delete the ``.step_<n>.tmp`` directories that a crash (or a kill) during a write left behind."""
    for partial in ckpt_root.glob(".step_*.tmp"):
        shutil.rmtree(partial, ignore_errors=True)


def _step_dirs(ckpt_root: Path) -> list[Path]:
    dirs = [p for p in ckpt_root.iterdir() if p.is_dir() and STEP_DIR.match(p.name)]
    return sorted(dirs, key=lambda p: int(STEP_DIR.match(p.name).group(1)))


def _prune(ckpt_root: Path, keep: int, newest: Path) -> None:
    dirs = _step_dirs(ckpt_root)
    for old in dirs:
        if old != newest:
            (old / "replay.pt").unlink(missing_ok=True)
    if keep > 0:
        for old in dirs[:-keep]:
            if old != newest:
                shutil.rmtree(old, ignore_errors=True)


def resolve_checkpoint(path: str | Path) -> Path:
    """A run directory (its ``latest`` checkpoint), a ``checkpoints/`` directory, or one checkpoint."""
    path = Path(path)
    if not path.exists():
        raise LfdError(f"no such run directory or checkpoint: {path}")
    if (path / "state.pt").exists() or (path / "meta.json").exists():
        return path
    root = path / "checkpoints" if (path / "checkpoints").is_dir() else path
    latest = root / "latest"
    if latest.is_file():
        candidate = root / latest.read_text().strip()
        if (candidate / "meta.json").is_file():
            return candidate
    dirs = _step_dirs(root) if root.is_dir() else []
    if dirs:  # latest missing or dangling: the newest complete directory
        return dirs[-1]
    raise LfdError(f"{path} holds no checkpoint (expected checkpoints/step_<n>/ with meta.json)")


def read_meta(path: Path) -> dict:
    """The checkpoint's meta.json (cheap: no tensors are loaded)."""
    try:
        return json.loads((path / "meta.json").read_text())
    except (OSError, ValueError) as exc:
        raise LfdError(f"checkpoint {path} has no readable meta.json ({exc.__class__.__name__})") from None


def load_checkpoint(path: Path, with_replay: bool = False) -> tuple[dict, dict, Optional[dict]]:
    """Returns (state, meta, replay or None). Any damage gives an LfdError naming the file."""
    meta = read_meta(path)
    state = _load_tensors(path / "state.pt")
    replay = None
    if with_replay and (path / "replay.pt").exists():
        replay = _load_tensors(path / "replay.pt")
    return state, meta, replay


def _load_tensors(file: Path) -> dict:
    try:
        return torch.load(file, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise LfdError(f"checkpoint file missing: {file}") from None
    except Exception as exc:  # torch raises several types for truncated or foreign files
        raise LfdError(f"checkpoint file {file} is corrupt or truncated ({exc.__class__.__name__})") from None
