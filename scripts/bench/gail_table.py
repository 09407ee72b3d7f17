"""The GAIL paper's table (Ho & Ermon 2016) with lfd's scripted experts: scaled return of GAIL.

    python scripts/bench/gail_table.py [envs=cartpole,acrobot,mountain_car] [trajectories=1,4,7,10]
        [algo=gail] [steps=cartpole:30000,acrobot:50000,mountain_car:100000,pendulum:20000]
        [eval_episodes=10] [seed=0] [any other lfd train override, e.g. reward.discriminator.reward_form=gail,
        or algo=dqn reward=imitation for GAIL's reward on DQN]

Scaled return: 0 = a uniformly random policy, 1 = the scripted expert, both on the evaluation
seeds. Each run is `lfd train algo=<algo> demos=<env>/scripted-v0 demos.episodes=<n>`; the paper
reaches about 1.0 on these three tasks with TRPO and far more env steps per run. Prints the table
and each run's curve; writes bench/results/gail_table-<stamp>.json.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bc_table import baseline_return  # noqa: E402
from common import collect_demos, eval_curve, run_lfd, write_result  # noqa: E402

DEFAULT_STEPS = {"cartpole": 30_000, "acrobot": 50_000, "mountain_car": 100_000, "pendulum": 20_000}


def main() -> None:
    args = dict(a.split("=", 1) for a in sys.argv[1:])
    envs = args.get("envs", "cartpole,acrobot,mountain_car").split(",")
    sizes = [int(x) for x in args.get("trajectories", "1,4,7,10").split(",")]
    algo, seed, evals = args.get("algo", "gail"), int(args.get("seed", 0)), int(args.get("eval_episodes", 10))
    steps = dict(DEFAULT_STEPS)
    if "steps" in args:
        steps.update({k: int(v) for k, v in (kv.split(":") for kv in args["steps"].split(","))})
    own = ("envs", "trajectories", "algo", "steps", "eval_episodes", "seed")
    extra = [f"{k}={v}" for k, v in args.items() if k not in own]  # passed to lfd train (e.g. reward=imitation)
    table = {}
    with tempfile.TemporaryDirectory() as tmp:
        environ = {"MINARI_DATASETS_PATH": str(Path(tmp) / "minari")}
        for env in envs:
            collect_demos([f"env={env}", f"episodes={max(sizes)}", "success_only=false"], environ)
            expert, rand = baseline_return(env, "scripted", evals, seed), baseline_return(env, "random", evals, seed)
            table[env] = {"expert_return": expert, "random_return": rand, "steps": steps[env], "rows": {}}
            for n in sizes:
                run = run_lfd([f"algo={algo}", f"env={env}", f"seed={seed}", f"demos={env}/scripted-v0",
                               f"demos.episodes={n}", "model=mlp_small", f"trainer.total_steps={steps[env]}",
                               f"trainer.eval_every={steps[env] // 10}", f"trainer.eval_episodes={evals}", *extra],
                              Path(tmp) / "runs", env=environ)
                final = json.loads((run / "run.json").read_text())["final_eval"]["return_mean"]
                curve = eval_curve(run)
                scaled = (final - rand) / (expert - rand)
                table[env]["rows"][n] = {"return": final, "scaled": scaled, "wall_s": curve[-1][1], "curve": curve}
                print(f"{algo} {env:13s} {n:3d} trajectories: return {final:8.1f}  scaled {scaled:5.2f}  "
                      f"({steps[env]} steps, {curve[-1][1]:.0f} s) curve "
                      + " ".join(f"{s // 1000}k:{v:.0f}" for s, _, v in curve), flush=True)
            print(f"{env}: expert {expert:.1f}, random {rand:.1f}", flush=True)
    write_result("gail_table", {"algo": algo, "seed": seed, "extra": extra, "table": table})


if __name__ == "__main__":
    main()
