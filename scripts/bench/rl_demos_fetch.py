"""TD3 + HER + demos (Nair et al. 2018) on FetchPickAndPlace (or FetchPush) from 100 scripted demos.

    python scripts/bench/rl_demos_fetch.py [env=fetch_pick_and_place] [steps=300000] [demos=100]
        [algo=td3_her_demos] [eval_every=5000] [seed=0] [extra overrides ...]

Prints eval success against env steps and wall time, and the first step at >= 0.9 success.
Extra `key=value` arguments that contain a dot are passed to `lfd train` (ablations:
algo.q_filter=false, algo.bc_weight=0, algo.demo_reset_prob=0, algo=td3_her for no demos), and
reward=mix reward.lam=<lam> for the GAIL + task reward of Zhu et al. (2018).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, collect_demos, eval_curve, run_lfd, train_sps, write_result  # noqa: E402


def main() -> None:
    args = dict(a.split("=", 1) for a in sys.argv[1:])
    env, algo = args.get("env", "fetch_pick_and_place"), args.get("algo", "td3_her_demos")
    steps, n_demos, seed = int(args.get("steps", 300_000)), int(args.get("demos", 100)), int(args.get("seed", 0))
    # Passed to lfd train: dotted keys, and the reward group (reward=mix reward.lam=0.5 for Zhu et al.'s mix).
    extra = [f"{k}={v}" for k, v in args.items() if "." in k or k == "reward"]
    # Kept (git-ignored) so a long run's curve can be read while it trains, or after a crash.
    tag = "".join(f"-{k.split('.')[-1]}{v}" for k, v in args.items() if k in ("reward", "reward.lam"))
    work = ROOT / "bench" / "work" / f"{algo}-{env}-s{seed}{tag}"
    work.mkdir(parents=True, exist_ok=True)
    environ = {"MINARI_DATASETS_PATH": str(work / "minari")}
    collect_demos([f"env={env}", f"episodes={n_demos}", f"dataset={env}/scripted{n_demos}-v0"], environ,
                  reuse_existing=True)
    demos = [f"demos={env}/scripted{n_demos}-v0"] if "demos" in algo else []
    run = run_lfd([f"algo={algo}", f"env={env}", f"seed={seed}", *demos, f"trainer.total_steps={steps}",
                   f"trainer.eval_every={args.get('eval_every', 5000)}", "trainer.eval_episodes=20",
                   "trainer.log_every=5000", "trainer.checkpoint_every=50000", *extra], work / "runs",
                  env=environ)
    curve = eval_curve(run, "eval/success")
    first = next(((s, w) for s, w, v in curve if v >= 0.9), None)
    for s, w, v in curve:
        print(f"step {s:7d}  {w:7.0f} s  success {v:.2f}")
    print(f"first >= 0.9: {first}; train steps/s median {train_sps(run):.0f}")
    write_result("rl_demos_fetch", {"env": env, "algo": algo, "seed": seed, "demos": n_demos, "steps": steps,
                                    "extra": extra, "curve": curve, "first_at_0.9": first, "train_sps": train_sps(run)})


if __name__ == "__main__":
    main()
