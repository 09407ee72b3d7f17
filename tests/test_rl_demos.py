"""RL with demonstrations (Nair et al. 2018): demo-mix sampler, BC loss with Q-filter, demo resets."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import read_jsonl
from lfd.algos.common import bc_term
from lfd.data.demos import load_demos
from lfd.data.samplers import DemoMixSampler, HerSampler, UniformSampler, demo_storage
from lfd.data.storage import Batch, ReplayStorage
from lfd.envs.make import EnvSpec, register_robotics
from lfd.errors import LfdError


@pytest.fixture
def reach_demos(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=fetch_reach", "episodes=4").code == 0
    register_robotics()
    env = gym.make("FetchReach-v4")
    return load_demos("fetch_reach/scripted-v0", env), env


def test_q_filter_masks_exactly_the_demo_rows_the_critic_prefers():
    batch = Batch(obs=torch.zeros(6, 2), action=torch.ones(6, 2), reward=torch.zeros(6), next_obs=torch.zeros(6, 2),
                  terminated=torch.zeros(6), demo=torch.tensor([0.0, 0, 1, 1, 1, 1]))
    policy_action = torch.zeros(6, 2, requires_grad=True)
    q_demo = torch.tensor([5.0, 5, 2, 0, 3, -1])
    q_policy = torch.tensor([0.0, 0, 1, 1, 3, -2])  # demo better on rows 2 and 5 only (3 is a tie)
    loss, metrics = bc_term(batch, policy_action, q_demo, q_policy, q_filter=True)
    assert float(metrics["q_filter_pass"]) == 0.5  # 2 of the 4 demo rows
    assert float(loss.detach()) == pytest.approx(2 * 2.0 / 4)  # ||0 - 1||^2 = 2 on each passing row, over 4 demo rows
    loss.backward()
    assert policy_action.grad[[0, 1, 3, 4]].abs().sum() == 0 and policy_action.grad[[2, 5]].abs().sum() > 0
    unfiltered, metrics = bc_term(batch, policy_action, q_demo, q_policy, q_filter=False)
    assert float(metrics["q_filter_pass"]) == 1.0 and float(unfiltered.detach()) == pytest.approx(2.0)


def test_demo_share_of_each_batch_and_demo_storage(reach_demos):
    demos, env = reach_demos
    spec = EnvSpec.of(env)
    store = demo_storage(demos, spec)
    assert len(store) == len(demos) == 200
    own = ReplayStorage(1000, 1, spec.obs_shape, spec.act_dim, spec.goal_dim)
    for _ in range(100):  # a replay full of zeros: every non-zero row below came from the demos
        own.add({k: np.zeros_like(v[:1]) for k, v in own.fields.items()}, np.array([False]))
    rng = np.random.default_rng(0)
    mix = DemoMixSampler(UniformSampler(own, rng), HerSampler(store, rng, env.unwrapped.compute_reward), 0.125)
    batch = mix.sample(1024)
    assert int(batch.demo.sum()) == 128
    assert torch.all(batch.obs[batch.demo == 1].abs().sum(1) > 0) and torch.all(batch.obs[batch.demo == 0] == 0)
    # demo transitions keep their recorded actions (in unit space) and are HER-relabelled
    relabelled = batch.obs[batch.demo == 1, 10:]
    assert not torch.allclose(relabelled, torch.from_numpy(demos.obs[:128, 10:]))
    with pytest.raises(LfdError, match="demo_share"):
        DemoMixSampler(None, None, 0.0)


def test_demo_resets_start_episodes_from_recorded_states(reach_demos):
    from lfd.loops.demo_resets import DemoResets

    demos, _ = reach_demos
    envs = gym.vector.SyncVectorEnv([lambda: gym.make("FetchReach-v4")] * 2)
    obs, _ = envs.reset(seed=0)
    resets = DemoResets(demos, prob=1.0, rng=np.random.default_rng(0))
    out = resets.apply(envs, {k: v.copy() for k, v in obs.items()}, np.array([False, True]))
    assert resets.count == 1
    np.testing.assert_array_equal(out["observation"][0], obs["observation"][0])  # untouched
    recorded = demos.raw_obs["observation"]
    distance = np.abs(recorded - out["observation"][1]).max(axis=1).min()
    assert distance < 1e-6  # env 1 now sits in a demonstrated state
    finals = demos.raw_obs["achieved_goal"][[sl.stop + i for i, sl in enumerate(demos.episode_slices())]]
    assert np.abs(finals - out["desired_goal"][1]).max(axis=1).min() < 1e-9  # goal: a demo's final achieved goal
    np.testing.assert_array_equal(envs.envs[1].unwrapped.goal, out["desired_goal"][1])


def test_a_demo_state_reset_restarts_the_randomisation_wrappers_memory_and_tests_no_adr_boundary(reach_demos):
    """Observation latency shows the restored state (not the discarded reset's), observe=true appends the
    factors to it, and an ADR episode started from a demo state reports to no boundary buffer."""
    from dataclasses import replace

    from lfd.config import ObservationNoiseConfig, RandomisationConfig
    from lfd.envs.randomise import RandomisedEnv
    from lfd.envs.randomise.dynamics import parse_params
    from lfd.loops.demo_resets import DemoResets

    demos, _ = reach_demos
    cfg = replace(RandomisationConfig(name="observation"), observe=True,
                  observation=ObservationNoiseConfig(latency=2))
    params = parse_params({"gripper_mass": {"field": "body_mass", "names": ["robot0:r_gripper_finger_link"],
                                            "range": [1.0, 1.0]}})
    envs = gym.vector.SyncVectorEnv([lambda: RandomisedEnv(gym.make("FetchReach-v4"), cfg, params)] * 2)
    obs, _ = envs.reset(seed=0)
    wrapper = envs.envs[1]
    wrapper.pin = (0, 1)  # as if ADR had pinned this episode to a boundary
    out = DemoResets(demos, prob=1.0, rng=np.random.default_rng(0)).apply(
        envs, {k: v.copy() for k, v in obs.items()}, np.array([False, True]))
    restored = wrapper.unwrapped._get_obs()["observation"]
    np.testing.assert_allclose(out["observation"][1], np.concatenate([restored, [1.0]]), rtol=1e-6)  # + the factor
    assert wrapper.pin is None
    step = envs.step(np.zeros((2, 4)))[0]  # latency 2: the first steps still show the restored state
    np.testing.assert_allclose(step["observation"][1][:-1], restored, rtol=1e-6)


def test_td3_her_demos_through_the_cli_logs_each_component(lfd, reach_demos):
    result = lfd("train", "algo=td3_her_demos", "env=fetch_reach", "demos=fetch_reach/scripted-v0", "preset=smoke",
                 "algo.demo_reset_prob=0.5")
    assert result.code == 0, result.err
    last = [e for e in read_jsonl(result.run_dir / "metrics.jsonl") if "sps" in e][-1]
    assert last["train/demo_share"] == pytest.approx(0.125)
    assert 0.0 <= last["train/q_filter_pass"] <= 1.0 and last["train/bc_loss"] > 0
    assert last["train/demo_resets"] >= 1


def test_bad_rl_with_demos_input(lfd, reach_demos):
    cases = [
        (["algo=td3_her_demos", "env=fetch_reach", "demos.collect=false"], "give demos=<dataset id>"),
        (["algo=td3_her", "env=fetch_reach", "demos=fetch_reach/scripted-v0", "algo.bc_weight=1"], "demo_share"),
        (["algo=td3_her_demos", "env=fetch_reach", "demos=fetch_reach/scripted-v0", "env.vector_mode=async"],
         "env.vector_mode=sync"),
        (["algo=td3_her_demos", "env=fetch_push", "demos=fetch_reach/scripted-v0"], "observation space"),
        (["algo=ddpgfd", "env=fetch_reach", "demos.collect=false"], "give demos=<id>"),
        (["algo=ddpgfd", "env=fetch_reach", "demos=fetch_reach/scripted-v0", "algo.demo_share=0.2"],
         "set algo.demo_share=0"),
        (["algo=td3", "env=pendulum", "algo.pretrain_updates=5"], "needs demos in the batches"),
    ]
    for args, message in cases:
        result = lfd("train", "preset=smoke", *args)
        assert result.code == 2 and message in result.err, (args, result.err)


def test_demo_resets_need_recorded_states(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    with monkeypatch.context() as patch:  # an env whose state lfd cannot record (every built-in env has one)
        patch.setattr("lfd.envs.episode.sim_state", lambda env: None)
        assert lfd("demos", "collect", "env=pendulum", "expert=random", "episodes=2").code == 0
    result = lfd("train", "algo=td3", "env=pendulum", "preset=smoke", "demos=pendulum/random-v0",
                 "algo.demo_reset_prob=0.5")
    assert result.code == 2 and "no recorded simulator states" in result.err
