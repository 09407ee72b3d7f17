"""Automatic domain randomisation (OpenAI et al. 2019, "Solving Rubik's Cube with a Robot Hand", sec. 5).

Every parameter i has a current range [low_i, high_i], starting at ``initial`` and bounded by its
limits (the parameter's configured range). An episode draws every parameter uniformly from its
current range; with probability p_b it instead *evaluates a boundary*: one parameter, chosen
uniformly, is pinned to one of its two bounds, and the episode's performance is appended to that
bound's buffer. When a buffer holds m results: mean >= t_H moves the bound outwards by delta
(wider), mean <= t_L moves it inwards (narrower, never inside the initial range), and the buffer
is cleared either way. One :class:`ADR` is shared by all the (sync) envs of a run, and its ranges
and buffers travel in the run's checkpoints, so a resumed run continues exactly.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from lfd.errors import LfdError


class ADR:
    def __init__(self, params, cfg):
        if cfg.low_threshold >= cfg.high_threshold:
            raise LfdError(f"randomisation.adr: low_threshold ({cfg.low_threshold:g}) must be < high_threshold "
                           f"({cfg.high_threshold:g})")
        if cfg.metric not in ("return", "success"):
            raise LfdError(f"randomisation.adr.metric must be return or success, got '{cfg.metric}'")
        self.cfg, self.labels = cfg, [p.label for p in params]
        self.limits = np.array([[p.low, p.high] for p in params], dtype=np.float64)
        # The initial range is given as factors; an additive parameter starts at its nominal offset 0.
        self.initial = np.array([[0.0, 0.0] if p.mode == "add" else list(cfg.initial) for p in params], dtype=np.float64)
        for label, (lo, hi), (a, b) in zip(self.labels, self.limits, self.initial):
            if not lo <= a <= b <= hi:
                raise LfdError(f"randomisation.adr.initial [{a:g}, {b:g}] must lie inside parameter '{label}''s range "
                               f"[{lo:g}, {hi:g}]")
        self.bounds = self.initial.copy()  # (n, 2): the current [low, high] of every parameter
        self.buffers: dict[str, list[float]] = {}
        self.moves = 0  # decisions taken (widen or narrow), for the log

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, Optional[tuple[int, int]]]:
        """Values for one episode, and the (parameter, side) it evaluates (None: not a boundary episode)."""
        values = rng.uniform(self.bounds[:, 0], self.bounds[:, 1])
        if len(values) and rng.random() < self.cfg.boundary_prob:
            i, side = int(rng.integers(len(values))), int(rng.integers(2))
            values[i] = self.bounds[i, side]
            return values, (i, side)
        return values, None

    def report(self, pin: Optional[tuple[int, int]], performance: float) -> None:
        """An episode's performance; only boundary episodes count."""
        if pin is None:
            return
        i, side = pin
        key = f"{i}:{side}"
        buffer = self.buffers.setdefault(key, [])
        buffer.append(float(performance))
        if len(buffer) < self.cfg.buffer_size:
            return
        mean = float(np.mean(buffer))
        buffer.clear()
        outward = -1.0 if side == 0 else 1.0  # low bound moves down to widen, high bound up
        if mean >= self.cfg.high_threshold:
            step = outward * self.cfg.delta
        elif mean <= self.cfg.low_threshold:
            step = -outward * self.cfg.delta
        else:
            return
        value = self.bounds[i, side] + step
        if side == 0:  # never below the limit, never above the initial low
            value = min(max(value, self.limits[i, 0]), self.initial[i, 0])
        else:
            value = max(min(value, self.limits[i, 1]), self.initial[i, 1])
        self.moves += int(value != self.bounds[i, side])
        self.bounds[i, side] = value

    def metrics(self) -> dict:
        out = {}
        for label, (lo, hi) in zip(self.labels, self.bounds):
            out[f"adr/{label}_low"], out[f"adr/{label}_high"] = float(lo), float(hi)
        out["adr/moves"] = self.moves
        return out

    def state_dict(self) -> dict:
        return {"bounds": self.bounds.tolist(), "buffers": {k: list(v) for k, v in self.buffers.items()},
                "moves": self.moves, "labels": list(self.labels)}

    def load_state_dict(self, state: dict) -> None:
        if list(state["labels"]) != self.labels:
            raise LfdError(f"the checkpoint's ADR parameters {state['labels']} are not this run's {self.labels}")
        self.bounds = np.array(state["bounds"], dtype=np.float64)
        self.buffers = {k: list(v) for k, v in state["buffers"].items()}
        self.moves = int(state["moves"])
