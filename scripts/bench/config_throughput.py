"""Issue 11's check: training throughput of the typed-config refactor against the commit before it.

    python scripts/bench/config_throughput.py [baseline=a7c22e7] [repeats=3] [dqn_steps=6000] [sac_steps=3000]

The agents and loops read their config in every update; before the refactor they read
``plain()`` SimpleNamespace copies, now the schema dataclasses that ``lfd.config.typed`` makes.
This runs DQN on CartPole and SAC+HER on FetchReach (1 torch thread, no TensorBoard, only the
final evaluation) from this tree and from ``baseline`` (exported with ``git archive`` into
bench/work/), alternating the two trees run by run so that a change in the machine's load hits
both, and prints the median env steps/s of each and their ratio (this tree / baseline).
Run it on a quiet machine: the result records the load average before and after.
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, script_args, train_sps, write_result  # noqa: E402

JOBS = {
    "dqn_cartpole": ["algo=dqn", "env=cartpole", "model=mlp_small"],
    "sac_her_fetch_reach": ["algo=sac_her", "env=fetch_reach", "model=mlp_small"],
}


def export(rev: str) -> Path:
    out = ROOT / "bench" / "work" / f"baseline-{rev}"
    if not (out / "cli" / "main.py").is_file():
        out.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out


def run(tree: Path, overrides: list[str], runs_root: Path) -> float:
    cmd = [sys.executable, "-m", "cli.main", "train", *overrides, f"runs_root={runs_root}", "logger.live=plain",
           "logger.tensorboard=false", "trainer.eval_every=0", "trainer.eval_episodes=1", "threads=1",
           "trainer.checkpoint_every=0", "trainer.save_replay=false", "trainer.log_every=500"]
    env = {**os.environ, "PYTHONPATH": str(tree), "WANDB_MODE": "disabled", "MUJOCO_GL": "egl"}
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: {' '.join(cmd)} failed:\n{proc.stderr[-1500:]}")
    (run_dir,) = re.findall(r"\] - run (\S+): eval return", proc.stdout + proc.stderr)[-1:]
    return train_sps(Path(run_dir))


def main(argv: list[str]) -> None:
    args = script_args(argv)
    rev, repeats = args.get("baseline", "a7c22e7"), int(args.get("repeats", 3))
    steps = {"dqn_cartpole": int(args.get("dqn_steps", 6000)), "sac_her_fetch_reach": int(args.get("sac_steps", 3000))}
    trees = {"baseline": export(rev), "current": ROOT}
    load_before = os.getloadavg()
    sps: dict[str, dict[str, list[float]]] = {job: {"baseline": [], "current": []} for job in JOBS}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            for job, overrides in JOBS.items():
                order = ("baseline", "current") if i % 2 == 0 else ("current", "baseline")
                for name in order:
                    value = run(trees[name], [*overrides, f"trainer.total_steps={steps[job]}", f"seed={i}"],
                                Path(tmp) / name)
                    sps[job][name].append(value)
                    print(f"{job:22s} {name:8s} repeat {i}: {value:7.1f} env steps/s", flush=True)
    summary = {}
    for job, by_tree in sps.items():
        base, cur = statistics.median(by_tree["baseline"]), statistics.median(by_tree["current"])
        summary[job] = {"baseline_median_sps": base, "current_median_sps": cur, "ratio": cur / base,
                        "baseline_sps": by_tree["baseline"], "current_sps": by_tree["current"]}
        print(f"{job}: baseline {base:.1f}, current {cur:.1f} env steps/s (median of {repeats}); "
              f"ratio current/baseline {cur / base:.3f}")
    write_result("config_throughput", {
        "baseline_commit": rev, "repeats": repeats, "steps": steps, "jobs": JOBS,
        "load_average_before": load_before, "load_average_after": os.getloadavg(), "results": summary})


if __name__ == "__main__":
    main(sys.argv[1:])
