"""MBPO (algo=mbpo, dynamics=ensemble) against lfd's SAC at equal env steps.

    python scripts/bench/mbpo.py [seeds=0,1,2] [envs=inverted_pendulum,hopper] [ip_steps=5000]
        [hopper_steps=20000] [evals=4] [eval_episodes=5] [updates_per_step=5] [sac_updates_per_step=same]
        [batch_size=256] [real_ratio=0.05] [rollout_batch=20000] [hopper_schedule=20000,100000,1,15]
        [hopper_target_entropy=-1] [hidden=200] [layers=3] [parallel=2]
        [checkpoint_every=5000] [work=<runs dir>] [partial=false] [sac=true] [name=mbpo] [algo.<key>=<value> ...]

- InvertedPendulum-v5: the target is return 1000 (the time limit, always upright); rollouts stop at
  its known termination (|angle| > 0.2); k = 1 (the paper's schedule for it).
- Hopper-v5: the target is 3000; k follows ``hopper_schedule`` ([start, end, k_min, k_max]: the paper's
  table's 1 to 15 over 20k-100k env steps; Janner et al.'s code and mbrl-lib stretch it to 150k) whatever
  the budget, so a shorter run is the first part of the paper's. MBPO's SAC aims at
  ``hopper_target_entropy`` (-1, as their code and mbrl-lib; SAC beside it keeps its usual -3). The long part of the default run (20k steps of MBPO at 5 updates per step, on a CPU: hours;
  the model's fit grows with D_env); ``envs=inverted_pendulum`` leaves it out, ``hopper_steps=`` sets
  how far the budget allows, and the same command with a larger ``hopper_steps`` continues its runs
  (evaluations stay ``hopper_steps / evals`` apart as the first call set them).

Both algorithms get the same env steps, the same SAC settings (batch size, learning_starts, and
updates_per_step unless ``sac_updates_per_step`` is given) and the same evaluation steps; MBPO differs
only by its model and the batch mix.
Arguments with a dot go to MBPO's runs alone (e.g. the paper's InvertedPendulum settings
``algo.epoch_length=250 algo.target_entropy=-0.05``); ``sac=false`` leaves SAC out, for a run that
only adds an MBPO variant beside an earlier file's (``name=`` names the result file).
Long budgets (Hopper) span sessions with ``work=``: every run checkpoints every ``checkpoint_every`` env
steps, and the same command again keeps the finished runs and continues the stopped ones (``lfd train
resume=``); the result is written once all have finished. ``partial=true`` (with the same ``work=``) runs
nothing and writes ``<name>-partial``: the curves so far, compared at the last step every run reached.
Reported per env and algorithm (scripts/bench/common.py's compare_at_equal_steps): lfd report's row
over the seeds (IQM of each seed's last evaluation), each seed's final evaluation and curve, the first
step a seed reached the target, wall seconds per run, and MBPO's last held-out model MSE.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import compare_at_equal_steps, last_metric, lfd_overrides, script_args  # noqa: E402

TARGETS = {"inverted_pendulum": 1000.0, "hopper": 3000.0}


def shared_overrides(env: str, steps: int, args: dict) -> list[str]:
    """What SAC and MBPO share: the env, the warm-up and the batch size."""
    return [f"env={env}", f"algo.learning_starts={min(1000, max(steps // 10, 100))}",
            f"algo.batch_size={args['batch_size']}"]


def updates(algo: str, args: dict) -> list[str]:
    """MBPO's update rate; SAC's is the same unless sac_updates_per_step says otherwise (the paper
    compares MBPO's 20-40 updates per step against SAC's usual 1)."""
    rate = args["updates_per_step"] if algo == "mbpo" or args["sac_updates_per_step"] == "same" \
        else args["sac_updates_per_step"]
    return [f"algo.updates_per_step={rate}"]


def rollout_length(env: str, steps: int, args: dict) -> str:
    """k's schedule: InvertedPendulum's k = 1 (the paper's); Hopper's ``hopper_schedule`` whatever the budget (the
    paper's 1 to 15 over 20k-100k steps by default), so a run of any length is the first part of the paper's run
    and a later call with a larger ``hopper_steps`` continues it on the same schedule."""
    if env == "hopper":
        return f"[{args['hopper_schedule']}]"
    return f"[{steps // 5},{steps},1,1]"


def mbpo_overrides(env: str, steps: int, args: dict) -> list[str]:
    # Hopper's SAC in MBPO aims at entropy -1 (Janner et al.'s code and mbrl-lib), not SAC's usual -|A| = -3
    entropy = [f"algo.target_entropy={args['hopper_target_entropy']}"] if env == "hopper" else []
    return ["algo=mbpo", f"algo.real_ratio={args['real_ratio']}", f"algo.rollout_batch={args['rollout_batch']}",
            f"algo.rollout_length={rollout_length(env, steps, args)}", f"dynamics.hidden={args['hidden']}",
            f"dynamics.layers={args['layers']}", *entropy]


def schedule(steps: int, args: dict) -> list[str]:
    every = max(steps // int(args["evals"]), 1)
    return [f"trainer.total_steps={steps}", f"trainer.eval_every={every}", f"trainer.log_every={min(every, 500)}",
            f"trainer.eval_episodes={args['eval_episodes']}",
            f"trainer.checkpoint_every={min(steps, int(args['checkpoint_every']))}"]


def mbpo_extra(dirs: list[Path]):
    mse = [last_metric(d, "train/model_val_mse") for d in dirs]
    return {"model_val_mse": mse}, f"; model val MSE {mse}"


def main() -> None:
    args = {"seeds": "0,1,2", "envs": "inverted_pendulum,hopper", "ip_steps": "5000", "hopper_steps": "20000",
            "evals": "4", "eval_episodes": "5", "updates_per_step": "5", "sac_updates_per_step": "same",
            "batch_size": "256", "real_ratio": "0.05", "rollout_batch": "20000", "hopper_schedule": "20000,100000,1,15",
            "hopper_target_entropy": "-1", "hidden": "200",
            "layers": "3", "parallel": "2", "checkpoint_every": "5000", "sac": "true", "name": "mbpo"}
    args.update(script_args())
    seeds = [int(s) for s in args["seeds"].split(",")]
    steps_of = {"inverted_pendulum": int(args["ip_steps"]), "hopper": int(args["hopper_steps"])}
    budgets = {env: steps_of[env] for env in args["envs"].split(",")}
    extra = lfd_overrides(args)
    variants = {"mbpo": lambda env, steps: mbpo_overrides(env, steps, args) + updates("mbpo", args) + extra}
    if args["sac"] == "true":
        variants["sac"] = lambda env, steps: ["algo=sac"] + updates("sac", args)
    compare_at_equal_steps(args["name"], args, variants, budgets, TARGETS, seeds,
                           lambda env, steps, seed: [*shared_overrides(env, steps, args), *schedule(steps, args),
                                                     f"seed={seed}"],
                           {"mbpo": mbpo_extra})


if __name__ == "__main__":
    main()
