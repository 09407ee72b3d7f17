"""lfd's own code runs without warnings: a warning on every run teaches users to ignore them."""

from __future__ import annotations

import warnings
from pathlib import Path

import lfd as lfd_package

LFD_DIR = str(Path(lfd_package.__file__).resolve().parent)


def test_a_continuous_ppo_run_warns_nothing_from_lfd(lfd):
    """PPO on a continuous env logs the Gaussian policy's std; reading the trainable log_std as a
    float without detaching it made torch warn on every update (issue 13)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = lfd("train", "algo=ppo", "env=pendulum", "preset=smoke")
    assert result.code == 0, result.err
    ours = [f"{w.filename}:{w.lineno}: {w.message}" for w in caught
            if str(Path(w.filename).resolve()).startswith(LFD_DIR)]
    assert ours == []
