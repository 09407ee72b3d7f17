"""PETS (algo=pets, dynamics=ensemble) against lfd's SAC at equal env steps, with one or more planners.

    python scripts/bench/pets.py [seeds=0,1,2] [ip_steps=2000] [pendulum_steps=5000] [reacher_steps=0] [evals=4]
        [eval_episodes=3] [planner=cem|mppi|cem,mppi|...] [population=200] [elites=20] [particles=20]
        [horizon=25] [iterations=5] [temperature=1.0] [noise_std=0.3] [smoothing=0.0] [hidden=200]
        [layers=3] [parallel=2] [name=pets] [ilqr=ensemble,...] [ilqr_horizon=15] [ilqr_iterations=3]
        [ilqr_first_iterations=10] [sac=true] [checkpoint_every=5000] [work=<runs dir>]

- InvertedPendulum-v5: the target is return 1000 (the time limit, always upright) within 2k env steps;
  PETS plans with the env's healthy reward (+1 while |angle| <= 0.2).
- Pendulum-v1: the target is >= -200 within 5k env steps; PETS plans with Pendulum's own reward.
- Reacher-v5 (``reacher_steps`` > 0; issue 15's "one harder task ... as far as the CPU allows", with no
  target): PETS plans with Reacher's own reward (lfd.envs.known.reacher_reward), as Chua et al. plan
  with each task's known cost (result files before this reward planned with the learned reward head).

``planner`` takes a comma-separated list (cem, icem, mppi, random): each is its own variant,
``pets_<planner>``, beside ``sac``; ``temperature``, ``noise_std`` and ``smoothing`` are MPPI's
(lfd/algos/shooting.py), ``elites`` CEM's and iCEM's. Every variant gets the same env steps and the
same evaluation steps (``evals`` evaluations, evenly spaced, ``eval_episodes`` episodes each).
Reported per env and variant (scripts/bench/common.py's compare_at_equal_steps): lfd report's row over
the seeds (IQM of each seed's last evaluation), each seed's final evaluation and curve, the first step
a seed's evaluation reached the target, wall seconds, and for PETS its planning wall ms per env step
(the median of its log lines, training and evaluation) and its last held-out model MSE. PETS' planning
on CPU is the cost: population x particles rows through the ensemble, horizon x iterations times per
env step; smaller population, particles or network trade return for speed.
``ilqr`` adds iLQR as MPC on a learned model (algo=ilqr dynamics=<each name given>; variant ``ilqr_<name>``),
learnt as PETS learns its model (the same random steps, refits and network) and planning with the
env's -reward as a quadratic (Reacher: its distance squared); ``planner=`` empty and ``sac=false`` leave out
PETS and SAC, for a run that only adds a variant beside an earlier file's.
The result file is named ``name`` (pets-reacher for a Reacher-only run keeps the full pets file beside it).
``work=`` keeps the runs in that directory, checkpointed every ``checkpoint_every`` env steps, so a long
budget (HalfCheetah, Reacher) spans sessions: the same command again continues them, and with ``partial=true``
runs nothing and writes ``<name>-partial``, the curves so far at the last step every run reached.
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import compare_at_equal_steps, last_metric, metrics, script_args  # noqa: E402

TARGETS = {"inverted_pendulum": 1000.0, "pendulum": -200.0, "reacher": None}
RANDOM_STEPS = {"pendulum": 200, "inverted_pendulum": 100, "reacher": 200}  # one Pendulum episode; a few IP ones; 4 Reacher ones
PLANNER_KEYS = ("population", "elites", "particles", "horizon", "iterations", "temperature", "noise_std", "smoothing")


def pets_overrides(env: str, planner: str, args: dict) -> list[str]:
    return ["algo=pets", f"env={env}", f"algo.random_steps={RANDOM_STEPS[env]}", "algo.train_every=200",
            f"algo.planner={planner}", *(f"algo.{k}={args[k]}" for k in PLANNER_KEYS),
            f"dynamics.hidden={args['hidden']}", f"dynamics.layers={args['layers']}"]


def ilqr_overrides(env: str, dynamics: str, args: dict) -> list[str]:
    return ["algo=ilqr", f"dynamics={dynamics}", f"env={env}", f"algo.random_steps={RANDOM_STEPS[env]}",
            "algo.train_every=200", f"algo.horizon={args['ilqr_horizon']}", f"algo.iterations={args['ilqr_iterations']}",
            f"algo.first_iterations={args['ilqr_first_iterations']}",
            f"dynamics.hidden={args['hidden']}", f"dynamics.layers={args['layers']}"]


def sac_overrides(env: str, steps: int) -> list[str]:
    return ["algo=sac", f"env={env}", f"algo.learning_starts={min(1000, steps // 5)}"]


def schedule(steps: int, args: dict) -> list[str]:
    every = max(steps // int(args["evals"]), 1)
    return [f"trainer.total_steps={steps}", f"trainer.eval_every={every}", f"trainer.log_every={min(every, 200)}",
            f"trainer.eval_episodes={args['eval_episodes']}",
            f"trainer.checkpoint_every={min(steps, int(args['checkpoint_every']))}"]


def plan_ms(run_dir: Path) -> float:
    values = [m[k] for m in metrics(run_dir) for k in ("train/plan_ms", "eval/plan_ms") if k in m]
    return statistics.median(values) if values else float("nan")


def pets_extra(dirs: list[Path]):
    extra = {"plan_ms_per_step": [round(plan_ms(d), 2) for d in dirs],
             "model_val_mse": [last_metric(d, "train/model_val_mse") for d in dirs]}
    return extra, f"; planning {extra['plan_ms_per_step']} ms/step; model val MSE {extra['model_val_mse']}"


def main() -> None:
    args = {"seeds": "0,1,2", "ip_steps": "2000", "pendulum_steps": "5000", "reacher_steps": "0", "evals": "4",
            "eval_episodes": "3",
            "population": "200", "elites": "20", "particles": "20", "horizon": "25", "iterations": "5",
            "planner": "cem", "temperature": "1.0", "noise_std": "0.3", "smoothing": "0.0", "hidden": "200",
            "layers": "3", "parallel": "2", "name": "pets", "ilqr": "", "ilqr_horizon": "15", "ilqr_iterations": "3",
            "ilqr_first_iterations": "10", "sac": "true", "checkpoint_every": "5000"}
    args.update(script_args())
    seeds = [int(s) for s in args["seeds"].split(",")]
    budgets = {"inverted_pendulum": int(args["ip_steps"]), "pendulum": int(args["pendulum_steps"]),
               "reacher": int(args["reacher_steps"])}
    budgets = {env: steps for env, steps in budgets.items() if steps > 0}
    variants = {f"pets_{p}": (lambda env, steps, p=p: pets_overrides(env, p, args))
                for p in args["planner"].split(",") if p}
    variants.update({f"ilqr_{d}": (lambda env, steps, d=d: ilqr_overrides(env, d, args))
                     for d in args["ilqr"].split(",") if d})
    if args["sac"] == "true":
        variants["sac"] = sac_overrides
    compare_at_equal_steps(args["name"], args, variants, budgets, TARGETS, seeds,
                           lambda env, steps, seed: [*schedule(steps, args), f"seed={seed}"],
                           {label: pets_extra for label in variants if label != "sac"})


if __name__ == "__main__":
    main()
