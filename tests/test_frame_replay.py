"""Replay that shares frames between pixel stacks (ReplayStorage(frame_stack=k)) gives back, bit for bit,
the obs and next_obs that a replay of whole stacks (frame_stack=0, the reference) holds, in 1-step,
n-step, prioritised and HER batches, across the ring's wrap-around, autoresets and a checkpoint; and it
takes about one frame per transition."""

from __future__ import annotations

import io
from collections import deque

import numpy as np
import pytest
import torch

from lfd.data.priority import PrioritizedSampler
from lfd.data.samplers import HerSampler, UniformSampler
from lfd.data.storage import ReplayStorage
from lfd.errors import LfdError

CPU = torch.device("cpu")


class StackedEpisodes:
    """Vector-env-like stream of frame stacks as PixelObservation and same-step autoreset make them: a
    reset fills the stack with its first frame, a step shifts in a new one, and an ended episode's
    next_obs is its true final stack (the next row's obs is the new episode's reset stack)."""

    def __init__(self, num_envs: int, k: int, frame=(3, 4, 4), max_len: int = 6, seed: int = 0):
        self.rng, self.k, self.frame, self.max_len = np.random.default_rng(seed), k, frame, max_len
        self.stacks = [self._reset() for _ in range(num_envs)]
        self.left = self.rng.integers(1, max_len + 1, num_envs)

    def _frame(self):
        return self.rng.integers(0, 256, self.frame, dtype=np.uint8)

    def _reset(self):
        first = self._frame()
        return deque([first] * self.k, maxlen=self.k)

    def step(self):
        obs, next_obs, done = [], [], []
        for i, stack in enumerate(self.stacks):
            obs.append(np.concatenate(stack))
            stack.append(self._frame())
            next_obs.append(np.concatenate(stack))
            self.left[i] -= 1
            done.append(self.left[i] == 0)
            if done[-1]:
                self.stacks[i] = self._reset()
                self.left[i] = self.rng.integers(1, self.max_len + 1)
        n = len(self.stacks)
        row = {"obs": np.stack(obs), "next_obs": np.stack(next_obs), "action": self.rng.uniform(-1, 1, (n, 1)),
               "reward": self.rng.normal(size=n), "terminated": (np.array(done) & (self.rng.random(n) < 0.5)) * 1.0,
               "desired_goal": self.rng.normal(size=(n, 2)), "next_achieved_goal": self.rng.normal(size=(n, 2))}
        return row, np.array(done)


def filled_pair(capacity=24, num_envs=2, k=3, steps=100, max_len=6, goal=True, seed=0):
    """The shared-frame storage and the reference, given the same rows."""
    shape = (3 * k, 4, 4)
    make = lambda stack: ReplayStorage(capacity, num_envs, shape, 1, 2 if goal else 0, obs_dtype=np.uint8,  # noqa: E731
                                       frame_stack=stack)
    shared, reference = make(k), make(0)
    stream = StackedEpisodes(num_envs, k, max_len=max_len, seed=seed)
    for _ in range(steps):
        row, done = stream.step()
        if not goal:
            row = {key: v for key, v in row.items() if "goal" not in key}
        shared.add(row, done)
        reference.add(row, done)
    return shared, reference


def assert_same_stored(shared: ReplayStorage, reference: ReplayStorage):
    rows = np.repeat(np.arange(shared.oldest_row, shared.rows_written), shared.num_envs)
    envs = np.tile(np.arange(shared.num_envs), shared.rows_written - shared.oldest_row)
    np.testing.assert_array_equal(shared.obs_at(rows, envs), reference.obs_at(rows, envs))
    np.testing.assert_array_equal(shared.next_obs_at(rows, envs), reference.next_obs_at(rows, envs))


