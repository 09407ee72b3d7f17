"""The GAIL paper's behaviour-cloning table (Ho & Ermon 2016) under issue 12's protocol.

    python scripts/bench/bc_table.py [envs=cartpole,acrobot,mountain_car] [trajectories=1,4,7,10]
        [updates=10000] [seeds=0,1,2] [eval_episodes=10]                        # lfd's scripted experts
    python scripts/bench/bc_table.py envs=hopper expert=bench/expert_policies/hopper/checkpoints/<step>
        trajectories=4,25 model=mlp env.normalize_obs=true name=bc_table-hopper     # the MuJoCo rows
    ... expert_noise=0.1 name=bc_table-hopper-noisy     # demos from the expert with Gaussian action noise

Each row: `lfd train algo=bc demos=<env>/expert-v0 demos.episodes=<n>` for `updates` gradient steps at
3 seeds (each seed also picks which n episodes), evaluated on `eval_episodes` episodes 10 times along
the way; the headline is `lfd report`'s IQM over seeds of each seed's mean of its last 3 evaluations,
with a bootstrap 95% interval, as scaled return (0 = a uniformly random policy, 1 = the expert, both on
the evaluation seeds). The demos come from lfd's scripted controller (CartPole, Acrobot, MountainCar,
Pendulum), or with `expert=<checkpoint dir>` from a trained checkpoint (scripts/bench/expert.py makes and
selects one; the MuJoCo rows need it). Runs and datasets live in bench/work/<name>/ (name= defaults to
bc_table), or with work=<dir> there, continued across sessions with partial=true as in gail_table.py.
Writes bench/results/<name>-<stamp>.json. Ho & Ermon report BC at about the expert on CartPole from 1
trajectory, and at 4 / 25 trajectories Hopper 0.01 / 0.95, HalfCheetah -0.04 / 0.84.

The MuJoCo rows give model=mlp env.normalize_obs=true (inputs whitened by the demos' statistics): with the
tables' default (model=mlp_small, raw observations, whose velocities have a std up to 6 on Hopper) BC
from 25 Hopper trajectories fell within 17 steps (scaled 0.06); with both, seed 0 evaluated 2,594-3,418.

`expert_noise=<std>` (see gail_table.checkpoint_experts) collects the demos with that action noise: Ho &
Ermon sampled a stochastic TRPO policy, whose trajectories differ from one another, where lfd's TD3
checkpoint repeats nearly the same one. The scale's 1 is then the noisy demonstrator's own return (Hopper at
0.1: 3,046, the checkpoint 3,402). Measured, noise makes BC better, not worse; what gave the paper's 0.01 at 4
Hopper trajectories (lfd: 0.88 from whole ones) is its subsampling, `demos.subsample=20` (lfd: 0.08).
On HalfCheetah the expert's speed matters too: from 25 subsampled trajectories of the kept 10.5k expert BC
scored 0.24 (paper 0.84; training without early stopping, algo.patience=1000, gave 0.20), and from those of
the same run's 100k-step checkpoint (4.5k, about the return of Ho & Ermon's HalfCheetah expert), 0.80:
    ... envs=halfcheetah expert=bench/expert_policies/halfcheetah/checkpoints/step_100000 demos.subsample=20
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import script_args  # noqa: E402
from gail_table import checkpoint_experts, imitation_table  # noqa: E402


def main() -> None:
    args = script_args()
    envs = args.get("envs", "cartpole,acrobot,mountain_car").split(",")
    sizes = [int(x) for x in args.get("trajectories", "1,4,7,10").split(",")]
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    evals, updates = int(args.get("eval_episodes", 10)), int(args.get("updates", 10_000))
    own = ("envs", "trajectories", "seeds", "eval_episodes", "updates", "expert", "expert_noise", "name", "work",
           "partial")
    extra = [f"{k}={v}" for k, v in args.items() if k not in own]  # passed to lfd train (e.g. model=mlp)
    imitation_table("bc", envs, sizes, {env: updates for env in envs}, seeds, evals, extra,
                    args.get("name", "bc_table"), checkpoint_experts(args, envs, evals), args.get("work"),
                    args.get("partial") == "true")


if __name__ == "__main__":
    main()
