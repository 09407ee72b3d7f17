"""Experts, Minari datasets (collect, load, info, validate), simulator-state restore, bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from lfd.data.collect import collect
from lfd.data.demos import load_demos
from lfd.data.minari_io import write_dataset
from lfd.envs.episode import run_episode
from lfd.envs.sim_state import restore_sim_state
from lfd.envs.experts import ScriptedExpert
from lfd.envs.make import register_robotics
from lfd.errors import LfdError
from conftest import read_jsonl


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def rollout(env, act, seed):
    """One recorded episode as arrays: observations, actions, rewards, terminations, truncations,
    simulator states, success."""
    ep = run_episode(env, act, seed, record_states=True)
    return (ep.observation_arrays(), np.stack(ep.actions), ep.rewards, ep.terminations, ep.truncations,
            ep.state_arrays(), ep.success)


def success_rate(env_id: str, episodes: int) -> float:
    register_robotics()
    env, expert = gym.make(env_id), ScriptedExpert(env_id)
    return float(np.mean([rollout(env, expert.act, seed)[-1] for seed in range(episodes)]))


@pytest.mark.parametrize("env_id", ["FetchReach-v4", "FetchPush-v4", "FetchPickAndPlace-v4", "FetchPushDense-v4"])
def test_scripted_experts_solve_their_tasks(env_id):
    assert success_rate(env_id, 20) >= 0.9


def test_collect_then_load_gives_identical_arrays(lfd, minari_root):
    import minari

    result = lfd("demos", "collect", "env=fetch_reach", "episodes=3", "seed=5")
    assert result.code == 0, result.err
    assert "fetch_reach/scripted-v0" in minari.list_local_datasets()
    dataset = minari.load_dataset("fetch_reach/scripted-v0")
    assert dataset.total_episodes == 3 and dataset.total_steps == 150
    register_robotics()
    env = gym.make("FetchReach-v4")
    expert = ScriptedExpert("FetchReach-v4")
    for i, episode in enumerate(dataset.iterate_episodes()):
        obs, actions, rewards, *_ = rollout(env, expert.act, seed=5 + i)
        np.testing.assert_array_equal(episode.actions, actions)
        np.testing.assert_array_equal(episode.rewards, rewards)
        for key in obs:
            np.testing.assert_array_equal(episode.observations[key], obs[key])
        assert set(episode.infos) >= {"qpos", "qvel", "mocap_pos", "mocap_quat", "goal", "time"}
        assert len(episode.infos["qpos"]) == len(episode.actions) + 1  # one state per observation
    demos = load_demos("fetch_reach/scripted-v0", env)
    assert demos.obs.shape == (150, 13) and demos.num_episodes == 3
    np.testing.assert_allclose(demos.obs[:50, 10:], episode_goal(dataset, 0), rtol=1e-6)  # float32 inputs
    subset = load_demos("fetch_reach/scripted-v0", env, episodes=2, seed=1)
    assert subset.episode_ids == load_demos("fetch_reach/scripted-v0", env, episodes=2, seed=1).episode_ids
    assert len(subset) == 100


def episode_goal(dataset, index):
    episode = next(dataset.iterate_episodes(episode_indices=[index]))
    return episode.observations["desired_goal"][:-1]


@pytest.mark.parametrize("env_id", ["FetchPush-v4", "FetchPickAndPlace-v4"])
def test_restoring_a_recorded_state_reproduces_the_next_observation(env_id):
    register_robotics()
    env = gym.make(env_id)
    obs, actions, _, _, _, states, _ = rollout(env, ScriptedExpert(env_id).act, seed=3)
    env.reset(seed=99)  # somewhere else entirely
    for t in np.random.default_rng(0).permutation(len(actions))[:15]:  # in any order
        restore_sim_state(env, {k: v[t] for k, v in states.items()}, elapsed_steps=int(t))
        nxt, *_ , truncated, _ = env.step(actions[t])
        for key in nxt:
            np.testing.assert_allclose(nxt[key], obs[key][t + 1], atol=1e-9)
        assert truncated == (t + 1 == len(actions))  # the TimeLimit counter was restored too


@pytest.mark.parametrize("env_id", ["CartPole-v1", "MountainCar-v0", "Acrobot-v1", "Pendulum-v1"])
def test_classic_control_states_restore_exactly(env_id):
    env = gym.make(env_id)
    obs, actions, _, _, _, states, _ = rollout(env, ScriptedExpert(env_id).act, seed=3)
    assert set(states) == {"classic_state"}
    env.reset(seed=99)
    for t in np.random.default_rng(0).permutation(len(actions))[:15]:
        restored = restore_sim_state(env, {k: v[t] for k, v in states.items()}, elapsed_steps=int(t))
        np.testing.assert_allclose(restored, obs[t], atol=1e-6)  # the observation of the restored state
        nxt, *_ = env.step(actions[t])
        np.testing.assert_allclose(nxt, obs[t + 1], atol=1e-6)


def test_on_policy_demo_resets_work_on_classic_control(lfd, minari_root):
    assert lfd("demos", "collect", "env=mountain_car", "episodes=2").code == 0
    result = lfd("train", "algo=gail", "env=mountain_car", "preset=smoke", "demos=mountain_car/scripted-v0",
                 "algo.demo_reset_prob=1.0", "trainer.total_steps=1024")
    assert result.code == 0, result.err
    train = [e for e in read_jsonl(result.run_dir / "metrics.jsonl") if "sps" in e]
    # Started mid-demonstration, with the TimeLimit counter at the demo's step: episodes end early.
    assert train[-1]["train/demo_resets"] >= 5


def test_validate_replays_states(lfd, minari_root):
    assert lfd("demos", "collect", "env=fetch_push", "episodes=2").code == 0
    result = lfd("demos", "validate", "fetch_push/scripted-v0", "env=fetch_push")
    assert result.code == 0 and "max_replay_error" in result.out
    result = lfd("demos", "validate", "fetch_push/scripted-v0", "env=fetch_reach")
    assert result.code == 2 and "observation space" in result.err and "FetchReach-v4" in result.err


def test_info_reports_the_dataset(lfd, minari_root):
    assert lfd("demos", "collect", "env=fetch_reach", "episodes=2", "dataset=mine/reach-v3").code == 0
    result = lfd("demos", "info", "mine/reach-v3")
    assert result.code == 0 and "FetchReach-v4" in result.out and "100" in result.out


def test_bad_demos_input(lfd, minari_root):
    assert lfd("demos", "collect", "env=fetch_reach", "episodes=2").code == 0
    cases = [
        (["demos", "info", "nope/none-v0"], "local datasets: fetch_reach/scripted-v0"),
        (["demos", "collect", "env=hopper"], "no scripted expert for Hopper-v5"),
        (["demos", "collect", "env=fetch_reach", "episodes=2"], "already exists"),
        (["demos", "collect", "env=fetch_reach", "dataset=bad id"], "not of Minari's form"),
        (["demos", "collect", "env=fetch_reach", "dataset=t/p1-v0"], "not of Minari's form <namespace>/<name>-v<N> (a "
                                                                      "namespace of two or more"),
        (["demos", "collect", "expert=checkpoint"], "expert.path"),
        # numbers out of range: one line before any env is made (episodes=0 was an IndexError, seed=-1 gymnasium's)
        (["demos", "collect", "env=fetch_reach", "episodes=0", "dataset=ab/cd-v0"], "episodes must be >= 1, got 0"),
        (["demos", "collect", "env=fetch_reach", "seed=-1", "dataset=ab/cd-v0"], "seed must be >= 0, got -1"),
        (["demos", "collect", "env=fetch_reach", "max_attempts=0", "dataset=ab/cd-v0"], "max_attempts must be >= 1"),
        (["demos", "collect", "env=fetch_reach", "expert.noise=-0.1", "dataset=ab/cd-v0"], "expert.noise must be >= 0"),
        (["demos", "collect", "env=fetch_reach", "episods=2"],  # not Hydra's advice to add it with '+'
         "unknown config key episods: CollectConfig does not declare it; did you mean episodes?"),
        (["train", "algo=bc", "env=fetch_reach", "demos=fetch_reach/scripted-v0", "demos.episodes=9"],
         "has 2 episodes"),
        (["train", "algo=bc", "env=fetch_push", "demos=fetch_reach/scripted-v0"], "observation space"),
        (["train", "algo=bc", "env=fetch_reach", "demos.collect=false"], "give demos=<dataset id>"),
    ]
    for args, message in cases:
        result = lfd(*args)
        assert result.code == 2, (args, result.err)
        assert message in result.err and "Traceback" not in result.err, (args, result.err)


def test_a_corrupt_dataset_is_one_clear_error(lfd, minari_root):
    assert lfd("demos", "collect", "env=fetch_reach", "episodes=2").code == 0
    data = minari_root / "fetch_reach" / "scripted-v0" / "data" / "main_data.hdf5"
    data.write_bytes(data.read_bytes()[:2000])
    result = lfd("train", "algo=bc", "env=fetch_reach", "demos=fetch_reach/scripted-v0")
    assert result.code == 2 and "corrupt or unreadable" in result.err


def test_an_interrupted_collection_leaves_nothing_under_the_id(minari_root, monkeypatch):
    import minari

    register_robotics()
    env = gym.make("FetchReach-v4")
    buffers, _ = collect(env, ScriptedExpert("FetchReach-v4").act, 2, 0, True)

    def crash(dataset_id, buffer, **kwargs):  # dies after Minari has started writing
        real(dataset_id, buffer[:1], **kwargs)
        raise KeyboardInterrupt

    real = minari.create_dataset_from_buffers
    monkeypatch.setattr(minari, "create_dataset_from_buffers", crash)
    with pytest.raises(KeyboardInterrupt):
        write_dataset("fetch_reach/scripted-v0", buffers, env, minari_root, "scripted", "test")
    assert not (minari_root / "fetch_reach" / "scripted-v0").exists()
    assert not any(p.name.startswith(".lfd-partial") for p in minari_root.iterdir())
    monkeypatch.setattr(minari, "create_dataset_from_buffers", real)
    write_dataset("fetch_reach/scripted-v0", buffers, env, minari_root, "scripted", "test")  # the id is free
    assert minari.load_dataset("fetch_reach/scripted-v0").total_episodes == 2


def test_success_only_drops_failures(minari_root):
    register_robotics()
    env = gym.make("FetchPush-v4")
    rng = np.random.default_rng(0)
    random_act = lambda obs: rng.uniform(-1, 1, 4)  # noqa: E731  (fails almost always)
    with pytest.raises(LfdError, match="only 0 of 2 episodes succeeded"):
        collect(env, random_act, 2, 0, success_only=True, max_attempts=3)
    buffers, stats = collect(env, random_act, 2, 0, success_only=False)
    assert len(buffers) == 2 and stats.attempts == 2


def test_a_trained_run_is_an_expert(lfd, minari_root):
    run = lfd("train", "algo=td3", "env=pendulum", "preset=smoke").run_dir
    result = lfd("demos", "collect", "env=pendulum", "expert=checkpoint", f"expert.path={run}", "episodes=2")
    assert result.code == 0, result.err
    result = lfd("demos", "collect", "env=fetch_reach", "expert=checkpoint", f"expert.path={run}",
                 "dataset=xx/y-v0")
    assert result.code == 2 and "was trained on Pendulum-v1" in result.err


def test_expert_noise_diversifies_actions_within_bounds(minari_root):
    from lfd.policy import make_expert

    register_robotics()
    for env_id in ("FetchReach-v4", "CartPole-v1"):
        env = gym.make(env_id)
        clean, noisy = make_expert("scripted", env, env_id), make_expert("scripted", env, env_id, noise=0.3, seed=1)
        obs, _ = env.reset(seed=0)
        a, b = np.array([clean.act(obs) for _ in range(200)]), np.array([noisy.act(obs) for _ in range(200)])
        assert (a == a[0]).all() and not (b == b[0]).all()
        assert all(env.action_space.contains(np.asarray(x, dtype=env.action_space.dtype)) for x in b)


def test_subsampled_demos_keep_every_nth_pair_of_each_episode_and_its_termination():
    """demos.subsample (Ho & Ermon's every 20th pair): within each episode the kept rows are n apart from an
    offset below n, each row keeps its own next observation, a terminated episode keeps its last row (the
    absorbing state's expert row), and the per-observation states and goal dicts are dropped."""
    from lfd.data.demos import Demos

    lengths, n = (45, 7, 60), 20
    total = sum(lengths)
    obs = np.arange(total, dtype=np.float32)[:, None]
    terminations = np.zeros(total, np.float32)
    terminations[45 + 7 - 1] = 1.0  # the second episode ends in a termination
    demos = Demos("d/x-v0", [0, 1, 2], obs, obs[:, 0] * 10, np.zeros(total, np.float32), obs + 0.5, terminations,
                  np.zeros(total, np.float32), np.array([0, 45, 52]), raw_obs={"achieved_goal": obs},
                  states={"qpos": obs})
    thin = demos.subsampled(n, np.random.default_rng(3))
    assert thin.raw_obs is None and thin.states is None and thin.num_episodes == 3
    for start, length, sl in zip((0, 45, 52), lengths, thin.episode_slices()):
        kept = thin.obs[sl, 0] - start
        last_terminated = terminations[start + length - 1] > 0
        regular = kept[:-1] if last_terminated and (kept[-1] - kept[0]) % n else kept
        assert 0 <= kept[0] < min(n, length) and (np.diff(regular) == n).all()
        assert len(regular) == len(range(int(kept[0]), length, n))
        assert (kept[-1] == length - 1) == (last_terminated or (length - 1 - kept[0]) % n == 0)
    np.testing.assert_array_equal(thin.next_obs, thin.obs + 0.5)
    np.testing.assert_array_equal(thin.actions, thin.obs[:, 0] * 10)
    assert thin.terminations.sum() == 1 and len(thin) < total / n + 4
    again = demos.subsampled(n, np.random.default_rng(3))
    np.testing.assert_array_equal(again.obs, thin.obs)  # the offsets come from the generator given


def test_a_run_with_subsampled_demos_trains_on_the_thinned_pairs(lfd, minari_root):
    """BC with demos.subsample: the run says how many pairs it kept, and its held-out split counts them."""
    assert lfd("demos", "collect", "env=pendulum", "episodes=3").code == 0
    result = lfd("train", "algo=bc", "env=pendulum", "demos=pendulum/scripted-v0", "demos.subsample=20",
                 "trainer.total_steps=20", "trainer.eval_every=20", "trainer.eval_episodes=1")
    assert result.code == 0, result.err
    assert "demos.subsample=20 kept one transition in 20 of each episode, 30 of 600" in (result.run_dir / "train.log").read_text()
