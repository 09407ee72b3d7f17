"""Replay storage, the uniform sampler and HER relabelling."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from lfd.data.samplers import HerSampler, UniformSampler
from lfd.data.storage import ReplayStorage
from lfd.envs.make import register_robotics
from lfd.errors import LfdError


def fill(storage: ReplayStorage, episode_lengths: list[int], env_index_offset: float = 0.0):
    """Write episodes whose achieved goal at step t of episode e is (e, t, env): easy to trace."""
    n = storage.num_envs
    episode = np.zeros(n, int)
    t = np.zeros(n, int)
    rows = 0
    while rows < sum(episode_lengths):
        ach = np.stack([episode, t + 1, np.arange(n) + env_index_offset], axis=1).astype(np.float32)
        done = np.array([t[i] + 1 == episode_lengths[episode[i] % len(episode_lengths)] for i in range(n)])
        storage.add({"obs": np.zeros((n, 2)), "next_obs": np.zeros((n, 2)), "action": np.zeros((n, 1)),
                     "reward": np.zeros(n), "terminated": np.zeros(n),
                     "desired_goal": np.full((n, 3), -1.0), "next_achieved_goal": ach}, done)
        t = np.where(done, 0, t + 1)
        episode = np.where(done, episode + 1, episode)
        rows += 1


def goal_reward(achieved, goal, info):
    return -(np.linalg.norm(achieved - goal, axis=-1) > 1e-6).astype(np.float32)


@pytest.mark.parametrize("strategy", ["future", "final", "episode"])
def test_her_goals_come_from_the_same_episode(strategy):
    storage = ReplayStorage(1000, 2, (2,), 1, goal_dim=3)
    fill(storage, [5, 7, 3])
    sampler = HerSampler(storage, np.random.default_rng(0), goal_reward, strategy=strategy, k=4)
    rows, envs = storage.sample_rows(np.random.default_rng(1), 4000)
    goals, relabelled = sampler.relabelled_goals(rows, envs)
    assert abs(relabelled.mean() - 0.8) < 0.03  # k / (k + 1)
    assert np.all(goals[~relabelled] == -1.0)
    ach = storage.fields["next_achieved_goal"][rows % storage.rows, envs]
    g, a, e = goals[relabelled], ach[relabelled], envs[relabelled]
    assert np.all(g[:, 0] == a[:, 0]) and np.all(g[:, 2] == e)  # same episode, same env
    lengths = {0: 5, 1: 7, 2: 3}
    final_t = np.array([lengths[int(x) % 3] for x in g[:, 0]])
    if strategy == "future":
        assert np.all(g[:, 1] >= a[:, 1])  # at or after the sampled step
    if strategy == "final":
        assert np.all(g[:, 1] == final_t)
    if strategy == "episode":
        assert np.all(g[:, 1] <= final_t) and np.any(g[:, 1] < a[:, 1])


def test_her_rewards_agree_with_fetch_compute_reward():
    register_robotics()
    env = gym.make("FetchReach-v4")
    compute = env.unwrapped.compute_reward
    storage = ReplayStorage(500, 1, (10,), 4, goal_dim=3)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(150):
        action = rng.uniform(-1, 1, 4)
        nxt, reward, term, trunc, _ = env.step(action)
        storage.add({"obs": obs["observation"][None], "next_obs": nxt["observation"][None],
                     "action": action[None], "reward": np.array([reward]), "terminated": np.array([term]),
                     "desired_goal": obs["desired_goal"][None],
                     "next_achieved_goal": nxt["achieved_goal"][None]}, np.array([term or trunc]))
        obs = env.reset()[0] if term or trunc else nxt
    sampler = HerSampler(storage, np.random.default_rng(3), compute, "future", 4)
    batch = sampler.sample(512)
    goal = batch.obs[:, 10:].numpy()
    rows = batch.index[0] % storage.rows
    achieved = storage.fields["next_achieved_goal"][rows, 0]
    expected = np.array([compute(a, g, {}) for a, g in zip(achieved, goal)], dtype=np.float32)
    np.testing.assert_array_equal(batch.reward.numpy(), expected)
    assert (expected == 0).mean() > 0.1  # relabelling makes successes that random actions never reach
    np.testing.assert_array_equal(batch.next_obs[:, 10:].numpy(), goal)  # the goal is the same on both sides


def test_uniform_sampler_sees_only_what_is_stored_and_the_ring_wraps():
    storage = ReplayStorage(10, 2, (1,), 1)
    for i in range(13):
        storage.add({"obs": np.full((2, 1), i), "next_obs": np.full((2, 1), i + 1), "action": np.zeros((2, 1)),
                     "reward": np.full(2, i), "terminated": np.zeros(2)}, np.zeros(2, bool))
    assert len(storage) == 10 and storage.oldest_row == 8
    batch = UniformSampler(storage, np.random.default_rng(0)).sample(2000)
    assert set(np.unique(batch.reward.numpy())) == {8.0, 9.0, 10.0, 11.0, 12.0}
    np.testing.assert_array_equal(batch.next_obs.numpy()[:, 0], batch.obs.numpy()[:, 0] + 1)


def test_episode_bounds_survive_wrapping():
    storage = ReplayStorage(8, 1, (2,), 1, goal_dim=3)
    fill(storage, [5])  # 5 rows, then 5 more: the second episode wraps around the ring
    fill(storage, [5])
    rows = np.arange(storage.oldest_row, storage.rows_written)  # rows 2..9 remain
    end = storage.episode_end(rows, np.zeros_like(rows))
    np.testing.assert_array_equal(end, np.where(rows < 5, 5, 10))


def test_her_needs_goals():
    with pytest.raises(LfdError, match="goal-conditioned"):
        HerSampler(ReplayStorage(10, 1, (3,), 1), np.random.default_rng(0), goal_reward)


def test_replay_state_round_trip():
    storage = ReplayStorage(100, 2, (2,), 1, goal_dim=3)
    fill(storage, [4, 6])
    copy = ReplayStorage(100, 2, (2,), 1, goal_dim=3)
    copy.load_state_dict(storage.state_dict())
    assert copy.rows_written == storage.rows_written
    for key, value in storage.fields.items():
        np.testing.assert_array_equal(copy.fields[key], value)
    np.testing.assert_array_equal(copy.ep_end, storage.ep_end)
    with pytest.raises(LfdError, match="another shape"):
        ReplayStorage(50, 2, (2,), 1, goal_dim=3).load_state_dict(storage.state_dict())
