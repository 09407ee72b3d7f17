"""GAIL, AIRL and the reward group: discriminator behaviour, reward conventions, the mix, learned
rewards, and the one-line errors for rewards that cannot work."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from conftest import final_eval, read_jsonl
from lfd.rewards.adversarial.airl import AIRLDiscriminator
from lfd.rewards.adversarial.gail import GAILDiscriminator
from lfd.rewards.adversarial.inputs import feature_indices
from lfd.rewards.adversarial.gcl import GCLCost
from lfd.config import DiscriminatorConfig
from lfd.envs.make import EnvSpec, make_env
from lfd.rewards.adversarial.term import AdversarialTerm
from lfd.rewards.mix import RewardMix


def spec_of(env_id: str) -> EnvSpec:
    env = make_env(OmegaConf.create({"id": env_id, "kwargs": {}, "max_episode_steps": None}))
    spec = EnvSpec.of(env)
    env.close()
    return spec


def rows(obs, action, terminated=None):
    n = obs.shape[0]
    return {"obs": obs, "action": action, "next_obs": obs,
            "terminated": torch.zeros(n) if terminated is None else terminated, "log_pi": torch.zeros(n)}


def dcfg(**kw):
    return OmegaConf.merge(OmegaConf.structured(DiscriminatorConfig), kw)


def test_discriminator_loss_falls_on_separable_data():
    spec = spec_of("Pendulum-v1")
    disc = GAILDiscriminator(dcfg(), spec, torch.device("cpu"), 0.99)
    gen = torch.Generator().manual_seed(0)
    expert = rows(torch.randn(256, 3, generator=gen) + 2.0, torch.full((256, 1), 0.5))
    policy = rows(torch.randn(256, 3, generator=gen) - 2.0, torch.full((256, 1), -0.5))
    first = disc.update(policy, expert)["disc_loss"]
    for _ in range(200):
        last = disc.update(policy, expert)
    assert last["disc_loss"] < 0.5 * first
    assert last["disc_expert_acc"] > 0.95 and last["disc_policy_acc"] > 0.95
    # D is the probability of "expert": expert rows get the larger reward, in both forms.
    assert disc.reward(expert).mean() > disc.reward(policy).mean()


def test_gcl_cost_falls_on_demos_and_rises_elsewhere():
    """Policy samples from a uniform pi (log pi = log 1/2 per unit of [-1, 1]): after fitting, demo
    pairs cost less than the policy's, and the reward -c ranks them the same way."""
    spec = spec_of("Pendulum-v1")
    gcl = GCLCost(dcfg(), spec, torch.device("cpu"), 0.99)
    gen = torch.Generator().manual_seed(0)
    expert = rows(torch.randn(256, 3, generator=gen) * 0.1 + 1.0, torch.full((256, 1), 0.8))
    policy = rows(torch.randn(256, 3, generator=gen), torch.rand(256, 1, generator=gen) * 2 - 1)
    policy["log_pi"] = torch.full((256,), float(np.log(0.5)))
    expert["log_pi"] = torch.full((256,), float(np.log(0.5)))
    first = gcl.update(policy, expert)["gcl_loss"]
    for _ in range(200):
        last = gcl.update(policy, expert)
    assert last["gcl_loss"] < first
    assert last["gcl_cost_expert"] < last["gcl_cost_policy"]
    assert gcl.reward(expert).mean() > gcl.reward(policy).mean()


def test_reward_forms_follow_the_documented_signs_and_scales():
    spec = spec_of("Pendulum-v1")
    batch = rows(torch.randn(64, 3), torch.rand(64, 1) * 2 - 1)
    gail = GAILDiscriminator(dcfg(reward_form="gail"), spec, torch.device("cpu"), 0.99)
    log_d = GAILDiscriminator(dcfg(reward_form="log_d"), spec, torch.device("cpu"), 0.99)
    log_d.net.load_state_dict(gail.net.state_dict())
    with torch.no_grad():
        d = torch.sigmoid(gail.net(gail._x(gail.inputs.of(batch))).squeeze(-1))
    assert torch.all(gail.reward(batch) >= 0) and torch.allclose(gail.reward(batch), -torch.log(1 - d), atol=1e-5)
    assert torch.all(log_d.reward(batch) <= 0) and torch.allclose(log_d.reward(batch), torch.log(d), atol=1e-5)


