"""Helpers the benchmark scripts share: run `lfd train` as a subprocess, read its run directory."""

from __future__ import annotations

import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "bench" / "results"


def script_args(argv: list[str] | None = None) -> dict[str, str]:
    """A benchmark script's ``key=value`` arguments (default: the command line's). ``-h``/``--help``
    prints the script's docstring; any other word without ``=`` is one line and exit status 2."""
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        try:
            print((sys.modules["__main__"].__doc__ or "").strip(), flush=True)
        except BrokenPipeError:  # `--help | head` closed the pipe: done, without a traceback at exit
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(0)
    if bad := [a for a in argv if "=" not in a]:
        print(f"error: arguments are key=value, not {' '.join(bad)} (--help lists them)", file=sys.stderr)
        raise SystemExit(2)
    return dict(a.split("=", 1) for a in argv)


def lfd_overrides(args: dict[str, str]) -> list[str]:
    """The script arguments that are `lfd train` overrides: those whose key has a dot (``algo.tau=0.01``)."""
    return [f"{k}={v}" for k, v in args.items() if "." in k]


def run_lfd(overrides: list[str], runs_root: Path, env: dict | None = None) -> Path:
    """Run `lfd train` with the given overrides; return the run directory it made."""
    runs_root.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "cli.main", "train", *overrides, f"runs_root={runs_root}", "logger.live=plain",
           "logger.tensorboard=false"]
    proc = subprocess.run(cmd, cwd=ROOT, env={**os.environ, **(env or {})}, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    # The run names its directory in its last log line (robust to other runs writing beside it).
    found = re.findall(r"\] - run (\S+): eval return", proc.stdout + proc.stderr)
    if not found:
        raise RuntimeError(f"{' '.join(cmd)}: no run directory in its output")
    return Path(found[-1])


def run_name(run: Path) -> str:
    """A run's name in a result file: its path relative to the checkout, else (a temporary or another
    directory) its own name, so a result file names no machine's paths (issue 12's protocol)."""
    return str(run.relative_to(ROOT)) if run.is_relative_to(ROOT) else run.name


def finished(meta: dict, steps: int) -> bool:
    """Whether a run.json records a run that ended normally at ``steps`` env steps or beyond."""
    return meta.get("status") == "done" and int(meta.get("step", 0)) >= steps


def made_with(meta: dict, overrides: list[str]) -> bool:
    """Whether a run.json's command holds every one of ``overrides``."""
    words = meta.get("command", "").split()
    return all(o in words for o in overrides)


def continue_or_start(overrides: list[str], runs_root: Path, env: dict | None = None) -> Path:
    """A benchmark run that may span sessions: the newest run under ``runs_root`` from an earlier call
    is kept as it is when it finished at ``trainer.total_steps`` or beyond, continued with `lfd train
    resume=` when it has a checkpoint (a session's end or a kill stopped it), and else (no run, or one
    stopped before its first checkpoint) a new run starts."""
    steps = int(next(o.split("=", 1)[1] for o in reversed(overrides) if o.startswith("trainer.total_steps=")))
    run = newest_run(runs_root)
    if run is not None:
        if finished(json.loads((run / "run.json").read_text()), steps):
            return run
        if (run / "checkpoints" / "latest").exists():
            return run_lfd([f"resume={run}", f"trainer.total_steps={steps}"], runs_root, env)
    return run_lfd(overrides, runs_root, env)


def newest_run(runs_root: Path) -> Path | None:
    """The newest run directory under a runs root (<algo>/<env>/<stamp>: stamps sort by time), or None."""
    found = sorted(Path(runs_root).glob("*/*/*/run.json"))
    return found[-1].parent if found else None


def run_jobs(jobs: dict[str, list[str]], work: Path, env: dict | None = None, parallel: int | None = None,
             resume: bool = False) -> dict[str, Path]:
    """Run several `lfd train` jobs, at most ``parallel`` at a time (default 2, this machine's two
    cores; LFD_BENCH_PARALLEL=1 when another benchmark holds a core),
    each in its own runs root ``work/<key>`` (so no two share a directory); key -> run directory.
    ``resume``: each job goes through :func:`continue_or_start`, so calling again with the same
    ``work`` continues what an earlier call left. A job that fails is reported and left out, and the
    others go on."""
    from concurrent.futures import ThreadPoolExecutor

    launch = continue_or_start if resume else run_lfd

    def one(item):
        key, overrides = item
        try:
            return key, launch(overrides, work / key.replace("/", "_"), env)
        except RuntimeError as exc:
            print(f"job {key} failed: {str(exc)[-600:]}", file=sys.stderr, flush=True)
            return key, None

    parallel = parallel or int(os.environ.get("LFD_BENCH_PARALLEL", 2))
    with ThreadPoolExecutor(max_workers=parallel) as pool:
        done = dict(pool.map(one, jobs.items()))
    return {k: v for k, v in done.items() if v is not None}


def continue_jobs(jobs: dict[str, list[str]], work: Path, env: dict | None = None,
                  parallel: int | None = None) -> dict[str, Path]:
    """:func:`run_jobs` with ``resume``, for runs that span sessions: every job's run, or (no result
    this time) a one-line exit naming the jobs that did not finish, which the same call again continues."""
    done = run_jobs(jobs, work, env, parallel, resume=True)
    if unfinished := sorted(set(jobs) - set(done)):
        raise SystemExit(f"no result: {', '.join(unfinished)} did not finish (see above); the same command again "
                         "continues them")
    return done


def variant_runs(done: dict[str, Path], variant: str) -> dict[str, Path]:
    """The finished runs of one variant, by seed key ("s0", ...), from :func:`run_jobs`'s
    ``"<variant>/s<seed>"`` keys."""
    return {key.split("/", 1)[1]: run for key, run in done.items() if key.split("/", 1)[0] == variant}


def variant_report(done: dict[str, Path], variant: str, metric: str = "eval/success"):
    """One variant's seeds from :func:`run_jobs`: (its runs by seed key, `lfd report`'s row over them, each
    seed's eval curve), or None (printed) when every one of its jobs failed."""
    runs = variant_runs(done, variant)
    if not runs:
        print(f"{variant}: every job failed", flush=True)
        return None
    return runs, seed_report(list(runs.values()), metric), {seed: eval_curve(r, metric) for seed, r in runs.items()}


# D4RL's (random, expert) reference returns (Fu et al. 2020), the scale issue 12 asks for beside lfd's own expert
D4RL = {"hopper": (20.272305, 3234.3), "halfcheetah": (-280.178953, 12135.0), "walker2d": (1.629008, 4592.3)}

LAST_K = 3  # issue 12's protocol: a seed's score is the mean of its last 3 evaluations


def seed_report(run_dirs: list[Path], metric: str = "eval/return", out: Path | None = None,
                last: int = LAST_K) -> dict:
    """`lfd report` over one group's runs (its seeds): the row it computes (IQM of each seed's mean
    of its last ``last`` evaluations, with a 95% bootstrap interval), as a dict."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        target = Path(out) if out is not None else Path(tmp)
        cmd = [sys.executable, "-m", "cli.main", "report", *map(str, run_dirs), f"metric={metric}", f"last={last}",
               f"out={target}"]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"lfd report failed: {proc.stderr[-1000:]}")
        report = json.loads((target / "report.json").read_text())
    rows = report["rows"]
    if len(rows) != 1:  # one group's seeds: the runs must differ only in seed
        raise RuntimeError(f"expected one group, lfd report found {[r['group'] for r in rows]}")
    row = rows[0]
    row["per_run"] = {run_name(Path(k)): v for k, v in row["per_run"].items()}
    return {k: row[k] for k in ("runs", "seeds", "mean", "std", "iqm", "iqm_ci_low", "iqm_ci_high", "final_step",
                                "per_run")} | {"last": last, "metric": metric}


def fmt_row(row: dict) -> str:
    return (f"IQM {row['iqm']:.3g} [{row['iqm_ci_low']:.3g}, {row['iqm_ci_high']:.3g}] over seeds {row['seeds']} "
            f"(mean of the last {row['last']} evaluations per seed, at step {row['final_step']})")


def kept_study(run: Path, episodes: int, extra: list[str], keep_in: Path) -> dict | None:
    """The one robustness*.json in ``keep_in`` if :func:`lfd_eval` wrote it with these arguments on the
    run's last step (run.json's), else None."""
    import shlex

    found = sorted(Path(keep_in).glob("robustness*.json"))
    if len(found) != 1:
        return None
    study = json.loads(found[0].read_text())
    command = "lfd eval " + shlex.join(eval_args(run, episodes, keep_in, extra))  # as lfd eval records it
    last_step = json.loads((run / "run.json").read_text()).get("step")
    return study if study.get("command") == command and study.get("step") == last_step else None


def eval_args(path: Path, episodes, out: Path, extra: list[str] | None) -> list[str]:
    """What :func:`lfd_eval` passes to `lfd eval` (and :func:`kept_study` finds in a study's command)."""
    return [str(path), f"episodes={episodes}", f"out={out}", *(extra or [])]


def lfd_eval(path: Path, episodes, environ: dict | None = None, extra: list[str] | None = None,
             record: str = "eval", out: Path | None = None) -> dict:
    """``lfd eval <path> episodes=N [extra...]`` into ``out`` (emptied first, so the one ``<record>*.json``
    there is this call's) or a fresh temporary directory, and the ``<record>*.json`` file it wrote."""
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        target = Path(tmp) if out is None else Path(out)
        if out is not None:
            shutil.rmtree(target, ignore_errors=True)
        done = subprocess.run([sys.executable, "-m", "cli.main", "eval", *eval_args(path, episodes, target, extra)],
                              cwd=ROOT, capture_output=True, text=True, env={**os.environ, **(environ or {})})
        if done.returncode != 0:
            raise SystemExit(done.stderr)
        (written,) = target.glob(f"{record}*.json")
        return json.loads(written.read_text())


def robustness_study(run: Path, spec: str, episodes: int, keep_in: Path | None = None,
                     contact: str | None = None, reuse: bool = False) -> dict:
    """``lfd eval <run> robustness=<spec> episodes=N [contact=...]``: the study's record, without its command
    and file paths, and its run and checkpoint named by :func:`run_name` (issue 12: result files name no
    machine's paths). ``keep_in``: where its table and heatmap stay (emptied first); else a temporary
    directory. ``contact``: the friction parameters' contact rule (None: each run's own). ``reuse``: a
    study already in ``keep_in`` from this very command, on the run's final checkpoint, is read instead
    of run again (a long benchmark evaluates its finished runs while others still train)."""
    extra = [f"robustness={spec}"] + ([f"contact={contact}"] if contact else [])
    study = kept_study(run, episodes, extra, keep_in) if reuse and keep_in is not None else None
    if study is None:
        study = lfd_eval(run, episodes, extra=extra, record="robustness", out=keep_in)
    study.pop("command", None)
    study.pop("files", None)
    for key in ("run", "checkpoint"):
        if key in study:
            study[key] = run_name(Path(study[key]))
    return study


def baseline_return(env_name: str, kind: str, episodes: int, seed: int, path: str | None = None,
                    noise: float = 0.0) -> float:
    """Mean return on the evaluation seeds of lfd's expert of that ``kind`` (scripted, random, or a
    checkpoint at ``path``), with ``noise`` as `lfd demos collect`'s expert.noise adds it."""
    import yaml
    from omegaconf import OmegaConf

    sys.path.insert(0, str(ROOT))
    from lfd.envs.make import make_env
    from lfd.loops.base import EVAL_SEED_OFFSET
    from lfd.policy import make_expert
    from lfd.runs.evaluate import evaluate

    env_id = yaml.safe_load((ROOT / "conf" / "env" / f"{env_name}.yaml").read_text())["id"]
    env = make_env(OmegaConf.create({"id": env_id, "kwargs": {}, "max_episode_steps": None}))
    actor = make_expert(kind, env, env_id, path, noise, seed)
    return float(evaluate(actor, env, episodes, seed + EVAL_SEED_OFFSET)["return_mean"])


def collect_demos(overrides: list[str], environ: dict, reuse_existing: bool = False) -> None:
    """`lfd demos collect <overrides>` into the Minari root ``environ`` names; with ``reuse_existing``,
    a dataset already there (from an earlier run of the same benchmark) is kept."""
    out = subprocess.run([sys.executable, "-m", "cli.main", "demos", "collect", *overrides], cwd=ROOT,
                         capture_output=True, text=True, env={**os.environ, **environ})
    if out.returncode != 0 and not (reuse_existing and "already exists" in out.stderr):
        raise SystemExit(out.stderr)


SB3_TAG = "SB3_RESULT "  # the line a peer-baseline child process prints its result on


def sb3_child_result(script: str, args: list[str]) -> dict:
    """Run ``script``'s `_sb3` mode in a fresh interpreter (so neither side's imports or thread pools
    touch the other) and return the JSON it printed after SB3_TAG."""
    cmd = [sys.executable, str(Path(script).resolve()), "_sb3", *args]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith(SB3_TAG)]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{' '.join(cmd)} failed (rc {proc.returncode}):\n{proc.stderr[-2000:]}")
    return json.loads(lines[-1][len(SB3_TAG):])


