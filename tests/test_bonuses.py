"""Exploration bonuses (reward.bonus): novelty, the normalisation's scale, exact checkpoints, and runs
through the CLI."""

from __future__ import annotations

import io

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from omegaconf import OmegaConf

from conftest import final_eval, read_jsonl
from lfd.config import IntrinsicConfig
from lfd.rewards.intrinsic import BONUSES
from lfd.rewards.intrinsic.term import IntrinsicTerm
from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

STATE, ACT = 4, 2
# (bonus, its overrides): every bonus, and the count bonus's learned hash
CASES = {"rnd": ("rnd", {}), "icm": ("icm", {}), "disagreement": ("disagreement", {}),
         "count": ("count", {"warmup": 64}), "count_autoencoder": ("count", {"encoder": "autoencoder", "warmup": 64})}


def make_term(case: str, seed: int = 0, discrete: bool = False, num_envs: int = 4, **shared) -> IntrinsicTerm:
    name, overrides = CASES[case]
    icfg = OmegaConf.structured(IntrinsicConfig())
    icfg = OmegaConf.merge(icfg, {name: overrides, "batch_size": 64, **shared})
    act_dim = 3 if discrete else ACT
    bonus = BONUSES[name](icfg[name], icfg, STATE, act_dim, discrete, torch.device("cpu"), seed)
    return IntrinsicTerm(bonus, icfg, num_envs, STATE, torch.device("cpu"), seed)


def transitions(obs: torch.Tensor, generator: torch.Generator, discrete: bool = False) -> dict:
    """Rows of a fixed deterministic system: s' = s + 0.1 B a (discrete: a one-hot of 3 actions)."""
    n = obs.shape[0]
    mixing = torch.tensor([[1.0, 0.0, -1.0], [0.0, 1.0, 1.0], [0.5, -0.5, 0.0], [1.0, 1.0, 0.0]])
    if discrete:
        index = torch.randint(0, 3, (n,), generator=generator)
        action, effect = index.float()[:, None], torch.nn.functional.one_hot(index, 3).float()
    else:
        action = torch.rand(n, ACT, generator=generator) * 2 - 1
        effect = torch.cat([action, torch.zeros(n, 1)], -1)
    return {"obs": obs, "action": action, "next_obs": obs + 0.1 * effect @ mixing.T,
            "terminated": torch.zeros(n)}


@pytest.mark.parametrize("case", CASES)
def test_novel_states_score_higher_than_the_states_trained_on(case):
    """Observe and train on a few states near 0; states far away (random signs, ~30 whitened stds,
    clipped to 5) then carry a larger bonus. (The learned hash's counts follow its current code: the
    last round counts under the trained autoencoder.)"""
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(1)
    term = make_term(case)
    familiar = transitions(torch.randn(64, STATE, generator=g) * 0.1, g)
    for updates in (150, 150, 0):  # the same 64 transitions over and over, 4 envs a step; trained in between
        for _ in range(8):
            for i in range(0, 64, 4):
                term.observe({k: v[i:i + 4] for k, v in familiar.items()}, np.zeros(4, bool))
        if updates:
            term._train(familiar, updates)
    signs = torch.randint(0, 2, (64, STATE), generator=g).float() * 2 - 1
    novel = signs * 3.0 + torch.randn(64, STATE, generator=g) * 0.1
    seen = term.bonus.reward(familiar).mean().item()
    new = term.bonus.reward(transitions(novel, g)).mean().item()
    assert new > 2.0 * seen, (seen, new)
    if case == "count":
        assert new == pytest.approx(1.0, abs=0.1)  # all but a few never seen: 1 / sqrt(1)


class Scaled:
    """A stand-in bonus: |N(0, 1)| times a magnitude the test sets."""

    def __init__(self):
        self.magnitude, self.generator = 1.0, torch.Generator().manual_seed(0)

    def reward(self, rows):
        return self.magnitude * torch.randn(rows["obs"].shape[0], generator=self.generator).abs()


