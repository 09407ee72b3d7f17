"""Residual physics (dynamics=residual) against the nominal simulator and learned-from-scratch models.

    python scripts/bench/residual_physics.py [env=InvertedPendulum-v5] [mass=1.5] [train_segments=40]
        [test_segments=40] [segment=25] [seeds=0,1,2] [ks=1,5,20]

The "real system" is ``env`` with every body's mass times ``mass``; the nominal simulator is the env as
shipped. Data: random-action segments of ``segment`` steps from reset states (the unwrapped env, so a
fallen pole is still physics), ``train_segments`` of them to fit on, ``test_segments`` held out.
Reported per model and k: the mean squared error of the open-loop k-step prediction over every window
of k steps of the held-out segments (raw state units, mean over state dims), mean and min/max over
seeds. Models, all fitted on the same rows: ``sim`` (the nominal simulator alone), ``residual``
(sim + learned correction, conf/dynamics/residual.yaml), ``mlp`` and ``ensemble`` (conf defaults,
learned from scratch, the ensemble's elite mean). HalfCheetah-v5 works too (its observation made the
simulator state: exclude_current_positions_from_observation=False).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from common import script_args, write_result  # noqa: E402

from lfd.config import EnsembleDynamicsConfig, MLPDynamicsConfig, ResidualDynamicsConfig  # noqa: E402
from lfd.dynamics import build_dynamics  # noqa: E402
from lfd.dynamics.mujoco_sim import random_segments  # noqa: E402
from lfd.dynamics_eval import predictor  # noqa: E402

DEFAULTS = {"env": "InvertedPendulum-v5", "mass": "1.5", "train_segments": "40", "test_segments": "40",
            "segment": "25", "seeds": "0,1,2", "ks": "1,5,20"}


def make_env(env_id: str, mass: float):
    kwargs = {} if "InvertedPendulum" in env_id else {"exclude_current_positions_from_observation": False}
    env = gym.make(env_id, **kwargs)
    env.unwrapped.model.body_mass[:] *= mass
    return env


def collect(env, segments: int, length: int, seed: int):
    """states (S, length + 1, n), actions (S, length, m) of random-action segments from reset states."""
    return random_segments(env, segments, length, seed, first_reset_seed=seed * 100_000)


def k_step_mse(predict, states, actions, k: int, scale: np.ndarray | None = None) -> float:
    """Open-loop MSE after k steps from every window start of every held-out segment (each state
    dimension's error divided by ``scale``, e.g. its spread in the training data, when given)."""
    length = actions.shape[1]
    starts = [(s, t) for s in range(len(states)) for t in range(length - k + 1)]
    seg, t0 = np.array([s for s, _ in starts]), np.array([t for _, t in starts])
    x = states[seg, t0]
    for j in range(k):
        x = predict(x, actions[seg, t0 + j])
        x = np.nan_to_num(x, nan=1e6, posinf=1e6, neginf=-1e6)
    error = x - states[seg, t0 + k]
    return float(((error if scale is None else error / scale) ** 2).mean())


def one_seed(args: dict, seed: int) -> dict:
    env = make_env(args["env"], float(args["mass"]))
    length = int(args["segment"])
    train_s, train_a = collect(env, int(args["train_segments"]), length, seed)
    test_s, test_a = collect(env, int(args["test_segments"]), length, 10_000 + seed)
    x, u = train_s[:, :-1].reshape(-1, train_s.shape[-1]), train_a.reshape(-1, train_a.shape[-1])
    x_next, r = train_s[:, 1:].reshape(-1, train_s.shape[-1]), np.zeros(len(x))
    torch.manual_seed(seed)
    residual = build_dynamics(ResidualDynamicsConfig(), env)
    predictors, fit_s = {"sim": residual.simulate}, {}
    for name, cfg in (("residual", ResidualDynamicsConfig()), ("mlp", MLPDynamicsConfig()),
                      ("ensemble", EnsembleDynamicsConfig())):
        torch.manual_seed(seed)
        model = residual if name == "residual" else build_dynamics(cfg, env)
        start = time.perf_counter()
        model.fit(x, u, r, x_next)
        fit_s[name] = time.perf_counter() - start
        predictors[name] = predictor(model)
    ks = [int(k) for k in args["ks"].split(",")]
    errors = {name: {k: k_step_mse(p, test_s, test_a, k) for k in ks} for name, p in predictors.items()}
    return {"errors": errors, "fit_s": fit_s, "train_rows": len(x)}


def main(argv: list[str]) -> None:
    args = dict(DEFAULTS, **script_args(argv))
    torch.set_num_threads(1)
    seeds = [int(s) for s in args["seeds"].split(",")]
    runs = {seed: one_seed(args, seed) for seed in seeds}
    ks = [int(k) for k in args["ks"].split(",")]
    table = {}
    print(f"{args['env']}, masses x{args['mass']}, {runs[seeds[0]]['train_rows']} training transitions, "
          f"seeds {seeds}: held-out k-step MSE (mean [min, max] over seeds)")
    for name in ("sim", "residual", "mlp", "ensemble"):
        table[name] = {}
        cells = []
        for k in ks:
            values = [runs[s]["errors"][name][k] for s in seeds]
            table[name][k] = {"mean": statistics.mean(values), "min": min(values), "max": max(values)}
            cells.append(f"k={k}: {statistics.mean(values):.3g} [{min(values):.3g}, {max(values):.3g}]")
        fit = "" if name == "sim" else f"  (fit {statistics.mean(runs[s]['fit_s'][name] for s in seeds):.1f}s)"
        print(f"  {name:9s} " + "  ".join(cells) + fit)
    write_result("residual_physics", {"args": args, "table": table, "runs": runs})


if __name__ == "__main__":
    main(sys.argv[1:])