def raw_env_rate(env_id: str, steps: int = 3000) -> float:
    """Random-action env steps/s, resets included: the ceiling any training loop on this env has."""
    import gymnasium as gym

    sys.path.insert(0, str(ROOT))
    from lfd.envs.make import register_robotics

    register_robotics()
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(100):  # warm-up: the first calls pay for lazy initialisation
        env.step(env.action_space.sample())
    env.reset(seed=1)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - t0
    env.close()
    return steps / elapsed


def best_seconds(fn, calls: int, rounds: int) -> tuple[float, float]:
    """(best, median) seconds per call over `rounds` timed rounds of `calls` calls each."""
    per_call = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        per_call.append((time.perf_counter() - t0) / calls)
    return min(per_call), statistics.median(per_call)


def first_at_target(run_dir: Path, target: float | None, key: str = "eval/return"):
    """The first evaluated step whose value reached ``target`` (None: never, or no target)."""
    if target is None:
        return None
    reached = [step for step, _, value in eval_curve(run_dir, key) if value >= target]
    return reached[0] if reached else None


def last_metric(run_dir: Path, key: str):
    return next((m[key] for m in reversed(metrics(run_dir)) if key in m), None)


def compare_at_equal_steps(name: str, args: dict, variants: dict, budgets: dict, targets: dict, seeds: list[int],
                           shared, extras: dict | None = None) -> dict:
    """A model-based algo (or several variants of one) against SAC at equal env steps: the loop
    scripts/bench/pets.py and mbpo.py share.

    ``variants``: label -> ``overrides(env, steps)`` (e.g. {"pets_cem": ..., "sac": ...}); ``shared``:
    ``overrides(env, steps, seed)`` every variant gets (the env, the schedule, the seed); ``budgets``:
    env -> env steps; ``targets``: env -> the return to reach (None: the issue sets none); ``extras``: label -> ``extra(run_dirs) ->
    (dict, text)`` of per-algo additions to its entry and its printed line. Jobs run through
    :func:`run_jobs` (``args['parallel']`` at a time); each (env, label) gets lfd report's row over the
    seeds (last evaluation), each seed's final return, curve, first step at the target and wall
    seconds. Written with :func:`write_result` under ``name``; returned too.
    ``args['work']``: the runs' directory, and runs that may span sessions: the same command again keeps
    its finished runs and continues stopped ones from their last checkpoint (:func:`continue_or_start`),
    and no result is written until every job has finished; ``partial=true`` then writes the curves so far
    (:func:`partial_comparison`)."""
    extras = extras or {}
    jobs = {f"{label}/{env}/s{seed}": make(env, steps) + shared(env, steps, seed)
            for env, steps in budgets.items() for seed in seeds for label, make in variants.items()}
    if args.get("partial") == "true":
        return partial_comparison(name, args, jobs, variants, budgets, targets, seeds)
    # the runs stay under bench/work/<name>/<stamp> (git-ignored), so their curves and checkpoints can be read
    parallel = int(args.get("parallel", 2))
    if "work" in args:
        runs = continue_jobs(jobs, Path(args["work"]).resolve(), parallel=parallel)
    else:
        runs = run_jobs(jobs, ROOT / "bench" / "work" / name / time.strftime("%Y%m%d-%H%M%S"), parallel=parallel)
    result = {"args": args, "envs": {}}
    for env, steps in budgets.items():
        target = targets[env]
        result["envs"][env] = {"steps": steps, "target": target}
        for label in variants:
            dirs = [runs[k] for k in (f"{label}/{env}/s{s}" for s in seeds) if k in runs]
            if not dirs:
                continue
            finals = [eval_curve(d)[-1][2] for d in dirs]
            entry = {"report": seed_report(dirs, last=1), "final_returns": finals,
                     "curves": [[(s, v) for s, _, v in eval_curve(d)] for d in dirs],
                     "first_step_at_target": [first_at_target(d, target) for d in dirs],
                     "wall_s": [round(metrics(d)[-1]["wall_time"], 1) for d in dirs]}
            extra, text = extras[label](dirs) if label in extras else ({}, "")
            entry.update(extra)
            result["envs"][env][label] = entry
            shown = ", ".join(f"{v:.1f}" for v in finals)
            curves = "; ".join(" ".join(f"{s}:{v:.0f}" for s, v in c) for c in entry["curves"])
            goal = "none" if target is None else f"{target:g}"
            print(f"{env} {label} at {steps} steps: final eval returns [{shown}] (target {goal}; first reached "
                  f"at {entry['first_step_at_target']}); curves {curves}; wall {entry['wall_s']} s{text}", flush=True)
    write_result(name, result)
    return result


