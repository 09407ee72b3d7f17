"""DQfD against DQN on MountainCar-v0 and Acrobot-v1 with 1 to 10 scripted demos: return curves.

    python scripts/bench/dqfd_classic.py [envs=mountain_car,acrobot] [demos=1,5,10] [steps=50000] [seeds=0,1,2]

Both use nets [64, 64] (model=mlp_small) and the schema defaults otherwise; evaluation: 10
greedy episodes every steps/10. Headline per (env, variant): `lfd report`'s IQM over seeds of each
seed's mean return over its last 3 evaluations, with a bootstrap 95% interval; beside it, per seed,
the first step whose eval return is within 10% of the scripted expert's return (MountainCar about
-120, Acrobot about -82). At most two runs at once (this machine's two cores).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import time

from common import (ROOT, collect_demos, eval_curve, fmt_row, run_jobs, script_args, seed_report,  # noqa: E402
                    write_result)


def main() -> None:
    args = script_args()
    envs = args.get("envs", "mountain_car,acrobot").split(",")
    sizes = [int(x) for x in args.get("demos", "1,5,10").split(",")]
    steps = int(args.get("steps", 50_000))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    work = ROOT / "bench" / "work" / "dqfd_classic"
    environ = {"MINARI_DATASETS_PATH": str(work / "minari")}
    experts, jobs = {}, {}
    for env in envs:
        collect_demos([f"env={env}", f"episodes={max(sizes)}"], environ, reuse_existing=True)
        info = subprocess.run([sys.executable, "-m", "cli.main", "demos", "info", f"{env}/scripted-v0"], cwd=ROOT,
                              capture_output=True, text=True, env={**os.environ, **environ}).stdout
        experts[env] = float(next(line.split("│")[2] for line in info.splitlines() if "return_mean" in line))
        for seed in seeds:
            common = [f"env={env}", f"seed={seed}", "model=mlp_small", f"trainer.total_steps={steps}",
                      f"trainer.eval_every={steps // 10}", "trainer.eval_episodes=10", f"trainer.checkpoint_every={steps}"]
            jobs[f"{env}/dqn/s{seed}"] = ["algo=dqn", *common]
            for n in sizes:
                jobs[f"{env}/dqfd-{n}/s{seed}"] = ["algo=dqfd", f"demos={env}/scripted-v0", f"demos.episodes={n}", *common]
    done = run_jobs(jobs, work / time.strftime("%Y%m%d-%H%M%S"), environ)
    results = {}
    for env in envs:
        expert = experts[env]
        threshold = expert * 1.1  # returns are negative: within 10% of the expert
        results[env] = {"expert_return": expert}
        for name in ["dqn", *(f"dqfd-{n}" for n in sizes)]:
            runs = {k.rsplit("/", 1)[1]: r for k, r in done.items() if k.rsplit("/", 1)[0] == f"{env}/{name}"}
            if not runs:
                continue
            curves = {seed: eval_curve(r) for seed, r in runs.items()}
            firsts = {seed: next((s for s, _, v in c if v >= threshold), None) for seed, c in curves.items()}
            headline = seed_report(list(runs.values()))
            results[env][name] = {"headline": headline, "first_step_within_10pct_of_expert": firsts,
                                  "curves": curves}
            print(f"{env:13s} {name:8s} {fmt_row(headline)} | first within 10% of expert ({expert:.0f}): {firsts}",
                  flush=True)
    write_result("dqfd_classic", {"steps": steps, "seeds": seeds, "results": results})


if __name__ == "__main__":
    main()
