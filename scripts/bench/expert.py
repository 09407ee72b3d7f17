"""Train (or continue) an expert for the imitation tables, pick its checkpoint on held-out seeds, score it.

    python scripts/bench/expert.py env=hopper [algo=td3] [steps=1000000] [seed=0] [select_episodes=10]
        [eval_episodes=10] [run=<existing run dir: select from it instead of training>]
        [start_from=<a finished or interrupted run of the same env and algo: continue a copy of it>]

Issue 12's protocol for experts: one documented command each (this one), as strong as a standard
run gets (CleanRL's TD3 at 1M steps: Hopper about 3.1k, HalfCheetah about 9.6k), and selected on
seeds disjoint from the evaluation seeds. The run lives in bench/experts/<env>/ (git-ignored),
keeps every checkpoint (trainer.keep_checkpoints=0, one every 50k steps) and continues with
`lfd train resume=` when run again, so 1M steps can be spread over several sessions.
``start_from`` (used only while bench/experts/<env>/ holds no run) copies a run made with the same
recipe, e.g. a td3_hopper_peers.py lfd run at 300k (its overrides include RECIPE's), into
bench/experts/<env>/ and continues the copy, so the steps already trained are not trained again;
the copy's run.json records where it came from, and only checkpoints from the copy onwards are
kept for selection (the original keeps its last three).

Selection: each kept checkpoint is evaluated on `select_episodes` episodes with seeds from
SELECTION_SEED (5,000,000: never an evaluation seed, which are seed + 1,000,000 + i); the best one
is then scored on the evaluation seeds, and that score is reported scaled against D4RL's expert
reference (Fu et al. 2020: Hopper 3234.3, HalfCheetah 12135.0, random 20.3 / -280.2).

The picked checkpoint (its weights, meta.json, and the run's config.yaml and run.json; no replay) is
copied to bench/expert_policies/<env>/, which git keeps: the imitation tables' experts then survive a
new machine, and `expert=bench/expert_policies/<env>/checkpoints/<step>` (the result file names it)
feeds bc_table.py and gail_table.py without training the expert again.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import D4RL, ROOT, lfd_eval, made_with, script_args, write_result  # noqa: E402

SELECTION_SEED = 5_000_000
RECIPE = ["algo.learning_starts=10000", "algo.batch_size=256", "model=mlp"]
# evaluations and checkpoints, every one kept for selection; set again on resume (a start_from copy's own differ)
SCHEDULE = ["trainer.eval_every=25000", "trainer.checkpoint_every=50000", "trainer.keep_checkpoints=0"]


def copy_start(source: Path, root: Path, env: str, algo: str) -> None:
    """Copy ``source`` (a run of ``algo`` on ``env`` with a checkpoint, on RECIPE) under ``root`` to continue."""
    meta = json.loads((source / "run.json").read_text())
    if (meta.get("env"), meta.get("algo")) != (env, algo) or not made_with(meta, RECIPE):
        raise SystemExit(f"start_from={source}: not an {algo} run on {env} with {' '.join(RECIPE)}")
    if not (source / "checkpoints" / "latest").exists():
        raise SystemExit(f"start_from={source}: no checkpoint to continue from")
    target = root / algo / env / source.name
    shutil.copytree(source, target, ignore=shutil.ignore_patterns("bench-*"))
    meta["continued_from"] = {"run": source.name, "step": meta.get("step"), "command": meta.get("command")}
    (target / "run.json").write_text(json.dumps(meta, indent=2))


def keep_policy(run: Path, step: str, target: Path) -> Path:
    """Copy checkpoint ``step`` of ``run`` (no replay) and the run's config.yaml and run.json to ``target``,
    replacing an earlier pick there; returns the copied checkpoint's directory."""
    if target.exists():
        shutil.rmtree(target)
    (target / "checkpoints" / step).mkdir(parents=True)
    for name in ("meta.json", "state.pt"):
        shutil.copy2(run / "checkpoints" / step / name, target / "checkpoints" / step / name)
    for name in ("config.yaml", "run.json"):
        shutil.copy2(run / name, target / name)
    (target / "checkpoints" / "latest").write_text(step)
    return target / "checkpoints" / step


def train(env: str, algo: str, steps: int, seed: int, start_from: Path | None = None) -> Path:
    root = ROOT / "bench" / "experts" / env
    existing = sorted(root.glob(f"{algo}/{env}/*/run.json"))
    if not existing and start_from is not None:
        copy_start(start_from, root, env, algo)
        existing = sorted(root.glob(f"{algo}/{env}/*/run.json"))
    if existing:
        args = [f"resume={existing[-1].parent}", f"trainer.total_steps={steps}", *SCHEDULE]
    else:
        args = [f"algo={algo}", f"env={env}", f"seed={seed}", *RECIPE, f"trainer.total_steps={steps}", *SCHEDULE,
                "trainer.eval_episodes=10", f"runs_root={root}"]
    done = subprocess.run([sys.executable, "-m", "cli.main", "train", *args, "logger.live=plain",
                           "logger.tensorboard=false"], cwd=ROOT)
    if done.returncode != 0:  # a stop signal (checkpointed: 130) or a failure the run's own line explained
        raise SystemExit(f"the expert's training stopped (exit {done.returncode}) before step {steps}; the same "
                         "command again continues it from its last checkpoint")
    return sorted(root.glob(f"{algo}/{env}/*/run.json"))[-1].parent


def main() -> None:
    args = script_args()
    env, algo = args.get("env", "hopper"), args.get("algo", "td3")
    steps, seed = int(args.get("steps", 1_000_000)), int(args.get("seed", 0))
    start_from = Path(args["start_from"]).resolve() if "start_from" in args else None
    run = Path(args["run"]) if "run" in args else train(env, algo, steps, seed, start_from)
    checkpoints = sorted((run / "checkpoints").glob("step_*"), key=lambda p: int(p.name.split("_")[1]))
    if not checkpoints:
        raise SystemExit(f"{run}: no checkpoints")
    selection = {}
    for ckpt in checkpoints:
        result = lfd_eval(ckpt, int(args.get("select_episodes", 10)), extra=[f"seed={SELECTION_SEED}"])
        selection[ckpt.name] = result["return_mean"]
        print(f"{ckpt.name}: selection return {result['return_mean']:.1f}", flush=True)
    best = max(selection, key=selection.get)
    scored = lfd_eval(run / "checkpoints" / best, int(args.get("eval_episodes", 10)))  # the evaluation seeds
    kept = keep_policy(run, best, ROOT / "bench" / "expert_policies" / env)
    out = {"env": env, "algo": algo, "run_dir": str(run.relative_to(ROOT)) if ROOT in run.parents else str(run),
           "steps": json.loads((run / "run.json").read_text()).get("step"),
           "selection_seed": SELECTION_SEED, "selection": selection, "expert_checkpoint": best,
           "kept": str(kept.relative_to(ROOT)),
           "eval_return": scored["return_mean"], "eval_return_std": scored["return_std"]}
    if env in D4RL:
        random, expert = D4RL[env]
        out["d4rl_normalised"] = (scored["return_mean"] - random) / (expert - random)
    print(f"expert {best}: eval return {scored['return_mean']:.1f}"
          + (f", D4RL-normalised {out['d4rl_normalised']:.2f}" if "d4rl_normalised" in out else ""))
    write_result(f"expert-{env}", out)


if __name__ == "__main__":
    main()
