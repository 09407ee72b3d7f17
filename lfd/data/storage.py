"""Replay storage: a ring buffer of transitions from ``num_envs`` envs, and the typed Batch samplers make.

:class:`ReplayStorage` is laid out ``(rows, num_envs, ...)`` so that each env's episode occupies
consecutive rows: HER can then find "a later state of the same episode" by row arithmetic.
Samplers (``samplers.py``, ``priority.py``) turn storage into :class:`Batch` objects.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch

from lfd.errors import LfdError


@dataclass
class Batch:
    """A typed batch of transitions. Observations are raw policy inputs (obs ++ desired goal)."""

    obs: torch.Tensor
    action: torch.Tensor  # in the networks' [-1, 1] units
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor  # 1.0 where the episode really ended: no bootstrapping
    weight: Optional[torch.Tensor] = None  # importance weights (prioritised samplers)
    index: Optional[np.ndarray] = None  # where the samples came from, for priority updates
    demo: Optional[torch.Tensor] = None  # 1.0 for rows drawn from demonstrations (demo-mix samplers)
    discount: Optional[torch.Tensor] = None  # gamma^k for k-step targets (None: the algo's gamma)
    # An n-step view of the same rows beside the 1-step one (DQfD's J_n uses both).
    n_reward: Optional[torch.Tensor] = None
    n_next_obs: Optional[torch.Tensor] = None
    n_terminated: Optional[torch.Tensor] = None
    n_discount: Optional[torch.Tensor] = None
    # A residual policy's base action (lfd/algos/residual.py) at obs, next_obs and n_next_obs, in
    # [-1, 1] units, for the goal each row carries (relabelled or not); None without a residual.
    base_action: Optional[torch.Tensor] = None
    next_base_action: Optional[torch.Tensor] = None
    n_next_base_action: Optional[torch.Tensor] = None
    # The env's state vector at obs and next_obs (env.obs=pixels with algo.asymmetric: what the critics read;
    # next_state is the final state where an episode ended); None where replay keeps no state.
    state: Optional[torch.Tensor] = None
    next_state: Optional[torch.Tensor] = None
    # A reward term's value fixed when the transition was collected (reward=video: it depends on the
    # episode's progress); None where replay keeps none
    collected_reward: Optional[torch.Tensor] = None


class ReplayStorage:
    """Transitions from ``num_envs`` envs stepped together, with episode boundaries.

    Fields: ``obs`` and ``next_obs`` (the observation, without goal), ``action``, ``reward``,
    ``terminated``; goal envs add ``desired_goal`` and ``next_achieved_goal``. ``ep_start`` and
    ``ep_end`` hold each transition's episode bounds as unwrapped row counters (``ep_end`` is -1
    while the episode is still running).

    ``obs_dtype`` is what ``obs`` and ``next_obs`` are stored as: float32 for state vectors, uint8 for
    pixel frames (``env.obs=pixels``), which :func:`to_batch` turns into float32 only for the sampled
    rows. Read them with :meth:`obs_at` and :meth:`next_obs_at`, never from ``fields``.

    ``frame_stack`` = k >= 1 (uint8 frames stacked k on the channel axis, oldest first, as
    :class:`lfd.envs.pixels.PixelObservation` makes them; 0 keeps whole observations) stores each frame
    once: row t keeps only the newest frame of its obs (``frames``), and obs and next_obs stacks are
    rebuilt when sampled: obs at t = the frames of rows max(t-k+1, ep_start) .. t (rows before the
    episode's start repeat its first frame, as a reset fills the stack), next_obs = that stack shifted by
    one with the frame of row t+1 as its newest, except at an episode's last row, where next_obs is the
    true final frame (autoreset put the next episode's first frame in row t+1): those come from a side
    ring, ``finals``, that grows when it would overwrite a final still in use. The frame ring has k rows
    more than the transition ring: k-1 to keep the history of the oldest stored row (so every stored row
    can be sampled, priorities and HER need no change), 1 for the newest row's next frame. Every add
    checks that the stacks follow that rule (a reset stack is its first frame k times, next_obs is obs
    shifted by one, and a running episode's obs is the previous row's next_obs); a stack that does not
    is a one-line error (a step left out of replay while its episode goes on, which the loop does for
    unstable randomised envs, is one: pixels refuse randomisation for now).
    Memory: an 84x84 RGB frame is 21,168 bytes, so whole stacks of 3 (obs + next_obs) cost 127,008 bytes
    per transition, 12.7 GB per 100k (50.8 GB as float32), and shared frames 21,168 plus one final
    frame per episode: about 2.1 GB per 100k transitions with any frame_stack, at most twice that
    with 1-step episodes (:attr:`nbytes`, ``scripts/bench/pixel_replay_memory.py``).

    ``state_dim`` > 0 adds float32 ``state`` and ``next_state`` fields: the env's state vector beside
    pixel frames, for an asymmetric critic (``algo.asymmetric``); ``next_state`` is the state of
    ``next_obs``, the final one where an episode ended (not the autoreset's).

    ``proprio_dim`` > 0 adds float32 ``proprio`` and ``next_proprio`` (env.pixels.proprio=true: the vector
    beside the frames), which batches put between the frames and the goal.

    ``scalars`` names extra float32 per-transition fields (``collected_reward``: reward=video's value,
    fixed when the transition was collected).
    """

    def __init__(self, capacity: int, num_envs: int, obs_shape: tuple, act_dim: int, goal_dim: int = 0,
                 obs_dtype=np.float32, state_dim: int = 0, proprio_dim: int = 0, scalars: tuple = (),
                 frame_stack: int = 0):
        if capacity < num_envs:
            raise LfdError(f"algo.replay.capacity ({capacity}) must be at least env.num_envs ({num_envs})")
        self.rows = capacity // num_envs
        self.num_envs = num_envs
        self.goal_dim = goal_dim
        shape = (self.rows, num_envs)
        self.obs_dtype = np.dtype(obs_dtype)
        self.obs_shape = tuple(obs_shape)
        self.frame_stack = int(frame_stack)
        k = self.frame_stack
        if k and (self.obs_dtype != np.uint8 or len(self.obs_shape) != 3 or self.obs_shape[0] % k):
            raise LfdError(f"replay shares frames of uint8 (C * frame_stack, H, W) observations; {self.obs_shape} "
                           f"{self.obs_dtype} with frame_stack={k} is not one")
        # np.zeros maps pages lazily: a large capacity costs memory only as it fills, where the OS lets a
        # process reserve it (frames at a large capacity can exceed what it lets reserve: one line then)
        try:
            if k:
                self.frame_shape = (self.obs_shape[0] // k,) + self.obs_shape[1:]
                # k rows more than the transitions: the oldest row's k-1 history frames, the newest row's next frame
                self.frames = np.zeros((self.rows + k, num_envs) + self.frame_shape, np.uint8)
                # episodes' final frames; a transition's index into them (a counter, -1: none)
                size = min(self.rows * num_envs, max(16, 2 * num_envs))
                self.finals = np.zeros((size,) + self.frame_shape, np.uint8)
                self.final_row = np.full(size, -1, np.int64)  # the (unwrapped) row each final belongs to
                self.final_index = np.full(shape, -1, np.int64)
                self.finals_written = 0
                obs_fields = {}
            else:
                obs_fields = {key: np.zeros(shape + self.obs_shape, self.obs_dtype) for key in ("obs", "next_obs")}
        except MemoryError:
            per_row = int(np.prod(obs_shape)) * self.obs_dtype.itemsize * (1 / k if k else 2)
            need = self.rows * num_envs * per_row / 2**30
            raise LfdError(f"replay: the observations at algo.replay.capacity={capacity} need {need:.1f} GiB, more "
                           "than this machine lets the process reserve: lower algo.replay.capacity (or, for pixels, "
                           "env.pixels.width/height)") from None
        self.fields: dict[str, np.ndarray] = {
            **obs_fields,
            "action": np.zeros(shape + (act_dim,), np.float32),
            "reward": np.zeros(shape, np.float32),
            "terminated": np.zeros(shape, np.float32),
        }
        if goal_dim:
            self.fields["desired_goal"] = np.zeros(shape + (goal_dim,), np.float32)
            self.fields["next_achieved_goal"] = np.zeros(shape + (goal_dim,), np.float32)
        if state_dim:
            self.fields["state"] = np.zeros(shape + (state_dim,), np.float32)
            self.fields["next_state"] = np.zeros(shape + (state_dim,), np.float32)
        if proprio_dim:
            self.fields["proprio"] = np.zeros(shape + (proprio_dim,), np.float32)
            self.fields["next_proprio"] = np.zeros(shape + (proprio_dim,), np.float32)
        for name in scalars:
            self.fields[name] = np.zeros(shape, np.float32)
        self.ep_start = np.zeros(shape, np.int64)
        self.ep_end = np.full(shape, -1, np.int64)
        self.current_start = np.zeros(num_envs, np.int64)
        self.rows_written = 0  # unwrapped: the next row to write is rows_written % rows

    def __len__(self) -> int:
        return min(self.rows_written, self.rows) * self.num_envs

    @property
    def oldest_row(self) -> int:
        return max(0, self.rows_written - self.rows)

    @property
    def nbytes(self) -> int:
        """Bytes the storage's arrays take (allocated; the OS maps np.zeros' pages as they are written)."""
        arrays = [*self.fields.values(), self.ep_start, self.ep_end]
        if self.frame_stack:
            arrays += [self.frames, self.finals, self.final_row, self.final_index]
        return int(sum(a.nbytes for a in arrays))

    def add(self, obs: dict, done: np.ndarray) -> None:
        """Write one row (a transition per env). ``done`` marks episodes that ended (either way)."""
        row = self.rows_written % self.rows
        if self.frame_stack:
            obs = dict(obs)
            self._add_frames(np.asarray(obs.pop("obs")), np.asarray(obs.pop("next_obs")))
            self.final_index[row] = -1
        for key, value in obs.items():
            self.fields[key][row] = value
        self.ep_start[row] = self.current_start
        self.ep_end[row] = -1
        self.rows_written += 1
        for env in np.flatnonzero(done):
            self._end_episode(env)

    def _add_frames(self, obs: np.ndarray, next_obs: np.ndarray) -> None:
        """The newest frames of obs and next_obs of the row being written, after checking that the stacks
        are what sampling rebuilds from them (by induction over the episode, see the class docstring).
        The check is kept on every write: with the write it costs about 0.1 ms per 84x84 RGB transition on
        this project's CPU, about 1% of rendering the frame, and a wrong stack would silently corrupt replay."""
        k, c, t = self.frame_stack, self.frame_shape[0], self.rows_written
        new = self.current_start == t
        running = np.flatnonzero(~new)
        expected = self.next_obs_at(np.full(len(running), t - 1), running) if len(running) else None
        for env in range(self.num_envs):
            o, n = obs[env], next_obs[env]
            if new[env] and not (o.reshape(k, -1) == o[-c:].reshape(1, -1)).all():
                why = "a new episode's stack is not its first frame repeated"
            elif not new[env] and not np.array_equal(o, expected[np.searchsorted(running, env)]):
                why = "its obs is not the previous row's next_obs"
            elif not np.array_equal(n[:-c], o[c:]):
                why = "its next_obs is not its obs shifted by one frame"
            else:
                continue
            raise LfdError(f"replay: env {env}'s frame stacks at row {t} are not what replay rebuilds from single "
                           f"frames ({why}); it stores frames stacked as lfd.envs.pixels.PixelObservation stacks them")
        self.frames[t % len(self.frames)] = obs[:, -c:]
        self.frames[(t + 1) % len(self.frames)] = next_obs[:, -c:]  # the next row's obs, or a final frame

    def _end_episode(self, env: int) -> None:
        start = max(int(self.current_start[env]), self.oldest_row)
        if self.frame_stack and start < self.rows_written:
            self._store_final(env)
        self.ep_end[np.arange(start, self.rows_written) % self.rows, env] = self.rows_written
        self.current_start[env] = self.rows_written

    def _store_final(self, env: int) -> None:
        """The newest row's next frame, kept as its episode's final one (the next row holds a reset frame)."""
        c, size, last = self.finals_written, len(self.finals), self.rows_written - 1
        if c >= size and self.final_row[c % size] >= self.oldest_row:  # it would overwrite a final still in use
            self._grow_finals(max(size + 1, min(2 * size, self.rows * self.num_envs)))
            size = len(self.finals)
        self.finals[c % size] = self.frames[self.rows_written % len(self.frames), env]
        self.final_row[c % size] = last
        self.final_index[last % self.rows, env] = c
        self.finals_written += 1

    def _grow_finals(self, size: int) -> None:
        old, c = len(self.finals), self.finals_written
        kept = np.arange(max(0, c - old), c)
        finals, final_row = np.zeros((size,) + self.frame_shape, np.uint8), np.full(size, -1, np.int64)
        finals[kept % size], final_row[kept % size] = self.finals[kept % old], self.final_row[kept % old]
        self.finals, self.final_row = finals, final_row

    # -- the stored observations of (unwrapped row, env) pairs
    def obs_at(self, rows: np.ndarray, envs: np.ndarray) -> np.ndarray:
        if not self.frame_stack:
            return self.fields["obs"][rows % self.rows, envs]
        return self._stack(rows, envs).reshape((len(rows),) + self.obs_shape)

    def next_obs_at(self, rows: np.ndarray, envs: np.ndarray) -> np.ndarray:
        if not self.frame_stack:
            return self.fields["next_obs"][rows % self.rows, envs]
        pos = rows % self.rows
        stack = self._stack(rows + 1, envs, self.ep_start[pos, envs])
        ended = self.ep_end[pos, envs] == rows + 1  # an episode's last row: the final frame, not the next row's
        if ended.any():
            stack[ended, -1] = self.finals[self.final_index[pos[ended], envs[ended]] % len(self.finals)]
        return stack.reshape((len(rows),) + self.obs_shape)

    def _stack(self, newest: np.ndarray, envs: np.ndarray, start: Optional[np.ndarray] = None) -> np.ndarray:
        """(B, k, C, H, W): the frames of rows newest-k+1 .. newest, those before ``start`` (the episode's
        first row, default the newest row's own) replaced by the first frame, as a reset fills a stack."""
        if start is None:
            start = self.ep_start[newest % self.rows, envs]
        index = np.maximum(newest[:, None] + np.arange(1 - self.frame_stack, 1)[None, :], start[:, None])
        return self.frames[index % len(self.frames), envs[:, None]]

    def prefill(self, rows: dict) -> int:
        """Write transitions that came before the run (demos seeding D_env), flat (N, ...) per field, as
        closed blocks: env column e gets the e-th of ``num_envs`` equal contiguous parts (a remainder
        of fewer than ``num_envs`` rows is dropped). Returns the rows written, N rounded down.
        Only for an empty storage; the block's bounds are one episode per column (1-step uniform
        sampling, MBPO's, reads no episode bounds)."""
        if self.rows_written:
            raise LfdError("prefill writes into an empty replay buffer only")
        if self.frame_stack:
            raise LfdError("prefill writes whole observations; this replay buffer shares frames between stacks")
        per_env = len(rows["obs"]) // self.num_envs
        if per_env > self.rows:
            raise LfdError(f"{per_env * self.num_envs} demo transitions do not fit algo.replay.capacity "
                           f"({self.rows * self.num_envs}): raise it or use fewer demos.episodes")
        for key, value in rows.items():
            block = np.asarray(value)[:per_env * self.num_envs]
            self.fields[key][:per_env] = block.reshape(self.num_envs, per_env, *block.shape[1:]).swapaxes(0, 1)
        self.ep_start[:per_env] = 0
        self.ep_end[:per_env] = per_env
        self.rows_written = per_env
        self.current_start[:] = per_env
        return per_env * self.num_envs

    def close_episodes(self) -> None:
        """End every running episode at the newest row (used on resume: env state is not saved)."""
        for env in range(self.num_envs):
            if self.current_start[env] < self.rows_written:
                self._end_episode(env)

    def sample_rows(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Uniform (unwrapped row, env) pairs over what is stored."""
        if self.rows_written == 0:
            raise LfdError("cannot sample from an empty replay buffer")
        rows = rng.integers(self.oldest_row, self.rows_written, size=n)
        envs = rng.integers(0, self.num_envs, size=n)
        return rows, envs

    def episode_end(self, rows: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """Exclusive episode end per sample; a running episode ends, for now, at the newest row."""
        end = self.ep_end[rows % self.rows, envs]
        return np.where(end < 0, self.rows_written, end)

    # -- checkpoints: only the filled part, as tensors (loadable with weights_only=True)
    def state_dict(self) -> dict:
        filled = min(self.rows_written, self.rows)
        state = {k: torch.from_numpy(v[:filled].copy()) for k, v in self.fields.items()}
        state.update(ep_start=torch.from_numpy(self.ep_start[:filled].copy()),
                     ep_end=torch.from_numpy(self.ep_end[:filled].copy()),
                     current_start=torch.from_numpy(self.current_start.copy()),
                     rows_written=torch.tensor(self.rows_written), rows=torch.tensor(self.rows))
        if self.frame_stack:  # the compact form as it is: ring positions, with the newest row's next frame
            finals = min(self.finals_written, len(self.finals))
            state.update(frame_stack=torch.tensor(self.frame_stack),
                         frames=torch.from_numpy(self.frames[:min(self.rows_written + 1, len(self.frames))].copy()),
                         finals=torch.from_numpy(self.finals[:finals].copy()),
                         final_row=torch.from_numpy(self.final_row[:finals].copy()),
                         final_index=torch.from_numpy(self.final_index[:filled].copy()),
                         finals_size=torch.tensor(len(self.finals)), finals_written=torch.tensor(self.finals_written))
        return state

    def load_state_dict(self, state: dict) -> None:
        saved_k = int(state["frame_stack"]) if "frame_stack" in state else 0
        if saved_k != self.frame_stack:
            if not saved_k:
                raise LfdError("the checkpoint's replay buffer keeps whole frame stacks (saved by an lfd from before "
                               "replay shared frames between them), which this lfd does not read: delete the "
                               "checkpoint's replay.pt to resume with an empty replay buffer")
            raise LfdError(f"the checkpoint's replay buffer stacks {saved_k} frames, this run "
                           f"{self.frame_stack or 'keeps whole observations'} (env.obs or env.pixels.frame_stack changed)")
        saved_shape = tuple(state["frames"].shape[2:]) if saved_k else tuple(state["obs"].shape[2:])
        own_shape = self.frame_shape if saved_k else self.obs_shape
        if int(state["rows"]) != self.rows or saved_shape != own_shape or \
                (state["frames"] if saved_k else state["obs"]).shape[1] != self.num_envs:
            raise LfdError("the checkpoint's replay buffer has another shape than this run's "
                           "(capacity, num_envs or observation size changed)")
        saved_dtype = np.dtype(str((state["frames"] if saved_k else state["obs"]).dtype).removeprefix("torch."))
        if saved_dtype != self.obs_dtype:
            raise LfdError(f"the checkpoint's replay buffer stores observations as {saved_dtype}, this run as "
                           f"{self.obs_dtype} (env.obs changed)")
        missing = [key for key in self.fields if key not in state]
        if missing:
            raise LfdError(f"the checkpoint's replay buffer has no {', '.join(missing)} (this run stores them: "
                           "algo.asymmetric, env.pixels.proprio or the env changed)")
        filled = state["ep_start"].shape[0]
        for key, value in self.fields.items():
            value[:filled] = state[key].numpy()
        self.ep_start[:filled] = state["ep_start"].numpy()
        self.ep_end[:filled] = state["ep_end"].numpy()
        self.current_start[:] = state["current_start"].numpy()
        self.rows_written = int(state["rows_written"])
        if saved_k:
            self.frames[:state["frames"].shape[0]] = state["frames"].numpy()
            size = int(state["finals_size"])
            self.finals = np.zeros((size,) + self.frame_shape, np.uint8)
            self.final_row = np.full(size, -1, np.int64)
            finals = state["finals"].shape[0]
            self.finals[:finals], self.final_row[:finals] = state["finals"].numpy(), state["final_row"].numpy()
            self.final_index[:filled] = state["final_index"].numpy()
            self.finals_written = int(state["finals_written"])


def to_batch(storage: ReplayStorage, rows: np.ndarray, envs: np.ndarray, goal: Optional[np.ndarray],
             reward: Optional[np.ndarray], device: torch.device) -> Batch:
    """Policy inputs of the rows: obs ++ goal; pixel frames flattened first where vectors (proprio, the goal)
    follow them, or kept (B, C, H, W) where none do (``lfd.envs.make.EnvSpec.image_size``)."""
    f, pos = storage.fields, rows % storage.rows
    if storage.frame_stack:  # pixels with shared frames: the stacks rebuilt
        obs, next_obs = storage.obs_at(rows, envs), storage.next_obs_at(rows, envs)
    else:
        obs, next_obs = f["obs"][pos, envs], f["next_obs"][pos, envs]
    if reward is None:
        reward = f["reward"][pos, envs]

    def t(x):
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(device)

    vectors = [[f["proprio"][pos, envs]], [f["next_proprio"][pos, envs]]] if "proprio" in f else [[], []]
    if goal is not None:
        vectors[0].append(goal)
        vectors[1].append(goal)
    if storage.obs_dtype == np.uint8:  # pixels: uint8 rows go to the device, float32 only there
        obs_t, next_obs_t = (torch.from_numpy(np.ascontiguousarray(x)).to(device).float() for x in (obs, next_obs))
        if vectors[0]:  # the vectors beside the frames, joined on the device
            obs_t, next_obs_t = (torch.cat([x.flatten(1), t(np.concatenate(v, axis=1))], dim=1)
                                 for x, v in zip((obs_t, next_obs_t), vectors))
    else:
        if vectors[0]:
            obs, next_obs = (np.concatenate([x.reshape(len(pos), -1), *v], axis=1)
                             for x, v in zip((obs, next_obs), vectors))
        obs_t, next_obs_t = t(obs), t(next_obs)
    # algo.asymmetric's critic input, and reward=video's value fixed at collection
    states = {k: t(f[k][pos, envs]) for k in ("state", "next_state", "collected_reward") if k in f}
    return Batch(obs=obs_t, action=t(f["action"][pos, envs]), reward=t(reward), next_obs=next_obs_t,
                 terminated=t(f["terminated"][pos, envs]), index=np.stack([rows, envs]), **states)


def concat_batches(parts: list[Batch]) -> Batch:
    """One batch from several, row-wise; tensor fields that every part has are kept."""
    joined = {f.name: torch.cat([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(Batch)
              if all(isinstance(getattr(p, f.name), torch.Tensor) for p in parts)}
    return Batch(**joined)
