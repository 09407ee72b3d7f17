"""GAIL from a few expert trajectories on MuJoCo (the GAIL paper's Hopper / HalfCheetah rows).

    python scripts/bench/gail_mujoco.py [env=halfcheetah] [trajectories=4] [steps=1000000]
        [algos=gail_sac,gail] [expert=<run or checkpoint dir>] [expert_algo=td3] [expert_steps=100000]
        [expert_seed=<seed>] [eval_every=10000] [seed=0] [runs=<algo>:<run dir>,...]

Without expert=, trains an `expert_algo` expert first (kept under bench/experts/<env>/). The
expert is the run's checkpoint with the best evaluation return (every checkpoint is kept; on
Hopper the return swings by 2,000 between evaluations, so the last one is a lottery); expert= a
run directory picks the same way, expert= a checkpoint directory uses that one. Collects the
expert's trajectories as a Minari dataset, then runs each algo from `trajectories` of them and
reports the scaled return (0 = random, 1 = the expert, re-measured over 10 episodes on the
evaluation seeds) against env steps. Runs are kept under bench/work/gail_mujoco-<env>/ so a long
run's curve can be read while it trains; `runs=gail_sac:<run dir>` reports that run (finished or
not: the result says which) instead of training one, for a run stopped by hand.
Target (issue 5): >= 0.95 scaled from 4 trajectories within 1M env steps, off-policy (gail_sac);
the on-policy variant's curve beside it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (ROOT, baseline_return, best_checkpoint, collect_demos, eval_curve, lfd_eval, run_lfd,  # noqa: E402
                    script_args, write_result)


def main() -> None:
    args = script_args()
    env, n = args.get("env", "halfcheetah"), int(args.get("trajectories", 4))
    steps, seed = int(args.get("steps", 1_000_000)), int(args.get("seed", 0))
    algos = args.get("algos", "gail_sac,gail").split(",")
    work = ROOT / "bench" / "work" / f"gail_mujoco-{env}"
    environ = {"MINARI_DATASETS_PATH": str(work / "minari")}
    expert = Path(args["expert"]) if "expert" in args else None
    if expert is None:
        expert_steps = int(args.get("expert_steps", 100_000))
        expert_seed = args.get("expert_seed", seed)
        expert = run_lfd([f"algo={args.get('expert_algo', 'td3')}", f"env={env}", f"seed={expert_seed}",
                          f"trainer.total_steps={expert_steps}", "algo.learning_starts=10000",
                          "trainer.eval_every=10000", "trainer.checkpoint_every=10000", "trainer.keep_checkpoints=0",
                          "trainer.save_replay=false"], ROOT / "bench" / "experts" / env)
        print(f"trained expert {expert}", flush=True)
    if not (expert / "meta.json").exists():
        expert = best_checkpoint(expert)
    print(f"expert checkpoint {expert}", flush=True)
    collect_demos([f"env={env}", "expert=checkpoint", f"expert.path={expert}", "episodes=25", "success_only=false",
                   f"dataset={env}/expert-v0"], environ, reuse_existing=True)
    expert_return = lfd_eval(expert, "10", environ)["return_mean"]
    rand = baseline_return(env, "random", 10, seed)
    print(f"expert return {expert_return:.1f}, random {rand:.1f}", flush=True)
    results = {}
    given = dict(item.split(":", 1) for item in args["runs"].split(",")) if "runs" in args else {}
    for algo in algos:
        if algo in given:
            run = Path(given[algo])
        else:
            run = run_lfd([f"algo={algo}", f"env={env}", f"seed={seed}", f"demos={env}/expert-v0",
                           f"demos.episodes={n}", f"trainer.total_steps={steps}",
                           f"trainer.eval_every={args.get('eval_every', 10000)}", "trainer.eval_episodes=10",
                           "trainer.checkpoint_every=50000"], work / "runs", env=environ)
        curve = [(s, w, (v - rand) / (expert_return - rand)) for s, w, v in eval_curve(run)]
        first = next((s for s, _, v in curve if v >= 0.95), None)
        status = json.loads((run / "run.json").read_text()).get("status")
        results[algo] = {"run": str(run), "status": status, "scaled_curve": curve, "first_at_0.95": first}
        print(f"{algo}: scaled " + " ".join(f"{s // 1000}k:{v:.2f}" for s, _, v in curve) + f" | first >= 0.95: {first}",
              flush=True)
    write_result("gail_mujoco", {"env": env, "trajectories": n, "steps": steps, "expert": str(expert),
                                 "expert_return": expert_return, "random_return": rand, "results": results})


if __name__ == "__main__":
    main()
