"""PETS (algo=pets, dynamics=ensemble) against lfd's SAC at equal env steps.

    python scripts/bench/pets.py [seeds=0,1,2] [ip_steps=2000] [pendulum_steps=5000] [evals=4]
        [eval_episodes=3] [population=200] [elites=20] [particles=20] [horizon=25] [iterations=5]
        [planner=cem] [hidden=200] [layers=3] [parallel=2]

- InvertedPendulum-v5: the target is return 1000 (the time limit, always upright) within 2k env steps;
  PETS plans with the env's healthy reward (+1 while |angle| <= 0.2).
- Pendulum-v1: the target is >= -200 within 5k env steps; PETS plans with Pendulum's own reward.

Both algorithms get the same env steps and the same evaluation steps (``evals`` evaluations, evenly
spaced, ``eval_episodes`` episodes each). Reported per env and algorithm: lfd report's row over the
seeds (IQM of each seed's mean of its last evaluation), each seed's final evaluation, the first step
a seed's evaluation reached the target, and PETS' planning wall ms per env step (the median of its
log lines, training and evaluation). PETS' planning on CPU is the cost: population x particles
rows through the ensemble, horizon x iterations times per env step; smaller population, particles or
network trade return for speed.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import eval_curve, metrics, run_jobs, seed_report, write_result  # noqa: E402

TARGETS = {"inverted_pendulum": 1000.0, "pendulum": -200.0}


def pets_overrides(env: str, steps: int, args: dict) -> list[str]:
    random_steps = 200 if env == "pendulum" else 100  # one Pendulum episode; a few InvertedPendulum ones
    return ["algo=pets", f"env={env}", f"algo.random_steps={random_steps}", "algo.train_every=200",
            *(f"algo.{k}={args[k]}" for k in ("population", "elites", "particles", "horizon", "iterations", "planner")),
            f"dynamics.hidden={args['hidden']}", f"dynamics.layers={args['layers']}"]


def sac_overrides(env: str, steps: int) -> list[str]:
    return ["algo=sac", f"env={env}", f"algo.learning_starts={min(1000, steps // 5)}"]


def schedule(steps: int, args: dict) -> list[str]:
    every = max(steps // int(args["evals"]), 1)
    return [f"trainer.total_steps={steps}", f"trainer.eval_every={every}", f"trainer.log_every={min(every, 200)}",
            f"trainer.eval_episodes={args['eval_episodes']}", f"trainer.checkpoint_every={steps}"]


def first_at_target(run_dir: Path, target: float):
    reached = [step for step, _, value in eval_curve(run_dir) if value >= target]
    return reached[0] if reached else None


def plan_ms(run_dir: Path) -> float:
    values = [m[k] for m in metrics(run_dir) for k in ("train/plan_ms", "eval/plan_ms") if k in m]
    return statistics.median(values) if values else float("nan")


def main() -> None:
    args = {"seeds": "0,1,2", "ip_steps": "2000", "pendulum_steps": "5000", "evals": "4", "eval_episodes": "3",
            "population": "200", "elites": "20", "particles": "20", "horizon": "25", "iterations": "5",
            "planner": "cem", "hidden": "200", "layers": "3", "parallel": "2"}
    args.update(dict(a.split("=", 1) for a in sys.argv[1:]))
    seeds = [int(s) for s in args["seeds"].split(",")]
    budgets = {"inverted_pendulum": int(args["ip_steps"]), "pendulum": int(args["pendulum_steps"])}
    jobs = {}
    for env, steps in budgets.items():
        for seed in seeds:
            common = [*schedule(steps, args), f"seed={seed}"]
            jobs[f"pets/{env}/s{seed}"] = pets_overrides(env, steps, args) + common
            jobs[f"sac/{env}/s{seed}"] = sac_overrides(env, steps) + common
    with tempfile.TemporaryDirectory(prefix="lfd-bench-pets-") as work:
        runs = run_jobs(jobs, Path(work), parallel=int(args["parallel"]))
        result = {"args": args, "envs": {}}
        for env, steps in budgets.items():
            target = TARGETS[env]
            result["envs"][env] = {"steps": steps, "target": target}
            for algo in ("pets", "sac"):
                dirs = [runs[k] for k in (f"{algo}/{env}/s{s}" for s in seeds) if k in runs]
                if not dirs:
                    continue
                row = seed_report(dirs, last=1)
                finals = [eval_curve(d)[-1][2] for d in dirs]
                entry = {"report": row, "final_returns": finals,
                         "first_step_at_target": [first_at_target(d, target) for d in dirs]}
                if algo == "pets":
                    entry["plan_ms_per_step"] = [round(plan_ms(d), 2) for d in dirs]
                    entry["model_val_mse"] = [next((m["train/model_val_mse"] for m in reversed(metrics(d))
                                                    if "train/model_val_mse" in m), None) for d in dirs]
                result["envs"][env][algo] = entry
                shown = ", ".join(f"{v:.1f}" for v in finals)
                extra = f"; planning {entry['plan_ms_per_step']} ms/step" if algo == "pets" else ""
                print(f"{env} {algo} at {steps} steps: final eval returns [{shown}] (target {target:g}; first "
                      f"reached at {entry['first_step_at_target']}){extra}", flush=True)
    write_result("pets", result)


if __name__ == "__main__":
    main()
