"""Issue 14: nominal training vs domain randomisation vs ADR, evaluated as Packer et al. (2018) do.

    python scripts/bench/dr_robustness.py [env=cartpole] [algo=ppo] [steps=50000] [seeds=0,1,2]
        [variants=nominal,dr,adr] [episodes=20] [grid=force:0.25:2.5:6,length:0.25:2.5:6] [trained=<work dir>]

Each variant trains `algo` on `env` for `steps` env steps per seed (at most two runs at once):
  nominal  the simulator as shipped
  dr       randomisation=dynamics: every episode samples env.dynamics (Packer's "random" ranges)
  adr      randomisation=adr with metric=return: ranges start at the nominal model and widen while
           the policy's return on a boundary is >= ADR_THRESHOLDS[env][1] (narrow <= [0])
Then every run is evaluated with `lfd eval <run> robustness=packer` (Default: nominal; Random:
parameters drawn from Packer's R ranges; Extreme: from E ranges outside R; `episodes` each) and
with `lfd eval <run> robustness=<grid>` (a 2-D grid of fixed factors). Headline per variant and
row: the IQM over seeds of the mean return, with a bootstrap 95% interval (lfd.report.stats).
CartPole-v1 pays up to 500 (Packer et al. used the 200-step v0).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, eval_curve, last_adr_ranges, run_jobs, variant_runs, write_result  # noqa: E402

# ADR's thresholds in return units (t_L, t_H), per env: near the top of what a trained policy gets.
ADR_THRESHOLDS = {"cartpole": (300.0, 475.0), "hopper": (1000.0, 2500.0), "halfcheetah": (1500.0, 4000.0)}
VARIANTS = {"nominal": [], "dr": ["randomisation=dynamics"],
            "adr": ["randomisation=adr", "randomisation.adr.metric=return", "randomisation.adr.buffer_size=5"]}


def robustness(run: Path, spec: str, episodes: int) -> dict:
    out = run / f"bench-robustness-{spec.split(':')[0]}"
    proc = subprocess.run([sys.executable, "-m", "cli.main", "eval", str(run), f"robustness={spec}",
                           f"episodes={episodes}", f"out={out}"], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ})
    if proc.returncode != 0:
        raise RuntimeError(f"lfd eval {run} robustness={spec}: {proc.stderr[-800:]}")
    (written,) = sorted(out.glob("robustness*.json"))[-1:]
    return json.loads(written.read_text())


def main() -> None:
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from lfd.report.stats import bootstrap_ci, iqm

    args = dict(a.split("=", 1) for a in sys.argv[1:])
    env, algo = args.get("env", "cartpole"), args.get("algo", "ppo")
    steps, episodes = int(args.get("steps", 50_000)), int(args.get("episodes", 20))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    names = args.get("variants", "nominal,dr,adr").split(",")
    grid = args.get("grid", "force:0.25:2.5:6,length:0.25:2.5:6")
    low, high = ADR_THRESHOLDS[env]
    jobs = {}
    for v in names:
        extra = VARIANTS[v] + ([f"randomisation.adr.low_threshold={low}", f"randomisation.adr.high_threshold={high}"]
                               if v == "adr" else [])
        for seed in seeds:
            jobs[f"{v}/s{seed}"] = [f"algo={algo}", f"env={env}", f"seed={seed}", f"trainer.total_steps={steps}",
                                    f"trainer.eval_every={max(steps // 10, 1)}", "trainer.eval_episodes=10", *extra]
    if "trained" in args:  # the finished runs of an earlier call (its work directory); the rest trained now
        work = Path(args["trained"]).resolve()
        done = {}
        for key in jobs:
            found = sorted((work / key.replace("/", "_")).glob("*/*/*/run.json"))
            if found and json.loads(found[-1].read_text()).get("status") == "done":
                done[key] = found[-1].parent
        missing = {k: v for k, v in jobs.items() if k not in done}  # trained now, into the same directory
        done.update(run_jobs(missing, work))
    else:
        work = ROOT / "bench" / "work" / f"dr_robustness-{env}" / time.strftime("%Y%m%d-%H%M%S")
        done = run_jobs(jobs, work)
    results = {}
    for v in names:
        runs = variant_runs(done, v)
        packer = {seed: robustness(r, "packer", episodes) for seed, r in runs.items()}
        grids = {seed: robustness(r, grid, max(episodes // 4, 3)) for seed, r in runs.items()}
        rows = {}
        for row in ("default", "random", "extreme"):
            values = np.array([next(r for r in p["rows"] if r["condition"].lower() == row)["return_mean"]
                               for p in packer.values()])
            lo, hi = bootstrap_ci(values)
            rows[row] = {"iqm": iqm(values), "ci": [lo, hi], "per_seed": values.tolist()}
        adr_ranges = {seed: last_adr_ranges(r) for seed, r in runs.items()} if v == "adr" else {}
        results[v] = {"packer": rows, "grids": grids, "curves": {s: eval_curve(r) for s, r in runs.items()},
                      "adr_final_ranges": adr_ranges, "run_dirs": {s: str(r.relative_to(ROOT)) for s, r in runs.items()}}
        print(f"{v:8s} " + "  ".join(f"{row} {rows[row]['iqm']:.0f} [{rows[row]['ci'][0]:.0f}, {rows[row]['ci'][1]:.0f}]"
                                     for row in rows), flush=True)
    write_result(f"dr_robustness-{env}", {"env": env, "algo": algo, "steps": steps, "seeds": seeds,
                                           "episodes": episodes, "grid": grid, "variants": results,
                                           "headline": "IQM over seeds of the mean eval return per Packer row"})


if __name__ == "__main__":
    main()
