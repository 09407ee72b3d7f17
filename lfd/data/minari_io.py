"""Minari I/O: where datasets live, writing them without jax, opening and checking them.

Datasets are real Minari datasets (``minari.load_dataset`` reads them) under Minari's data root
(``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``; ``root=`` overrides). lfd builds Minari's
``EpisodeBuffer`` objects itself and calls ``create_dataset_from_buffers`` on a hidden temporary
root, then renames the finished dataset into place, so an interrupted collection leaves nothing
under the dataset id.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import uuid
import warnings
from pathlib import Path
from typing import Optional

import gymnasium as gym
import numpy as np

from lfd.errors import LfdError

DEFAULT_ROOT = Path("~/.minari/datasets").expanduser()


def minari_root(root: Optional[str] = None) -> Path:
    if root:
        return Path(root).expanduser()
    return Path(os.environ.get("MINARI_DATASETS_PATH", DEFAULT_ROOT)).expanduser()


@contextlib.contextmanager
def _minari_env(root: Path):
    """Point Minari at ``root`` for the duration (it reads MINARI_DATASETS_PATH on every call)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Minari warns about unset author/permalink fields
            yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def write_dataset(dataset_id: str, buffers: list, env: gym.Env, root: Path, algorithm: str,
                  description: str) -> Path:
    """Create the Minari dataset in a hidden temporary root, then rename it into place."""
    import minari

    check_dataset_id(dataset_id)
    final = root / dataset_id
    if final.exists():
        raise LfdError(f"dataset {dataset_id} already exists under {root}; pick another id "
                       "(dataset=<namespace>/<name>-v<N>) or delete it")
    root.mkdir(parents=True, exist_ok=True)
    staging = root / f".lfd-partial-{uuid.uuid4().hex[:8]}"
    try:
        with _minari_env(staging):
            minari.create_dataset_from_buffers(
                dataset_id, buffers, env=env, algorithm_name=algorithm, author="lfd",
                author_email="lfd@localhost", code_permalink="lfd (made by `lfd demos collect`)",
                description=description, eval_env=env.spec)
        final.parent.mkdir(parents=True, exist_ok=True)
        for meta in (staging / dataset_id).parent.glob("namespace_metadata.json"):
            if not (final.parent / meta.name).exists():
                shutil.copy(meta, final.parent / meta.name)
        os.replace(staging / dataset_id, final)
    except (OSError, ValueError) as exc:  # a full disk, an unwritable root, Minari refusing the data
        raise LfdError(f"could not write dataset {dataset_id} under {root}: {exc}") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return final


def check_dataset_id(dataset_id: str) -> None:
    """Minari's own parser decides (it rejects, e.g., one-letter namespaces and a missing -v<N>)."""
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
    except ValueError:
        raise LfdError(f"dataset id '{dataset_id}' is not of Minari's form <namespace>/<name>-v<N> (a namespace of "
                       "two or more letters, digits, - or _), e.g. fetch_reach/scripted-v0") from None


def local_datasets(root: Path) -> list[str]:
    import minari

    with _minari_env(root):
        return sorted(minari.list_local_datasets())


def dataset_exists(dataset_id: str, root: Path) -> bool:
    """Whether a complete dataset is under the id (collection renames it into place only when done)."""
    return (root / dataset_id / "data").is_dir()


def open_dataset(dataset_id: str, root: Path):
    """The Minari dataset, or a one-line error: unknown id (listing those that exist), or damage."""
    import minari

    if not dataset_exists(dataset_id, root):
        known = local_datasets(root) if root.is_dir() else []
        raise LfdError(f"no dataset '{dataset_id}' under {root}; local datasets: {', '.join(known) or 'none'} "
                       "(make one with `lfd demos collect`)")
    try:
        with _minari_env(root):
            return minari.load_dataset(dataset_id)
    except Exception as exc:  # h5py / json / minari errors for damaged files
        raise LfdError(f"dataset {dataset_id} is corrupt or unreadable ({exc.__class__.__name__}: "
                       f"{str(exc).splitlines()[0][:200]})") from None


