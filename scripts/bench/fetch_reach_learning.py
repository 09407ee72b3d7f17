"""SAC+HER on FetchReach: eval success against env steps, over several seeds.

    python scripts/bench/fetch_reach_learning.py [steps=5000] [seeds=0,1,2,3,4] [model=mlp_small]

Target (issue 2): eval success >= 0.95 within 5,000 env steps. Reference: SB3 with the RL Zoo
settings reaches 1.0 from about 4,000 steps. Evaluation: 20 deterministic episodes every 500 steps.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import eval_curve, fmt_row, run_jobs, script_args, seed_report, train_sps, write_result  # noqa: E402


def main() -> None:
    args = script_args()
    steps = int(args.get("steps", 5000))
    seeds = [int(s) for s in args.get("seeds", "0,1,2,3,4").split(",")]
    model = args.get("model", "mlp_small")
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        jobs = {f"s{seed}": ["algo=sac_her", "env=fetch_reach", f"model={model}", f"seed={seed}",
                             f"trainer.total_steps={steps}", "trainer.eval_every=500", "trainer.eval_episodes=20",
                             f"trainer.checkpoint_every={steps}"] for seed in seeds}
        done = run_jobs(jobs, Path(tmp))
        headline = seed_report(list(done.values()), "eval/success")
        for key, run in done.items():
            curve = eval_curve(run, "eval/success")
            first = next((step for step, _, s in curve if s >= 0.95), None)
            runs[key] = {"curve": curve, "first_step_at_0.95": first, "final_success": curve[-1][2],
                         "wall_time_s": curve[-1][1], "train_sps_median": train_sps(run)}
            print(f"{key}: success " + " ".join(f"{s}:{v:.2f}" for s, _, v in curve)
                  + f" | first >= 0.95 at {first} | {curve[-1][1]:.0f} s")
    headline.pop("per_run")
    print(f"final eval success: {fmt_row(headline)}; first step >= 0.95 per seed: "
          f"{[r['first_step_at_0.95'] for r in runs.values()]}")
    write_result("fetch_reach_learning", {"benchmark": "fetch_reach_learning", "steps": steps, "model": model,
                                          "seeds": seeds, "target": "eval success >= 0.95 within 5000 env steps",
                                          "headline": headline, "runs": runs})


if __name__ == "__main__":
    main()