def assert_same_batch(a, b):
    for name in ("obs", "next_obs", "n_next_obs", "reward", "n_reward", "discount", "n_discount", "terminated"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert torch.equal(x, y), name


@pytest.mark.parametrize("k, max_len", [(3, 6), (1, 4), (4, 1)])
def test_every_stored_stack_is_rebuilt_bit_for_bit_across_wraps_and_resets(k, max_len):
    # capacity 24 over 2 envs is 12 rows: 100 steps wrap it 8 times; max_len=1 ends every episode at once
    shared, reference = filled_pair(k=k, max_len=max_len)
    assert shared.rows_written == 100 and shared.oldest_row == 88
    assert "obs" not in shared.fields and "next_obs" not in shared.fields
    assert_same_stored(shared, reference)
    if max_len == 1:  # every row is an episode's last: the final frames' ring grew to hold all of them
        assert len(shared.finals) == shared.rows * shared.num_envs


def test_uniform_n_step_per_and_her_batches_equal_the_reference():
    shared, reference = filled_pair()
    for make in (lambda s, r: UniformSampler(s, r, CPU, n_step=3, gamma=0.9, extra_n_step=5),
                 lambda s, r: UniformSampler(s, r, CPU),
                 lambda s, r: PrioritizedSampler(s, r, n_step=2, extra_n_step=4, device=CPU),
                 lambda s, r: HerSampler(s, r, lambda a, g, info: -np.linalg.norm(a - g, axis=-1), "future", 4, CPU)):
        a, b = make(shared, np.random.default_rng(1)), make(reference, np.random.default_rng(1))
        for _ in range(5):
            batch = a.sample(32)
            assert_same_batch(batch, b.sample(32))
            assert batch.obs.shape == (32, 9 * 4 * 4 + 2)  # the frames flattened, the goal beside them
    # without vectors beside them the frames stay (B, C, H, W), n-step views too
    shared, reference = filled_pair(goal=False, seed=3)
    a = UniformSampler(shared, np.random.default_rng(2), CPU, n_step=3, extra_n_step=2)
    b = UniformSampler(reference, np.random.default_rng(2), CPU, n_step=3, extra_n_step=2)
    batch = a.sample(16)
    assert_same_batch(batch, b.sample(16))
    assert batch.obs.shape == batch.next_obs.shape == batch.n_next_obs.shape == (16, 9, 4, 4)


def test_a_checkpoint_round_trip_keeps_the_compact_form_and_every_stack():
    shared, reference = filled_pair(max_len=2)  # short episodes: the finals' ring has grown
    state = shared.state_dict()
    assert "obs" not in state and state["frames"].dtype == torch.uint8
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    restored = ReplayStorage(24, 2, (9, 4, 4), 1, 2, obs_dtype=np.uint8, frame_stack=3)
    restored.load_state_dict(torch.load(buffer, weights_only=True))
    assert restored.rows_written == shared.rows_written and restored.nbytes == shared.nbytes
    assert_same_stored(restored, reference)
    # it goes on as the original does: a closed episode, then new rows that wrap over the old ones
    stream = StackedEpisodes(2, 3, seed=5)
    for store in (restored, reference):
        store.close_episodes()
    for _ in range(20):
        row, done = stream.step()
        restored.add(row, done)
        reference.add(row, done)
    assert_same_stored(restored, reference)

    old = reference.state_dict()  # whole stacks (an older lfd's checkpoint): one line, not a traceback
    with pytest.raises(LfdError, match="delete the checkpoint's replay.pt"):
        ReplayStorage(24, 2, (9, 4, 4), 1, 2, obs_dtype=np.uint8, frame_stack=3).load_state_dict(old)
    with pytest.raises(LfdError, match="stacks 3 frames"):
        ReplayStorage(24, 2, (9, 4, 4), 1, 2, obs_dtype=np.uint8).load_state_dict(state)


def test_stacks_replay_cannot_rebuild_are_refused_in_one_line():
    storage = ReplayStorage(8, 1, (6, 2, 2), 1, obs_dtype=np.uint8, frame_stack=2)
    a, b = np.zeros((3, 2, 2), np.uint8), np.ones((3, 2, 2), np.uint8)
    row = lambda o, n: {"obs": o[None], "next_obs": n[None], "action": np.zeros((1, 1)), "reward": np.zeros(1),  # noqa: E731
                        "terminated": np.zeros(1)}
    with pytest.raises(LfdError, match="first frame repeated"):
        storage.add(row(np.concatenate([a, b]), np.concatenate([b, b])), np.zeros(1, bool))
    with pytest.raises(LfdError, match="shifted by one frame"):
        storage.add(row(np.concatenate([a, a]), np.concatenate([b, b])), np.zeros(1, bool))
    storage.add(row(np.concatenate([a, a]), np.concatenate([a, b])), np.zeros(1, bool))
    with pytest.raises(LfdError, match="previous row's next_obs"):  # a step missing from the stream
        storage.add(row(np.concatenate([b, a]), np.concatenate([a, b])), np.zeros(1, bool))


def test_84x84_rgb_stacked_3_costs_about_one_frame_per_transition():
    frame = 3 * 84 * 84
    shared = ReplayStorage(100_000, 1, (9, 84, 84), 6, obs_dtype=np.uint8, frame_stack=3)
    whole = ReplayStorage(1000, 1, (9, 84, 84), 6, obs_dtype=np.uint8)  # scaled: 12.7 GB would be allocated
    per_shared, per_whole = shared.nbytes / 100_000, whole.nbytes / 1000
    assert frame < per_shared < 1.01 * frame  # one frame, a few index fields, k+16 spare frames
    assert per_whole > 6 * frame and per_whole / per_shared > 5.9
    single = [ReplayStorage(1000, 1, (3, 84, 84), 6, obs_dtype=np.uint8, frame_stack=k).nbytes for k in (0, 1)]
    assert single[0] / single[1] > 1.9  # one frame, no stacking: still half of obs + next_obs


def test_a_pixel_run_samples_exactly_what_its_loop_stored(lfd, monkeypatch):
    """The off-policy loop's own storage path (InvertedPendulum frames, 2 envs, 9-step episodes and falls,
    a 20-row ring written 100 times): each batch the run samples equals, bit for bit, the rows a replay of
    whole stacks got from the same add calls; so do n-step views over the final buffer and its checkpoint."""
    import lfd.data.samplers as samplers

    seen, checked = {}, []
    add, to_batch = ReplayStorage.add, samplers.to_batch

    def add_both(self, row, done):
        add(self, row, done)
        if self.frame_stack:
            if "ref" not in seen:
                seen.update(shared=self, ref=ReplayStorage(self.rows * self.num_envs, self.num_envs, self.obs_shape,
                                                           row["action"].shape[1], obs_dtype=np.uint8))
            add(seen["ref"], {k: row[k] for k in ("obs", "next_obs", "action", "reward", "terminated")}, done)

    def checked_batch(storage, rows, envs, goal, reward, device):
        batch = to_batch(storage, rows, envs, goal, reward, device)
        if storage is seen.get("shared"):
            ref = seen["ref"]
            checked.append(torch.equal(batch.obs, torch.from_numpy(ref.obs_at(rows, envs)).float()) and
                           torch.equal(batch.next_obs, torch.from_numpy(ref.next_obs_at(rows, envs)).float()))
        return batch

    monkeypatch.setattr(ReplayStorage, "add", add_both)
    monkeypatch.setattr(samplers, "to_batch", checked_batch)
    result = lfd("train", "algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "env.pixels.width=16",
                 "env.pixels.height=16", "env.num_envs=2", "env.max_episode_steps=9", "algo.replay.capacity=40",
                 "trainer.total_steps=200", "algo.learning_starts=60", "model.hidden=[32,32]", "algo.batch_size=16",
                 "trainer.eval_episodes=1", "seed=1")
    assert result.code == 0, result.err[-3000:]
    shared, ref = seen["shared"], seen["ref"]
    assert shared.rows_written == 100 and shared.rows == 20 and shared.frame_shape == (3, 16, 16)
    assert len(checked) >= 80 and all(checked)
    assert shared.finals_written >= 20  # episodes ended often (<= 9 steps each)
    assert_same_stored(shared, ref)
    for n in (2, 5):
        a = UniformSampler(shared, np.random.default_rng(n), CPU, n_step=n, gamma=0.9, extra_n_step=n + 1)
        b = UniformSampler(ref, np.random.default_rng(n), CPU, n_step=n, gamma=0.9, extra_n_step=n + 1)
        for _ in range(3):
            assert_same_batch(a.sample(64), b.sample(64))
    root = result.run_dir / "checkpoints"
    replay = torch.load(root / (root / "latest").read_text().strip() / "replay.pt", weights_only=True)
    assert "obs" not in replay and "next_obs" not in replay
    restored = ReplayStorage(40, 2, shared.obs_shape, 1, obs_dtype=np.uint8, frame_stack=3)
    restored.load_state_dict(replay)
    assert_same_stored(restored, ref)
