"""MPPI (lfd/algos/shooting.py, Williams et al. 2017) on toy batched objectives with known optima,
and algo=pets algo.planner=mppi through the CLI."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
import torch

from lfd.algos.shooting import MPPI, build_shooting


def mppi_cfg(**overrides):
    values = dict(planner="mppi", population=200, elites=20, iterations=6, temperature=0.1, noise_std=0.5,
                  smoothing=0.0)
    return SimpleNamespace(**{**values, **overrides})


def reach(goal: torch.Tensor):
    """x' = x + u from x0 = 0, return -sum_t |x_t' - goal|^2: the best plan moves to the goal and stays."""
    def objective(plans):
        states = torch.cumsum(plans, 1)
        return -((states - goal) ** 2).sum(-1).sum(-1)
    return objective


def test_mppi_finds_the_optimum_of_a_quadratic_toy():
    # MPPI's mean is an importance-weighted average of samples: its error shrinks with the noise
    goal = torch.tensor([0.6, -0.4])
    for seed in range(3):
        shooting = build_shooting(mppi_cfg(iterations=8, noise_std=0.2), -torch.ones(2), torch.ones(2),
                                  torch.Generator().manual_seed(seed))
        assert isinstance(shooting, MPPI)
        plan, metrics = shooting.optimise(reach(goal), torch.zeros(3, 2))
        # optimum: u_0 = goal, then 0
        torch.testing.assert_close(plan[0], goal, atol=0.06, rtol=0)
        assert plan[1:].abs().max() < 0.1, plan
        assert -0.05 < metrics["plan_return"] <= 0


def test_mppi_beats_random_shooting_at_equal_samples():
    # a 10-step, 2-D plan: 20 numbers, where uniform samples rarely land near the optimum
    goal = torch.tensor([0.6, -0.4])
    objective = reach(goal)
    scores = {"mppi": [], "random": []}
    for seed in range(3):
        mppi = build_shooting(mppi_cfg(population=100, iterations=5, noise_std=0.2, temperature=1.0), -torch.ones(2),
                              torch.ones(2),
                              torch.Generator().manual_seed(seed))
        shooting = build_shooting(mppi_cfg(planner="random", population=500), -torch.ones(2), torch.ones(2),
                                  torch.Generator().manual_seed(seed))
        for name, planner in (("mppi", mppi), ("random", shooting)):
            plan, _ = planner.optimise(objective, torch.zeros(10, 2))
            scores[name].append(float(objective(plan[None])[0]))
    assert min(scores["mppi"]) > max(scores["random"]), scores
    assert max(scores["random"]) < -2.0 and min(scores["mppi"]) > -0.5, scores


@pytest.mark.parametrize("smoothing", [0.0, 0.5])
def test_mppi_respects_the_action_bounds_where_the_optimum_lies_outside_them(smoothing):
    low, high = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 0.5])
    goal = torch.tensor([2.0, -1.0])  # unreachable in one step: the best first action sits on the bounds
    seen = []

    def objective(plans):
        seen.append(plans.clone())
        return reach(goal)(plans)

    shooting = build_shooting(mppi_cfg(noise_std=1.0, smoothing=smoothing), low, high, torch.Generator().manual_seed(1))
    plan, _ = shooting.optimise(objective, torch.zeros(4, 2))
    samples = torch.cat(seen)
    assert (samples >= low).all() and (samples <= high).all()
    assert (plan >= low).all() and (plan <= high).all()
    assert plan[0, 0] > 0.9 and plan[0, 1] < 0.05, plan[0]  # pushed against high[0] and low[1]


def test_a_seed_reproduces_mppi_and_another_does_not():
    def run(seed, smoothing=0.3):
        shooting = build_shooting(mppi_cfg(population=50, iterations=3, smoothing=smoothing), -torch.ones(2),
                                  torch.ones(2), torch.Generator().manual_seed(seed))
        first, _ = shooting.optimise(reach(torch.tensor([0.3, 0.2])), torch.zeros(5, 2))
        second, _ = shooting.optimise(reach(torch.tensor([0.3, 0.2])), torch.cat([first[1:], first[-1:]]))
        return torch.stack([first, second])

    assert torch.equal(run(7), run(7))
    assert not torch.equal(run(7), run(8))


def test_mppi_weights_follow_the_temperature():
    # one round, two kinds of candidate: a low temperature takes the better one almost alone, a high one averages
    low, high = -torch.ones(1), torch.ones(1)

    def objective(plans):
        return -(plans[:, :, 0] - 0.8).abs().sum(-1)

    means = {}
    for temperature in (0.01, 100.0):
        shooting = build_shooting(mppi_cfg(population=400, iterations=1, temperature=temperature, noise_std=0.6),
                                  low, high, torch.Generator().manual_seed(0))
        means[temperature] = float(shooting.optimise(objective, torch.zeros(1, 1))[0][0, 0])
    assert means[0.01] > 0.6 and abs(means[100.0]) < 0.1, means


@pytest.mark.parametrize("key, value, message", [
    ("temperature", 0.0, "algo.temperature (0.0) and algo.noise_std (0.5) must be > 0"),
    ("smoothing", 1.0, "algo.smoothing must be in [0, 1)"),
])
def test_bad_mppi_keys_are_one_line(key, value, message):
    from lfd.errors import LfdError

    with pytest.raises(LfdError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        build_shooting(mppi_cfg(**{key: value}), -torch.ones(1), torch.ones(1))


def test_pets_plans_with_mppi_through_the_cli(lfd):
    # wiring only (how well MPPI plans on a learned model is scripts/bench/pets.py's question)
    result = lfd("train", "algo=pets", "env=inverted_pendulum", "env.max_episode_steps=30", "algo.planner=mppi",
                 "trainer.total_steps=60", "algo.random_steps=30", "algo.train_every=30", "trainer.eval_episodes=1",
                 "trainer.log_every=30", "dynamics.hidden=32", "dynamics.layers=2", "dynamics.epochs=20",
                 "dynamics.members=3", "dynamics.elites=2", "algo.population=40", "algo.iterations=2",
                 "algo.particles=2", "algo.horizon=8", "algo.temperature=0.5", "algo.smoothing=0.2")
    assert result.code == 0, result.err
    rows = [json.loads(line) for line in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    planned = [row for row in rows if "train/plan_return" in row]
    assert planned and 0 <= planned[-1]["train/plan_return"] <= 8  # InvertedPendulum: +1 per healthy step
    assert "mppi planner" in (result.run_dir / "train.log").read_text()


def test_bad_mppi_config_through_the_cli_is_one_line(lfd):
    result = lfd("train", "algo=pets", "env=pendulum", "algo.planner=mppi", "algo.smoothing=1.0")
    assert result.code == 2 and "algo.smoothing must be in [0, 1), got 1.0" in result.err, result.err
    assert result.err.strip().count("\n") == 0