def test_normalisation_keeps_the_scored_bonus_on_one_scale_whatever_the_raw_magnitude():
    """Raw bonuses over 8 orders of magnitude score about the same once the return's std has caught
    up, and never more than about sqrt(window / envs) even right after a jump up. A jump up is caught
    within a few windows; a fall is slower (the old variance, swollen by the return's ramp down,
    fades as exp(-returns / window)): a 100x fall takes about 20 windows here."""
    window, envs = 2000, 4
    icfg = OmegaConf.structured(IntrinsicConfig(normalize_window=window))
    bonus = Scaled()
    term = IntrinsicTerm(bonus, icfg, envs, STATE, torch.device("cpu"), 0)
    rows = {"obs": torch.zeros(envs, STATE), "next_obs": torch.zeros(envs, STATE), "action": torch.zeros(envs, ACT),
            "terminated": torch.zeros(envs)}
    settled, highest = {}, 0.0
    for magnitude, steps in ((1e-4, 2000), (1.0, 2000), (1e4, 2000), (1e2, 10_000)):
        bonus.magnitude = magnitude
        for _ in range(steps):  # 4 returns a step: 4 windows, or 20
            term.observe(rows, np.zeros(envs, bool))
            highest = max(highest, float(term.score(rows)[0].max()))
        scored, metrics = term.score({k: v.repeat(64, *[1] * (v.dim() - 1)) for k, v in rows.items()})
        settled[magnitude] = scored.mean()
        assert metrics["reward/intrinsic_raw"] == pytest.approx(magnitude * 0.8, rel=0.3)
    values = np.array(list(settled.values()))
    assert np.all((values > 0.02) & (values < 1.0)), settled  # |N(0,1)| / std of its return: about 0.1
    assert values.max() / values.min() < 4.0, settled  # a window holds only ~20 independent returns here
    assert highest < 2 * np.sqrt(window / envs), highest


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("case", CASES)
def test_a_checkpoint_restores_identical_rewards_and_an_identical_next_update(case, discrete):
    g = torch.Generator().manual_seed(2)
    term = make_term(case, discrete=discrete)
    for _ in range(30):
        term.observe(transitions(torch.randn(4, STATE, generator=g), g, discrete), np.zeros(4, bool))
    rollout = transitions(torch.randn(128, STATE, generator=g), g, discrete)
    term.train_on_rollout(rollout, None)
    buffer = io.BytesIO()
    torch.save(term.state_dict(), buffer)  # as a checkpoint does
    buffer.seek(0)
    fresh = make_term(case, seed=5, discrete=discrete)  # another seed: everything must come from the state
    fresh.load_state_dict(torch.load(buffer, weights_only=True))
    probe = transitions(torch.randn(256, STATE, generator=g) * 2, g, discrete)
    assert probe["action"].shape == ((256, 1) if discrete else (256, ACT))
    a, b = term.score(probe), fresh.score(probe)
    assert a[0].shape == (256,)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]
    assert term.train_on_rollout(rollout, None) == fresh.train_on_rollout(rollout, None)
    np.testing.assert_array_equal(term.score(probe)[0], fresh.score(probe)[0])
    step = transitions(torch.randn(4, STATE, generator=g), g, discrete)
    term.observe(step, np.zeros(4, bool))
    fresh.observe(step, np.zeros(4, bool))
    np.testing.assert_array_equal(term.discounted, fresh.discounted)


def test_counts_freeze_their_whitening_after_the_warmup_and_drop_the_earlier_counts():
    term = make_term("count")  # warmup 64
    g = torch.Generator().manual_seed(3)
    bonus = term.bonus
    for _ in range(15):  # 60 states: still warming up
        bonus.observe(transitions(torch.randn(4, STATE, generator=g), g), None)
    assert not bonus.frozen and sum(bonus.counts.values()) == 60
    bonus.observe(transitions(torch.randn(4, STATE, generator=g), g), None)  # the 64th: frozen, counted afresh
    assert bonus.frozen and sum(bonus.counts.values()) == 4
    mean = bonus.whiten.mean.copy()
    same = transitions(torch.ones(1, STATE) * 3.0, g)  # one state, far from the random ones' cells
    for _ in range(9):
        bonus.observe(same, None)
    np.testing.assert_array_equal(bonus.whiten.mean, mean)
    assert bonus.reward(same).tolist() == pytest.approx([1 / 3])  # seen 9 times: 1 / sqrt(9)


def run_without_timing(run_dir) -> list[dict]:
    events = read_jsonl(run_dir / "metrics.jsonl")
    return [{k: v for k, v in e.items() if k not in ("wall_time", "sps")} for e in events]


def test_a_bonus_of_weight_zero_changes_nothing_and_a_weighted_one_is_logged(lfd, tmp_path):
    common = ("train", "algo=dqn", "env=cartpole", "preset=smoke", "trainer.total_steps=200",
              "trainer.eval_every=0")
    plain = lfd(*common, runs_root=tmp_path / "plain")
    zero = lfd(*common, "reward.bonus=icm", "reward.bonus_weight=0", runs_root=tmp_path / "zero")
    assert plain.code == 0 and zero.code == 0, zero.err
    assert run_without_timing(plain.run_dir) == run_without_timing(zero.run_dir)
    assert not any("reward/intrinsic" in k for e in read_jsonl(zero.run_dir / "metrics.jsonl") for k in e)
    weighted = lfd(*common, "reward.bonus=icm", runs_root=tmp_path / "icm")
    assert weighted.code == 0, weighted.err
    last = [e for e in read_jsonl(weighted.run_dir / "metrics.jsonl") if "sps" in e][-1]
    assert last["train/reward/intrinsic"] > 0 and "train/intrinsic/icm_forward_loss" in last


