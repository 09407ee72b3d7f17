"""MBPO (lfd/algos/mbpo.py, lfd/loops/mbpo.py): model rollouts, the batch mixer, the rollout-length
schedule, and algo=mbpo through the CLI (metrics, learning, checkpoints, resume, lfd eval, bad input)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from lfd.algos.mbpo import MixedSampler, ModelBuffer, model_rollouts, rollout_length, termination_for
from lfd.config import EnsembleDynamicsConfig
from lfd.data.samplers import UniformSampler
from lfd.data.storage import ReplayStorage
from lfd.dynamics import build_dynamics
from lfd.envs.known import inverted_pendulum_done

SMALL_MODEL = ["dynamics.hidden=32", "dynamics.layers=2", "dynamics.epochs=15", "dynamics.members=3",
               "dynamics.elites=2"]


class TiltingModel:
    """A stand-in model: every step tilts the pole (obs[1]) by 0.1 rad and pays reward 1."""

    elite_count = 2

    def new_assignment(self, rows, generator=None):
        return torch.zeros(rows, dtype=torch.long)

    def propagate(self, states, actions, assignment, generator=None, sample_reward=False):
        return states + torch.tensor([0.0, 0.1, 0.0, 0.0]), torch.ones(len(states))


def zero_policy(obs):
    return torch.zeros(len(obs), 1)


# ------------------------------------------------------------------------------- rollouts
def test_model_rollouts_have_the_right_shapes_on_the_ensemble():
    torch.manual_seed(0)
    model = build_dynamics(EnsembleDynamicsConfig(hidden=16, layers=1, members=3, elites=2),
                           gym.make("InvertedPendulum-v5"))
    start = torch.zeros(20, 4)
    out = model_rollouts(model, zero_policy, start, steps=3)
    assert out["obs"].shape == (60, 4) and out["next_obs"].shape == (60, 4) and out["action"].shape == (60, 1)
    assert out["reward"].shape == (60,) and out["terminated"].shape == (60,)
    assert not out["terminated"].any() and out["mean_length"] == 3.0
    # step t+1 starts where step t ended: the second step's obs are the first step's next_obs
    np.testing.assert_allclose(out["obs"][20:40], out["next_obs"][:20])


def test_model_rollouts_stop_rows_at_the_known_termination():
    start = torch.zeros(3, 4)
    start[:, 1] = torch.tensor([0.0, 0.05, 0.15])  # the angle passes 0.2 after 3, 2 and 1 steps
    out = model_rollouts(TiltingModel(), zero_policy, start, steps=5, terminated_fn=inverted_pendulum_done)
    assert len(out["obs"]) == 3 + 2 + 1  # each row stored up to and including its terminal step
    assert out["terminated"].sum() == 3
    assert np.all(np.abs(out["next_obs"][out["terminated"] == 1, 1]) > 0.2)
    assert np.all(np.abs(out["next_obs"][out["terminated"] == 0, 1]) <= 0.2)
    assert out["mean_length"] == pytest.approx(2.0)
    # no known termination: every row runs its k steps
    free = model_rollouts(TiltingModel(), zero_policy, start, steps=5, terminated_fn=None)
    assert len(free["obs"]) == 15 and not free["terminated"].any()


def test_a_known_reward_pays_model_rows_as_the_env_pays_real_ones():
    """Pendulum's reward from (s, a, s') with the policy's [-1, 1] actions (the env's are +-2) equals what
    the env paid; InvertedPendulum's row that terminates pays 0, as the env's does (a reward head does not)."""
    from lfd.algos.mbpo import reward_for, step_reward

    env = gym.make("Pendulum-v1")
    reward, _ = step_reward("Pendulum-v1", {}, env.action_space.low, env.action_space.high)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(40):
        unit = rng.uniform(-1, 1, size=1)
        next_obs, paid, *_ = env.step(2.0 * unit)
        rows.append((obs, unit, next_obs, paid))
        obs = next_obs
    s, a, s2, paid = (torch.as_tensor(np.array(x), dtype=torch.float32) for x in zip(*rows))
    np.testing.assert_allclose(reward(s, a, s2).numpy(), paid.numpy(), rtol=1e-4, atol=1e-4)

    start = torch.zeros(3, 4)
    start[:, 1] = torch.tensor([0.0, 0.05, 0.15])
    known, description = reward_for("auto", "InvertedPendulum-v5", {}, [-3.0], [3.0])
    assert "healthy" in description
    out = model_rollouts(TiltingModel(), zero_policy, start, steps=5, terminated_fn=inverted_pendulum_done,
                         reward_fn=known)
    assert out["reward"][out["terminated"] == 1].tolist() == [0.0] * 3
    assert out["reward"][out["terminated"] == 0].tolist() == [1.0] * 3
    assert reward_for("auto", "Hopper-v5", {}, [-1.0] * 3, [1.0] * 3) == (None, "the model's learned reward head")
    assert reward_for("learned", "InvertedPendulum-v5", {}, [-3.0], [3.0])[0] is None


def test_termination_is_known_for_inverted_pendulum_and_hopper_and_none_elsewhere():
    assert termination_for("auto", "InvertedPendulum-v5")[0] is inverted_pendulum_done
    assert termination_for("auto", "Hopper-v5")[0] is not None
    assert termination_for("auto", "Pendulum-v1")[0] is None
    assert termination_for("none", "Hopper-v5")[0] is None
    healthy_hopper = torch.tensor([[1.25, 0.0] + [0.0] * 9, [0.5, 0.0] + [0.0] * 9, [1.25, 0.3] + [0.0] * 9])
    assert termination_for("auto", "Hopper-v5")[0](healthy_hopper).tolist() == [False, True, True]


def test_hoppers_termination_follows_the_kwargs_the_env_was_made_with():
    import gymnasium as gym

    assert termination_for("auto", "Hopper-v5", {"terminate_when_unhealthy": False})[0] is None
    wide = termination_for("auto", "Hopper-v5", {"healthy_angle_range": [-0.5, 0.5]})[0]
    tilted = torch.tensor([[1.25, 0.3] + [0.0] * 9])
    assert wide(tilted).tolist() == [False] and termination_for("auto", "Hopper-v5")[0](tilted).tolist() == [True]
    # with x in the observation, the termination agrees with the env's own on the states it visits
    kwargs = {"exclude_current_positions_from_observation": False}
    done_fn = termination_for("auto", "Hopper-v5", kwargs)[0]
    env = gym.make("Hopper-v5", **kwargs)
    env.reset(seed=0)
    for _ in range(200):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert done_fn(torch.as_tensor(obs, dtype=torch.float32)[None]).item() == terminated
        if terminated or truncated:
            env.reset()


def test_rollout_length_follows_the_linear_schedule():
    schedule = [20_000, 100_000, 1, 15]
    assert [rollout_length(schedule, s) for s in (0, 20_000, 60_000, 100_000, 500_000)] == [1, 1, 8, 15, 15]
    assert rollout_length([0, 10_000, 1, 1], 5_000) == 1


# ---------------------------------------------------------------------------------- mixing
def filled_storages(rows: int = 300):
    storage = ReplayStorage(1000, 1, (4,), 1)
    for _ in range(rows):
        storage.add({"obs": np.zeros((1, 4)), "next_obs": np.zeros((1, 4)), "action": np.zeros((1, 1)),
                     "reward": np.ones(1), "terminated": np.zeros(1)}, np.array([False]))
    model = ModelBuffer(500, 4, 1)
    return storage, model


@pytest.mark.parametrize("ratio", [0.0, 0.05, 0.25, 1.0])
def test_the_mixer_draws_the_configured_real_share(ratio):
    storage, model = filled_storages()
    rng = np.random.default_rng(0)
    sampler = MixedSampler(UniformSampler(storage, rng), model, ratio, rng, "cpu")
    assert float(sampler.sample(200).reward.mean()) == 1.0 and sampler.model_share == 0.0  # no model rows yet
    model.add({"obs": np.zeros((50, 4)), "next_obs": np.zeros((50, 4)), "action": np.zeros((50, 1)),
               "reward": np.zeros(50), "terminated": np.zeros(50)})
    batch = sampler.sample(200)
    assert batch.obs.shape == (200, 4)
    assert float(batch.reward.sum()) == round(ratio * 200)  # real rows carry reward 1, model rows 0
    assert sampler.model_share == pytest.approx(1 - round(ratio * 200) / 200)


def test_the_model_buffer_is_a_ring():
    buffer = ModelBuffer(10, 1, 1)
    for start in (0, 6, 12):
        buffer.add({"obs": np.arange(start, start + 6, dtype=np.float32)[:, None], "next_obs": np.zeros((6, 1)),
                    "action": np.zeros((6, 1)), "reward": np.zeros(6), "terminated": np.zeros(6)})
    assert len(buffer) == 10 and sorted(buffer.fields["obs"][:, 0].tolist()) == list(range(8, 18))


def rows_from(start: int, n: int) -> dict:
    return {"obs": np.arange(start, start + n, dtype=np.float32)[:, None], "next_obs": np.zeros((n, 1)),
            "action": np.zeros((n, 1)), "reward": np.zeros(n), "terminated": np.zeros(n)}


def test_d_model_keeps_the_epochs_of_the_current_rollout_length_only():
    """Janner et al.'s code resizes D_model with k: at k = 1 of a 1-to-15 schedule it holds one epoch of
    rows, not the 15 a ring sized for k = 15 would keep; rows dropped stay dropped when k grows."""
    from types import SimpleNamespace

    from lfd.loops.mbpo import model_buffer_capacity, model_buffer_rows

    hopper = SimpleNamespace(rollout_batch=400, rollout_length=[20_000, 100_000, 1, 15], epoch_length=1000,
                             rollout_every=250, model_retain_epochs=1)
    assert model_buffer_rows(hopper, 1) == 1600 and model_buffer_capacity(hopper) == 24_000
    buffer = ModelBuffer(100, 1, 1)
    buffer.set_keep(10)
    for start in range(0, 40, 8):  # five rounds of 8 rows: 0..39
        buffer.add(rows_from(start, 8))
    rng = np.random.default_rng(0)
    drawn = buffer.sample(rng, 2000, "cpu").obs[:, 0].numpy()
    assert len(buffer) == 10 and set(drawn.tolist()) == set(range(30, 40))  # the newest 10 rows only
    buffer.set_keep(30)  # k grew: the ring keeps more from now on, but not the rows it had dropped
    buffer.add(rows_from(40, 8))
    assert len(buffer) == 18 and set(buffer.sample(rng, 4000, "cpu").obs[:, 0].numpy().tolist()) == set(range(30, 48))
    for start in range(48, 160, 8):  # past the capacity: the ring wraps and the newest 30 are kept
        buffer.add(rows_from(start, 8))
    assert len(buffer) == 30 and set(buffer.sample(rng, 4000, "cpu").obs[:, 0].numpy().tolist()) == set(range(130, 160))


def test_a_discriminator_learns_from_real_rows_while_sac_learns_from_model_rows():
    """reward=imitation|mix under MBPO: with real_ratio 0 SAC's batches are all model rows (reward 0 here),
    but the rows the discriminator is handed as the policy's are all real (reward 1)."""
    from types import SimpleNamespace

    from lfd.loops.mbpo import MBPOLoop

    storage, model = filled_storages()
    rng = np.random.default_rng(0)
    sampler = MixedSampler(UniformSampler(storage, rng), model, 0.0, rng, "cpu")
    model.add({"obs": np.zeros((50, 4)), "next_obs": np.zeros((50, 4)), "action": np.zeros((50, 1)),
               "reward": np.zeros(50), "terminated": np.zeros(50)})
    assert float(sampler.sample(64).reward.max()) == 0.0
    assert float(MBPOLoop.policy_rows(SimpleNamespace(sampler=sampler), 64).reward.min()) == 1.0


