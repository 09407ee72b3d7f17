"""`lfd eval` keeps every evaluation's record, and finds an unwritable output before evaluating."""

from __future__ import annotations

import json
import time

import pytest


@pytest.fixture
def run_dir(lfd):
    """A finished smoke run (PPO on CartPole, ~2 s) with its step_320 checkpoint."""
    result = lfd("train", "algo=ppo", "env=cartpole", "preset=smoke")
    assert result.code == 0, result.err
    return result.run_dir


def test_each_evaluation_gets_its_own_file(lfd, run_dir, tmp_path):
    first = lfd("eval", str(run_dir), "episodes=4")
    assert first.code == 0, first.err
    again = lfd("eval", str(run_dir), "episodes=4")
    other = lfd("eval", str(run_dir), "episodes=2", "deterministic=false")
    assert again.code == 0 and other.code == 0, again.err + other.err
    names = sorted(p.name for p in run_dir.glob("eval*.json"))
    assert names == ["eval_step_320_2episodes_sampled.json", "eval_step_320_4episodes-2.json",
                     "eval_step_320_4episodes.json"]
    assert len(json.loads((run_dir / "eval_step_320_4episodes.json").read_text())["returns"]) == 4
    assert len(json.loads((run_dir / "eval_step_320_2episodes_sampled.json").read_text())["returns"]) == 2
    assert f"wrote {run_dir / 'eval_step_320_4episodes-2.json'}" in again.out  # the line names this file
    # out= picks the directory, and creates it
    moved = lfd("eval", str(run_dir), "episodes=1", f"out={tmp_path / 'evals' / 'a'}")
    assert moved.code == 0, moved.err
    assert (tmp_path / "evals" / "a" / "eval_step_320_1episodes.json").is_file()


def test_an_unwritable_output_fails_before_the_evaluation(lfd, run_dir, tmp_path, monkeypatch):
    import lfd.runs.evaluate as evaluate_module

    def never(*args, **kwargs):
        raise AssertionError("the evaluation ran although its result could not be written")

    monkeypatch.setattr(evaluate_module, "evaluate", never)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    # A directory under a regular file cannot exist, even for root (who ignores chmod).
    started = time.perf_counter()
    result = lfd("eval", str(run_dir), "episodes=50", f"out={blocker / 'evals'}")
    assert result.code == 2
    assert result.err.count("\n") == 1 and str(blocker / "evals") in result.err and "out=" in result.err
    assert time.perf_counter() - started < 5
    assert not list(run_dir.glob("eval*.json"))


def test_a_read_only_run_dir_fails_before_the_evaluation(lfd, run_dir, monkeypatch):
    import os
    import stat

    import lfd.runs.evaluate as evaluate_module

    monkeypatch.setattr(evaluate_module, "evaluate", lambda *a, **k: pytest.fail("evaluated a read-only run"))
    mode = run_dir.stat().st_mode
    os.chmod(run_dir, stat.S_IRUSR | stat.S_IXUSR)
    try:
        if os.access(run_dir, os.W_OK):
            pytest.skip("running as root: a read-only mode does not stop writes (the test above covers root)")
        result = lfd("eval", str(run_dir), "episodes=50")
        assert result.code == 2 and "cannot write" in result.err and str(run_dir) in result.err
    finally:
        os.chmod(run_dir, mode)


@pytest.mark.parametrize("arg, message", [("episodes=0", "episodes must be >= 1, got 0"),
                                          ("seed=-1", "seed must be >= 0, got -1"),  # was gymnasium's traceback
                                          ("threads=0", "threads must be >= 1, got 0"),  # was torch's
                                          # a wrong type names its key, not the list of valid keys
                                          ("deterministic=maybe",
                                           "lfd eval: deterministic: Value 'maybe' is not a valid bool (type str)")])
def test_numbers_out_of_range_are_one_line_and_write_nothing(lfd, run_dir, arg, message):
    result = lfd("eval", str(run_dir), arg)
    assert result.code == 2 and result.err == f"error: {message}\n", result.err
    assert not list(run_dir.glob("eval*.json"))