def test_resume_continues_the_counts_exactly(lfd):
    """warmup=0 (no whitening): every env step adds one count, before and after the resume."""
    first = lfd("train", "algo=ppo", "env=pendulum", "preset=smoke", "reward.bonus=count",
                "reward.intrinsic.count.warmup=0", "trainer.eval_every=0")
    assert first.code == 0, first.err
    run = first.run_dir
    state, _, _ = load_checkpoint(resolve_checkpoint(run))
    steps = state["counters"]["step"]
    assert int(state["reward"]["terms"]["intrinsic"]["bonus"]["counts"].sum()) == steps
    resumed = lfd("train", f"resume={run}", "trainer.total_steps=500")
    assert resumed.code == 0, resumed.err
    state, _, _ = load_checkpoint(resolve_checkpoint(run))
    assert state["counters"]["step"] > steps
    assert int(state["reward"]["terms"]["intrinsic"]["bonus"]["counts"].sum()) == state["counters"]["step"]


@pytest.mark.parametrize("overrides, message", [
    (["reward.bonus=curiosity"], "unknown reward.bonus 'curiosity'; valid: count, disagreement, episodic, icm, none, rnd"),
    (["reward.bonus=rnd", "reward.bonus_weight=-1"], "reward.bonus_weight must be >= 0, got -1"),
    (["reward.bonus=count", "reward.intrinsic.count.encoder=pixels"],
     "unknown reward.intrinsic.count.encoder 'pixels'; valid: autoencoder, raw"),
    (["reward.bonus=disagreement", "reward.intrinsic.disagreement.members=1"],
     "reward.intrinsic.disagreement.members must be >= 2"),
])
def test_bad_bonus_settings_are_one_line_errors(lfd, overrides, message):
    result = lfd("train", "algo=dqn", "env=cartpole", "preset=smoke", *overrides)
    assert result.code == 2 and message in result.err, result.err
    assert len(result.err.strip().splitlines()) == 1, result.err


class Chain(gym.Env):
    """A chain of n states, one-hot observed: start at the left end, step left or right; reward 1 and
    the end of the episode only at the right end. Episodes last 2n steps: a random walk gets there
    in about 1 episode of 400 (n = 20)."""

    def __init__(self, n: int = 20, render_mode=None):
        self.n, self.position = n, 0
        self.observation_space = spaces.Box(0.0, 1.0, (n,), np.float32)
        self.action_space = spaces.Discrete(2)

    def _obs(self):
        return np.eye(self.n, dtype=np.float32)[self.position]

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.position = 0
        return self._obs(), {}

    def step(self, action):
        self.position = min(self.n - 1, self.position + 1) if action == 1 else max(0, self.position - 1)
        done = self.position == self.n - 1
        return self._obs(), float(done), done, False, {}


COUNTS = ["reward.bonus=count", "reward.intrinsic.count.warmup=0"]


@pytest.mark.parametrize("bonus, solved", [([], False), (COUNTS, True)], ids=["epsilon_greedy", "counts"])
def test_counts_solve_a_sparse_chain_that_epsilon_greedy_does_not(lfd, bonus, solved):
    """DQN, 5000 steps on the 20-state chain: seeds 0, 1, 2 all reach the end greedily with
    reward.bonus=count (weight 0.1); without it seeds 0 and 1 do not and seed 2 does (measured on an
    AMD EPYC machine; seed 0 here). At 3000 steps counts passed on another machine and failed on that
    one: float differences across CPUs move a greedy policy that has only just formed, so the budget
    leaves a margin (and neither algo.train_every=2 nor model=mlp_small keeps seed 0 solved). The two
    runs are two tests, so the suite's workers run them side by side."""
    if "LfdTestChain-v0" not in gym.registry:
        gym.register("LfdTestChain-v0", entry_point=Chain, max_episode_steps=40)
    result = lfd("train", "algo=dqn", "env=gym", "env.id=LfdTestChain-v0", "trainer.total_steps=5000",
                 "trainer.eval_every=0", "trainer.eval_episodes=1", "trainer.log_every=1000",
                 "trainer.checkpoint_every=0", "algo.learning_starts=200", "algo.exploration_steps=1500",
                 "algo.target_update_every=100", "algo.batch_size=64", *bonus)
    assert result.code == 0, result.err
    final = final_eval(result.run_dir)
    assert final["return_mean"] == (1.0 if solved else 0.0)
    if solved:
        assert final["length_mean"] == 19  # straight there