def runs_so_far(jobs: dict, work: Path) -> tuple[dict[str, Path], dict[str, list]]:
    """For a benchmark whose runs span sessions: each job's newest run under ``work`` that has evaluated, and
    its eval curve (each metrics file read once); a one-line exit when none has."""
    newest = {key: newest_run(work / key.replace("/", "_")) for key in jobs}
    curves = {key: eval_curve(run) for key, run in newest.items() if run is not None}
    curves = {key: curve for key, curve in curves.items() if curve}
    if not curves:
        raise SystemExit(f"partial=true: no run under {work} has evaluated yet")
    return {key: newest[key] for key in curves}, curves


def scores_at(curves: list[list], at: int, last: int) -> tuple[list[float], dict]:
    """Each curve's mean of its last ``last`` evaluations up to step ``at``, and `lfd report`'s row over them:
    the IQM with a bootstrap 95% interval (lfd.report.stats)."""
    from lfd.report.stats import bootstrap_ci, iqm

    scores = []
    for curve in curves:
        upto = [v for s, _, v in curve if s <= at][-last:]
        scores.append(sum(upto) / len(upto))
    low, high = bootstrap_ci(scores)
    return scores, {"runs": len(scores), "iqm": iqm(scores), "iqm_ci_low": low, "iqm_ci_high": high,
                    "metric": "eval/return", "last": last, "at_step": at}


