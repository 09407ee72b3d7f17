"""Issue 14: a residual policy (Silver et al. 2018; Johannink et al. 2019) on a degraded controller.

    python scripts/bench/residual_fetch.py [env=fetch_pick_and_place] [steps=20000] [seeds=0,1,2]
        [noise=0.004] [eval_every=2000] [variants=base,residual] [name=residual_fetch]

The base is lfd's scripted PickAndPlace expert, degraded by the env: Gaussian observation noise of
std `noise` (randomisation=observation; 0.004 takes the expert from success 1.0 to about 0.4 on
this machine's check). Evaluation runs under the same degradation (randomisation.evaluate=true),
20 episodes every `eval_every` steps. Variants, each for every seed, at equal env steps:
  base      algo.residual=scripted with no updates (learning_starts > steps): the degraded expert alone
  residual  algo=td3_her algo.residual=scripted: TD3+HER learns a residual on top of it
  scale<x>, l2_<x>, burnin<x>   the residual with algo.residual_scale, residual_l2 or residual_burn_in
            set to x (the residual collapsed its base in the first runs: these test why)
Each seed's last logged train/residual_abs (the mean |residual| on replay batches) is recorded beside its curve.
Headline: `lfd report`'s IQM over seeds of each seed's mean success over its last 3 evaluations.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, fmt_row, last_metric, run_jobs, script_args, variant_report, write_result  # noqa: E402


PREFIXES = {"scale": "algo.residual_scale", "l2_": "algo.residual_l2", "burnin": "algo.residual_burn_in"}


def variant(name: str, steps: int) -> list[str]:
    if name == "base":
        return [f"algo.learning_starts={steps + 1}"]
    if name == "residual":
        return []
    for prefix, key in PREFIXES.items():
        if name.startswith(prefix) and name[len(prefix):]:
            return [f"{key}={name[len(prefix):]}"]
    raise SystemExit(f"unknown variant '{name}'; valid: base, residual, {', '.join(p + '<x>' for p in PREFIXES)}")


def main() -> None:
    args = script_args()
    env, steps = args.get("env", "fetch_pick_and_place"), int(args.get("steps", 20_000))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    noise = float(args.get("noise", 0.004))
    degrade = ["randomisation=observation", f"randomisation.observation.noise_std={noise}",
               "randomisation.evaluate=true"]
    common = [f"env={env}", "algo=td3_her", "algo.residual=scripted", f"trainer.total_steps={steps}",
              f"trainer.eval_every={args.get('eval_every', 2000)}", "trainer.eval_episodes=20",
              "trainer.log_every=2000", *degrade]
    names = args.get("variants", "base,residual").split(",")
    variants = {v: variant(v, steps) for v in names}
    jobs = {f"{v}/s{seed}": [*common, f"seed={seed}", *extra] for v, extra in variants.items() for seed in seeds}
    done = run_jobs(jobs, ROOT / "bench" / "work" / "residual_fetch" / time.strftime("%Y%m%d-%H%M%S"))
    results = {}
    for v in variants:
        if (report := variant_report(done, v)) is None:
            continue
        runs, headline, curves = report
        residual_abs = {s: last_metric(r, "train/residual_abs") for s, r in runs.items()}
        results[v] = {"overrides": common + variants[v], "headline": headline, "residual_abs_last": residual_abs,
                      "curves": curves}
        print(f"{v:9s} {fmt_row(headline)}; last mean |residual| per seed: {residual_abs}", flush=True)
    write_result(args.get("name", "residual_fetch"), {"env": env, "steps": steps, "seeds": seeds, "observation_noise": noise,
                                    "variants": results})


if __name__ == "__main__":
    main()
