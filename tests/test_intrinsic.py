"""The exploration-bonus seam (lfd/rewards/intrinsic): RND's novelty, the return-std normalisation,
checkpoints, and the bonus inside real runs of both loop families."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch
from conftest import read_jsonl
from omegaconf import OmegaConf

from lfd.config import IntrinsicConfig, RNDConfig
from lfd.rewards.intrinsic.rnd import RND
from lfd.rewards.intrinsic.term import IntrinsicTerm
from lfd.rewards.mix import RunningScale

STATE_DIM = 3


def rows_at(states: np.ndarray) -> dict:
    x = torch.as_tensor(states, dtype=torch.float32)
    return {"obs": x, "next_obs": x, "action": torch.zeros(len(x), 1), "terminated": torch.zeros(len(x))}


def make_term(seed: int = 0, **icfg) -> IntrinsicTerm:
    icfg = OmegaConf.structured(IntrinsicConfig(**icfg))
    bonus = RND(icfg.rnd, icfg, STATE_DIM, 1, True, torch.device("cpu"), seed)
    return IntrinsicTerm(bonus, icfg, 2, STATE_DIM, torch.device("cpu"), seed)


def familiar_and_novel(rng):
    """Visited states near the origin, and states the agent has never been near."""
    familiar = rng.normal(0.0, 0.3, size=(512, STATE_DIM))
    novel = rng.normal(0.0, 0.3, size=(256, STATE_DIM)) + np.array([3.0, -3.0, 3.0])
    return familiar, novel


def test_rnd_bonus_is_larger_on_novel_states_than_on_visited_ones():
    rng = np.random.default_rng(0)
    term = make_term()
    familiar, novel = familiar_and_novel(rng)
    for chunk in np.split(familiar, 256):  # the states arrive two envs at a time, as in a run
        term.observe(rows_at(chunk), np.zeros(2, bool))
    before = term.score(rows_at(familiar))[0].mean()
    term._train(term.states(rows_at(familiar)), 300)
    visited, unseen = term.score(rows_at(familiar))[0].mean(), term.score(rows_at(novel))[0].mean()
    assert visited < 0.2 * before  # the predictor learned the visited states
    assert unseen > 5 * visited


def test_the_predictor_trains_on_its_fraction_of_each_batch_only():
    term = make_term(rnd=RNDConfig(predictor_fraction=0.25))
    bonus = term.bonus
    seen = []
    original = bonus._error

    def spy(x):
        out = original(x)
        out.register_hook(lambda g: seen.append((g != 0).float().mean().item()))
        return out

    bonus._error = spy
    bonus.update(rows_at(np.random.default_rng(0).normal(size=(4000, STATE_DIM))))
    assert seen and abs(seen[0] - 0.25) < 0.03


def test_normalisation_keeps_the_bonus_scale_bounded_whatever_the_raw_scale():
    # Raw bonuses 1e-4 and 1e4: after normalisation both give a bonus of the same order.
    scored = []
    for raw_scale in (1e-4, 1e4):
        term = make_term(normalize_window=2000)
        term.bonus.reward = lambda rows, s=raw_scale: s * (1.0 + rows["next_obs"][:, 0].abs())
        states = np.random.default_rng(1).normal(size=(2000, STATE_DIM))
        for chunk in np.split(states, 1000):
            term.observe(rows_at(chunk), np.zeros(2, bool))
        scored.append(term.score(rows_at(states))[0].mean())
    assert 1e-3 < scored[0] < 1.0 and scored[0] == pytest.approx(scored[1], rel=1e-3)


def test_the_normalising_window_forgets_an_untrained_start():
    moments = RunningScale(window=100)
    moments.update(np.full(100, 1000.0) * np.random.default_rng(0).normal(size=100))
    for _ in range(50):
        moments.update(np.random.default_rng(1).normal(size=100))
    assert moments.std < 5.0  # the 1000-sized start has faded; without a window it would stay ~ 140
    unwindowed = RunningScale()
    unwindowed.update(np.full(100, 1000.0) * np.random.default_rng(0).normal(size=100))
    for _ in range(50):
        unwindowed.update(np.random.default_rng(1).normal(size=100))
    assert unwindowed.std > 50.0


def through_a_checkpoint(state: dict) -> dict:
    """Saved and loaded as lfd's checkpoints are (tensors only: weights_only=True)."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def test_state_round_trip_gives_identical_scores_and_updates():
    rng = np.random.default_rng(2)
    term = make_term(seed=3)
    states = rng.normal(size=(64, STATE_DIM))
    for chunk in np.split(states, 32):
        term.observe(rows_at(chunk), np.array([False, True]))
    term._train(term.states(rows_at(states)), 5)
    copy = make_term(seed=99)  # another random target: the loaded state must replace it
    copy.load_state_dict(through_a_checkpoint(term.state_dict()))
    probe = rows_at(rng.normal(size=(16, STATE_DIM)))
    np.testing.assert_array_equal(term.score(probe)[0], copy.score(probe)[0])
    assert term._train(term.states(rows_at(states)), 3) == copy._train(copy.states(rows_at(states)), 3)
    np.testing.assert_array_equal(term.score(probe)[0], copy.score(probe)[0])