def partial_comparison(name: str, args: dict, jobs: dict, variants: dict, budgets: dict, targets: dict,
                       seeds: list[int]) -> dict:
    """The curves so far of a benchmark whose runs span sessions (``work=`` given, ``partial=true``): starts
    nothing, reads each job's newest run under ``work``, and compares every env's runs at equal steps, the
    last evaluated step all of them reached. Each (env, label) gets the IQM over its seeds of their
    evaluation at that step, with the bootstrap 95% interval (lfd.report.stats, as `lfd report`; `lfd
    report` itself scores finished runs only), each seed's whole curve and last evaluated step. Written as
    ``<name>-partial``, marked ``partial``; the same command without ``partial`` continues the runs."""
    if "work" not in args:
        raise SystemExit("partial=true reads the runs of an earlier call: give its work=<dir>")
    runs, evaluated = runs_so_far(jobs, Path(args["work"]).resolve())
    curve_of = {key: [(s, v) for s, _, v in curve] for key, curve in evaluated.items()}
    result = {"args": args, "partial": True, "envs": {}}
    for env, budget in budgets.items():
        here = [key for key in runs if key.split("/")[1] == env]
        if not here:
            continue
        at = min(curve_of[key][-1][0] for key in here)  # every run of this env has reached it
        result["envs"][env] = {"steps": at, "budget": budget, "target": targets[env]}
        for label in variants:
            keys = [k for k in (f"{label}/{env}/s{s}" for s in seeds) if k in here]
            if not keys:
                continue
            curves = [curve_of[k] for k in keys]
            scores, report = scores_at([evaluated[k] for k in keys], at, last=1)
            result["envs"][env][label] = {
                "report": report,
                "final_returns": scores, "curves": curves, "last_step": [curve[-1][0] for curve in curves],
                "first_step_at_target": [first_at_target(runs[k], targets[env]) for k in keys]}
            curves = "; ".join(" ".join(f"{s}:{v:.0f}" for s, v in c) for c in result["envs"][env][label]["curves"])
            print(f"{env} {label}, {len(keys)} of {len(seeds)} seeds, at {at} of {budget} steps: eval returns "
                  f"{[round(v, 1) for v in scores]}; curves so far {curves}", flush=True)
    write_result(f"{name}-partial", result)
    return result


