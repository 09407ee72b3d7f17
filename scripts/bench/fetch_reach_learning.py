"""SAC+HER on FetchReach: eval success against env steps, over several seeds.

    python scripts/bench/fetch_reach_learning.py [steps=5000] [seeds=0,1,2] [model=mlp_small]

Target (issue 2): eval success >= 0.95 within 5,000 env steps. Reference: SB3 with the RL Zoo
settings reaches 1.0 from about 4,000 steps. Evaluation: 20 deterministic episodes every 500 steps.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import eval_curve, run_lfd, train_sps, write_result  # noqa: E402


def main() -> None:
    args = dict(a.split("=", 1) for a in sys.argv[1:])
    steps = int(args.get("steps", 5000))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    model = args.get("model", "mlp_small")
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            run = run_lfd(["algo=sac_her", "env=fetch_reach", f"model={model}", f"seed={seed}",
                           f"trainer.total_steps={steps}", "trainer.eval_every=500", "trainer.eval_episodes=20",
                           f"trainer.checkpoint_every={steps}"], Path(tmp))
            curve = eval_curve(run, "eval/success")
            first = next((step for step, _, s in curve if s >= 0.95), None)
            runs[seed] = {"curve": curve, "first_step_at_0.95": first, "final_success": curve[-1][2],
                          "wall_time_s": curve[-1][1], "train_sps_median": train_sps(run)}
            print(f"seed {seed}: success " + " ".join(f"{s}:{v:.2f}" for s, _, v in curve)
                  + f" | first >= 0.95 at {first} | {curve[-1][1]:.0f} s")
    finals = [r["final_success"] for r in runs.values()]
    firsts = [r["first_step_at_0.95"] for r in runs.values()]
    print(f"final success median {statistics.median(finals):.2f} (min {min(finals):.2f}); "
          f"steps to 0.95: {firsts}")
    write_result("fetch_reach_learning", {"benchmark": "fetch_reach_learning", "steps": steps, "model": model,
                                          "target": "eval success >= 0.95 within 5000 env steps",
                                          "runs": runs})


if __name__ == "__main__":
    main()
