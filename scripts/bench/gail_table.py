"""The GAIL paper's table (Ho & Ermon 2016): scaled return of GAIL from lfd's scripted or trained experts.

    python scripts/bench/gail_table.py [envs=cartpole,acrobot,mountain_car] [trajectories=1,4,7,10]
        [algo=gail] [steps=cartpole:30000,acrobot:50000,mountain_car:100000,pendulum:20000]
        [eval_episodes=10] [seeds=0,1,2] [name=gail_table] [any other lfd train override, e.g.
        reward.discriminator.reward_form=gail, or algo=dqn reward=imitation for GAIL's reward on DQN]

    python scripts/bench/gail_table.py envs=hopper algo=gail_sac trajectories=4,25 steps=hopper:200000
        expert=bench/expert_policies/hopper/checkpoints/<step: scripts/bench/expert.py's pick> model=mlp
        name=gail_table-hopper work=bench/work/gail_table-hopper [partial=true]      # the MuJoCo rows

The tables' default net is model=mlp_small (64 x 64), sized for the classic tasks; the MuJoCo rows give
model=mlp (256 x 256, the net gail_mujoco.py's gail_sac learned Hopper with).

Scaled return: 0 = a uniformly random policy, 1 = the expert (lfd's scripted one, or with
`expert=<checkpoint dir>` a trained checkpoint), both on the evaluation seeds. Each run is `lfd train
algo=<algo> demos=<env>/expert-v0 demos.episodes=<n>`; the paper reaches about 1.0 on the three classic
tasks with TRPO and far more env steps per run. Prints the table and each run's curve; writes
bench/results/<name>-<stamp>.json.

Runs that span sessions (the MuJoCo rows): with `work=<dir>` the runs and the dataset live there, and
the same command again keeps the finished runs and continues stopped ones from their last checkpoint;
no table is written until every run has finished. `partial=true` (same `work=`) starts nothing and
writes `<name>-partial`: each row scored at the last evaluation step that every run of its env reached.
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (D4RL, LAST_K, ROOT, baseline_return, collect_demos, continue_jobs, eval_curve, fmt_row,  # noqa: E402
                    lfd_eval, run_jobs, runs_so_far, scores_at, script_args, seed_report, write_result)

DEFAULT_STEPS = {"cartpole": 30_000, "acrobot": 50_000, "mountain_car": 100_000, "pendulum": 20_000}


def checkpoint_experts(args: dict, envs: list[str], evals: int) -> dict | None:
    """``expert=<checkpoint dir>`` (scripts/bench/expert.py selects one on held-out seeds) as
    :func:`imitation_table`'s ``experts``: env -> (its demos' source, its return on the evaluation seeds).
    ``expert_noise=<std>``: the demos come from the expert with that Gaussian action noise (`lfd demos
    collect expert.noise=`, std on the [-1, 1]-scaled actions), closer to Ho & Ermon's stochastic experts
    than the deterministic checkpoint; the scale's 1 is then this noisy demonstrator's return."""
    if "expert" not in args:
        return None
    if len(envs) != 1:
        raise SystemExit(f"expert=<checkpoint dir> is one env's expert; give one env, not envs={','.join(envs)}")
    path = Path(args["expert"]).resolve()
    named = path.relative_to(ROOT) if ROOT in path.parents else path  # as the result records it: no machine's paths
    source = ["expert=checkpoint", f"expert.path={named}"]
    noise = float(args.get("expert_noise", 0.0))
    if noise <= 0:
        return {envs[0]: (source, lfd_eval(path, evals)["return_mean"])}
    noisy = baseline_return(envs[0], "checkpoint", evals, 0, str(path), noise)
    return {envs[0]: ([*source, f"expert.noise={noise}"], noisy)}


def imitation_table(algo: str, envs: list[str], sizes: list[int], steps: dict, seeds: list[int], evals: int,
                    extra: list[str], name: str, experts: dict | None = None, work: str | None = None,
                    partial: bool = False) -> dict:
    """Each env's scaled-return rows over demo counts and seeds: ``lfd train algo=<algo>`` on the first n
    episodes of one dataset per env, headline by ``lfd report`` (IQM of each seed's last 3 evaluations).
    ``experts``: env -> (``lfd demos collect`` source overrides, the expert's return on the evaluation
    seeds); by default lfd's scripted expert. ``work``: runs that span sessions (continued, see the module
    docstring); ``partial``: the rows so far (:func:`partial_table`). Writes bench/results/<name>-<stamp>.json."""
    if missing := [env for env in envs if env not in steps]:
        raise SystemExit(f"no default budget for {', '.join(missing)}: give steps=<env>:<env steps>")
    table, jobs = {}, {}
    model = [] if any(e.startswith("model=") for e in extra) else ["model=mlp_small"]  # the tables' default net
    root = Path(work).resolve() if work else ROOT / "bench" / "work" / name
    environ = {"MINARI_DATASETS_PATH": str(root / "minari")}
    for env in envs:
        source, expert = (experts or {}).get(env, (["expert=scripted"], None))
        # A scripted expert's dataset is kept from an earlier run of this table; a checkpoint's is made anew
        # (the expert= given may differ from the last call's), except under work=, where continued runs must
        # read the dataset they started on.
        dataset = f"{env}/expert-v0"
        if not partial:
            reuse = work is not None or source == ["expert=scripted"]
            if not reuse:
                shutil.rmtree(root / "minari" / dataset, ignore_errors=True)  # Minari keeps <root>/<namespace>/<name>
            collect_demos([f"env={env}", *source, f"episodes={max(sizes)}", "success_only=false",
                           f"dataset={dataset}"], environ, reuse_existing=reuse)
        # expert and random returns on the evaluation seeds of seed 0 (the scale; one number per env)
        expert = baseline_return(env, "scripted", evals, 0) if expert is None else expert
        rand = baseline_return(env, "random", evals, 0)
        table[env] = {"expert_return": expert, "random_return": rand, "steps": steps[env], "source": source,
                      "rows": {}}
        for n in sizes:
            for seed in seeds:
                jobs[f"{env}/{n}/s{seed}"] = [
                    f"algo={algo}", f"env={env}", f"seed={seed}", f"demos={dataset}", f"demos.episodes={n}",
                    *model, f"trainer.total_steps={steps[env]}", f"trainer.eval_every={steps[env] // 10}",
                    f"trainer.eval_episodes={evals}", *extra]
    if partial:
        if work is None:
            raise SystemExit("partial=true reads the runs of an earlier call: give its work=<dir>")
        return partial_table(name, table, jobs, root, algo, seeds, extra)
    if work is not None:
        done = continue_jobs(jobs, root, environ)
    else:
        done = run_jobs(jobs, root / time.strftime("%Y%m%d-%H%M%S"), environ)
    for env in envs:
        expert, rand = table[env]["expert_return"], table[env]["random_return"]
        for n in sizes:
            runs = {k.rsplit("/", 1)[1]: r for k, r in done.items() if k.rsplit("/", 1)[0] == f"{env}/{n}"}
            if not runs:
                continue
            headline = seed_report(list(runs.values()))
            row = table[env]["rows"][n] = scaled_row(env, table[env], headline,
                                                     {seed: eval_curve(r) for seed, r in runs.items()})
            print(f"{algo} {env:13s} {n:3d} trajectories: {scaled_text(row)}; return {fmt_row(headline)}", flush=True)
        print(f"{env}: expert {expert:.1f}, random {rand:.1f}", flush=True)
    result = {"algo": algo, "seeds": seeds, "extra": extra, "table": table}
    write_result(name, result)
    return result


def scaled_row(env: str, t: dict, headline: dict, curves: dict) -> dict:
    """A table row: the headline's IQM and interval scaled (0 = random, 1 = the expert, both measured on the
    evaluation seeds) and, for envs D4RL scores, by D4RL's random and expert references too (Fu et al.
    2020; issue 12 asks for both)."""
    scales = {"scaled": (t["random_return"], t["expert_return"]), **({"d4rl_scaled": D4RL[env]} if env in D4RL else {})}
    row = {"headline": headline, "curves": curves}
    for key, (zero, one) in scales.items():
        row[f"{key}_iqm"] = (headline["iqm"] - zero) / (one - zero)
        row[f"{key}_ci"] = [(headline[k] - zero) / (one - zero) for k in ("iqm_ci_low", "iqm_ci_high")]
    return row


def scaled_text(row: dict) -> str:
    lo, hi = row["scaled_ci"]
    text = f"scaled IQM {row['scaled_iqm']:5.2f} [{lo:.2f}, {hi:.2f}]"
    if "d4rl_scaled_iqm" in row:
        lo, hi = row["d4rl_scaled_ci"]
        text += f", D4RL-scaled {row['d4rl_scaled_iqm']:.2f} [{lo:.2f}, {hi:.2f}]"
    return text


def partial_table(name: str, table: dict, jobs: dict, work: Path, algo: str, seeds: list[int],
                  extra: list[str]) -> dict:
    """The rows so far of a table whose runs span sessions: starts nothing, reads each job's newest run
    under ``work`` and scores every row of an env at the last evaluation step all that env's runs reached
    (equal steps), each seed by the mean of its last LAST_K evaluations up to it, the IQM over seeds with
    a bootstrap 95% interval (lfd.report.stats, as `lfd report`). Written as ``<name>-partial``."""
    _, curves = runs_so_far(jobs, work)
    for env, t in table.items():
        here = {key: curve for key, curve in curves.items() if key.split("/")[0] == env}
        if not here:
            continue
        at = min(curve[-1][0] for curve in here.values())  # every run of this env has reached it
        t["at_step"] = at
        for n in sorted({int(key.split("/")[1]) for key in here}):
            row = {key.rsplit("/", 1)[1]: curve for key, curve in here.items() if key.split("/")[1] == str(n)}
            scores, headline = scores_at(list(row.values()), at, LAST_K)
            t["rows"][n] = {**scaled_row(env, t, headline, row),
                            "last_step": {seed: curve[-1][0] for seed, curve in row.items()}}
            print(f"{algo} {env} {n} trajectories, {len(scores)} of {len(seeds)} seeds, at {at} of {t['steps']} "
                  f"steps: {scaled_text(t['rows'][n])}", flush=True)
    result = {"algo": algo, "seeds": seeds, "extra": extra, "partial": True, "table": table}
    write_result(f"{name}-partial", result)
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
    own = ("envs", "trajectories", "algo", "steps", "eval_episodes", "seeds", "name", "expert", "expert_noise", "work",
           "partial")
    extra = [f"{k}={v}" for k, v in args.items() if k not in own]  # passed to lfd train (e.g. reward=imitation)
    imitation_table(algo, envs, sizes, steps, seeds, evals, extra, args.get("name", "gail_table"),
                    checkpoint_experts(args, envs, evals), args.get("work"), args.get("partial") == "true")


if __name__ == "__main__":
    main()