def metrics(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line.strip()]


def adr_range_curve(run_dir: Path) -> list[list]:
    """ADR's ranges over training, as the run logged them: [step, {"adr/<param>_low": ..., "_high": ...,
    "adr/moves": ...}] per log line that has them ([] for a run without ADR)."""
    return [[m["step"], {k: v for k, v in m.items() if k.startswith("adr/")}] for m in metrics(run_dir)
            if any(k.startswith("adr/") for k in m)]


def last_adr_ranges(run_dir: Path) -> dict:
    """ADR's ranges as a run last logged them (its ``adr/...`` metrics), {} for a run without ADR."""
    return next(({k: v for k, v in m.items() if k.startswith("adr/")} for m in reversed(metrics(run_dir))
                 if any(k.startswith("adr/") for k in m)), {})


def eval_curve(run_dir: Path, key: str = "eval/return") -> list[tuple[int, float, float]]:
    """(step, wall_time, value) of every evaluation."""
    return [(m["step"], m["wall_time"], m[key]) for m in metrics(run_dir) if key in m]


def best_checkpoint(run_dir: Path, key: str = "eval/return") -> Path:
    """The run's checkpoint whose step had the best evaluation (among the checkpoints kept)."""
    kept = {int(p.name.split("_")[1]): p for p in (run_dir / "checkpoints").glob("step_*") if (p / "meta.json").exists()}
    scored = [(v, s) for s, _, v in eval_curve(run_dir, key) if s in kept]
    if not scored:
        raise SystemExit(f"{run_dir}: no checkpoint at an evaluated step")
    return kept[max(scored)[1]]