def test_goal_envs_bonus_reads_the_state_without_the_goal():
    term = make_term()
    x = torch.randn(5, STATE_DIM + 2)  # a policy input: state ++ desired goal
    rows = {"obs": x, "next_obs": x, "action": torch.zeros(5, 1), "terminated": torch.zeros(5)}
    other_goal = {**rows, "next_obs": torch.cat([x[:, :STATE_DIM], torch.randn(5, 2)], 1)}
    np.testing.assert_array_equal(term.score(rows)[0], term.score(other_goal)[0])


# --------------------------------------------------------------------------- in real runs
TINY_DQN = ["algo=dqn", "env=cartpole", "trainer.total_steps=600", "algo.learning_starts=200",
            "trainer.eval_every=300", "trainer.eval_episodes=2", "trainer.log_every=100", "model=mlp_small"]


def test_a_bonus_of_weight_zero_leaves_the_run_identical(lfd, tmp_path):
    plain = lfd("train", *TINY_DQN, runs_root=tmp_path / "a")
    zero = lfd("train", *TINY_DQN, "reward.bonus=rnd", "reward.bonus_weight=0", runs_root=tmp_path / "b")
    assert plain.code == 0 and zero.code == 0, zero.err
    strip = [{k: v for k, v in row.items() if k not in ("wall_time", "sps")}
             for row in read_jsonl(plain.run_dir / "metrics.jsonl")]
    assert strip == [{k: v for k, v in row.items() if k not in ("wall_time", "sps")}
                     for row in read_jsonl(zero.run_dir / "metrics.jsonl")]


def test_off_policy_runs_log_the_intrinsic_term_and_it_changes_what_is_learnt(lfd, tmp_path):
    plain = lfd("train", *TINY_DQN, runs_root=tmp_path / "a")
    bonus = lfd("train", *TINY_DQN, "reward.bonus=rnd", "reward.bonus_weight=1", runs_root=tmp_path / "b")
    assert bonus.code == 0, bonus.err
    rows = [r for r in read_jsonl(bonus.run_dir / "metrics.jsonl") if "train/reward/intrinsic" in r]
    assert rows and all(r["train/reward/intrinsic"] > 0 for r in rows)
    assert all(r["train/reward/total"] > r["train/reward/task"] for r in rows)  # CartPole's task reward is 1
    assert "train/intrinsic/rnd_loss" in rows[-1]
    q = [r["train/q"] for r in read_jsonl(plain.run_dir / "metrics.jsonl") if "train/q" in r]
    q_bonus = [r["train/q"] for r in rows if "train/q" in r]
    assert q != q_bonus


def test_on_policy_resume_restores_the_bonus_state(lfd):
    args = ["algo=ppo", "env=cartpole", "algo.n_steps=64", "algo.batch_size=32", "algo.epochs=1",
            "trainer.total_steps=128", "trainer.checkpoint_every=64", "trainer.eval_every=0",
            "trainer.eval_episodes=1", "reward.bonus=rnd", "model=mlp_small"]
    first = lfd("train", *args)
    assert first.code == 0, first.err
    saved = torch.load(first.run_dir / "checkpoints" / "step_128" / "state.pt", weights_only=True)
    term = saved["reward"]["terms"]["intrinsic"]
    assert float(term["moments"]["stats"][0]) == 128  # every collected step extended the normaliser
    resumed = lfd("train", f"resume={first.run_dir}", "trainer.total_steps=192")
    assert resumed.code == 0, resumed.err
    after = torch.load(first.run_dir / "checkpoints" / "step_192" / "state.pt", weights_only=True)
    assert float(after["reward"]["terms"]["intrinsic"]["moments"]["stats"][0]) == 192  # continued, not restarted
    # The random target is the run's: a resumed run keeps it (a fresh one would be another net).
    for name, tensor in term["bonus"]["target"].items():
        assert torch.equal(tensor, after["reward"]["terms"]["intrinsic"]["bonus"]["target"][name])


