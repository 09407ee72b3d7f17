"""lfd's own code runs without warnings: a warning on every run teaches users to ignore them."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

import lfd as lfd_package

LFD_DIR = str(Path(lfd_package.__file__).resolve().parent)


@pytest.mark.parametrize("algo", ["ppo", "trpo"])
def test_a_continuous_on_policy_run_warns_nothing_from_lfd(lfd, algo):
    """PPO and TRPO on a continuous env log the Gaussian policy's std (and TRPO its losses); reading
    a tensor that requires grad as a float made torch warn on every update (issue 13)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = lfd("train", f"algo={algo}", "env=pendulum", "preset=smoke")
    assert result.code == 0, result.err
    ours = [f"{w.filename}:{w.lineno}: {w.message}" for w in caught
            if str(Path(w.filename).resolve()).startswith(LFD_DIR)]
    assert ours == []
