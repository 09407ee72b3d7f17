"""`lfd dynamics eval`: open-loop k-step errors of a run's learned model on held-out episodes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfd.dynamics_eval import k_step_errors

PETS = ["algo=pets", "env=pendulum", "env.max_episode_steps=50", "trainer.total_steps=200", "algo.random_steps=200",
        "algo.train_every=200", "trainer.eval_episodes=1", "trainer.log_every=100", "dynamics.hidden=64",
        "dynamics.layers=2", "dynamics.epochs=60", "dynamics.members=3", "dynamics.elites=2", "algo.population=20",
        "algo.elites=4", "algo.iterations=1", "algo.particles=1", "algo.horizon=5"]


def test_k_step_errors_of_an_exact_and_a_still_model():
    # x' = x + u: the exact model scores 0; "no motion" misses by the summed actions
    rng = np.random.default_rng(0)
    paths = []
    for length in (6, 3):
        actions = rng.normal(size=(length, 2))
        states = np.concatenate([np.zeros((1, 2)), np.cumsum(actions, 0)])
        paths.append((states, actions))
    variance = np.array([2.0, 0.5])
    exact = k_step_errors(lambda x, u: x + u, paths, 2, variance)
    assert exact["windows"] == 5 + 2 and exact["model"]["raw"] == pytest.approx(0, abs=1e-12)
    squared = np.stack([(s[t + 2] - s[t]) ** 2 for s, _ in paths for t in range(len(s) - 2)])
    assert exact["no_motion"]["raw"] == pytest.approx(squared.mean())
    assert exact["no_motion"]["normalised"] == pytest.approx((squared / variance).mean(0).mean())
    still = k_step_errors(lambda x, u: x, paths, 2, variance)
    assert still["model"] == still["no_motion"]
    assert k_step_errors(lambda x, u: x + u, paths, 7, variance) == {"windows": 0, "model": None, "no_motion": None}
    diverged = k_step_errors(lambda x, u: x * np.nan, paths, 1, variance)
    assert diverged["model"]["raw"] > 1e11  # a non-finite prediction is scored, not dropped


@pytest.fixture
def pets_run(lfd):
    result = lfd("train", *PETS)
    assert result.code == 0, result.err
    return result.run_dir


def test_dynamics_eval_of_a_pets_run_beats_no_motion_at_one_step(lfd, pets_run):
    result = lfd("dynamics", "eval", str(pets_run), "horizon=1,5,60", "episodes=2", "actions=random")
    assert result.code == 0, result.err
    written = json.loads((pets_run / "dynamics_eval.json").read_text())
    assert written["algo"] == "pets" and written["dynamics"] == "ensemble" and written["episode_lengths"] == [50, 50]
    assert written["seed"] == 2_000_000  # disjoint from training's (seed + step) and evaluation's (seed + 1e6 + i)
    one, five, long = (written["horizons"][k] for k in ("1", "5", "60"))
    assert one["windows"] == 100 and five["windows"] == 92 and long["windows"] == 0
    assert len(one["model"]["normalised_per_dimension"]) == 3  # Pendulum's (cos, sin, theta_dot)
    assert one["model"]["normalised"] < 0.5 * one["no_motion"]["normalised"], one
    assert five["model"]["raw"] > one["model"]["raw"]  # errors compound open loop
    assert "no motion" in result.out and "wrote" in result.out and "no held-out episode had 60" in result.out
    # the run's own policy (the planner) acts too, and a seed reproduces the held-out data
    again = lfd("dynamics", "eval", str(pets_run), "horizon=1", "episodes=1", "seed=7", "out=" + str(pets_run / "o"))
    assert again.code == 0, again.err
    first = json.loads((pets_run / "o" / "dynamics_eval.json").read_text())
    assert first["actions"] == "policy" and first["seed"] == 7
    lfd("dynamics", "eval", str(pets_run), "horizon=1", "episodes=1", "seed=7", "out=" + str(pets_run / "o"))
    assert json.loads((pets_run / "o" / "dynamics_eval.json").read_text())["horizons"] == first["horizons"]


def test_dynamics_eval_refuses_a_run_without_a_learned_model(lfd, tmp_path):
    sac = lfd("train", "algo=sac", "env=pendulum", "preset=smoke", "trainer.total_steps=100", "trainer.eval_every=0",
              "trainer.eval_episodes=1", "env.max_episode_steps=50")
    assert sac.code == 0, sac.err
    result = lfd("dynamics", "eval", str(sac.run_dir))
    message = "this sac run has no learned dynamics model to evaluate (it learns no model)"
    assert result.code == 2 and message in result.err
    assert result.err.strip().count("\n") == 0, result.err
    assert not (sac.run_dir / "dynamics_eval.json").exists()


@pytest.mark.parametrize("args, message", [
    (["horizon=0"], "horizon= takes whole numbers >= 1"),
    (["horizon=1,x"], "horizon= takes whole numbers >= 1"),
    (["episodes=0"], "episodes must be a whole number >= 1"),
    (["actions=expert"], "actions must be one of policy, random"),
    (["bogus=1"], "unknown option(s) bogus"),
])
def test_bad_dynamics_eval_options_are_one_line(lfd, tmp_path, args, message):
    result = lfd("dynamics", "eval", str(tmp_path), *args)
    assert result.code == 2 and message in result.err and result.err.strip().count("\n") == 0, result.err


def test_a_missing_run_and_an_unwritable_out_are_one_line_before_any_episode(lfd, pets_run, tmp_path):
    missing = lfd("dynamics", "eval", str(tmp_path / "nope"))
    assert missing.code == 2 and "no such run directory or checkpoint" in missing.err, missing.err
    blocker = tmp_path / "file"
    blocker.write_text("")
    unwritable = lfd("dynamics", "eval", str(pets_run), f"out={blocker / 'sub'}")
    assert unwritable.code == 2 and "cannot write" in unwritable.err and "pass out=" in unwritable.err
    assert "collecting" not in unwritable.err  # said before the episodes
    unknown = lfd("dynamics", "fit", str(pets_run))
    assert unknown.code == 2 and "unknown dynamics command 'fit'" in unknown.err


def test_dynamics_eval_reads_an_mbpo_runs_model_and_refuses_known_dynamics(lfd, tmp_path):
    mbpo = lfd("train", "algo=mbpo", "env=inverted_pendulum", "preset=smoke", "trainer.total_steps=200",
               "dynamics.hidden=32", "dynamics.layers=2", "dynamics.epochs=10", runs_root=tmp_path / "mbpo")
    assert mbpo.code == 0, mbpo.err
    result = lfd("dynamics", "eval", str(mbpo.run_dir), "horizon=1", "episodes=2")
    assert result.code == 0, result.err
    written = json.loads((mbpo.run_dir / "dynamics_eval.json").read_text())
    assert written["algo"] == "mbpo" and written["actions"] == "policy"  # SAC acted
    assert written["horizons"]["1"]["windows"] == written["transitions"] > 0
    lqr = lfd("train", "algo=lqr", "env=inverted_pendulum", "dynamics=true", "trainer.total_steps=20",
              "env.max_episode_steps=20", "trainer.eval_episodes=1", runs_root=tmp_path / "lqr")
    assert lqr.code == 0, lqr.err
    refused = lfd("dynamics", "eval", str(lqr.run_dir))
    assert refused.code == 2 and "its dynamics=true is the env's own, not learned" in refused.err, refused.err
