"""`demos=<id>` seeds D_env for algo=pets (its TransitionData) and algo=mbpo (its real replay): the
first model fit is on the demos' transitions plus the run's own."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import read_jsonl

SMALL_MODEL = ["dynamics.hidden=32", "dynamics.layers=2", "dynamics.epochs=10", "dynamics.members=3",
               "dynamics.elites=2"]
PETS = ["algo=pets", "env=inverted_pendulum", "env.max_episode_steps=30", "trainer.total_steps=60",
        "algo.random_steps=30", "algo.train_every=30", "trainer.eval_episodes=1", "trainer.log_every=30",
        "algo.population=30", "algo.elites=5", "algo.iterations=2", "algo.particles=2", "algo.horizon=6",
        *SMALL_MODEL]
MBPO = ["algo=mbpo", "env=inverted_pendulum", "preset=smoke", "trainer.total_steps=200", "trainer.eval_every=0",
        "trainer.log_every=100", "trainer.eval_episodes=1", *SMALL_MODEL]
DATASET = "inverted_pendulum/random-v0"


@pytest.fixture
def demos(lfd):
    """A few random-action InvertedPendulum episodes (short: the pole falls in ~5-10 steps)."""
    assert lfd("demos", "collect", "env=inverted_pendulum", "expert=random", "episodes=4", f"dataset={DATASET}",
               "success_only=false").code == 0
    from lfd.data.demos import load_demos

    return load_demos(DATASET, gym.make("InvertedPendulum-v5"))


def first_fit_rows(run_dir) -> int:
    return next(row["train/model_rows"] for row in read_jsonl(run_dir / "metrics.jsonl") if "train/model_rows" in row)


def test_pets_demos_seed_the_data_of_its_first_fit(lfd, tmp_path, demos):
    plain = lfd("train", *PETS, runs_root=tmp_path / "plain")
    seeded = lfd("train", *PETS, f"demos={DATASET}", runs_root=tmp_path / "seeded")
    assert plain.code == 0 and seeded.code == 0, plain.err + seeded.err
    assert first_fit_rows(plain.run_dir) == 30  # the random steps
    assert first_fit_rows(seeded.run_dir) == 30 + len(demos) and len(demos) > 10
    data = torch.load(seeded.run_dir / "checkpoints" / "step_60" / "state.pt", weights_only=True)["agent"]["data"]
    assert data["obs"].shape[0] == 60 + len(demos)
    np.testing.assert_allclose(data["obs"][:len(demos)].numpy(), demos.obs, rtol=0, atol=1e-6)
    np.testing.assert_allclose(data["next_obs"][:len(demos)].numpy(), demos.next_obs, rtol=0, atol=1e-6)
    np.testing.assert_allclose(data["action"][:len(demos)].numpy(), demos.actions, rtol=0, atol=1e-6)
    assert "its data starts with" in (seeded.run_dir / "train.log").read_text()


def test_mbpo_demos_seed_the_real_replay_of_its_first_fit(lfd, tmp_path, demos):
    from lfd.runs.checkpoint import load_checkpoint

    plain = lfd("train", *MBPO, runs_root=tmp_path / "plain")
    seeded = lfd("train", *MBPO, f"demos={DATASET}", runs_root=tmp_path / "seeded")
    assert plain.code == 0 and seeded.code == 0, plain.err + seeded.err
    assert first_fit_rows(seeded.run_dir) == first_fit_rows(plain.run_dir) + len(demos)
    _, _, replay = load_checkpoint(seeded.run_dir / "checkpoints" / "step_200", with_replay=True)
    obs = replay["obs"][:, 0].numpy()  # one env: row i is transition i
    assert obs.shape[0] == 200 + len(demos)
    np.testing.assert_allclose(obs[:len(demos)], demos.obs, rtol=0, atol=1e-6)
    # actions are stored in the networks' [-1, 1] units: InvertedPendulum's bounds are +-3
    np.testing.assert_allclose(replay["action"][:len(demos), 0].numpy(), demos.actions / 3.0, rtol=0, atol=1e-6)
    assert "D_env starts with" in (seeded.run_dir / "train.log").read_text()


@pytest.mark.parametrize("reward", [["reward=imitation"], ["reward=mix", "reward.lam=0.5"]])
def test_mbpo_learns_from_a_gail_reward_whose_demos_stay_out_of_d_env(lfd, tmp_path, demos, reward):
    """Zhu et al.'s reward for MBPO: SAC's batches (model rows included) are rescored by the
    discriminator, which trains on real rows against the demos; the demos are its expert rows and do
    not seed D_env (there they would be called the policy's)."""
    from lfd.runs.checkpoint import load_checkpoint

    result = lfd("train", *MBPO, f"demos={DATASET}", *reward, "reward.discriminator.update_every=50",
                 runs_root=tmp_path)
    assert result.code == 0, result.err
    train = [row for row in read_jsonl(result.run_dir / "metrics.jsonl") if "train/reward/imitation" in row]
    assert train and "train/disc_loss" in train[-1] and "train/model_share" in train[-1], train
    assert first_fit_rows(result.run_dir) == 100  # the run's own steps only (smoke: the first fit at 100)
    _, _, replay = load_checkpoint(result.run_dir / "checkpoints" / "step_200", with_replay=True)
    assert replay["obs"].shape[0] == 200
    assert "they do not seed D_env" in (result.run_dir / "train.log").read_text()


def test_a_known_dynamics_planner_refuses_demos_in_one_line(lfd, demos):
    result = lfd("train", "algo=lqr", "env=inverted_pendulum", f"demos={DATASET}")
    assert result.code == 2 and "algo lqr plans on known dynamics and learns nothing from data" in result.err
    assert result.err.strip().count("\n") == 0, result.err


def test_prefill_splits_transitions_over_env_columns_and_refuses_overflow():
    from lfd.data.storage import ReplayStorage
    from lfd.errors import LfdError

    storage = ReplayStorage(capacity=20, num_envs=2, obs_shape=(1,), act_dim=1)
    rows = {"obs": np.arange(7, dtype=np.float32)[:, None], "action": np.zeros((7, 1)), "reward": np.arange(7.0),
            "next_obs": np.arange(7, dtype=np.float32)[:, None] + 1, "terminated": np.zeros(7)}
    assert storage.prefill(rows) == 6 and storage.rows_written == 3 and len(storage) == 6
    assert storage.fields["obs"][:3, :, 0].tolist() == [[0, 3], [1, 4], [2, 5]]
    assert (storage.ep_end[:3] == 3).all() and (storage.current_start == 3).all()
    with pytest.raises(LfdError, match="empty replay buffer"):
        storage.prefill(rows)
    with pytest.raises(LfdError, match="do not fit algo.replay.capacity"):
        ReplayStorage(capacity=4, num_envs=1, obs_shape=(1,), act_dim=1).prefill(rows)
