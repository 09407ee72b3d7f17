"""One entry for the benchmark suite: runs the scripts other issues name and collects their results.

    python scripts/bench/run.py [suite=quick|full] [only=name,name]

quick (under 15 minutes on this 2-core CPU when nothing else runs): small versions of each
benchmark, for a first look and for catching regressions. full: every benchmark at the size its
issue asks for (hours). Each entry runs as its own subprocess and writes its own
bench/results/<name>-<stamp>.json; this script then writes bench/results/suite-<suite>-<date>.json
and a Markdown table (same name, .md) with each entry's headline numbers and its wall time.
Peer baselines (stable-baselines3, `pip install -e ".[bench]"`) run side by side inside the
entries that compare against them (throughput, peers).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, ROOT, machine, script_args  # noqa: E402

HERE = Path(__file__).resolve().parent
SUITES = {
    "quick": [
        ("throughput", ["fetch_reach_throughput.py", "steps=2000", "repeats=1", "nets=64x64", "modes=sync"]),
        ("peers", ["peers.py", "tasks=sac_her_fetch_reach,dqn_cartpole", "seeds=0", "eval_episodes=10"]),
        ("gail_cartpole", ["gail_table.py", "envs=cartpole", "trajectories=4", "steps=cartpole:25000"]),
        ("gail_sac_pendulum", ["gail_table.py", "envs=pendulum", "algo=gail_sac", "trajectories=4",
                               "steps=pendulum:8000"]),
        ("dqfd_mountain_car", ["dqfd_classic.py", "envs=mountain_car", "demos=5", "steps=10000"]),
        ("bc_cartpole", ["bc_table.py", "env=cartpole", "trajectories=1,4", "expert=scripted", "bc_updates=2000"]),
    ],
    "full": [
        ("throughput", ["fetch_reach_throughput.py"]),
        ("fetch_reach_learning", ["fetch_reach_learning.py"]),
        ("peers", ["peers.py", "seeds=0,1,2"]),
        ("td3_mujoco", ["td3_mujoco.py"]),
        ("imitation_fetch", ["imitation_fetch.py"]),
        ("bc_table_classic", ["bc_table.py", "env=cartpole", "trajectories=1,4,7,10", "expert=scripted"]),
        ("rl_demos_pick_and_place", ["rl_demos_fetch.py", "algo.batch_size=256"]),
        ("rl_demos_push", ["rl_demos_fetch.py", "env=fetch_push", "algo.batch_size=256"]),
        ("dqfd_classic", ["dqfd_classic.py"]),
        ("gail_table", ["gail_table.py"]),
        ("gail_sac_pendulum", ["gail_table.py", "envs=pendulum", "algo=gail_sac", "trajectories=1,4,10"]),
        ("gail_halfcheetah", ["gail_mujoco.py", "env=halfcheetah"]),
        ("gail_hopper", ["gail_mujoco.py", "env=hopper", "expert_seed=1", "expert_steps=200000"]),
    ],
}


def headline(name: str, result: dict) -> str:
    """A one-line summary of an entry's result file (the numbers its issue asks about)."""
    if name == "throughput":
        return "; ".join(f"{net} {mode}: lfd {r['lfd'][mode]['sps']:.0f} vs SB3 {r['sb3']['sps']:.0f} steps/s "
                         f"(ratio {r['lfd'][mode]['ratio_vs_sb3']:.2f})"
                         for net, r in result["results"].items() for mode in r["lfd"])
    if "results" in result and name == "peers":
        return "; ".join(f"{task}: steps/s ratio {r['sps_ratio']:.2f}, steps-to-threshold lfd {r['lfd']['first']} "
                         f"vs SB3 {r['sb3']['first']}" for task, r in result["results"].items())
    if "table" in result:
        return "; ".join(f"{env} " + ", ".join(f"{n} demos {row['scaled']:.2f}" for n, row in t["rows"].items())
                         for env, t in result["table"].items())
    if "rows" in result and "expert_return" in result:
        return f"{result['env']}: " + ", ".join(f"{n}: {row['scaled']:.2f}" for n, row in result["rows"].items())
    if name.startswith("gail_") and "results" in result and "expert_return" in result:
        return f"{result['env']} (expert {result['expert_return']:.0f}): " + ", ".join(
            f"{algo} first >= 0.95 at {r['first_at_0.95']}" for algo, r in result["results"].items())
    if name.startswith("dqfd"):
        return "; ".join(f"{env}: " + ", ".join(f"{k} first within 10% at {v['first_step_within_10pct_of_expert']}"
                                                 for k, v in r.items() if isinstance(v, dict))
                         for env, r in result["results"].items())
    keys = [k for k in ("ratios", "summary", "first_at_0.9") if k in result]
    return json.dumps({k: result[k] for k in keys})[:300] if keys else "(see the result file)"


def main() -> None:
    args = script_args()
    suite = args.get("suite", "quick")
    if suite not in SUITES:
        raise SystemExit(f"error: unknown suite '{suite}'; valid: {', '.join(SUITES)}")
    only = set(args["only"].split(",")) if "only" in args else None
    entries, t_suite = [], time.perf_counter()
    for name, cmd in SUITES[suite]:
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, str(HERE / cmd[0]), *cmd[1:]], cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        written = re.findall(r"wrote (\S+\.json)", proc.stdout)
        entry = {"name": name, "command": "python scripts/bench/" + " ".join(cmd), "wall_s": round(wall, 1),
                 "ok": proc.returncode == 0 and bool(written), "result_file": written[-1] if written else None}
        if entry["ok"]:
            try:
                entry["headline"] = headline(name, json.loads(Path(written[-1]).read_text()))
            except (KeyError, TypeError, ValueError) as exc:  # a result shape this table does not know
                entry["headline"] = f"(see {written[-1]}: {type(exc).__name__})"
        else:
            entry["error"] = (proc.stderr or proc.stdout)[-800:]
        entries.append(entry)
        print(f"{name:24s} {wall:7.0f} s  {'ok' if entry['ok'] else 'FAILED'}  {entry.get('headline', entry.get('error', ''))}",
              flush=True)
    total = time.perf_counter() - t_suite
    stamp = time.strftime("%Y%m%d-%H%M%S")
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"suite-{suite}-{stamp}.json"
    out.write_text(json.dumps({"machine": machine(), "suite": suite, "wall_s": round(total, 1), "entries": entries},
                              indent=2))
    md = [f"# lfd benchmark suite `{suite}` ({machine()['date']}, {machine()['cpus']} CPUs): {total / 60:.1f} min", "",
          "| entry | wall (s) | result |", "|---|---|---|"]
    md += [f"| {e['name']} | {e['wall_s']:.0f} | {e.get('headline', 'FAILED') if e['ok'] else 'FAILED'} |" for e in entries]
    out.with_suffix(".md").write_text("\n".join(md) + "\n")
    print(f"suite {suite}: {total / 60:.1f} min; wrote {out} and {out.with_suffix('.md')}")
    if not all(e["ok"] for e in entries):
        sys.exit(1)


if __name__ == "__main__":
    main()