@pytest.mark.parametrize("absorbing", [True, False])
def test_airl_reward_is_f_minus_log_pi_and_exports_g(absorbing):
    spec = spec_of("Pendulum-v1")
    airl = AIRLDiscriminator(dcfg(input="s", absorbing=absorbing), spec, torch.device("cpu"), 0.9)
    batch = rows(torch.randn(16, 3), torch.zeros(16, 1), terminated=torch.tensor([0.0, 1.0] * 8))
    batch["next_obs"] = torch.randn(16, 3)
    batch["log_pi"] = torch.randn(16)
    with torch.no_grad():
        g, h, h_next = airl._g(batch), airl._h(batch["obs"]), airl._h(batch["next_obs"])
        # A terminated transition leads to the absorbing state (or, without it, to nothing: 0).
        h_end = airl.h(airl.h_abs).squeeze() if absorbing else torch.tensor(0.0)
    f = g + 0.9 * torch.where(batch["terminated"] > 0, h_end, h_next) - h
    assert torch.allclose(airl.reward(batch), f - batch["log_pi"], atol=1e-6)
    assert torch.allclose(airl.learned_reward(batch), g)
    scored, _ = AdversarialTerm(airl, airl.cfg, 0.9, "cpu", 0, None).score(batch)
    if absorbing:  # staying in s_abs forever: f_abs = g(s_abs) + (gamma - 1) h(s_abs) per step, log pi = 0
        with torch.no_grad():
            f_abs = float(airl.g(airl.g_abs).squeeze() - 0.1 * airl.h(airl.h_abs).squeeze())
        expected = (f - batch["log_pi"]).numpy() + 0.9 * batch["terminated"].numpy() * f_abs / (1 - 0.9)
    else:
        expected = (f - batch["log_pi"]).numpy()
    assert np.allclose(scored, expected, atol=1e-5)


def test_airl_learns_that_only_the_policy_ends_episodes():
    """Policy rows that terminate, expert rows that never do: D(s_abs) must fall towards 0, so
    that ending an episode is worth less than the expert's way of going on."""
    spec = spec_of("Pendulum-v1")
    airl = AIRLDiscriminator(dcfg(input="s", lr=1e-3), spec, torch.device("cpu"), 0.9)
    gen = torch.Generator().manual_seed(0)
    policy = rows(torch.randn(64, 3, generator=gen), torch.zeros(64, 1), terminated=torch.ones(64))
    expert = rows(torch.randn(64, 3, generator=gen), torch.zeros(64, 1), terminated=torch.zeros(64))
    for batch in (policy, expert):
        batch["log_pi"] = torch.zeros(64)
    first = airl.update(policy, expert)["disc_absorbing_d"]
    for _ in range(200):
        last = airl.update(policy, expert)["disc_absorbing_d"]
    assert first > 0.3 and last < 0.1


@pytest.mark.parametrize("normalize", [False, True])
def test_lam_zero_and_one_are_the_pure_rewards_exactly(normalize):
    task = np.random.default_rng(0).standard_normal(50).astype(np.float32)
    imitation = np.random.default_rng(1).standard_normal(50).astype(np.float32) * 4 + 1
    pure = {}
    for lam in (0.0, 1.0, 0.25):
        mix = RewardMix({}, {"task": 1.0 - lam, "imitation": lam}, normalize, "cpu")
        pure[lam], _ = mix.total(task, {"imitation": imitation})
    if not normalize:
        assert np.array_equal(pure[0.0], task) and np.array_equal(pure[1.0], imitation)
        assert np.allclose(pure[0.25], 0.25 * imitation + 0.75 * task)
    else:  # each term divided by its own running std: lam weighs terms of unit scale
        assert np.allclose(pure[0.0], task / task.std(), atol=1e-5)
        assert np.allclose(pure[1.0], imitation / imitation.std(), atol=1e-5)


def test_absorbing_state_values_termination_as_forever():
    spec = spec_of("CartPole-v1")
    term = GAILDiscriminator(dcfg(), spec, torch.device("cpu"), 0.9)
    fn = AdversarialTerm(term, term.cfg, 0.9, "cpu", 0, None)
    batch = rows(torch.randn(4, 4), torch.zeros(4, 1), terminated=torch.tensor([0.0, 1.0, 0.0, 1.0]))
    scored, metrics = fn.score(batch)
    plain = term.reward(batch).numpy()
    r_abs = term.absorbing_reward()
    assert metrics["reward/absorbing"] == r_abs
    assert np.allclose(scored, plain + 0.9 * batch["terminated"].numpy() * r_abs / (1 - 0.9), atol=1e-5)


def test_fetch_feature_names_select_the_object_and_hide_the_arm():
    spec = spec_of("FetchPickAndPlace-v4")
    idx = feature_indices(["object_pos", "object_rot", "desired_goal"], spec)
    assert idx.tolist() == [3, 4, 5, 11, 12, 13, 25, 26, 27]
    assert feature_indices([0, 7], spec).tolist() == [0, 7]
    assert len(feature_indices(None, spec)) == spec.obs_dim