# ------------------------------------------------------------------------------- through the CLI
def test_mbpo_smoke_run_writes_model_metrics(lfd):
    result = lfd("train", "algo=mbpo", "env=inverted_pendulum", "preset=smoke", *SMALL_MODEL)
    assert result.code == 0, result.err
    rows = [json.loads(line) for line in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    train = [row for row in rows if "train/model_val_nll" in row]
    assert train, rows
    for key in ("train/model_train_nll", "train/model_val_mse", "train/model_train_mse", "train/rollout_length",
                "train/model_share", "train/model_buffer_size", "train/critic_loss"):
        assert key in train[-1], key
    assert train[-1]["train/model_share"] == pytest.approx(1 - round(0.05 * 32) / 32)
    assert train[-1]["train/model_buffer_size"] > 0
    log = (result.run_dir / "train.log").read_text()
    assert "terminate by InvertedPendulum-v5's own termination" in log
    # the smoke preset: 1 update x 32 rows x 0.95 model share x 100 steps per round / 64 rollouts of 1 step
    assert "SAC draws each model row about 47.5 times (k=1;" in log
    assert "reward: model rows: InvertedPendulum's healthy reward" in log


def test_mbpo_checkpoint_resume_and_eval_round_trip(lfd, tmp_path):
    args = ["algo=mbpo", "env=inverted_pendulum", "preset=smoke", "trainer.total_steps=200", *SMALL_MODEL]
    result = lfd("train", *args)
    assert result.code == 0, result.err
    run = result.run_dir
    state = torch.load(run / "checkpoints" / "step_200" / "state.pt", weights_only=True)
    assert state["model"]["net"]["head.weight"].shape[0] == 3 and bool(state["model"]["fitted"])
    assert int(state["mbpo"]["next_fit"]) == 200  # fits at 100, 200, ...: the one at 200 is the resumed run's first

    evaluated = lfd("eval", str(run), "episodes=1", f"out={tmp_path / 'evals'}")
    assert evaluated.code == 0, evaluated.err

    resumed = lfd("train", f"resume={run}", "trainer.total_steps=300")
    assert resumed.code == 0, resumed.err
    assert json.loads((run / "run.json").read_text())["step"] == 300
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    after = [row for row in rows if row["step"] == 300 and "train/model_buffer_size" in row]
    assert after and after[-1]["train/model_buffer_size"] > 0  # D_model regenerated after the resume
    final = torch.load(run / "checkpoints" / "step_300" / "state.pt", weights_only=True)
    assert int(final["mbpo"]["next_fit"]) == 300


@pytest.mark.parametrize("args, message", [
    (["algo=mbpo", "env=inverted_pendulum", "dynamics=none"], "algo mbpo rolls out a learned probabilistic ensemble"),
    (["algo=mbpo", "env=inverted_pendulum", "dynamics=mlp"], "dynamics=ensemble, not dynamics=mlp"),
    (["algo=mbpo", "env=inverted_pendulum", "algo.real_ratio=1.5"], "algo.real_ratio must be in [0, 1]"),
    (["algo=mbpo", "env=inverted_pendulum", "algo.real_ratio=-0.1"], "algo.real_ratio must be in [0, 1]"),
    (["algo=mbpo", "env=cartpole"], "algo mbpo needs continuous actions"),
    (["algo=mbpo", "env=inverted_pendulum", "algo.rollout_length=[0,100,1]"], "algo.rollout_length is [start_step"),
    (["algo=mbpo", "env=inverted_pendulum", "algo.termination=learned"], "algo.termination"),
    (["algo=mbpo", "env=inverted_pendulum", "algo.replay.sampler=per"], "algo.replay.sampler=uniform"),
    (["algo=mbpo", "env=inverted_pendulum", "reward=video"], "reward=video is fixed when a real transition"),
    (["algo=mbpo", "env=hopper", "algo.reward=known"], "algo.reward=known: lfd cannot compute Hopper-v5's reward"),
    (["algo=mbpo", "env=inverted_pendulum", "algo.reward=oracle"], "algo.reward"),
])
def test_bad_mbpo_input_is_one_line_and_leaves_no_run_dir(lfd, args, message):
    result = lfd("train", *args)
    assert result.code == 2, result.err
    assert message in result.err and result.err.strip().count("\n") == 0, result.err
    assert not result.runs_root.exists() or not any(result.runs_root.iterdir())


def test_mbpo_learns_to_balance_the_inverted_pendulum_beyond_random(lfd):
    # A weaker assertion than "beats SAC" (that needs thousands of steps, minutes on a CPU): random
    # actions hold the pole for ~5-10 steps; a few hundred MBPO steps hold it several times longer.
    result = lfd("train", "algo=mbpo", "env=inverted_pendulum", "trainer.total_steps=600", "trainer.eval_every=0",
                 "trainer.log_every=200", "trainer.eval_episodes=2", "algo.learning_starts=200",
                 "algo.updates_per_step=3", "algo.batch_size=64", "algo.model_train_every=200",
                 "algo.rollout_every=100", "algo.rollout_batch=200", *SMALL_MODEL)
    assert result.code == 0, result.err
    rows = [json.loads(line) for line in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert rows[0]["train/episode_length"] < 12  # the random warm-up
    assert rows[-1]["eval/return"] > 30, rows[-1]
