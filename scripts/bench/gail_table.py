"""The GAIL paper's table (Ho & Ermon 2016) with lfd's scripted experts: scaled return of GAIL.

    python scripts/bench/gail_table.py [envs=cartpole,acrobot,mountain_car] [trajectories=1,4,7,10]
        [algo=gail] [steps=cartpole:30000,acrobot:50000,mountain_car:100000,pendulum:20000]
        [eval_episodes=10] [seeds=0,1,2] [name=gail_table] [any other lfd train override, e.g.
        reward.discriminator.reward_form=gail, or algo=dqn reward=imitation for GAIL's reward on DQN]

Scaled return: 0 = a uniformly random policy, 1 = the scripted expert, both on the evaluation
seeds. Each run is `lfd train algo=<algo> demos=<env>/scripted-v0 demos.episodes=<n>`; the paper
reaches about 1.0 on these three tasks with TRPO and far more env steps per run. Prints the table
and each run's curve; writes bench/results/gail_table-<stamp>.json.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (ROOT, baseline_return, collect_demos, eval_curve, fmt_row, run_jobs, script_args,  # noqa: E402
                    seed_report, write_result)

DEFAULT_STEPS = {"cartpole": 30_000, "acrobot": 50_000, "mountain_car": 100_000, "pendulum": 20_000}


def imitation_table(algo: str, envs: list[str], sizes: list[int], steps: dict, seeds: list[int], evals: int,
                    extra: list[str], name: str, experts: dict | None = None) -> dict:
    """Each env's scaled-return rows over demo counts and seeds: ``lfd train algo=<algo>`` on the first n
    episodes of one dataset per env, headline by ``lfd report`` (IQM of each seed's last 3 evaluations).
    ``experts``: env -> (``lfd demos collect`` source overrides, the expert's return on the evaluation
    seeds); by default lfd's scripted expert. Writes bench/results/<name>-<stamp>.json."""
    table, jobs = {}, {}
    model = [] if any(e.startswith("model=") for e in extra) else ["model=mlp_small"]  # the tables' default net
    work = ROOT / "bench" / "work" / name
    environ = {"MINARI_DATASETS_PATH": str(work / "minari")}
    for env in envs:
        source, expert = (experts or {}).get(env, (["expert=scripted"], None))
        # a scripted expert's dataset is kept from an earlier run of this table; a checkpoint's is made anew
        collect_demos([f"env={env}", *source, f"episodes={max(sizes)}", "success_only=false",
                       f"dataset={env}/expert-v0"], environ, reuse_existing=source == ["expert=scripted"])
        # expert and random returns on the evaluation seeds of seed 0 (the scale; one number per env)
        expert = baseline_return(env, "scripted", evals, 0) if expert is None else expert
        rand = baseline_return(env, "random", evals, 0)
        table[env] = {"expert_return": expert, "random_return": rand, "steps": steps[env], "source": source,
                      "rows": {}}
        for n in sizes:
            for seed in seeds:
                jobs[f"{env}/{n}/s{seed}"] = [
                    f"algo={algo}", f"env={env}", f"seed={seed}", f"demos={env}/expert-v0", f"demos.episodes={n}",
                    *model, f"trainer.total_steps={steps[env]}", f"trainer.eval_every={steps[env] // 10}",
                    f"trainer.eval_episodes={evals}", *extra]
    done = run_jobs(jobs, work / time.strftime("%Y%m%d-%H%M%S"), environ)
    for env in envs:
        expert, rand = table[env]["expert_return"], table[env]["random_return"]
        for n in sizes:
            runs = {k.rsplit("/", 1)[1]: r for k, r in done.items() if k.rsplit("/", 1)[0] == f"{env}/{n}"}
            if not runs:
                continue
            headline = seed_report(list(runs.values()))
            scale = lambda v: (v - rand) / (expert - rand)  # noqa: E731
            curves = {seed: eval_curve(r) for seed, r in runs.items()}
            table[env]["rows"][n] = {"headline": headline, "scaled_iqm": scale(headline["iqm"]),
                                     "scaled_ci": [scale(headline["iqm_ci_low"]), scale(headline["iqm_ci_high"])],
                                     "curves": curves}
            print(f"{algo} {env:13s} {n:3d} trajectories: scaled IQM {scale(headline['iqm']):5.2f} "
                  f"[{scale(headline['iqm_ci_low']):.2f}, {scale(headline['iqm_ci_high']):.2f}]; return "
                  f"{fmt_row(headline)}", flush=True)
        print(f"{env}: expert {expert:.1f}, random {rand:.1f}", flush=True)
    result = {"algo": algo, "seeds": seeds, "extra": extra, "table": table}
    write_result(name, result)
    return result


def main() -> None:
    args = script_args()
    envs = args.get("envs", "cartpole,acrobot,mountain_car").split(",")
    sizes = [int(x) for x in args.get("trajectories", "1,4,7,10").split(",")]
    algo, evals = args.get("algo", "gail"), int(args.get("eval_episodes", 10))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    steps = dict(DEFAULT_STEPS)
    if "steps" in args:
        steps.update({k: int(v) for k, v in (kv.split(":") for kv in args["steps"].split(","))})
    own = ("envs", "trajectories", "algo", "steps", "eval_episodes", "seeds", "name")
    extra = [f"{k}={v}" for k, v in args.items() if k not in own]  # passed to lfd train (e.g. reward=imitation)
    imitation_table(algo, envs, sizes, steps, seeds, evals, extra, args.get("name", "gail_table"))


if __name__ == "__main__":
    main()