def pendulum_reward(obs: np.ndarray, unit_action: np.ndarray) -> np.ndarray:
    """Pendulum-v1's reward recomputed from the observation (cos, sin, angular velocity) and the
    action in [-1, 1] (torque x2, clipped): -(theta^2 + 0.1 thetadot^2 + 0.001 u^2)."""
    theta = np.arctan2(obs[:, 1], obs[:, 0])
    u = np.clip(unit_action[:, 0], -1.0, 1.0) * 2.0
    return -(theta**2 + 0.1 * obs[:, 2] ** 2 + 0.001 * u**2)


def test_mix_and_learned_reward_end_to_end(lfd, tmp_path, monkeypatch):
    """A GAIL run mixing in the task reward, then a fresh PPO on the reward that run learned.

    The mixed run checks the reward the policy is actually trained on (what enters GAE, Schulman
    et al. 2016), row by row, against Zhu et al. (2018)'s r = lam r_imitation + (1 - lam) r_task with
    both terms computed here: r_task from Pendulum's reward formula on the rollout's observations and
    actions, r_imitation from the discriminator as it stands after training on that rollout."""
    import lfd.loops.on_policy as on_policy

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=pendulum", "episodes=2").code == 0
    expected, received = [], []
    real_on_rollout, real_gae = RewardMix.on_rollout, on_policy.gae

    def on_rollout(self, rollout, agent):
        out = real_on_rollout(self, rollout, agent)  # trains the discriminator on this rollout, then scores
        obs, action = rollout.flat("obs"), rollout.flat("action")
        term = self.terms["imitation"]
        rows = term.with_log_pi({"obs": torch.as_tensor(obs), "action": torch.as_tensor(action),
                                 "next_obs": torch.as_tensor(rollout.flat("next_obs")),
                                 "terminated": torch.as_tensor(rollout.flat("terminated"))}, agent)
        assert not rows["terminated"].any()  # Pendulum only truncates: no absorbing-state value to add
        with torch.no_grad():
            imitation = term.adversary.reward(rows).numpy()
        task = pendulum_reward(obs, action)
        np.testing.assert_allclose(rollout.flat("task_reward"), task, rtol=1e-4, atol=1e-4)
        expected.append((0.3 * imitation + 0.7 * task).reshape(rollout.task_reward.shape))
        return out

    def gae(reward, *args, **kwargs):
        received.append(np.array(reward))
        return real_gae(reward, *args, **kwargs)

    monkeypatch.setattr(RewardMix, "on_rollout", on_rollout)
    monkeypatch.setattr(on_policy, "gae", gae)
    gail = lfd("train", "algo=gail", "env=pendulum", "preset=smoke", "demos=pendulum/scripted-v0",
               "reward=mix", "reward.lam=0.3", runs_root=tmp_path / "gail")
    assert gail.code == 0, gail.err
    assert len(received) == len(expected) >= 2
    for got, want in zip(received, expected):
        assert np.std(want) > 0.1  # the rows differ: a constant offset would not pass by chance
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    monkeypatch.setattr(RewardMix, "on_rollout", real_on_rollout)  # the learned-reward run below as it is
    monkeypatch.setattr(on_policy, "gae", real_gae)
    ppo = lfd("train", "algo=ppo", "env=pendulum", "preset=smoke", "reward=learned",
              f"reward.path={gail.run_dir}", runs_root=tmp_path / "ppo")
    assert ppo.code == 0, ppo.err
    train = [e for e in read_jsonl(ppo.run_dir / "metrics.jsonl") if "sps" in e][-1]
    assert "train/reward/imitation" in train and "train/disc_loss" not in train  # frozen: no training


