"""TD3 + HER + demos (Nair et al. 2018) on FetchPickAndPlace (or FetchPush) from 100 scripted demos,
over seeds, and its ablations side by side.

    python scripts/bench/rl_demos_fetch.py [env=fetch_pick_and_place] [steps=40000] [demos=100]
        [variants=paper,q_weight1] [seeds=0,1,2] [eval_every=5000] [name=rl_demos_fetch] [pixels=<size>]
        [asymmetric=true] [checkpoint_every=20000] [work=<runs dir>] [extra overrides ...]

Variants (each run for every seed; at most two runs at once, this machine's two cores):
  paper         algo=td3_her_demos: Nair et al.'s actor loss (lambda1 = q_weight = 0.001, BC summed over
                demo rows), Q-filter, demo-state resets, 100 demos
  q_weight1     the same with q_weight=1 (lfd's weighting before issue 12: BC about 1000x weaker)
  no_q_filter   algo.q_filter=false          no_bc        algo.bc_weight=0
  no_resets     algo.demo_reset_prob=0       no_demos     algo=td3_her (HER alone, gamma 0.98, batch 512)
  dr, adr       randomisation=dynamics | adr (issue 14): object mass/friction, table friction
  lam0.5, lam0.9, ...  reward=mix reward.lam=<lam>: Zhu et al. (2018)'s GAIL + task reward mix on the recipe
`grid=object_mass:0.5:2:4,object_friction:0.5:1.5:3` also evaluates every run over that robustness grid
(`lfd eval <run> robustness=<grid> episodes=grid_episodes`, default 10) and keeps the tables;
`grid_contact=own` evaluates every run's grid with the friction parameters governing their contacts
(`lfd eval ... contact=own`), nominal runs included, whatever rule each was trained with.
`runs=paper/s1:<run dir>,...` reports finished runs (e.g. from an earlier session, same settings) for
those variant/seed pairs instead of training them. Extra `key=value` arguments that contain a dot are passed to every `lfd train` (e.g. algo.batch_size=256).
Headline per variant: `lfd report`'s IQM over seeds of each seed's mean eval success over its last 3
evaluations (20 episodes each), with a bootstrap 95% interval; the first step at >= 0.9 beside it.
Runs are kept under bench/work/<name>/<stamp>/ (git-ignored) so a long run's curve can be read.
Long budgets (pixels on a CPU) span sessions with ``work=<runs dir>``: every run lives there and checkpoints
(with its replay) every ``checkpoint_every`` env steps, and the same command again keeps the finished runs
and continues the stopped ones (`lfd train resume=`); the result is written once all have finished.

`pixels=<size>` (issue 17; Pinto et al. 2018's setup): the demos are collected from pixels (`lfd demos collect
env.obs=pixels`, size x size, 3 stacked RGB frames from Fetch's external_camera_0, the state vector recorded
beside them) and every run observes pixels with model=cnn and, unless `asymmetric=false`, algo.asymmetric=true
(critics on the state, the actor on frames). A pixel update at model=cnn's DrQ sizes takes seconds on a CPU:
give device=cuda on a GPU machine, e.g. `name=pixels_pick_and_place pixels=84 variants=paper device=cuda`.
A CPU-sized pixel run passes smaller model sizes through, e.g. `pixels=48 model.conv_layers=2
model.conv_channels=16 model.hidden=[256,256] work=bench/work/pixels_pick_and_place/runs`.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (ROOT, adr_range_curve, collect_demos, continue_jobs, fmt_row, last_adr_ranges,  # noqa: E402
                    robustness_study, lfd_overrides, run_jobs, run_name, script_args, train_sps, variant_report, write_result)


VARIANTS = {"paper": ["algo=td3_her_demos"], "q_weight1": ["algo=td3_her_demos", "algo.q_weight=1"],
            "no_q_filter": ["algo=td3_her_demos", "algo.q_filter=false"],
            "no_bc": ["algo=td3_her_demos", "algo.bc_weight=0"],
            "no_resets": ["algo=td3_her_demos", "algo.demo_reset_prob=0"],
            # issue 14: domain randomisation of the object's mass and friction and the table's friction
            # (env.dynamics), and ADR over the same parameters, growing from the nominal model
            "dr": ["algo=td3_her_demos", "randomisation=dynamics"],
            "adr": ["algo=td3_her_demos", "randomisation=adr"],
            # HER alone, with the recipe's own settings (td3_her's defaults differ: gamma 0.95, batch 256)
            "no_demos": ["algo=td3_her", "algo.gamma=0.98", "algo.batch_size=512"]}


def variant(name: str) -> list[str]:
    if name.startswith("lam"):
        return ["algo=td3_her_demos", "reward=mix", f"reward.lam={float(name[3:])}"]
    if name not in VARIANTS:
        raise SystemExit(f"unknown variant '{name}'; valid: {', '.join(VARIANTS)}, lam<value>")
    return VARIANTS[name]


def main() -> None:
    args = script_args()
    env, name = args.get("env", "fetch_pick_and_place"), args.get("name", "rl_demos_fetch")
    steps, n_demos = int(args.get("steps", 40_000)), int(args.get("demos", 100))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    names = args.get("variants", "paper,q_weight1").split(",")
    extra = lfd_overrides(args)  # passed to every lfd train
    work = ROOT / "bench" / "work" / name
    work.mkdir(parents=True, exist_ok=True)
    environ = {"MINARI_DATASETS_PATH": str(work / "minari")}
    pixels = ["env.obs=pixels", f"env.pixels.width={args['pixels']}", f"env.pixels.height={args['pixels']}"] \
        if args.get("pixels") else []
    dataset = f"{env}/scripted{n_demos}{'-pixels' + args['pixels'] if pixels else ''}-v0"
    collect_demos([f"env={env}", f"episodes={n_demos}", f"dataset={dataset}", *pixels], environ, reuse_existing=True)
    if pixels:  # what every run adds: the frames, the conv encoder, the asymmetric critic, the device
        pixels += ["model=cnn", f"algo.asymmetric={args.get('asymmetric', 'true')}",
                   f"device={args.get('device', 'cpu')}"]
    jobs = {}
    for v in names:
        overrides = variant(v) + pixels
        demos = [f"demos={dataset}"] if "algo=td3_her_demos" in overrides else []
        for seed in seeds:
            jobs[f"{v}/s{seed}"] = [*overrides, f"env={env}", f"seed={seed}", *demos, f"trainer.total_steps={steps}",
                                    f"trainer.eval_every={args.get('eval_every', 5000)}", "trainer.eval_episodes=20",
                                    "trainer.log_every=5000",
                                    f"trainer.checkpoint_every={min(steps, int(args.get('checkpoint_every', 20000)))}",
                                    *extra]
    given = dict(kv.split(":", 1) for kv in args["runs"].split(",")) if args.get("runs") else {}
    for key, path in given.items():  # already trained: check it is what this job would have run
        if key not in jobs:
            raise SystemExit(f"runs={key}:... names no job of this benchmark; jobs: {', '.join(jobs)}")
        status = json.loads((Path(path) / "run.json").read_text())
        if status.get("status") != "done" or status.get("step") != steps:
            raise SystemExit(f"{path}: not a finished {steps}-step run ({status.get('status')}, step {status.get('step')})")
    todo = {k: v for k, v in jobs.items() if k not in given}
    if args.get("work"):  # runs that span sessions: the same command continues them
        done = continue_jobs(todo, (ROOT / args["work"]).resolve(), environ)  # ROOT / an absolute path: that path
    else:
        done = run_jobs(todo, work / time.strftime("%Y%m%d-%H%M%S"), environ)
    done.update({k: Path(v).resolve() for k, v in given.items()})
    results = {}
    for v in names:
        if (report := variant_report(done, v)) is None:
            continue
        runs, headline, curves = report
        firsts = {seed: next((s for s, _, x in c if x >= 0.9), None) for seed, c in curves.items()}
        grids = {seed: robustness_study(r, args["grid"], int(args.get("grid_episodes", 10)),
                                        contact=args.get("grid_contact"))
                 for seed, r in runs.items()} if args.get("grid") else {}
        adr = {seed: last_adr_ranges(r) for seed, r in runs.items()}
        results[v] = {"overrides": variant(v), "headline": headline, "first_step_at_0.9": firsts, "grids": grids,
                      "adr_ranges_last": adr if any(adr.values()) else {},
                      "adr_range_curves": {seed: adr_range_curve(r) for seed, r in runs.items()} if any(adr.values())
                      else {},
                      "train_sps_median": {seed: train_sps(r) for seed, r in runs.items()}, "curves": curves}
        print(f"{v:12s} {fmt_row(headline)}; first >= 0.9: {firsts}", flush=True)
    write_result(name, {"env": env, "demos": n_demos, "steps": steps, "seeds": seeds, "extra": extra, "pixels": pixels,
                        "reused_runs": {k: run_name(Path(v).resolve()) for k, v in given.items()},  # (no machine paths)
                        "variants": results})


if __name__ == "__main__":
    main()
