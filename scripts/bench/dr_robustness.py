"""Issue 14: nominal training vs domain randomisation vs ADR, evaluated as Packer et al. (2018) do.

    python scripts/bench/dr_robustness.py [env=cartpole] [algo=ppo] [steps=50000] [seeds=0,1,2]
        [variants=nominal,dr,adr] [episodes=20] [grid=<per env>] [work=<dir>] [nominal_from=<dir>]

Each variant trains `algo` on `env` for `steps` env steps per seed (at most two runs at once):
  nominal  the simulator as shipped
  dr       randomisation=dynamics: every episode samples env.dynamics (Packer's "random" ranges)
  adr      randomisation=adr with metric=return: ranges start at the nominal model and widen while
           the policy's return on a boundary is >= ADR_THRESHOLDS[env][1] (narrow <= [0])
Then every run is evaluated with `lfd eval <run> robustness=packer` (Default: nominal; Random:
parameters drawn from Packer's R ranges; Extreme: from E ranges outside R; `episodes` each) and
with `lfd eval <run> robustness=<grid>` (a 2-D grid of fixed factors: CartPole's force x pole
length, Hopper's and HalfCheetah's body mass x friction). Headline per variant and row: the IQM
over seeds of the mean return, with a bootstrap 95% interval (lfd.report.stats).
CartPole-v1 pays up to 500 (Packer et al. used the 200-step v0).

Hopper and HalfCheetah with TD3 train on the common MuJoCo recipe that td3_hopper_peers.py runs
(its LFD overrides: 10k random steps, batch 256, a 1M replay, ...), evaluated every 10k steps and
checkpointed every 25k. Their runs take hours each, so training spans sessions: the runs live in
``work`` (default bench/work/dr_robustness-<env>-<algo>), and calling the script again with the
same arguments keeps the finished runs, continues the interrupted ones from their last checkpoint
(`lfd train resume=`) and starts the missing ones; the evaluations and the result file come once
every run has finished. ``nominal_from=<td3_hopper_peers work dir>`` takes the nominal runs from
td3_hopper_peers.py (its lfd-s<seed> runs: the same recipe, so the same experiment) instead of
training them again. ``trained=`` is an older name for ``work=``. ``reuse_studies=true`` keeps a study a
run already holds from the same command on its final checkpoint (`evaluate_only=true` writes them for
the finished runs, training nothing, while other runs still train), instead of evaluating it again.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (ROOT, eval_curve, finished, last_adr_ranges, made_with, newest_run, robustness_study,  # noqa: E402
                    run_jobs, run_name, script_args, variant_runs, write_result)
from td3_hopper_peers import LFD as MUJOCO_TD3  # noqa: E402

# ADR's thresholds in return units (t_L, t_H), per env. CartPole: near the top of what a trained
# policy gets. Hopper: TD3 on the recipe is at 1,900-2,600 at 300k (td3_hopper_peers), so 1,600 is
# a return it reaches mid-run, and the ranges have the rest of training to widen.
ADR_THRESHOLDS = {"cartpole": (300.0, 475.0), "hopper": (800.0, 1600.0), "halfcheetah": (1500.0, 4000.0)}
GRIDS = {"cartpole": "force:0.25:2.5:6,length:0.25:2.5:6", "hopper": "body_mass:0.5:1.5:5,friction:0.5:1.5:5",
         "halfcheetah": "body_mass:0.5:1.5:5,friction:0.5:1.5:5"}
MUJOCO = ("hopper", "halfcheetah")
VARIANTS = {"nominal": [], "dr": ["randomisation=dynamics"],
            "adr": ["randomisation=adr", "randomisation.adr.metric=return", "randomisation.adr.buffer_size=5"]}


def schedule(env: str, algo: str, steps: int) -> list[str]:
    """Training length and evaluations, and for TD3 on MuJoCo the recipe td3_hopper_peers.py runs."""
    if env in MUJOCO and algo == "td3":
        recipe = [o for o in MUJOCO_TD3 if not o.startswith(("algo=", "env="))]
        return [*recipe, f"trainer.total_steps={steps}", "trainer.eval_every=10000", "trainer.eval_episodes=10",
                "trainer.log_every=5000", "trainer.checkpoint_every=25000"]
    return [f"trainer.total_steps={steps}", f"trainer.eval_every={max(steps // 10, 1)}", "trainer.eval_episodes=10"]


def peer_nominal_runs(peers: Path, seeds: list[int], steps: int) -> dict[str, Path]:
    """td3_hopper_peers.py's lfd runs as the nominal variant, those that finished ``steps`` on the same
    recipe (the command holds every override of MUJOCO_TD3); td3_hopper_peers.py continues the others."""
    found = {}
    for seed in seeds:
        runs = sorted((peers / f"lfd-s{seed}").glob("td3/*/*/run.json"))
        if not runs:
            continue
        meta = json.loads(runs[-1].read_text())
        if not made_with(meta, [*MUJOCO_TD3, f"seed={seed}"]):
            raise SystemExit(f"nominal_from: {runs[-1].parent} is not td3_hopper_peers' recipe for seed {seed}")
        if finished(meta, steps):
            found[f"nominal/s{seed}"] = runs[-1].parent
        else:
            print(f"nominal_from: seed {seed}'s run is at step {meta.get('step')} of {steps}", flush=True)
    return found


def main() -> None:
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from lfd.report.stats import bootstrap_ci, iqm

    args = script_args()
    env, algo = args.get("env", "cartpole"), args.get("algo", "ppo")
    steps, episodes = int(args.get("steps", 50_000)), int(args.get("episodes", 20))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    names = args.get("variants", "nominal,dr,adr").split(",")
    grid = args.get("grid", GRIDS.get(env, GRIDS["cartpole"]))
    evaluate_only = args.get("evaluate_only", "false") == "true"
    reuse = evaluate_only or args.get("reuse_studies", "false") == "true"  # evaluate_only keeps what is there
    low, high = ADR_THRESHOLDS[env]
    jobs = {}
    for v in names:
        extra = VARIANTS[v] + ([f"randomisation.adr.low_threshold={low}", f"randomisation.adr.high_threshold={high}"]
                               if v == "adr" else [])
        for seed in seeds:
            jobs[f"{v}/s{seed}"] = [f"algo={algo}", f"env={env}", f"seed={seed}", *schedule(env, algo, steps), *extra]
    work = Path(args.get("work", args.get("trained", ROOT / "bench" / "work" / f"dr_robustness-{env}-{algo}")))
    done, train = {}, jobs
    if "nominal_from" in args:  # td3_hopper_peers.py trains (and continues) these; here they are only read
        done.update(peer_nominal_runs(Path(args["nominal_from"]).resolve(), seeds, steps))
        train = {k: v for k, v in jobs.items() if not k.startswith("nominal/")}

    def studies(run: Path) -> tuple[dict, dict]:
        """The run's Packer rows and its grid; each study's table and heatmap stay in the run, under
        bench-robustness-<kind>."""
        return (robustness_study(run, "packer", episodes, run / "bench-robustness-packer", reuse=reuse),
                robustness_study(run, grid, max(episodes // 4, 3), run / f"bench-robustness-{grid.split(':')[0]}",
                                 reuse=reuse))

    if evaluate_only:  # the finished runs' studies now; no training, no result
        for key in train:
            run = newest_run(work.resolve() / key.replace("/", "_"))  # the run continue_or_start would keep
            if run is not None and finished(json.loads((run / "run.json").read_text()), steps):
                done[key] = run
        for key, run in sorted(done.items()):
            studies(run)
            print(f"evaluated {key}: {run_name(run)}", flush=True)
        return
    done.update(run_jobs(train, work.resolve(), resume=True))
    unfinished = sorted(set(jobs) - set(done))
    if unfinished:
        raise SystemExit(f"not evaluated: {', '.join(unfinished)} did not finish (see above); "
                         "the same command again continues them")
    results = {}
    for v in names:
        runs = variant_runs(done, v)
        both = {seed: studies(r) for seed, r in runs.items()}
        packer, grids = ({seed: b[0] for seed, b in both.items()}, {seed: b[1] for seed, b in both.items()})
        rows = {}
        for row in ("default", "random", "extreme"):
            values = np.array([next(r for r in p["rows"] if r["condition"].lower() == row)["return_mean"]
                               for p in packer.values()])
            lo, hi = bootstrap_ci(values)
            rows[row] = {"iqm": iqm(values), "ci": [lo, hi], "per_seed": values.tolist()}
        adr_ranges = {seed: last_adr_ranges(r) for seed, r in runs.items()} if v == "adr" else {}
        results[v] = {"packer": rows, "grids": grids, "curves": {s: eval_curve(r) for s, r in runs.items()},
                      "adr_final_ranges": adr_ranges, "run_dirs": {s: run_name(r) for s, r in runs.items()}}
        print(f"{v:8s} " + "  ".join(f"{row} {rows[row]['iqm']:.0f} [{rows[row]['ci'][0]:.0f}, {rows[row]['ci'][1]:.0f}]"
                                     for row in rows), flush=True)
    write_result(f"dr_robustness-{env}", {"env": env, "algo": algo, "steps": steps, "seeds": seeds,
                                           "episodes": episodes, "grid": grid, "variants": results,
                                           "headline": "IQM over seeds of the mean eval return per Packer row"})


if __name__ == "__main__":
    main()
