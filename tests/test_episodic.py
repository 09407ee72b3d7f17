"""Episodic curiosity through reachability (reward.bonus=episodic, lfd/rewards/intrinsic/episodic.py)."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import torch

from conftest import read_jsonl
from lfd.config import EpisodicConfig, IntrinsicConfig
from lfd.errors import LfdError
from lfd.rewards.intrinsic.episodic import EpisodicCuriosity, masked_percentile
from lfd.rewards.intrinsic.term import IntrinsicTerm
from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

ENVS, EPISODE = 2, 100


def rows_of(obs, next_obs) -> dict:
    obs, next_obs = (torch.as_tensor(np.asarray(x, np.float32)).reshape(-1, 2) for x in (obs, next_obs))
    return {"obs": obs, "next_obs": next_obs, "action": torch.zeros(obs.shape[0], 1),
            "terminated": torch.zeros(obs.shape[0])}


def walk(steps: int, seed: int):
    """Toy trajectories: per env a point drifting right by about 0.05 a step from a random start in
    [-1, 1], episodes of EPISODE steps; yields (rows, done) per env step."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-1, 1, ENVS)
    for t in range(steps):
        nxt = pos + 0.05 + 0.01 * rng.standard_normal(ENVS)
        done = np.full(ENVS, (t + 1) % EPISODE == 0)
        yield rows_of(np.stack([pos, np.zeros(ENVS)], 1), np.stack([nxt, np.zeros(ENVS)], 1)), done
        pos = np.where(done, rng.uniform(-1, 1, ENVS), nxt)


def make_bonus(**kw) -> EpisodicCuriosity:
    return EpisodicCuriosity(EpisodicConfig(**{"trajectory_steps": 1000, **kw}), IntrinsicConfig(), 2, 1, True,
                             "cpu", 0)


@pytest.fixture(scope="module")
def trained() -> dict:
    """The state of a bonus that observed 1000 steps of the toy walk and trained 300 steps on it."""
    bonus = make_bonus()
    for rows, done in walk(1000, seed=0):
        bonus.observe(rows, done)
    for _ in range(300):
        bonus.update({"obs": torch.zeros(128, 2)})
    return bonus.state_dict()


def loaded(state: dict) -> EpisodicCuriosity:
    bonus = make_bonus()
    bonus.load_state_dict(state)
    return bonus


def test_comparator_learns_reachability_on_a_toy_trajectory(trained):
    bonus = loaded(trained)
    # Held-out pairs from a fresh walk: k = 5 steps apart (reachable) vs 40 steps apart (not)
    xs = np.cumsum(np.full(200, 0.05)) + np.random.default_rng(1).uniform(-1, 1)
    obs = torch.tensor(np.stack([xs, np.zeros_like(xs)], 1), dtype=torch.float32)
    i = torch.arange(0, 150)
    with torch.no_grad():
        e = bonus._embedding(obs)
        near = torch.sigmoid(bonus._logit(e[i], e[i + 5]))
        far = torch.sigmoid(bonus._logit(e[i], e[i + 40]))
    accuracy = 0.5 * ((near > 0.5).float().mean() + (far < 0.5).float().mean())
    assert accuracy > 0.8, accuracy
    assert bonus.update({"obs": torch.zeros(128, 2)})["ec_accuracy"] > 0.8


def test_bonus_is_high_for_a_novel_observation_and_low_for_a_remembered_one(trained):
    bonus = loaded(trained)  # memories empty: fresh episodes
    here = [[0.0, 0.0], [0.0, 0.0]]
    bonus.observe(rows_of(here, here), np.zeros(ENVS, bool))  # the first obs seeds memory; the same obs again
    assert torch.all(bonus.reward(rows_of(here, here)) < 0.2)
    assert bonus.memory_count.tolist() == [1, 1]  # not novel: not added
    far = [[3.0, 0.0], [0.02, 0.0]]  # env 0 jumps far away, env 1 stays about where it was
    bonus.observe(rows_of(here, far), np.zeros(ENVS, bool))
    b = bonus.reward(rows_of(here, far))
    assert b[0] > 0.8 and b[1] < 0.2, b
    assert bonus.memory_count.tolist() == [2, 1]  # the novel one is remembered
    bonus.observe(rows_of(far, far), np.zeros(ENVS, bool))  # ... so revisiting it is no longer novel
    assert bonus.reward(rows_of(far, far))[0] < 0.2


def test_memory_is_full_then_replaces_and_resets_at_done():
    bonus = make_bonus(memory=3, novelty_threshold=0.0)  # every observation is novel enough
    for rows, _ in walk(5, seed=2):
        bonus.observe(rows, np.zeros(ENVS, bool))
    assert bonus.memory_count.tolist() == [3, 3]  # capped at `memory`: later entries replaced random ones
    bonus.observe(next(walk(1, seed=3))[0], np.array([True, False]))
    assert bonus.memory_count.tolist() == [0, 3]
    assert bonus.episode.tolist() == [1, 0]
    rows, _ = next(walk(1, seed=4))
    bonus.observe(rows, np.zeros(ENVS, bool))  # env 0's new episode: its first obs, then the reached one
    assert bonus.memory_count.tolist() == [2, 3]
    assert torch.allclose(bonus.memory[0, 0], bonus._embedding(rows["obs"][:1])[0].detach())


