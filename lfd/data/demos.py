"""Demonstrations as Minari datasets: collect, inspect, validate and load.

Datasets are real Minari datasets (``minari.load_dataset`` reads them, ``minari.list_local_datasets``
lists them) under Minari's data root (``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``; ``root=``
overrides). They are written without jax: lfd builds Minari's ``EpisodeBuffer`` objects itself and
calls ``create_dataset_from_buffers`` on a hidden temporary root, then renames the finished dataset
into place, so an interrupted collection leaves nothing under the dataset id.

Each step's ``infos`` carry the full simulator state (``qpos``, ``qvel``, ``mocap_pos``,
``mocap_quat``, ``goal``, ``time``, plus ``qacc_warmstart`` and the bodies' ``xpos``/``xquat``) of the
observation it belongs to, so a trainer can reset the simulator to any demonstrated state
(:func:`restore_sim_state`). The last two matter: Fetch's action moves the mocap target relative
to the gripper body's ``xpos`` as the previous ``mj_step`` left it (one substep stale), so a restore
that only recomputes kinematics from ``qpos`` drifts by about 5e-3 after one step; restoring them
reproduces the recorded next observation to ~1e-14. Classic-control envs (CartPole, Acrobot,
MountainCar, Pendulum) keep their whole state in ``env.unwrapped.state``, recorded as
``classic_state``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import gymnasium as gym
import numpy as np

from lfd.envs.make import is_goal_space, policy_input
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


# ------------------------------------------------------------------------------- simulator state
STATE_KEYS = ("qpos", "classic_state")  # a dataset with either key can restore its states


def has_states(infos) -> bool:
    return bool(infos) and any(k in infos for k in STATE_KEYS)


def sim_state(env: gym.Env) -> Optional[dict]:
    """The simulator state of the env's current observation: MuJoCo's, or a classic-control env's
    ``state`` vector; None for other envs."""
    u = env.unwrapped
    data = getattr(u, "data", None)
    if data is None or not hasattr(data, "qpos"):
        vector = getattr(u, "state", None)
        if isinstance(u, _classic_control_envs()) and vector is not None:
            return {"classic_state": np.array(vector, dtype=np.float64)}
        return None
    state = {"qpos": data.qpos.copy(), "qvel": data.qvel.copy(), "time": np.array([data.time]),
             "qacc_warmstart": data.qacc_warmstart.copy(), "xpos": data.xpos.copy(), "xquat": data.xquat.copy()}
    if u.model.nmocap:
        state["mocap_pos"] = data.mocap_pos.copy()
        state["mocap_quat"] = data.mocap_quat.copy()
    if hasattr(u, "goal"):
        state["goal"] = np.asarray(u.goal, dtype=np.float64).copy()
    return state


def restore_sim_state(env: gym.Env, state: dict, elapsed_steps: int = 0):
    """Put the simulator into a recorded state and return the observation there.

    ``elapsed_steps`` sets the TimeLimit's counter, so an episode started mid-demonstration ends
    where the demonstration would have. Call ``env.reset()`` first (it also clears wrappers' state).
    """
    import mujoco

    u = env.unwrapped
    if "classic_state" in state:
        return _restore_classic_state(env, state, elapsed_steps)
    if getattr(u, "data", None) is None:
        raise LfdError(f"{env.spec.id if env.spec else env}: recorded states cannot be restored (not a MuJoCo env)")
    u.data.qpos[:] = state["qpos"]
    u.data.qvel[:] = state["qvel"]
    if "mocap_pos" in state:
        u.data.mocap_pos[:] = state["mocap_pos"]
        u.data.mocap_quat[:] = state["mocap_quat"]
    u.data.time = float(np.asarray(state["time"]).reshape(-1)[0])
    if "qacc_warmstart" in state:
        u.data.qacc_warmstart[:] = state["qacc_warmstart"]
    mujoco.mj_forward(u.model, u.data)
    if "xpos" in state:  # as mj_step left them, one substep behind qpos: the next action uses them
        u.data.xpos[:] = state["xpos"]
        u.data.xquat[:] = state["xquat"]
    if "goal" in state:
        u.goal = np.asarray(state["goal"]).copy()
    _set_elapsed_steps(env, elapsed_steps)
    return u._get_obs()


def _set_elapsed_steps(env: gym.Env, elapsed_steps: int) -> None:
    wrapper = env
    while isinstance(wrapper, gym.Wrapper):
        if isinstance(wrapper, gym.wrappers.TimeLimit):
            wrapper._elapsed_steps = elapsed_steps
        wrapper = wrapper.env


def _classic_control_envs() -> tuple:
    from gymnasium.envs.classic_control import AcrobotEnv, CartPoleEnv, MountainCarEnv, PendulumEnv
    from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv

    return AcrobotEnv, CartPoleEnv, MountainCarEnv, PendulumEnv, Continuous_MountainCarEnv


def _restore_classic_state(env: gym.Env, state: dict, elapsed_steps: int):
    u = env.unwrapped
    if not isinstance(u, _classic_control_envs()):
        raise LfdError(f"{env.spec.id if env.spec else env}: a classic-control state cannot be restored here")
    u.state = np.array(state["classic_state"], dtype=np.float64)
    _set_elapsed_steps(env, elapsed_steps)
    for observe in ("_get_obs", "_get_ob"):  # Pendulum, Acrobot: the observation is a function of the state
        if hasattr(u, observe):
            return getattr(u, observe)()
    return np.array(u.state, dtype=np.float32)  # CartPole, MountainCar: the observation is the state


# ------------------------------------------------------------------------------------ collection
@dataclass
class CollectStats:
    episodes: int = 0
    attempts: int = 0
    steps: int = 0
    returns: list = field(default_factory=list)
    successes: list = field(default_factory=list)  # of every attempt, kept or not
    seconds: float = 0.0


def run_episode(env: gym.Env, act: Callable, seed: int):
    """One episode with the simulator state recorded at every observation (T + 1 of them)."""
    obs, _ = env.reset(seed=seed)
    goal = isinstance(obs, dict)
    observations = [obs]
    actions, rewards, terms, truncs = [], [], [], []
    states = [sim_state(env)]
    done, info = False, {}
    while not done:
        action = act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        actions.append(np.asarray(action))
        rewards.append(float(reward))
        terms.append(bool(terminated))
        truncs.append(bool(truncated))
        states.append(sim_state(env))
        done = terminated or truncated
    if goal:
        obs_arrays = {k: np.stack([o[k] for o in observations]) for k in observations[0]}
    else:
        obs_arrays = np.stack(observations)
    infos = {}
    if states[0] is not None:
        infos = {k: np.stack([s[k] for s in states]) for k in states[0]}
    success = float(info["is_success"]) if "is_success" in info else None
    return obs_arrays, np.stack(actions), rewards, terms, truncs, infos, success


def collect(env: gym.Env, act: Callable, episodes: int, seed: int, success_only: bool,
            max_attempts: Optional[int] = None, progress: Optional[Callable[[CollectStats], None]] = None):
    """Minari episode buffers from ``act``; episodes that fail are dropped when ``success_only``."""
    from minari.data_collector.episode_buffer import EpisodeBuffer
    import time

    stats, buffers = CollectStats(), []
    max_attempts = max_attempts or 10 * episodes
    t0 = time.perf_counter()
    while len(buffers) < episodes:
        if stats.attempts >= max_attempts:
            raise LfdError(f"only {len(buffers)} of {episodes} episodes succeeded in {stats.attempts} attempts; "
                           "the expert is too weak for this env (or use success_only=false)")
        ep_seed = seed + stats.attempts
        obs, actions, rewards, terms, truncs, infos, success = run_episode(env, act, ep_seed)
        stats.attempts += 1
        if success is not None:
            stats.successes.append(success)
        if success_only and success is not None and success < 1.0:
            continue
        buffers.append(EpisodeBuffer(id=len(buffers), seed=ep_seed, observations=obs, actions=actions,
                                     rewards=rewards, terminations=terms, truncations=truncs, infos=infos))
        stats.episodes += 1
        stats.steps += len(actions)
        stats.returns.append(float(np.sum(rewards)))
        if progress is not None:
            progress(stats)
    stats.seconds = time.perf_counter() - t0
    return buffers, stats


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
        raise LfdError(f"dataset id '{dataset_id}' is not of Minari's form <namespace>/<name>-v<N>, "
                       "e.g. fetch_reach/scripted-v0") from None


# --------------------------------------------------------------------------------------- loading
def local_datasets(root: Path) -> list[str]:
    import minari

    with _minari_env(root):
        return sorted(minari.list_local_datasets())


def open_dataset(dataset_id: str, root: Path):
    """The Minari dataset, or a one-line error: unknown id (listing those that exist), or damage."""
    import minari

    if not (root / dataset_id / "data").is_dir():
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


@dataclass
class Demos:
    """Demonstration transitions, flattened across the chosen episodes (policy inputs as the
    networks see them, actions in the env's units), with episode boundaries and sim states."""

    dataset_id: str
    episode_ids: list
    obs: np.ndarray  # (N, obs_dim): observation ++ desired goal for goal envs
    actions: np.ndarray  # (N, act_dim) or (N,) for discrete actions
    rewards: np.ndarray
    next_obs: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    episode_starts: np.ndarray  # index into the arrays where each episode begins
    next_achieved_goal: Optional[np.ndarray] = None  # goal envs: (N, goal_dim), for HER on demos
    raw_obs: Optional[dict] = None  # goal envs: the dict entries, each (N + episodes, ...) incl. final obs
    states: Optional[dict] = None  # simulator states per observation (N + episodes rows)

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def num_episodes(self) -> int:
        return len(self.episode_ids)

    def episode_slices(self) -> list[slice]:
        ends = list(self.episode_starts[1:]) + [len(self)]
        return [slice(int(s), int(e)) for s, e in zip(self.episode_starts, ends)]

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
    obs, nxt, acts, rews, terms, truncs, starts, raw, states, ach = [], [], [], [], [], [], [], [], [], []
    n = 0
    for ep in eps:
        flat = policy_input(ep.observations)
        obs.append(flat[:-1])
        nxt.append(flat[1:])
        acts.append(np.asarray(ep.actions))
        rews.append(np.asarray(ep.rewards, dtype=np.float32))
        terms.append(np.asarray(ep.terminations, dtype=np.float32))
        truncs.append(np.asarray(ep.truncations, dtype=np.float32))
        starts.append(n)
        n += len(ep.actions)
        if goal:
            raw.append(ep.observations)
            ach.append(np.asarray(ep.observations["achieved_goal"][1:], dtype=np.float32))
        if has_states(ep.infos):
            states.append(ep.infos)
    cat = lambda items: {k: np.concatenate([i[k] for i in items]) for k in items[0]} if items else None  # noqa: E731
    return Demos(dataset_id, ids, np.concatenate(obs).astype(np.float32), np.concatenate(acts),
                 np.concatenate(rews), np.concatenate(nxt).astype(np.float32), np.concatenate(terms),
                 np.concatenate(truncs), np.asarray(starts), np.concatenate(ach) if ach else None, cat(raw),
                 cat(states))


def dataset_info(dataset_id: str, root: Optional[str] = None) -> dict:
    root_path = minari_root(root)
    dataset = open_dataset(dataset_id, root_path)
    returns, lengths = [], []
    try:
        for ep in dataset.iterate_episodes():
            returns.append(float(np.sum(ep.rewards)))
            lengths.append(len(ep.actions))
    except Exception as exc:
        raise LfdError(f"dataset {dataset_id} is corrupt or unreadable ({exc.__class__.__name__})") from None
    meta_path = root_path / dataset_id / "data" / "metadata.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    lfd_meta = json.loads(meta.get("description") or "{}") if str(meta.get("description", "")).startswith("{") else {}

    return {"dataset_id": dataset_id, "path": str(root_path / dataset_id), "episodes": dataset.total_episodes,
            "steps": dataset.total_steps, "return_mean": float(np.mean(returns)), "return_std": float(np.std(returns)),
            "length_mean": float(np.mean(lengths)), "success_rate_of_kept": lfd_meta.get("kept_success_rate"),
            "expert_success_rate": lfd_meta.get("success_rate"), "env_id": dataset.spec.env_spec.id if dataset.spec.env_spec else None,
            "observation_space": str(dataset.observation_space), "action_space": str(dataset.action_space),
            "algorithm": meta.get("algorithm_name"), "has_sim_states": lfd_meta.get("sim_states")}
