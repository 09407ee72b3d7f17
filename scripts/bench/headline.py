"""The README's "what to expect" table: the headline commands as a new user types them (default
budgets, default settings), each timed on this machine, with the score it reached.

    python scripts/bench/headline.py [commands=default,ppo_cartpole,bc_fetch,dagger_fetch,gail_fetch]

Each command runs in a fresh runs root and a fresh Minari root (so a command that needs demos
collects its default dataset, as a new user's would, and that time is included). The result holds
per command: the command, wall time (process start to exit), the final evaluation, every
evaluation (step, wall time, return, success) and the machine's load average around it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, eval_curve, script_args, write_result  # noqa: E402

COMMANDS = {
    "default": [],  # `lfd train`: SAC+HER on FetchReach
    "ppo_cartpole": ["algo=ppo", "env=cartpole"],
    "bc_fetch": ["algo=bc", "env=fetch"],
    "dagger_fetch": ["algo=dagger", "env=fetch"],
    "gail_fetch": ["algo=gail", "env=fetch"],  # the design card's headline
}


def main(argv: list[str]) -> None:
    args = script_args(argv)
    names = args.get("commands", ",".join(COMMANDS)).split(",")
    rows = {}
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "MINARI_DATASETS_PATH": f"{tmp}/minari", "WANDB_MODE": "disabled", "MUJOCO_GL": "egl"}
            cmd = [sys.executable, "-m", "cli.main", "train", *COMMANDS[name], f"runs_root={tmp}/runs",
                   "logger.live=plain"]
            load, t0 = os.getloadavg(), time.perf_counter()
            proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                raise SystemExit(f"{name}: {' '.join(cmd)} failed:\n{proc.stderr[-1500:]}")
            (record,) = Path(tmp, "runs").rglob("run.json")
            final = json.loads(record.read_text())["final_eval"]
            successes = {s: v for s, _, v in eval_curve(record.parent, "eval/success")}  # {} where none is reported
            curve = [{"step": s, "wall_time": w, "return": r, "success": successes.get(s)}
                     for s, w, r in eval_curve(record.parent)]
            demos = [line for line in (proc.stdout + proc.stderr).splitlines() if "demos: none given" in line]
            rows[name] = {"command": "lfd train " + " ".join(COMMANDS[name]), "wall_s": round(wall, 1),
                          "final_eval": final, "evaluations": curve, "load_before": load, "load_after": os.getloadavg(),
                          # the log line, less the temporary Minari root it names (no machine paths in results)
                          "demos": demos[0].split("] - ", 1)[-1].replace(f"{tmp}/", "<tmp>/") if demos else None}
            success = "-" if final["success_rate"] is None else f"{final['success_rate']:.2f}"
            print(f"{rows[name]['command']:40s} {wall / 60:6.1f} min  step {final['step']:8d}  "
                  f"return {final['return_mean']:9.2f}  success {success}", flush=True)
    write_result("headline" + ("" if len(names) > 1 else f"-{names[0]}"),
                 {"results": rows})


if __name__ == "__main__":
    main(sys.argv[1:])
