"""BC, BC-RNN and DAgger on FetchPickAndPlace with 10, 50 and 100 scripted demos; and demo
collection throughput against the raw env step rate.

    python scripts/bench/imitation_fetch.py [env=fetch_pick_and_place] [demos=10,50,100] [seed=0]
        [bc_updates=5000] [rnn_updates=2000] [eval_episodes=50] [algos=bc,bc_rnn,dagger]

DAgger gets the same number of expert labels as BC at each size: it starts from half the demos
and labels learner rollouts for the other half (episodes of 50 steps). Success is measured on
eval_episodes deterministic episodes with fixed seeds.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, collect_demos, lfd_eval, raw_env_rate, run_lfd, script_args, write_result  # noqa: E402


def main() -> None:
    args = script_args()
    env = args.get("env", "fetch_pick_and_place")
    sizes = [int(x) for x in args.get("demos", "10,50,100").split(",")]
    seed = int(args.get("seed", 0))
    algos = args.get("algos", "bc,bc_rnn,dagger").split(",")
    evals = args.get("eval_episodes", "50")
    results: dict = {"env": env, "sizes": sizes, "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        environ = {"MINARI_DATASETS_PATH": str(Path(tmp) / "minari")}
        t = time.perf_counter()
        collect_demos([f"env={env}", f"episodes={max(sizes)}"], environ)
        collect_s = time.perf_counter() - t
        import yaml

        env_id = yaml.safe_load((ROOT / "conf" / "env" / f"{env}.yaml").read_text())["id"]
        steps = max(sizes) * 50
        results["collection"] = {"episodes": max(sizes), "wall_s_incl_startup": collect_s,
                                 "steps_per_s_incl_startup": steps / collect_s, "raw_env_steps_per_s": raw_env_rate(env_id)}
        print(f"collection: {steps} steps in {collect_s:.1f} s incl. process start "
              f"({steps / collect_s:.0f} steps/s; raw env {results['collection']['raw_env_steps_per_s']:.0f})")
        dataset = f"{env}/scripted-v0"
        for n in sizes:
            for algo in algos:
                overrides = [f"algo={algo}", f"env={env}", f"seed={seed}", f"trainer.eval_episodes={evals}"]
                if algo == "bc":
                    overrides += [f"demos={dataset}", f"demos.episodes={n}", f"trainer.total_steps={args.get('bc_updates', 5000)}"]
                elif algo == "bc_rnn":
                    overrides += [f"demos={dataset}", f"demos.episodes={n}", f"trainer.total_steps={args.get('rnn_updates', 2000)}"]
                else:  # same label budget: n/2 demo episodes + n/2 labelled learner episodes
                    first = max(1, n // 2)
                    rounds = max(1, min(8, n - first))
                    per_round = max(1, (n - first) // rounds)
                    overrides += [f"demos={dataset}", f"demos.episodes={first}",
                                  f"trainer.total_steps={2000 + rounds * 1000}",  # initial updates, then the rounds
                                  f"algo.episodes_per_iteration={per_round}", "algo.initial_updates=2000",
                                  "algo.updates_per_iteration=1000", "trainer.eval_episodes=10"]
                t = time.perf_counter()
                run = run_lfd(overrides, Path(tmp) / "runs", env=environ)
                final = json.loads((run / "run.json").read_text())["final_eval"]
                if algo == "dagger":  # the last evaluation used 10 episodes: re-evaluate on the same 50
                    final = lfd_eval(run, evals, environ)
                labels = [json.loads(line).get("expert_labels") for line in (run / "metrics.jsonl").read_text().splitlines()]
                labels = max([x for x in labels if x] or [n * 50])
                results["runs"][f"{algo}-{n}"] = {"algo": algo, "demos": n, "expert_labels": labels,
                                                  "success": final["success_rate"], "return": final["return_mean"],
                                                  "wall_s": time.perf_counter() - t}
                print(f"{algo:7s} {n:4d} demos ({labels} labels): success {final['success_rate']:.2f} "
                      f"in {time.perf_counter() - t:.0f} s")
    write_result("imitation_fetch", results)


if __name__ == "__main__":
    main()
