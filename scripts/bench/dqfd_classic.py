"""DQfD against DQN on MountainCar-v0 and Acrobot-v1 with 1 to 10 scripted demos: return curves.

    python scripts/bench/dqfd_classic.py [envs=mountain_car,acrobot] [demos=1,5,10] [steps=50000] [seed=0]

Both use nets [64, 64] (model=mlp_small) and the schema defaults otherwise; evaluation: 10
greedy episodes every steps/10. Reports each curve and the first step whose eval return is
within 10% of the scripted expert's return (MountainCar about -120, Acrobot about -82).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, collect_demos, eval_curve, run_lfd, write_result  # noqa: E402


def main() -> None:
    args = dict(a.split("=", 1) for a in sys.argv[1:])
    envs = args.get("envs", "mountain_car,acrobot").split(",")
    sizes = [int(x) for x in args.get("demos", "1,5,10").split(",")]
    steps, seed = int(args.get("steps", 50_000)), int(args.get("seed", 0))
    work = ROOT / "bench" / "work" / f"dqfd-s{seed}"
    environ = {"MINARI_DATASETS_PATH": str(work / "minari")}
    results = {}
    for env in envs:
        collect_demos([f"env={env}", f"episodes={max(sizes)}"], environ, reuse_existing=True)
        info = subprocess.run([sys.executable, "-m", "cli.main", "demos", "info", f"{env}/scripted-v0"], cwd=ROOT,
                              capture_output=True, text=True, env={**os.environ, **environ}).stdout
        expert = float(next(line.split("│")[2] for line in info.splitlines() if "return_mean" in line))
        common = [f"env={env}", f"seed={seed}", "model=mlp_small", f"trainer.total_steps={steps}",
                  f"trainer.eval_every={steps // 10}", "trainer.eval_episodes=10", f"trainer.checkpoint_every={steps}"]
        runs = {"dqn": run_lfd(["algo=dqn", *common], work / "runs", env=environ)}
        for n in sizes:
            runs[f"dqfd-{n}"] = run_lfd(["algo=dqfd", f"demos={env}/scripted-v0", f"demos.episodes={n}", *common],
                                        work / "runs", env=environ)
        threshold = expert * 1.1  # returns are negative: within 10% of the expert
        results[env] = {"expert_return": expert}
        for name, run in runs.items():
            curve = eval_curve(run)
            first = next((s for s, _, v in curve if v >= threshold), None)
            results[env][name] = {"curve": curve, "first_step_within_10pct_of_expert": first}
            print(f"{env:13s} {name:8s} " + " ".join(f"{s // 1000}k:{v:.0f}" for s, _, v in curve)
                  + f" | first within 10% of expert ({expert:.0f}): {first}")
    write_result("dqfd_classic", {"steps": steps, "seed": seed, "results": results})


if __name__ == "__main__":
    main()
