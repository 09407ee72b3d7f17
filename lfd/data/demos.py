"""Demonstrations as the trainers see them: :class:`Demos` (flattened transitions of the chosen
episodes, with episode boundaries and simulator states) and :func:`load_demos`.

Storage is Minari (:mod:`lfd.data.minari_io`); collection is :mod:`lfd.data.collect`.

Pixel demonstrations (BC from pixels, ``env.obs=pixels``): a dataset collected with ``lfd demos collect
env.obs=pixels ...`` stores the env's own pixel observations, the uint8 frame stacks (and the dict with
proprio and goals where the env has one), so what BC trains on is exactly what the policy sees when it
acts: same size, camera, grayscale, frame stack and stacking at resets. (A ``video=true`` dataset's
``frames`` are single RGB frames rendered beside state observations, from the env's default view, with
Fetch's goal marker drawn; rebuilding stacks from them would match only some settings, so BC refuses
them.) The observation space fixes the size, channels and stack; the dataset's description records the
env.pixels settings it was collected with, and the camera (which no space shows) must match too. Each
mismatch, and a state-only dataset, is one line. Frames stay uint8 here, once per observation (:attr:`Demos.obs`
and :attr:`Demos.next_obs` are :class:`FrameRows` of one array), the vectors
beside them float32 (:attr:`Demos.vectors`). Datasets collected since pixel demos feed off-policy replay also
record each observation's state vector (the env's ``info["state"]``, infos' ``state_vector``): an asymmetric
critic reads it on demo rows (:attr:`Demos.state`, :attr:`Demos.next_state`). The goal dict's frames are not
kept a second time in :attr:`Demos.raw_obs` (only its vectors).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import gymnasium as gym
import numpy as np

from lfd.data.collect import FRAMES_KEY, STATE_VECTOR_KEY
from lfd.data.minari_io import check_spaces, minari_root, open_dataset
from lfd.envs.make import is_goal_space, policy_input
from lfd.envs.sim_state import has_states
from lfd.errors import LfdError


class FrameRows:
    """The rows of one shared uint8 frame array, by index, read like an array: a pixel demo's ``obs`` and
    ``next_obs`` are its episodes' observations without each episode's last and without its first, so
    both read one copy of the frames (at 84x84 RGB stacks of 3, 64 KB a row: two copies of 100
    PickAndPlace episodes were 0.64 GB). Indexing returns arrays; ``np.asarray`` makes a copy of all rows."""

    def __init__(self, frames: np.ndarray, rows: np.ndarray):
        self.frames, self.rows = frames, rows

    @property
    def shape(self) -> tuple:
        return (len(self.rows), *self.frames.shape[1:])

    @property
    def dtype(self):
        return self.frames.dtype

    @property
    def ndim(self) -> int:
        return self.frames.ndim

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, key):
        first, rest = (key[0], key[1:]) if isinstance(key, tuple) else (key, ())
        return self.frames[(self.rows[first], *rest)]

    def __array__(self, dtype=None, copy=None):
        out = self.frames[self.rows]
        return out if dtype is None else out.astype(dtype)


@dataclass
class Demos:
    """Demonstration transitions, flattened across the chosen episodes (policy inputs as the
    networks see them, actions in the env's units), with episode boundaries and sim states."""

    dataset_id: str
    episode_ids: list
    obs: np.ndarray  # (N, obs_dim): observation ++ desired goal for goal envs (pixels: FrameRows (N, C, H, W))
    actions: np.ndarray  # (N, act_dim) or (N,) for discrete actions
    rewards: np.ndarray
    next_obs: np.ndarray  # (pixels: FrameRows over the same frames as obs)
    terminations: np.ndarray
    truncations: np.ndarray
    episode_starts: np.ndarray  # index into the arrays where each episode begins
    next_achieved_goal: Optional[np.ndarray] = None  # goal envs: (N, goal_dim), for HER on demos
    raw_obs: Optional[dict] = None  # goal envs: the dict entries, each (N + episodes, ...) incl. final obs
    states: Optional[dict] = None  # simulator states per observation (N + episodes rows)
    # pixel demos: obs/next_obs are uint8 frames (N, C, H, W); these the vectors beside them (N, v), v may be 0
    vectors: Optional[np.ndarray] = None
    next_vectors: Optional[np.ndarray] = None
    # pixel demos that recorded it: the env's state vector (info["state"]) at obs and next_obs, (N, state_dim)
    state: Optional[np.ndarray] = None
    next_state: Optional[np.ndarray] = None

    @property
    def pixels(self) -> bool:
        return self.vectors is not None

    def normalizer_rows(self) -> np.ndarray:
        """What the input normaliser learns from: the policy inputs, or for pixels the vectors beside the frames."""
        return self.vectors if self.pixels else self.obs

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def num_episodes(self) -> int:
        return len(self.episode_ids)

    def episode_slices(self) -> list[slice]:
        ends = list(self.episode_starts[1:]) + [len(self)]
        return [slice(int(s), int(e)) for s, e in zip(self.episode_starts, ends)]

    def subsampled(self, every: int, rng: np.random.Generator) -> "Demos":
        """Every ``every``-th transition of each episode, from an offset drawn per episode (``demos.subsample``).

        Ho & Ermon (2016) gave their MuJoCo learners every 20th state-action pair of each expert
        trajectory, as DAC (Kostrikov et al. 2019) does after them: consecutive pairs of a deterministic
        expert are nearly copies, and without subsampling behaviour cloning sees far more data than the
        paper's. A terminated episode keeps its last transition, so the discriminator still gets the
        absorbing state's expert row (DAC keeps its absorbing transitions likewise). The rows are
        independent transitions: the per-observation simulator states and goal dicts (demo-state resets,
        HER on demo replay) are dropped, and :func:`lfd.build.check_compatible` refuses the algorithms
        that need them or need consecutive transitions."""
        keep, starts, kept = [], [], 0
        for sl in self.episode_slices():
            length = sl.stop - sl.start
            rows = np.arange(sl.start + int(rng.integers(min(every, length))), sl.stop, every)
            if self.terminations[sl.stop - 1] > 0 and rows[-1] != sl.stop - 1:
                rows = np.append(rows, sl.stop - 1)
            starts.append(kept)  # this episode's first row in the subsampled arrays
            keep.append(rows)
            kept += len(rows)
        rows = np.concatenate(keep)

        def take(x):
            if x is None:
                return None
            return FrameRows(x.frames, x.rows[rows]) if isinstance(x, FrameRows) else x[rows]

        return Demos(self.dataset_id, self.episode_ids, take(self.obs), take(self.actions), take(self.rewards),
                     take(self.next_obs), take(self.terminations), take(self.truncations), np.asarray(starts),
                     take(self.next_achieved_goal), None, None, take(self.vectors), take(self.next_vectors),
                     take(self.state), take(self.next_state))

    def tensors(self, spec, device) -> dict:
        """The transitions as float tensors: obs, action (as replay stores it), next_obs, terminated."""
        import torch

        def t(x):
            return torch.as_tensor(np.asarray(x, dtype=np.float32), device=device)

        return {"obs": t(self.obs), "action": t(spec.to_stored_action(self.actions)), "next_obs": t(self.next_obs),
                "terminated": t(self.terminations)}


def load_demos(dataset_id: str, env: gym.Env, episodes: Optional[int] = None, seed: int = 0,
               root: Optional[str] = None) -> Demos:
    """A reproducible subset of ``episodes`` episodes (chosen by ``seed``), checked against ``env``."""
    root_path = minari_root(root)
    dataset = open_dataset(dataset_id, root_path)
    check_pixel_demos(dataset, env, dataset_id)
    check_spaces(dataset, env, dataset_id)
    total = dataset.total_episodes
    if episodes is not None and episodes > total:
        raise LfdError(f"dataset {dataset_id} has {total} episodes; demos.episodes={episodes} asks for more")
    if episodes is not None and episodes < 1:
        raise LfdError(f"demos.episodes must be >= 1, got {episodes}")
    ids = sorted(np.random.default_rng(seed).choice(total, size=episodes, replace=False).tolist()) \
        if episodes is not None else list(range(total))
    try:
        eps = list(dataset.iterate_episodes(episode_indices=ids))
    except Exception as exc:
        raise LfdError(f"dataset {dataset_id} is corrupt or unreadable ({exc.__class__.__name__})") from None
    goal = is_goal_space(env.observation_space)
    pixels = pixel_frames_of(env.observation_space) is not None
    obs, nxt, acts, rews, terms, truncs, starts, raw, states, ach = [], [], [], [], [], [], [], [], [], []
    vectors, state_vectors = [], []
    n = 0
    for ep in eps:
        if pixels:  # uint8 frames as they are, once (T + 1 rows); the vectors beside them (proprio, goal)
            frames, vector = split_pixel_observations(ep.observations)
            first = sum(len(f) for f in obs)  # where this episode's frames start in the shared array
            obs.append(frames)
            nxt.append(np.arange(first + 1, first + len(frames)))
            vectors.append(vector)
        else:
            flat = policy_input(ep.observations)
            obs.append(flat[:-1])
            nxt.append(flat[1:])
        acts.append(np.asarray(ep.actions))
        rews.append(np.asarray(ep.rewards, dtype=np.float32))
        terms.append(np.asarray(ep.terminations, dtype=np.float32))
        truncs.append(np.asarray(ep.truncations, dtype=np.float32))
        starts.append(n)
        n += len(ep.actions)
        if goal:  # (pixels: the vectors only; the frames are obs and next_obs already)
            raw.append({k: v for k, v in ep.observations.items() if not (pixels and k == "observation")})
            ach.append(np.asarray(ep.observations["achieved_goal"][1:], dtype=np.float32))
        if has_states(ep.infos):  # (a demo video's frames are not simulator state)
            states.append({k: v for k, v in ep.infos.items() if k not in (FRAMES_KEY, STATE_VECTOR_KEY)})
        if ep.infos and STATE_VECTOR_KEY in ep.infos:
            state_vectors.append(np.asarray(ep.infos[STATE_VECTOR_KEY], dtype=np.float32))
    cat = lambda items: {k: np.concatenate([i[k] for i in items]) for k in items[0]} if items else None  # noqa: E731
    # every chosen episode recorded its state vectors, or none is used (datasets collected before they were)
    recorded = len(state_vectors) == len(eps) and len(eps) > 0
    if pixels:  # obs and next_obs: rows of one frame array (FrameRows)
        frames, next_rows = np.concatenate(obs), np.concatenate(nxt)
        obs_rows, next_obs = FrameRows(frames, next_rows - 1), FrameRows(frames, next_rows)
    else:
        obs_rows, next_obs = np.concatenate(obs).astype(np.float32), np.concatenate(nxt).astype(np.float32)
    demos = Demos(dataset_id, ids, obs_rows, np.concatenate(acts),
                 np.concatenate(rews), next_obs, np.concatenate(terms),
                 np.concatenate(truncs), np.asarray(starts), np.concatenate(ach) if ach else None, cat(raw),
                 cat(states), np.concatenate([v[:-1] for v in vectors]) if pixels else None,
                 np.concatenate([v[1:] for v in vectors]) if pixels else None)
    if recorded:
        demos.state = np.concatenate([v[:-1] for v in state_vectors])
        demos.next_state = np.concatenate([v[1:] for v in state_vectors])
    return demos


def pixel_frames_of(space: gym.Space) -> Optional[gym.spaces.Box]:
    """The frames' space of a pixel observation space (env.obs=pixels: the Box, or a dict's ``observation``)."""
    from lfd.envs.make import is_pixel_space

    if isinstance(space, gym.spaces.Dict):
        space = space.spaces.get("observation")
    return space if space is not None and is_pixel_space(space) else None


def split_pixel_observations(observations) -> tuple[np.ndarray, np.ndarray]:
    """An episode's pixel observations as (uint8 frames (T + 1, C, H, W), float32 vectors (T + 1, v)): proprio
    then the desired goal, in :func:`lfd.envs.make.policy_input`'s order (v = 0 for frames alone)."""
    if not isinstance(observations, dict):
        frames = np.asarray(observations, dtype=np.uint8)
        return frames, np.zeros((len(frames), 0), np.float32)
    frames = np.asarray(observations["observation"], dtype=np.uint8)
    parts = [np.asarray(observations[k], dtype=np.float32).reshape(len(frames), -1)
             for k in ("proprio", "desired_goal") if k in observations]
    return frames, (np.concatenate(parts, axis=1) if parts else np.zeros((len(frames), 0), np.float32))


def _describe_frames(space: gym.spaces.Box) -> str:
    c, h, w = space.shape
    return f"{w}x{h} frames, {c} channels (RGB or grayscale x frame_stack)"


def check_pixel_demos(dataset, env: gym.Env, dataset_id: str) -> None:
    """Pixel envs need pixel demos of the same frames, and the other way round (one line each, before the
    generic space check): a state-only dataset, a video dataset, another size/stack/grayscale, another camera."""
    from lfd.data.minari_io import _lfd_description

    ours, theirs = pixel_frames_of(env.observation_space), pixel_frames_of(dataset.observation_space)
    if ours is None and theirs is None:
        return
    if ours is None:
        raise LfdError(f"dataset {dataset_id} records pixel observations ({_describe_frames(theirs)}); this env "
                       "observes states: train with env.obs=pixels model=cnn and the env.pixels settings it was "
                       "collected with (lfd demos info shows them)")
    if theirs is None:
        has_video = bool(_lfd_description(dataset.storage.metadata).get("frames"))  # collected with video=true
        video = (" (its video=true frames are rendered beside the states from the env's default view, not the "
                 "env's pixel observations)") if has_video else ""
        raise LfdError(f"dataset {dataset_id} records state observations{video}; BC from pixels needs the env's own "
                       "pixel observations: collect them with `lfd demos collect env.obs=pixels` and the same "
                       "env.pixels settings")
    recorded = _lfd_description(dataset.storage.metadata).get("pixels") or {}
    if ours.shape != theirs.shape:
        said = ", ".join(f"{k}={recorded[k]}" for k in ("width", "height", "frame_stack", "grayscale")
                         if k in recorded)
        raise LfdError(f"dataset {dataset_id} has {_describe_frames(theirs)}{f' ({said})' if said else ''}; "
                       f"this env's env.pixels settings give {_describe_frames(ours)}: train with the settings "
                       "the dataset was collected with, or collect it again with these")
    env_camera = pixel_camera(env)
    if "camera" in recorded and recorded["camera"] != env_camera:
        raise LfdError(f"dataset {dataset_id} was rendered from camera {recorded['camera']}; this env renders "
                       f"from {env_camera}: set env.pixels.camera to the dataset's (lfd demos info shows it)")


def pixel_camera(env: gym.Env) -> Optional[str]:
    """The camera a pixel env renders from, as resolved (Fetch's default is its external camera); None: default."""
    try:
        return env.get_wrapper_attr("camera")
    except AttributeError:
        return None
