"""Hierarchical BC (algo=hbc): the cVAE subgoal proposer, the goal-conditioned low level, the CLI."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lfd.data.supervised import SubgoalData, split_episodes

from conftest import final_eval

ENV, DATASET = "fetch_pick_and_place", "fetch_pick_and_place/scripted-v0"


def test_subgoals_look_k_ahead_and_stop_at_the_episode_end():
    obs = np.arange(10, dtype=np.float32)[:, None]  # two episodes: steps 0-3 and 4-9
    data = SubgoalData(obs, np.zeros((10, 1)), np.array([0, 4]), horizon=3)
    batch = data.batch(np.array([0, 1, 3, 4, 7, 9]), ahead=np.array([1, 3, 2, 2, 3, 1]))
    np.testing.assert_array_equal(batch.subgoal[:, 0].numpy(), [3, 3, 3, 7, 9, 9])
    np.testing.assert_array_equal(batch.goal[:, 0].numpy(), [1, 3, 3, 6, 9, 9])
    sample = data.sample(np.random.default_rng(0), 256)
    ahead = sample.goal - sample.obs  # j in 1..k, or less at the episode's end
    assert ahead.min() >= 0 and ahead.max() <= 3 and (ahead == 3).any() and (ahead == 1).any()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """16 scripted pick-and-place demos (4 held out) and an HBC agent trained on the other 12."""
    import gymnasium as gym

    from cli.main import main
    from lfd.algos.hbc import HBC
    from lfd.config import HBCConfig, ModelConfig
    from lfd.data.demos import load_demos
    from lfd.envs.make import EnvSpec, register_robotics
    from lfd.models.normalizer import RunningNormalizer

    root = tmp_path_factory.mktemp("minari")
    assert main(["demos", "collect", f"env={ENV}", "episodes=16", f"root={root}"]) == 0
    register_robotics()
    env = gym.make("FetchPickAndPlace-v4")
    spec = EnvSpec.of(env)
    demos = load_demos(DATASET, env, root=str(root))
    env.close()
    torch.manual_seed(0)
    cfg = HBCConfig(subgoal_horizon=10, latent=8, kl_weight=0.1, vae_hidden=[128, 128], policy="deterministic")
    normalizer = RunningNormalizer(spec.obs_dim)
    normalizer.update(demos.obs)
    agent = HBC(cfg, ModelConfig(hidden=[128, 128]), spec.obs_dim, spec.act_dim, normalizer, torch.device("cpu"))
    rng = np.random.default_rng(0)
    train, hold = split_episodes(demos, spec, 0.25, rng, 1, cfg.subgoal_horizon)
    assert hold.num_episodes == 4 and train.num_episodes == 12
    for _ in range(1000):
        agent.update(train.sample(rng, 128))
    return agent, train, hold


def test_cvae_reconstructs_held_out_subgoals_better_than_baselines(trained):
    agent, train, hold = trained
    held = hold.all()  # (s_t, s_{t+k}) of episodes never trained on
    errors = agent.subgoal_errors(held)
    s_k = agent.normalizer(held.subgoal)
    train_mean = agent.normalizer(train.all().subgoal).mean(0)  # the training set's mean s_{t+k}
    mean_error = float((s_k - train_mean).pow(2).sum(-1).mean())
    assert errors["posterior"] < 0.5 * errors["no_motion"], errors
    assert errors["posterior"] < 0.5 * mean_error, (errors, mean_error)
    assert errors["prior_mean"] < mean_error, (errors, mean_error)  # z = 0 alone beats a constant guess


def test_low_level_reproduces_held_out_actions_given_the_true_future(trained):
    agent, train, hold = trained
    held = hold.all()
    error = agent.action_error(held)  # pi(a | s_t, g = s_{t+k}) vs the demo's action
    mean_action = train.all().action.mean(0)  # unconditional: the training set's mean action
    baseline = float((held.action - mean_action).pow(2).sum(-1).mean())
    assert error < 0.5 * baseline, (error, baseline)


def test_a_new_subgoal_every_k_steps_and_at_reset(trained):
    agent = trained[0]
    proposed = []
    planner = agent.policy.planner
    original = planner.propose

    def counting(s, sample):
        proposed.append(sample)
        return original(s, sample)

    planner.propose = counting
    try:
        obs = torch.as_tensor(trained[1].obs[:1])
        agent.reset()
        for _ in range(25):
            action = agent.act(obs)
        assert action.shape == (1, 4) and action.abs().max() <= 1
        assert proposed == [False, False, False]  # steps 0, 10, 20; deterministic acting decodes z = 0
        agent.reset()
        agent.act(obs, deterministic=False)
        assert len(proposed) == 4 and proposed[-1] is True
    finally:
        planner.propose = original
        agent.reset()


def test_hbc_trains_checkpoints_and_evaluates_through_the_cli(lfd):
    assert lfd("demos", "collect", f"env={ENV}", "episodes=5").code == 0
    result = lfd("train", "algo=hbc", f"env={ENV}", f"demos={DATASET}", "trainer.total_steps=200",
                 "algo.check_every=100", "algo.batch_size=64", "algo.subgoal_horizon=5", "trainer.eval_episodes=1",
                 "model.hidden=[64,64]", "algo.vae_hidden=[64,64]")
    assert result.code == 0, result.err
    run = result.run_dir
    assert (run / "checkpoints" / "step_200" / "state.pt").is_file()
    assert "success_rate" in final_eval(run)
    assert lfd("eval", str(run), "episodes=1").code == 0


@pytest.mark.parametrize("env, override, message", [
    (ENV, "algo.subgoal_horizon=0", "algo.subgoal_horizon must be >= 1, got 0"),
    (ENV, "algo.kl_weight=-1", "algo.kl_weight must be >= 0"),
    (ENV, "algo.subgoal=best", "unknown algo.subgoal 'best'; valid: mean, sample"),
    (ENV, "algo.vae_hidden=[]", "algo.vae_hidden must be a non-empty list"),
    ("cartpole", "seed=0", "algo hbc needs continuous actions"),
])
def test_bad_hbc_settings_are_one_line_errors(lfd, env, override, message):
    """Refused before any demos are read (the dataset named here does not exist)."""
    result = lfd("train", "algo=hbc", f"env={env}", f"demos={env}/absent-v0", override)
    assert result.code == 2
    assert message in result.err and "Traceback" not in result.err
    assert len([line for line in result.err.splitlines() if line.startswith("error:")]) == 1
