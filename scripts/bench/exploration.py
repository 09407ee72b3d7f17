"""Exploration bonuses side by side, on the sparse tasks issue 16 names: return curves over seeds.

    python scripts/bench/exploration.py suite=mountain_car [algos=dqn,ppo] [variants=none,rnd,count,icm,episodic,bootstrapped]
                                        [steps=50000] [seeds=0,1,2] [weight=W] [runs=<key>:<run dir>,...]
                                        [name=exploration_<suite>] [<lfd override>=<value> ...]
    python scripts/bench/exploration.py suite=mountain_car_continuous [variants=none,rnd,icm,disagreement] ...
    python scripts/bench/exploration.py suite=gail_mountain_car [variants=none,rnd,count] [demos=4] ...
    python scripts/bench/exploration.py suite=noisy_tv [variants=none,rnd,icm,count,episodic] ...
    python scripts/bench/exploration.py suite=fetch_push [variants=none,disagreement] [steps=30000] ...

Suites (one benchmark each; the result file is exploration_<suite>, or ``name``: e.g. a rerun of one
algorithm's rows, `algos=ppo name=exploration_mountain_car-ppo`, beside the earlier file's other rows):
- mountain_car: MountainCar-v0 with DQN and PPO. Variants: `none` (the algorithm alone), a bonus
  (`reward.bonus=<name> reward.bonus_weight=<weight>`), and `bootstrapped` (algo=bootstrapped_dqn,
  DQN only: posterior sampling over K heads instead of a bonus). Anchor: tuned DQN reaches -100.8 at
  120k steps (RL Zoo); plain DQN here never came within 10% of the scripted expert in 50k.
- mountain_car_continuous: MountainCarContinuous-v0 with SAC and default noise. Target: >= 90 within
  50k steps with a bonus (RL Zoo needs gSDE and tuned noise for 94.7 at 50k).
- gail_mountain_car: GAIL (PPO) from `demos` scripted trajectories, with and without a bonus;
  score scaled as (return - random) / (expert - random) with the dataset's expert return and a
  uniform-random policy's -200. Target >= 0.9 scaled (today 0.00).
- fetch_push: FetchPush-v4 without demos, TD3+HER with and without a bonus: eval success (20
  episodes) at equal env steps; the bonus reads the observation, not the goal.
- noisy_tv: MountainCar-v0 with PPO (every bonus, episodic included, runs on-policy) and `env.noisy_tv=action`: the extra action turns on a channel of
  pure noise. Reports the fraction of steps the TV was on and the task return, per bonus: a
  prediction-error bonus should be drawn to the noise; RND and episodic less so.

Every variant shares the algorithm's schema defaults and nets [64, 64] (model=mlp_small);
evaluation: 10 episodes every steps/10 on the evaluation seeds. Headline per (algo, variant):
`lfd report`'s IQM over seeds of each seed's mean return over its last 3 evaluations, with a
bootstrap 95% interval; beside it, per seed, the first step an evaluation reached the target
(never alone). At most two runs at once (LFD_BENCH_PARALLEL). Any other key=value is passed to every
run's `lfd train` (e.g. `reward.intrinsic.value_head=separate`) and recorded in the result as `extra`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (ROOT, collect_demos, eval_curve, fmt_row, metrics, run_jobs, script_args, seed_report,  # noqa: E402
                    write_result)

SUITES = {
    # suite: (env, algos, default variants, default steps, target return for "first step at target")
    "mountain_car": ("mountain_car", ["dqn", "ppo"], ["none", "rnd", "count", "icm", "episodic", "bootstrapped"],
                     50_000, -110.0),
    "mountain_car_continuous": ("mountain_car_continuous", ["sac"], ["none", "rnd", "icm", "disagreement"],
                                50_000, 90.0),
    "gail_mountain_car": ("mountain_car", ["gail"], ["none", "rnd", "count"], 100_000, None),
    "noisy_tv": ("mountain_car", ["ppo"], ["none", "rnd", "icm", "count", "episodic"], 100_000, -110.0),
    "fetch_push": ("fetch_push", ["td3_her"], ["none", "disagreement"], 30_000, 0.5),
}
METRIC = {"fetch_push": "eval/success"}  # the others: eval/return
RANDOM_RETURN = {"mountain_car": -200.0}


def variant_overrides(algo: str, variant: str, weight: str | None) -> list[str] | None:
    """The overrides of one variant, or None where it does not apply (bootstrapped is DQN's)."""
    if variant == "none":
        return [f"algo={algo}"]
    if variant == "bootstrapped":
        return ["algo=bootstrapped_dqn"] if algo == "dqn" else None
    return [f"algo={algo}", f"reward.bonus={variant}", *([f"reward.bonus_weight={weight}"] if weight else [])]


def tv_on_fraction(run_dir: Path) -> float | None:
    """The share of training steps spent with the noisy TV on, over the run's last quarter."""
    rows = [r for r in metrics(run_dir) if "train/tv_on_fraction" in r]
    if not rows:
        return None
    tail = rows[len(rows) * 3 // 4:] or rows
    return sum(r["train/tv_on_fraction"] for r in tail) / len(tail)


def main() -> None:
    args = script_args()
    suite = args.get("suite", "mountain_car")
    env, algos, variants, steps, target = SUITES[suite]
    algos = args["algos"].split(",") if "algos" in args else algos
    variants = args["variants"].split(",") if "variants" in args else variants
    steps = int(args.get("steps", steps))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    weight = args.get("weight")
    given = dict(item.split(":", 1) for item in args["runs"].split(",")) if args.get("runs") else {}
    work = ROOT / "bench" / "work" / f"exploration_{suite}"
    environ = {"MINARI_DATASETS_PATH": str(work / "minari")}
    own = ("suite", "algos", "variants", "steps", "seeds", "weight", "runs", "name", "demos")
    passed = [f"{k}={v}" for k, v in args.items() if k not in own]  # to every run's lfd train
    extra: list[str] = []
    expert = None
    if suite == "gail_mountain_car":
        n = int(args.get("demos", 4))
        collect_demos([f"env={env}", "episodes=25"], environ, reuse_existing=True)
        info = subprocess.run([sys.executable, "-m", "cli.main", "demos", "info", f"{env}/scripted-v0"], cwd=ROOT,
                              capture_output=True, text=True, env={**os.environ, **environ}).stdout
        expert = float(next(line.split("│")[2] for line in info.splitlines() if "return_mean" in line))
        extra = [f"demos={env}/scripted-v0", f"demos.episodes={n}"]
    if suite == "noisy_tv":
        extra = ["env.noisy_tv=action"]

    jobs = {}
    for algo in algos:
        for variant in variants:
            overrides = variant_overrides(algo, variant, weight)
            if overrides is None:
                continue
            for seed in seeds:
                key = f"{algo}/{variant}/s{seed}"
                if key in given:
                    continue
                episodes = 20 if suite in METRIC else 10  # success rates: 20 episodes (issue 12's protocol)
                model = [] if suite == "fetch_push" else ["model=mlp_small"]  # Fetch keeps its HER-sized nets
                jobs[key] = [*overrides, f"env={env}", f"seed={seed}", *model, *extra, *passed,
                             f"trainer.total_steps={steps}", f"trainer.eval_every={steps // 10}",
                             f"trainer.eval_episodes={episodes}", f"trainer.checkpoint_every={steps // 4}"]
    done = {**{k: Path(v) for k, v in given.items()}, **run_jobs(jobs, work / time.strftime("%Y%m%d-%H%M%S"), environ)}

    results: dict = {}
    for algo in algos:
        for variant in variants:
            runs = {k.rsplit("/", 1)[1]: r for k, r in sorted(done.items()) if k.rsplit("/", 1)[0] == f"{algo}/{variant}"}
            if not runs:
                continue
            metric = METRIC.get(suite, "eval/return")
            curves = {seed: eval_curve(r, metric) for seed, r in runs.items()}
            row = {"headline": seed_report(list(runs.values()), metric=metric), "curves": curves}
            line = f"{algo:6s} {variant:13s} {fmt_row(row['headline'])}"
            if target is not None:
                row["first_step_at_target"] = {s: next((st for st, _, v in c if v >= target), None)
                                               for s, c in curves.items()}
                line += f" | first eval >= {target:g}: {row['first_step_at_target']}"
            if expert is not None:
                low = RANDOM_RETURN[env]
                row["scaled_iqm"] = (row["headline"]["iqm"] - low) / (expert - low)
                line += f" | scaled {row['scaled_iqm']:.2f} (expert {expert:.1f}, random {low:g})"
            if suite == "noisy_tv":
                row["tv_on_fraction"] = {s: tv_on_fraction(r) for s, r in runs.items()}
                line += f" | TV on: {row['tv_on_fraction']}"
            results.setdefault(algo, {})[variant] = row
            print(line, flush=True)
    write_result(args.get("name", f"exploration_{suite}"),
                 {"suite": suite, "env": env, "steps": steps, "seeds": seeds, "bonus_weight": weight, "extra": passed,
                  "expert_return": expert, "results": results})


if __name__ == "__main__":
    main()
