"""TD3 on HalfCheetah-v5 and Hopper-v5: eval return after N env steps, and training steps/s.

    python scripts/bench/td3_mujoco.py [steps=100000] [envs=halfcheetah,hopper] [seed=0]

Reference (CleanRL's TD3, 1M steps): about 9.6k on HalfCheetah and 3.1k on Hopper. Settings follow
the common MuJoCo recipe: nets [256, 256], batch 256, lr 3e-4, 10k random steps first.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import eval_curve, run_lfd, script_args, train_sps, write_result  # noqa: E402


def main() -> None:
    args = script_args()
    steps, seed = int(args.get("steps", 100_000)), int(args.get("seed", 0))
    envs = args.get("envs", "halfcheetah,hopper").split(",")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for env in envs:
            run = run_lfd(["algo=td3", f"env={env}", f"seed={seed}", f"trainer.total_steps={steps}",
                           "algo.learning_starts=10000", f"trainer.eval_every={steps // 10}",
                           "trainer.eval_episodes=5", "trainer.log_every=5000",
                           f"trainer.checkpoint_every={steps}"], Path(tmp))
            curve = eval_curve(run)
            out[env] = {"steps": steps, "final_return": curve[-1][2], "wall_time_s": curve[-1][1],
                        "train_sps_median": train_sps(run), "curve": curve}
            print(f"td3 {env}: return {curve[-1][2]:.1f} after {steps} steps, "
                  f"{out[env]['train_sps_median']:.0f} env steps/s, {curve[-1][1]:.0f} s")
    write_result("td3_mujoco", {"benchmark": "td3_mujoco", "seed": seed, "results": out})


if __name__ == "__main__":
    main()