def train_sps(run_dir: Path) -> float | None:
    """Median env steps/s over the log lines after learning started (each line's own window); None for a
    run too short to have logged one."""
    values = [m["sps"] for m in metrics(run_dir) if "sps" in m and m.get("updates", 0) > 0]
    return statistics.median(values[1:] if len(values) > 2 else values) if values else None


def machine() -> dict:
    return {"host": platform.node(), "cpus": os.cpu_count(), "python": platform.python_version(),
            "date": time.strftime("%Y-%m-%d %H:%M"), "load_average": [round(x, 2) for x in os.getloadavg()]}


def portable(command: str) -> str:
    """A command with every absolute path into some checkout's ``bench/work``, ``bench/results``,
    ``bench/experts`` or ``bench/expert_policies`` (another worktree's, this one's) written from ``bench/``
    on, as it reads in any checkout: a result names no machine's paths (issue 12's protocol)."""
    return re.sub(r"/[^\s,:=]*?/(?=bench/(?:work|results|experts|expert_policies)/)", "", command)


def provenance() -> dict:
    """What every result records about where it came from (issue 12's protocol): the lfd commit
    (and whether the tree had uncommitted changes) and the command, relative to the checkout."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    script = Path(sys.argv[0]).resolve()
    shown = script.relative_to(ROOT) if ROOT in script.parents else script.name
    return {"commit": git("rev-parse", "--short", "HEAD"), "tree_dirty": bool(git("status", "--porcelain", "lfd")),
            "command": portable(" ".join(["python", str(shown), *sys.argv[1:]]))}


def write_result(name: str, result: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}.json"
    path.write_text(json.dumps({"machine": machine(), **provenance(), **result}, indent=2))
    print(f"wrote {path}")
    return path