def spaces_match(a: gym.Space, b: gym.Space) -> bool:
    if isinstance(a, gym.spaces.Dict) and isinstance(b, gym.spaces.Dict):
        return a.spaces.keys() == b.spaces.keys() and all(spaces_match(a[k], b[k]) for k in a.spaces)
    if type(a) is not type(b):
        return False
    if isinstance(a, gym.spaces.Discrete):
        return a.n == b.n
    return a.shape == b.shape


def check_spaces(dataset, env: gym.Env, dataset_id: str) -> None:
    for what, ours, theirs in (("observation", env.observation_space, dataset.observation_space),
                               ("action", env.action_space, dataset.action_space)):
        if not spaces_match(ours, theirs):
            env_id = env.spec.id if env.spec else "the env"
            raise LfdError(f"dataset {dataset_id} has {what} space {theirs}, but {env_id} has {ours}")


def read_episodes(dataset, dataset_id: str, indices=None):
    """The dataset's episodes, with a damaged file (a truncated HDF5, a missing group) as one line:
    Minari opens the data file only when episodes are read, after open_dataset has succeeded."""
    try:
        yield from dataset.iterate_episodes(episode_indices=indices)
    except Exception as exc:  # h5py / minari raise several types for damaged files (as in load_demos)
        raise LfdError(f"dataset {dataset_id} is corrupt or unreadable ({exc.__class__.__name__}: "
                       f"{str(exc).splitlines()[0][:200] if str(exc) else ''})") from None


def _lfd_description(meta: dict) -> dict:
    """What `lfd demos collect` wrote into the description (JSON); {} for another's, or a damaged one."""
    text = meta.get("description")
    if not isinstance(text, str) or not text.startswith("{"):
        return {}
    try:
        parsed = json.loads(text)
    except ValueError:  # edited by hand, or cut short: the dataset itself is still readable
        return {}
    return parsed if isinstance(parsed, dict) else {}


def dataset_info(dataset_id: str, root: Optional[str] = None) -> dict:
    root_path = minari_root(root)
    dataset = open_dataset(dataset_id, root_path)
    returns, lengths, frames = [], [], None
    try:
        for ep in dataset.iterate_episodes():
            returns.append(float(np.sum(ep.rewards)))
            lengths.append(len(ep.actions))
            if frames is None and ep.infos and "frames" in ep.infos:  # a demo video (collect video=true)
                frames = ep.infos["frames"]
    except Exception as exc:
        raise LfdError(f"dataset {dataset_id} is corrupt or unreadable ({exc.__class__.__name__})") from None
    meta_path = root_path / dataset_id / "data" / "metadata.json"
    try:
        meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    except (OSError, ValueError):
        meta = {}
    lfd_meta = _lfd_description(meta if isinstance(meta, dict) else {})

    return {"dataset_id": dataset_id, "path": str(root_path / dataset_id), "episodes": dataset.total_episodes,
            "steps": dataset.total_steps, "return_mean": float(np.mean(returns)), "return_std": float(np.std(returns)),
            "length_mean": float(np.mean(lengths)), "success_rate_of_kept": lfd_meta.get("kept_success_rate"),
            "expert_success_rate": lfd_meta.get("success_rate"), "env_id": dataset.spec.env_spec.id if dataset.spec.env_spec else None,
            "observation_space": str(dataset.observation_space), "action_space": str(dataset.action_space),
            "algorithm": meta.get("algorithm_name"), "has_sim_states": lfd_meta.get("sim_states"),
            # per episode (T + 1, H, W, 3) uint8, one frame per observation; None: no frames (reward=video needs them)
            "frames": None if frames is None else f"(T+1, {', '.join(map(str, frames.shape[1:]))}) {frames.dtype}",
            # collected with env.obs=pixels: the env.pixels settings and camera its observations were rendered with
            "pixels": lfd_meta.get("pixels")}