def test_masked_percentile_matches_numpy():
    values = torch.rand(3, 7, generator=torch.Generator().manual_seed(0))
    count = torch.tensor([1, 4, 7])
    got = masked_percentile(values, count, 0.9)
    want = [np.percentile(values[r, :c].numpy(), 90) for r, c in enumerate(count.tolist())]
    assert np.allclose(got.numpy(), want, atol=1e-6)


def test_reward_returns_the_collection_time_bonuses_of_a_rollout_in_order():
    bonus = make_bonus()
    steps, at_visit = [], []
    for rows, done in walk(30, seed=5):
        bonus.observe(rows, done)
        at_visit.append(bonus.reward(rows))  # the step just observed
        steps.append(rows)
        bonus.update({"obs": torch.zeros(64, 2)})  # the networks move on: stored bonuses do not
    rollout = {k: torch.cat([r[k] for r in steps]) for k in steps[0]}  # t-major: t * num_envs + env
    assert torch.equal(bonus.reward(rollout), torch.cat(at_visit))
    with pytest.raises(LfdError, match="latest observed steps"):  # not the latest steps: refused, not guessed
        bonus.reward({k: v[:4] for k, v in rollout.items()})


def test_intrinsic_term_normalises_the_collection_time_bonus_by_its_return_std():
    icfg = IntrinsicConfig()
    bonus = make_bonus()
    term = IntrinsicTerm(bonus, icfg, ENVS, 2, "cpu", 0)
    steps, raw, discounted = [], [], np.zeros(ENVS)
    for rows, done in walk(EPISODE * 2, seed=6):
        term.observe(rows, done)
        b = bonus.traj_bonus[:, (bonus.written - 1) % bonus.cfg.trajectory_steps].numpy().astype(np.float64)
        discounted = discounted * icfg.gamma + b  # the term's normalisation saw exactly the stored bonus
        raw.append(b)
        steps.append(rows)
    assert np.allclose(term.discounted, discounted)
    rollout = {k: torch.cat([r[k] for r in steps]) for k in steps[0]}
    scored, metrics = term.score(rollout)
    raw = np.concatenate(raw)
    assert np.all((raw >= 0) & (raw <= 1))
    assert metrics["reward/intrinsic_scale"] == pytest.approx(term.return_moments.std)
    assert np.allclose(scored, raw / term.return_moments.std)
    assert np.all(np.isfinite(scored)) and scored.max() <= 1.0 / term.return_moments.std + 1e-9


def test_state_round_trips_through_a_weights_only_checkpoint(trained):
    bonus = loaded(trained)
    for rows, done in walk(7, seed=7):
        bonus.observe(rows, done)
    buffer = io.BytesIO()
    torch.save(bonus.state_dict(), buffer)
    buffer.seek(0)
    back = make_bonus()
    back.load_state_dict(torch.load(buffer, weights_only=True))
    for a, b in zip([*bonus.embed.parameters(), *bonus.compare.parameters()],
                    [*back.embed.parameters(), *back.compare.parameters()]):
        assert torch.equal(a, b)
    assert torch.equal(back.traj_obs, bonus.traj_obs) and torch.equal(back.traj_bonus, bonus.traj_bonus)
    assert back.written == bonus.written
    assert back.memory_count.tolist() == [0, 0]  # resumed runs start fresh episodes
    assert torch.all(back.episode == bonus.episode + 1)  # no training pair across the resume
    # Same networks, optimizer, ring and generator: the next training steps are the same
    for _ in range(3):
        assert bonus.update({"obs": torch.zeros(64, 2)}) == back.update({"obs": torch.zeros(64, 2)})


def test_ppo_on_cartpole_with_the_episodic_bonus_runs_and_resumes(lfd):
    result = lfd("train", "algo=ppo", "env=cartpole", "preset=smoke", "reward.bonus=episodic")
    assert result.code == 0, result.err
    train = [e for e in read_jsonl(result.run_dir / "metrics.jsonl") if "sps" in e]
    assert "train/reward/intrinsic" in train[-1] and "train/intrinsic/ec_loss" in train[-1]
    state, _, _ = load_checkpoint(resolve_checkpoint(result.run_dir))
    assert "traj_obs" in state["reward"]["terms"]["intrinsic"]["bonus"]
    resumed = lfd("train", f"resume={result.run_dir}", "trainer.total_steps=500")
    assert resumed.code == 0, resumed.err
    status = json.loads((result.run_dir / "run.json").read_text())
    assert status["status"] == "done" and status["step"] >= 500


@pytest.mark.parametrize("args, message", [
    (("algo=dqn", "env=cartpole"), "needs an on-policy algorithm"),
    (("algo=ppo", "env=cartpole", "reward.intrinsic.episodic.trajectory_steps=10"), "must be at least algo.n_steps"),
    (("algo=ppo", "env=cartpole", "reward.intrinsic.episodic.negative_gap=3"), "must be greater than reachable_steps"),
])
def test_episodic_refuses_what_it_cannot_score(lfd, args, message):
    result = lfd("train", *args, "preset=smoke", "reward.bonus=episodic")
    assert result.code == 2
    assert message in result.err and len(result.err.strip().splitlines()) == 1, result.err