@pytest.mark.parametrize("args, message", [
    (["reward.bonus=curiosity"], "unknown reward.bonus 'curiosity'"),
    (["reward.bonus=rnd", "reward.bonus_weight=-0.5"], "reward.bonus_weight must be >= 0"),
    (["reward.bonus=rnd", "reward.intrinsic.rnd.predictor_fraction=0"], "predictor_fraction must be > 0"),
    (["reward.bonus=rnd", "reward.intrinsic.value_head=two"], "unknown reward.intrinsic.value_head 'two'"),
    (["algo=sac", "env=pendulum", "reward.bonus=rnd", "reward.intrinsic.value_head=separate"],
     "reward.intrinsic.value_head=separate is for on-policy algorithms"),
])
def test_bad_bonus_settings_are_one_line_errors(lfd, args, message):
    result = lfd("train", "algo=ppo", "env=cartpole", *args)
    assert result.code != 0
    assert message in result.err and "Traceback" not in result.err


class _Rollout:
    """What RewardMix.on_rollout reads of an on-policy rollout: flat fields, collected values, task rewards."""

    def __init__(self, states: np.ndarray):
        self.rows = {k: v.numpy() for k, v in rows_at(states).items()}
        self.collected, self.task_reward = {}, np.zeros((len(states) // 2, 2), np.float32)

    def flat(self, key):
        return self.rows[key]


def test_an_on_policy_rollout_is_scored_by_the_bonus_as_it_was_when_visited_then_trained_on():
    import copy

    from lfd.rewards.mix import RewardMix

    rng = np.random.default_rng(0)
    familiar, novel = familiar_and_novel(rng)
    term = make_term()
    term._train(term.states(rows_at(familiar)), 300)  # earlier rollouts visited the familiar states
    rollout_states = np.concatenate([familiar[:256], novel])
    as_visited = copy.deepcopy(term).score(rows_at(rollout_states))[0]
    mix = RewardMix({}, {"task": 1.0}, False, torch.device("cpu"))
    mix.add_term("intrinsic", term, 1.0, self_normalised=True)
    total, _ = mix.on_rollout(_Rollout(rollout_states), agent=None)
    np.testing.assert_allclose(total.reshape(-1), as_visited, rtol=1e-5)  # task reward 0: the bonus alone
    assert total.reshape(-1)[256:].mean() > 3 * total.reshape(-1)[:256].mean()  # the novel half still stands out
    after = term.score(rows_at(rollout_states))[0]
    assert after[256:].mean() < 0.5 * as_visited[256:].mean()  # and then the predictor trained on them


@pytest.mark.parametrize("args, message", [
    (["algo=dqfd", "env=cartpole", "reward.bonus=rnd"], "algo.n_step_loss=10 (dqfd's J_n) sums the stored task"),
    (["algo=sac", "env=pendulum", "reward.bonus=count", "algo.replay.n_step=3"], "set algo.replay.n_step=1"),
    (["algo=ddpgfd", "env=pendulum", "reward=mix", "demos=pendulum/x-v0"], "set algo.n_step_loss=1, or reward=task"),
])
def test_a_rescored_reward_with_n_step_returns_is_refused_in_one_line(lfd, args, message):
    """An n-step return sums the stored task rewards; a bonus or a mix rescores one step only."""
    result = lfd("train", *args)
    assert result.code == 2 and message in result.err and result.err.strip().count("\n") == 0, result.err


def test_a_separate_intrinsic_head_learns_the_bonus_apart_from_the_task():
    """reward.intrinsic.value_head=separate: V_E's target holds the task's reward only, stopped at
    terminations; V_I's holds the bonus, run through them; the advantage is A_E + A_I."""
    from types import SimpleNamespace

    from lfd.algos.ppo import PPO
    from lfd.config import ModelConfig, PPOConfig
    from lfd.data.rollout import Rollout, gae, stream_gae
    from lfd.loops.on_policy import OnPolicyLoop
    from lfd.models.normalizer import RunningNormalizer

    torch.manual_seed(0)
    agent = PPO(OmegaConf.structured(PPOConfig()), OmegaConf.structured(ModelConfig(hidden=[8])), STATE_DIM, 2,
                RunningNormalizer(STATE_DIM, enabled=False), torch.device("cpu"), discrete=True, intrinsic_value=True)
    rng = np.random.default_rng(0)
    rollout = Rollout(4, 1, STATE_DIM, 1)
    states = rng.normal(size=(6, 1, STATE_DIM)).astype(np.float32)  # 0..3 the rollout, 4 a final one, 5 after
    for step in range(4):
        ended = step == 1  # the episode terminates after step 1; step 2 starts from a reset (states[2])
        nxt = states[4] if ended else states[step + 1]
        rollout.add(states[step], np.zeros((1, 1)), np.zeros(1), agent.value(torch.from_numpy(states[step])).numpy(),
                    np.ones(1), nxt, np.array([float(ended)]), np.array([float(ended)]))
    task, bonus = np.ones((4, 1), np.float32), np.array([[0.5], [0.25], [2.0], [1.0]], np.float32)
    rollout.reward, rollout.intrinsic_reward = task + bonus, bonus
    loop = SimpleNamespace(agent=agent, algo=agent.cfg, obs=states[5],
                           cfg=OmegaConf.create({"reward": {"intrinsic": {"gamma": 0.99}}}))
    for name in ("_values", "_intrinsic_advantage"):
        setattr(loop, name, getattr(OnPolicyLoop, name).__get__(loop))
    batch = OnPolicyLoop._batch(loop, rollout)

    v = lambda x, intrinsic=False: agent.value(torch.from_numpy(np.asarray(x)), intrinsic).numpy().reshape(-1, 1)  # noqa: E731
    next_e = v(rollout.next_obs[:, 0])
    adv_e = gae(task, rollout.value, next_e, rollout.terminated, rollout.done, agent.cfg.gamma, agent.cfg.gae_lambda)
    v_i = v(states[:4, 0], True)
    adv_i = stream_gae(bonus, v_i, v(states[5], True)[0], 0.99, agent.cfg.gae_lambda)
    np.testing.assert_allclose(batch.ret.numpy(), (adv_e + rollout.value).reshape(-1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(batch.ret_int.numpy(), (adv_i + v_i).reshape(-1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(batch.advantage.numpy(), (adv_e + adv_i).reshape(-1), rtol=1e-5, atol=1e-6)
    # the bonus flows back across the termination into step 1's V_I target, never into V_E's
    assert batch.ret_int[1] > bonus[1, 0] + 0.5 * bonus[2, 0] and batch.ret[1] == pytest.approx(1.0)
    losses = agent.update(batch)
    assert losses["value_loss_intrinsic"] > 0 and "value_loss" in losses


def test_a_separate_intrinsic_head_trains_checkpoints_and_resumes(lfd):
    args = ["algo=ppo", "env=cartpole", "algo.n_steps=64", "algo.batch_size=32", "algo.epochs=1",
            "trainer.total_steps=128", "trainer.checkpoint_every=64", "trainer.eval_every=0", "trainer.log_every=64",
            "trainer.eval_episodes=1", "reward.bonus=rnd", "reward.intrinsic.value_head=separate", "model=mlp_small"]
    first = lfd("train", *args)
    assert first.code == 0, first.err
    assert all("train/value_loss_intrinsic" in r for r in read_jsonl(first.run_dir / "metrics.jsonl") if "train/value_loss" in r)
    saved = torch.load(first.run_dir / "checkpoints" / "step_128" / "state.pt", weights_only=True)
    assert "vf_int" in saved["agent"]
    resumed = lfd("train", f"resume={first.run_dir}", "trainer.total_steps=192")
    assert resumed.code == 0, resumed.err
    after = torch.load(first.run_dir / "checkpoints" / "step_192" / "state.pt", weights_only=True)
    moved = [not torch.equal(saved["agent"]["vf_int"][k], after["agent"]["vf_int"][k]) for k in saved["agent"]["vf_int"]]
    assert any(moved)  # V_I went on training from its checkpoint
