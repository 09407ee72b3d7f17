"""Behaviour cloning, BC-RNN and DAgger."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lfd.algos.bc import bc_loss
from lfd.data.supervised import SupervisedData

from conftest import final_eval


def test_gaussian_bc_loss_is_the_negative_log_likelihood():
    mean, log_std, action = torch.randn(8, 3), torch.randn(8, 3) * 0.3, torch.randn(8, 3)
    nll = -torch.distributions.Normal(mean, log_std.exp()).log_prob(action).sum(-1).mean()
    constant = 0.5 * np.log(2 * np.pi) * 3
    torch.testing.assert_close(bc_loss(mean, log_std, action), nll - constant)
    torch.testing.assert_close(bc_loss(mean, None, action), (mean - action).pow(2).sum(-1).mean())


def test_windows_stop_at_episode_starts():
    obs = np.arange(10, dtype=np.float32)[:, None]  # two episodes: steps 0-3 and 4-9
    data = SupervisedData(obs, np.zeros((10, 1)), np.array([0, 4]), window=3)
    batch = data.batch(np.array([0, 1, 4, 5, 9]))
    np.testing.assert_array_equal(batch.obs[..., 0].numpy(),
                                  [[0, 0, 0], [0, 0, 1], [4, 4, 4], [4, 4, 5], [7, 8, 9]])


def clone(lfd, tmp_path, monkeypatch, env: str, episodes: int, *overrides: str):
    """Collect scripted demos for ``env`` and run BC on them; returns the CLI result."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", f"env={env}", f"episodes={episodes}").code == 0
    result = lfd("train", "algo=bc", f"env={env}", f"demos={env}/scripted-v0", *overrides)
    assert result.code == 0, result.err
    return result


def test_bc_learns_fetch_reach_from_20_scripted_demos(lfd, tmp_path, monkeypatch):
    result = clone(lfd, tmp_path, monkeypatch, "fetch_reach", 20, "trainer.total_steps=2000", "trainer.eval_episodes=20")
    final = final_eval(result.run_dir)
    assert final["success_rate"] >= 0.9
    events = [json.loads(x) for x in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert any("holdout/action_error" in e for e in events)
    assert lfd("eval", str(result.run_dir), "episodes=2").code == 0  # a BC run is evaluated like any other


def test_bc_rnn_trains_and_acts_through_the_cli(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=fetch_reach", "episodes=4").code == 0
    result = lfd("train", "algo=bc_rnn", "env=fetch_reach", "demos=fetch_reach/scripted-v0", "trainer.total_steps=100",
                 "algo.check_every=50", "algo.window=4", "trainer.eval_episodes=2")
    assert result.code == 0, result.err
    events = [json.loads(x) for x in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    mse = [e["train/action_error"] for e in events if "train/action_error" in e]
    assert mse[-1] < mse[0]  # it learns something


def test_dagger_labels_the_states_the_learner_visits(lfd, tmp_path):
    """With beta = 0 the learner drives; every visited state is stored with the expert's action."""
    import gymnasium as gym
    from types import SimpleNamespace

    from lfd.config import DAggerConfig, TrainerConfig
    from lfd.envs.experts import ScriptedExpert
    from lfd.envs.make import EnvSpec, policy_input, register_robotics
    from lfd.loops.imitation import DAggerLoop

    register_robotics()
    env = gym.make("FetchReach-v4")
    spec = EnvSpec.of(env)

    class StandStill:  # a learner that never moves: its states differ from any expert episode
        def reset(self):
            pass

        def act(self, obs, deterministic=True):
            return np.zeros(4, np.float32)

    class NoNormalizer:
        def update(self, x):
            pass

    expert = ScriptedExpert("FetchReach-v4")
    data = SupervisedData(np.zeros((0, 13)), np.zeros((0, 4)), np.zeros(0, np.int64))
    cfg = SimpleNamespace(algo=DAggerConfig(), seed=0, trainer=TrainerConfig(total_steps=1000))
    loop = DAggerLoop(cfg, run=None, agent=None, policy=StandStill(), normalizer=NoNormalizer(), train_data=data,
                  eval_env=None, rng=np.random.default_rng(0), logger=None, display=None, expert=expert, env=env,
                  spec=spec)
    loop.rollout_and_label(beta=0.0, seed=7)
    assert len(data) == 50
    obs, _ = env.reset(seed=7)
    first = policy_input(obs)
    np.testing.assert_allclose(data.obs, np.repeat(first[None], 50, 0), atol=0.01)  # it stood (nearly) still
    relabelled = [expert.act({"observation": x[:10], "desired_goal": x[10:]}) for x in data.obs]
    np.testing.assert_allclose(data.actions, relabelled, atol=1e-5)  # each state got the expert's action
    loop.rollout_and_label(beta=1.0, seed=7)  # the expert drives: the states move towards the goal
    assert len(data) == 100 and np.abs(data.obs[-1, :3] - first[:3]).max() > 0.02


def test_dagger_through_the_cli_aggregates_labels_each_round(lfd):
    result = lfd("train", "algo=dagger", "env=fetch_reach", "trainer.total_steps=300", "algo.episodes_per_iteration=2",
                 "algo.initial_expert_episodes=1", "algo.initial_updates=100", "algo.updates_per_iteration=100",
                 "trainer.eval_episodes=2")
    assert result.code == 0, result.err
    events = [json.loads(x) for x in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    labels = [e["expert_labels"] for e in events if "eval/return" in e]
    assert labels == [50, 150, 250]
    betas = [e["dagger/beta"] for e in events if "dagger/beta" in e and "eval/return" in e]
    assert betas == [1.0, 0.5]


@pytest.mark.slow
def test_dagger_beats_bc_at_equal_expert_labels_on_pick_and_place(lfd, tmp_path, monkeypatch):
    """The benchmark's 100-demo row as a test (about 2 minutes: run with -m slow).

    BC gets 100 scripted demos (5,000 labels); DAgger gets 50 demos plus 49 labelled learner
    rollouts (4,900 labels). FetchPickAndPlace punishes BC's compounding errors at grasp time.
    At 10 demos (500 labels) neither works and BC is ahead (0.18 vs 0.06 in the benchmark).
    """
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=fetch_pick_and_place", "episodes=100").code == 0
    common = ["env=fetch_pick_and_place", "demos=fetch_pick_and_place/scripted-v0", "trainer.eval_episodes=50"]
    bc = lfd("train", "algo=bc", *common, "demos.episodes=100", "trainer.total_steps=5000")
    dagger = lfd("train", "algo=dagger", *common, "demos.episodes=50", "trainer.total_steps=10000",
                 "algo.episodes_per_iteration=6", "algo.initial_updates=2000", "algo.updates_per_iteration=1000")
    assert bc.code == dagger.code == 0, bc.err + dagger.err
    bc_final = final_eval(bc.run_dirs[0])
    dagger_run = [d for d in dagger.run_dirs if "dagger" in d.parts][0]
    dagger_final = final_eval(dagger_run)
    assert dagger_final["success_rate"] > bc_final["success_rate"], (dagger_final, bc_final)


def test_categorical_bc_clones_the_cartpole_expert(lfd, tmp_path, monkeypatch):
    result = clone(lfd, tmp_path, monkeypatch, "cartpole", 4, "trainer.total_steps=1000", "trainer.eval_episodes=5")
    assert final_eval(result.run_dir)["return_mean"] >= 475
    assert lfd("train", "algo=bc_rnn", "env=cartpole", "demos=cartpole/scripted-v0").code == 2
