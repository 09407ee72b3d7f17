"""The noisy-TV probe (env.noisy_tv): noise channels, the TV action, seeding, refusals, the logged share."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from omegaconf import OmegaConf

from conftest import read_jsonl
from lfd.envs.make import make_env, make_vec_env
from lfd.envs.noisy_tv import NoisyTV, noisy_tv_mode, tv_on_this_step
from lfd.errors import LfdError


def env_cfg(env_id="CartPole-v1", **extra):
    return OmegaConf.create({"id": env_id, "kwargs": {}, "max_episode_steps": None, "num_envs": 1,
                             "vector_mode": "sync", **extra})


def test_always_on_appends_noise_channels_and_reproduces_from_the_reset_seed():
    env = make_env(env_cfg(noisy_tv="always", noisy_tv_dims=4))
    assert env.observation_space.shape == (8,)
    obs, info = env.reset(seed=3)
    assert obs.shape == (8,) and info["tv_on"] and env.observation_space.contains(obs)
    frames = [obs] + [env.step(0)[0] for _ in range(5)]
    noise = np.stack(frames)[:, 4:]
    assert np.all(np.abs(noise) <= 1.0) and np.unique(noise).size == noise.size  # fresh noise every step
    plain = gym.make("CartPole-v1")
    first, _ = plain.reset(seed=3)
    np.testing.assert_array_equal(obs[:4], first)  # the env's own observation is untouched
    np.testing.assert_array_equal(frames[1][:4], plain.step(0)[0])
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(again, obs)  # the same seed, the same noise
    assert not np.array_equal(env.reset(seed=4)[0][4:], obs[4:])


def test_the_tv_action_switches_it_on_for_one_step_and_repeats_the_previous_action():
    env = make_env(env_cfg(noisy_tv="action", noisy_tv_dims=3))
    assert env.action_space == gym.spaces.Discrete(3) and env.observation_space.shape == (7,)
    obs, info = env.reset(seed=0)
    assert not info["tv_on"] and np.all(obs[4:] == 0)  # off at reset: zeros
    obs, _, _, _, info = env.step(1)
    assert not info["tv_on"] and np.all(obs[4:] == 0)
    obs, _, _, _, info = env.step(2)  # the TV action: noise, and the env repeats action 1
    assert info["tv_on"] and np.all(obs[4:] != 0)
    obs, _, _, _, info = env.step(0)
    assert not info["tv_on"] and np.all(obs[4:] == 0)  # one step only
    plain = gym.make("CartPole-v1")
    plain.reset(seed=0)
    for a in (1, 1):
        expected = plain.step(a)[0]
    tv = make_env(env_cfg(noisy_tv="action"))
    tv.reset(seed=0)
    tv.step(1)
    np.testing.assert_array_equal(tv.step(2)[0][:4], expected)
    first = make_env(env_cfg(noisy_tv="action"))
    first.reset(seed=0)
    plain.reset(seed=0)
    np.testing.assert_array_equal(first.step(2)[0][:4], plain.step(0)[0])  # first step of an episode: action 0


def test_the_tv_dimension_of_a_box_action_space():
    env = make_env(env_cfg("Pendulum-v1", noisy_tv="action"))
    assert env.action_space.shape == (2,) and env.action_space.high[-1] == 1.0 and env.action_space.low[-1] == -1.0
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.array([0.5, 0.2], np.float32))
    assert info["tv_on"] and obs.shape == (7,) and np.all(obs[3:] != 0)
    obs, _, _, _, info = env.step(np.array([0.5, -0.2], np.float32))
    assert not info["tv_on"] and np.all(obs[3:] == 0)
    plain = gym.make("Pendulum-v1")
    plain.reset(seed=0)
    tv = make_env(env_cfg("Pendulum-v1", noisy_tv="action"))
    tv.reset(seed=0)
    np.testing.assert_array_equal(tv.step(np.array([0.5, 1.0], np.float32))[0][:3],
                                  plain.step(np.array([0.5], np.float32))[0])  # the env gets the other dims


def test_off_modes_names_and_refusals():
    assert [noisy_tv_mode(v) for v in (False, "false", "False", "off", None, "always", "ACTION")] == \
        ["off"] * 5 + ["always", "action"]
    with pytest.raises(LfdError, match="unknown env.noisy_tv 'tv'; valid: action, always, off"):
        noisy_tv_mode("tv")
    assert make_env(env_cfg(noisy_tv=False)).observation_space.shape == (4,)
    assert make_env(env_cfg()).observation_space.shape == (4,)  # a config without the key: off
    from lfd.envs.make import register_robotics

    register_robotics()
    with pytest.raises(LfdError, match="dict \\(goal\\) observation") as err:
        NoisyTV(gym.make("FetchReach-v4"), "always")
    assert "\n" not in str(err.value)
    with pytest.raises(LfdError, match="flat Box observation"):
        NoisyTV(gym.make("FrozenLake-v1"), "always")


def test_vector_envs_report_the_tv_through_final_info():
    envs = make_vec_env(env_cfg(noisy_tv="action", num_envs=2))
    assert envs.single_observation_space.shape == (8,)
    envs.reset(seed=0)
    seen_done = False
    for t in range(200):
        action = np.array([2, t % 2])  # env 0 always watches the TV (and repeats action 0: it falls over)
        obs, _, terminated, truncated, info = envs.step(action)
        done = terminated | truncated
        on = tv_on_this_step(info, done)
        assert on.tolist() == [True, False]
        assert np.all(obs[0, 4:] != 0) or done[0]  # (a reset observation: off)
        seen_done |= bool(done[0])
    assert seen_done
    envs.close()
    assert tv_on_this_step({}, np.zeros(2, bool)) is None


def test_a_run_with_the_tv_logs_how_often_it_was_on(lfd):
    result = lfd("train", "algo=dqn", "env=cartpole", "preset=smoke", "env.noisy_tv=action", "env.noisy_tv_dims=2")
    assert result.code == 0, result.err
    lines = [e for e in read_jsonl(result.run_dir / "metrics.jsonl") if "sps" in e]
    fractions = [e["train/tv_on_fraction"] for e in lines]
    assert len(fractions) == 3 and all(0.0 <= f <= 1.0 for f in fractions)
    assert abs(fractions[0] - 1 / 3) < 0.15  # warm-up acts uniformly over 3 actions
    result = lfd("train", "algo=sac", "env=fetch_reach", "preset=smoke", "env.noisy_tv=always")
    assert result.code == 2 and "dict (goal) observation" in result.err and result.err.strip().count("\n") == 0
