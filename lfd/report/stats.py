"""Aggregate statistics over seeds, as rliable recommends (Agarwal et al. 2021, "Deep RL at the
Edge of the Statistical Precipice"): the interquartile mean with a percentile bootstrap interval,
and a bootstrap band for learning curves. Fixed resampling seeds, so a report reproduces."""

from __future__ import annotations

import numpy as np


def iqm(x) -> float:
    """Interquartile mean: the mean of the middle 50%, dropping int(n / 4) values from each end
    (scipy.stats.trim_mean(x, 0.25), which rliable uses)."""
    x = np.sort(np.asarray(x, dtype=np.float64))
    k = int(0.25 * len(x))
    return float(x[k:len(x) - k].mean())


def bootstrap_ci(x, statistic=iqm, resamples: int = 2000, level: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic`` over runs resampled with replacement."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) < 2:
        return float(statistic(x)), float(statistic(x))
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(x), size=(resamples, len(x)))
    stats = np.array([statistic(x[d]) for d in draws])
    alpha = (1.0 - level) / 2.0
    return float(np.quantile(stats, alpha)), float(np.quantile(stats, 1.0 - alpha))


def curve_band(curves: list[tuple[np.ndarray, np.ndarray]], resamples: int = 1000, level: float = 0.95,
               seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean curve over runs and a bootstrap band of that mean, on a shared x grid.

    Each run's (x, y) is linearly interpolated onto the union of all x values up to the shortest
    run's last x (no extrapolation past where every run has data). Returns (grid, mean, lo, hi).
    """
    end = min(float(x[-1]) for x, _ in curves)
    grid = np.unique(np.concatenate([x[x <= end] for x, _ in curves]))
    ys = np.stack([np.interp(grid, x, y) for x, y in curves])
    mean = ys.mean(0)
    if len(curves) < 2:
        return grid, mean, mean, mean
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(curves), size=(resamples, len(curves)))
    means = ys[draws].mean(1)
    alpha = (1.0 - level) / 2.0
    return grid, mean, np.quantile(means, alpha, axis=0), np.quantile(means, 1.0 - alpha, axis=0)
