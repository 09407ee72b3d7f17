"""`lfd demos validate` says how much of the dataset it replayed, and can replay all of it."""

from __future__ import annotations

import re

import pytest


@pytest.fixture
def pendulum_demos(lfd, tmp_path):
    """7 scripted Pendulum episodes (under a second): more than validate's default of 5."""
    root = tmp_path / "minari"
    result = lfd("demos", "collect", "env=pendulum", "episodes=7", f"root={root}")
    assert result.code == 0, result.err
    return root


def replayed_steps(out: str) -> int:
    return int(re.search(r"replayed_steps\s*│\s*(\d+)", out).group(1))


def test_validate_says_how_many_episodes_it_replayed(lfd, pendulum_demos):
    default = lfd("demos", "validate", "pendulum/scripted-v0", "env=pendulum", f"root={pendulum_demos}")
    assert default.code == 0, default.err
    assert "replayed 5 of the dataset's 7 episodes (episodes=all replays every one)" in default.out
    every = lfd("demos", "validate", "pendulum/scripted-v0", "env=pendulum", f"root={pendulum_demos}",
                "episodes=all")
    assert every.code == 0, every.err
    assert "replayed 7 of the dataset's 7 episodes" in every.out and "episodes=all replays" not in every.out
    assert replayed_steps(every.out) == replayed_steps(default.out) * 7 // 5  # the same steps per episode
    two = lfd("demos", "validate", "pendulum/scripted-v0", "env=pendulum", f"root={pendulum_demos}", "episodes=2")
    assert two.code == 0 and "replayed 2 of the dataset's 7 episodes" in two.out


@pytest.mark.parametrize("bad", ["0", "-1", "some"])
def test_validate_rejects_a_bad_episode_count(lfd, bad):
    result = lfd("demos", "validate", "pendulum/scripted-v0", "env=pendulum", f"episodes={bad}")
    assert result.code == 2 and f"got '{bad}'" in result.err and "all" in result.err