def test_on_policy_demo_resets_start_episodes_from_demo_states(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=fetch_reach", "episodes=3").code == 0
    result = lfd("train", "algo=gail", "env=fetch_reach", "preset=smoke", "demos=fetch_reach/scripted-v0",
                 "algo.demo_reset_prob=1.0", "reward.discriminator.features=[grip_pos,desired_goal]")
    assert result.code == 0, result.err
    train = [e for e in read_jsonl(result.run_dir / "metrics.jsonl") if "sps" in e]
    assert train[-1]["train/demo_resets"] >= 6  # every episode after the first (50 steps each)


def test_gail_imitates_cartpole_from_four_demos(lfd, tmp_path, monkeypatch):
    """The log D reward (<= 0) with absorbing states: without them, log D teaches the policy to end
    episodes at once; with them it has to imitate the expert to score. Two discriminator steps per 50
    env steps (the default is 5, a third of this test's time): evaluations every 2,048 steps were
    146, 430, 194, 358, 167, 255, 486, 384, 500, 500 (seed 0), so the budget ends two rollouts past
    the first 500."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=cartpole", "episodes=4").code == 0
    result = lfd("train", "algo=gail", "env=cartpole", "demos=cartpole/scripted-v0", "model=mlp_small",
                 "reward.discriminator.reward_form=log_d", "reward.discriminator.updates=2",
                 "trainer.total_steps=20000", "trainer.eval_every=0", "trainer.eval_episodes=5")
    assert result.code == 0, result.err
    assert final_eval(result.run_dir)["return_mean"] >= 450


def test_airl_with_absorbing_states_keeps_the_cartpole_up(lfd, tmp_path, monkeypatch):
    """AIRL's f - log pi is mostly negative early on; without the absorbing state a termination is
    worth 0, and the policy learns to fall at once (return 9 at 20k steps). Two discriminator steps
    per 50 env steps (default 5): evaluations every 2,048 steps were 295, 325, 355, 327, 346, 402,
    454, 472, 500, 500 (seed 0; with 5 steps, 61 to 496 and noisier)."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=cartpole", "episodes=4").code == 0
    result = lfd("train", "algo=airl", "env=cartpole", "demos=cartpole/scripted-v0", "model=mlp_small",
                 "reward.discriminator.updates=2", "trainer.total_steps=20000", "trainer.eval_every=0",
                 "trainer.eval_episodes=5")
    assert result.code == 0, result.err
    assert final_eval(result.run_dir)["return_mean"] >= 300


@pytest.mark.parametrize("args, message", [
    (["algo=gail", "reward=mix", "reward.lam=1.5"], "reward.lam must be in [0, 1]"),
    # Demos needed and none given: with demos.collect=false (no default dataset) the error stands.
    (["algo=gail", "demos.collect=false"], "reward=imitation trains a discriminator against demonstrations"),
    (["algo=ppo", "reward=mix", "demos.collect=false"], "give demos="),
    (["algo=ppo", "reward=learned"], "reward=learned needs reward.path"),
    (["algo=ppo", "reward=frobnicate"], "Could not find 'reward/frobnicate'"),
    (["algo=gail_sac", "algo.adversary=airl", "demos=x/y-v0"], "algo.adversary=airl needs"),
    (["algo=bc", "reward=imitation", "demos=x/y-v0"], "needs an algorithm that learns from rewards"),
    (["algo=ppo", "algo.bc_warmstart_updates=10", "demos.collect=false"], "clones demonstrations"),
])
def test_bad_reward_input_is_one_line_and_exit_2(lfd, args, message):
    result = lfd("train", "env=pendulum", "preset=smoke", *args)
    assert result.code == 2, result.err
    assert message in result.err
    assert result.err.strip().count("\n") == 0 and result.err.startswith("error: ")


def test_bad_feature_mask_and_learned_path_are_one_line_errors(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=pendulum", "episodes=2").code == 0
    bad_key = lfd("train", "algo=gail", "env=pendulum", "preset=smoke", "demos=pendulum/scripted-v0",
                  "reward.discriminator.features=[object_pos]")
    assert bad_key.code == 2 and "unknown key 'object_pos'" in bad_key.err
    bad_index = lfd("train", "algo=gail", "env=pendulum", "preset=smoke", "demos=pendulum/scripted-v0",
                    "reward.discriminator.features=[7]")
    assert bad_index.code == 2 and "index 7 is outside the policy input" in bad_index.err
    plain = lfd("train", "algo=ppo", "env=pendulum", "preset=smoke", runs_root=tmp_path / "ppo")
    assert plain.code == 0
    no_reward = lfd("train", "algo=ppo", "env=pendulum", "preset=smoke", "reward=learned",
                    f"reward.path={plain.run_dir}")
    assert no_reward.code == 2 and "holds no learned reward" in no_reward.err


def test_a_learned_reward_that_does_not_fit_the_networks_is_one_line(lfd, tmp_path, monkeypatch):
    """A reward saved by another version of a discriminator (as AIRL's before its nets took the
    absorbing indicator) is an error naming the path, not a size-mismatch traceback."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=pendulum", "episodes=2").code == 0
    airl = lfd("train", "algo=airl", "env=pendulum", "preset=smoke", "demos=pendulum/scripted-v0",
               runs_root=tmp_path / "airl")
    assert airl.code == 0, airl.err
    for state_file in (airl.run_dir / "checkpoints").glob("step_*/state.pt"):
        state = torch.load(state_file, weights_only=True)
        g = state["reward"]["terms"]["imitation"]["adversary"]["g"]
        first = next(k for k in g if k.endswith("weight"))
        g[first] = g[first][:, :-1]  # the input width of an older g
        torch.save(state, state_file)
    retrain = lfd("train", "algo=ppo", "env=pendulum", "preset=smoke", "reward=learned",
                  f"reward.path={airl.run_dir}", runs_root=tmp_path / "ppo")
    assert retrain.code == 2 and "does not fit this lfd's airl networks" in retrain.err
