"""HBC against BC and BC-RNN on FetchPickAndPlace from noisy scripted demos: success rate.

    python scripts/bench/hbc_table.py [env=fetch_pick_and_place] [demos=100,1000] [algos=hbc,bc,bc_rnn]
        [noise=0.1] [seeds=0,1,2] [updates=5000] [eval_episodes=20] [success_only=true]
        [any other lfd train override, e.g. algo.subgoal_horizon=20 (applied to every algo: use algos=hbc)]

The demos are one dataset of max(demos) episodes of the scripted expert with Gaussian action noise
(`lfd demos collect expert.noise=<noise>`; by default only the episodes that still succeed are
kept); each run takes a reproducible subset of demos.episodes=<n> of them. Every run has the same
budget of trainer.total_steps=<updates> gradient updates (early stopping on held-out action error
may end it sooner, and keeps the best weights). A seed's score is its final evaluation (the kept
weights) on eval_episodes deterministic episodes: seed_report with last=1 and metric=eval/success
(IQM over seeds with a 95% bootstrap interval). Writes bench/results/hbc_table-<stamp>.json.
Results: bench/RESULTS.md (hbc_table) and the README's hbc section.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, collect_demos, fmt_row, run_jobs, script_args, seed_report, write_result  # noqa: E402


def main() -> None:
    args = script_args()
    env = args.get("env", "fetch_pick_and_place")
    sizes = [int(x) for x in args.get("demos", "100,1000").split(",")]
    algos = args.get("algos", "hbc,bc,bc_rnn").split(",")
    noise, updates = float(args.get("noise", 0.1)), int(args.get("updates", 5000))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    evals, success_only = int(args.get("eval_episodes", 20)), args.get("success_only", "true")
    own = ("env", "demos", "algos", "noise", "seeds", "updates", "eval_episodes", "success_only")
    extra = [f"{k}={v}" for k, v in args.items() if k not in own]  # passed to every lfd train
    work = ROOT / "bench" / "work" / "hbc_table"
    environ = {"MINARI_DATASETS_PATH": str(work / "minari")}
    dataset = f"{env}/scripted_noise{noise:g}-v0".replace(".", "p")
    collect_demos([f"env={env}", f"episodes={max(sizes)}", f"expert.noise={noise}", f"dataset={dataset}",
                   f"success_only={success_only}"], environ, reuse_existing=True)
    jobs = {}
    for n in sizes:
        for algo in algos:
            for seed in seeds:
                jobs[f"{algo}/{n}/s{seed}"] = [
                    f"algo={algo}", f"env={env}", f"seed={seed}", f"demos={dataset}", f"demos.episodes={n}",
                    f"trainer.total_steps={updates}", f"trainer.eval_every={updates}",
                    f"trainer.eval_episodes={evals}", *extra]
    t = time.perf_counter()
    done = run_jobs(jobs, work / time.strftime("%Y%m%d-%H%M%S"), environ)
    table: dict = {}
    for n in sizes:
        for algo in algos:
            runs = [r for k, r in done.items() if k.rsplit("/", 1)[0] == f"{algo}/{n}"]
            if not runs:
                continue
            row = seed_report(runs, metric="eval/success", last=1)
            table[f"{algo}/{n}"] = {"algo": algo, "demos": n, **row}
            print(f"{algo:7s} {n:5d} noisy demos: success {fmt_row(row)}", flush=True)
    write_result("hbc_table", {"env": env, "dataset": dataset, "noise": noise, "success_only": success_only,
                               "updates": updates, "eval_episodes": evals, "seeds": seeds, "extra": extra,
                               "wall_s": time.perf_counter() - t, "table": table})


if __name__ == "__main__":
    main()
