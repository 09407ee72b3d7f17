"""`lfd report`: learning curves and final-performance tables for a sweep or any set of runs.

Runs are found by their ``run.json`` under each path given. Runs that differ only in ``seed`` form
one group. Groups are labelled by what the user varied: the command-line overrides (Hydra's
``.hydra/overrides.yaml`` in each run) whose values differ between groups, e.g. ``algo=sac_her``
versus ``algo=td3_her`` -- not the dozen ``algo.*`` keys that follow from that choice. Runs without
that record fall back to the config keys that differ, with a group's ``name`` (``algo.name``)
standing in for its sub-keys. ``group_by=algo,reward.lam`` picks the keys explicitly.

For each group: the number of finished runs, the mean, sample std (ddof 1) and interquartile mean (IQM, 95%
bootstrap interval) of each run's final score -- the mean of its last ``last`` values of ``metric``
(1: the final evaluation; benchmarks use 3, since one evaluation is noisy) -- the normalised score where the env's random
and expert returns are known, and a mean learning curve with a 95% bootstrap band. Outputs: a
rich table on the terminal, ``report.csv``, ``report.md``, ``report.json`` and ``curves.png`` /
``curves.svg`` in ``out``. A group holding two runs of one seed (a rerun) is noted: both count.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from lfd.errors import LfdError
from lfd.report.references import normalise
from lfd.report.stats import bootstrap_ci, curve_band, iqm

# Keys that never define a group: how a run was launched and logged, not what it learned.
IGNORED = ("seed", "runs_root", "resume", "logger", "device", "threads", "trainer.log_every",
           "trainer.checkpoint_every", "trainer.keep_checkpoints", "demos.root")


@dataclass
class RunRecord:
    path: Path
    status: str
    config: dict
    events: list = field(default_factory=list)
    overrides: list[str] | None = None  # the command line's task overrides; None where unknown
    choices: dict = field(default_factory=dict)  # Hydra's config-group choices (algo: sac_her, ...)

    @property
    def env_id(self) -> str:
        """The run's ``env.id`` ("" where its config has none)."""
        return str((self.config.get("env") or {}).get("id") or "")

    @property
    def metrics(self) -> set[str]:
        return {k for e in self.events for k in e if k not in ("step", "wall_time", "time")}

    def series(self, metric: str, x: str) -> tuple[np.ndarray, np.ndarray]:
        rows = [(e[x], e[metric]) for e in self.events if e.get(metric) is not None and x in e]
        return np.array([r[0] for r in rows], float), np.array([r[1] for r in rows], float)


def _alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
        return True
    except (OSError, TypeError, ValueError):
        return False


def job_status(record: dict) -> str:
    """done | failed | interrupted | running | lost (marked running, but its process is gone)."""
    status = record.get("status", "unknown")
    if status == "running" and record.get("host") in (None, os.uname().nodename) and not _alive(record.get("pid")):
        return "lost"
    return status


def read_events(path: Path) -> tuple[list[dict], bool]:
    """The metric rows of a metrics.jsonl, and whether it is corrupt. A malformed *last* line is a
    write cut short by a crash (the rows before it stand); a malformed line with rows after it means
    the file was written by two processes at once or edited, and nothing in it can be trusted."""
    if not path.is_file():
        return [], False
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    events = []
    for i, line in enumerate(lines):
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            return events, i < len(lines) - 1
    return events, False


def find_runs(paths: list[Path], allow_none: bool = False) -> list[RunRecord]:
    """Every run (a directory with run.json) under ``paths``; a path that does not exist, or (unless
    ``allow_none``) no run at all, is an error."""
    runs = []
    for root in paths:
        if not root.exists():
            raise LfdError(f"{root} does not exist")
        for status_file in sorted(root.rglob("run.json")):
            run_dir = status_file.parent
            try:
                record = json.loads(status_file.read_text())
            except (OSError, json.JSONDecodeError):
                record = {"status": "unreadable"}
            config = {}
            if (run_dir / "config.yaml").is_file():
                config = OmegaConf.to_container(OmegaConf.load(run_dir / "config.yaml"))
            events, corrupt = read_events(run_dir / "metrics.jsonl")
            overrides, choices = read_overrides(run_dir, record)
            status = "corrupt" if corrupt else job_status(record)
            runs.append(RunRecord(run_dir, status, config, events, overrides, choices))
    if not runs and not allow_none:
        raise LfdError(f"no lfd runs (no run.json) under {', '.join(str(p) for p in paths)}")
    return runs


def read_overrides(run_dir: Path, record: dict) -> tuple[list[str] | None, dict]:
    """The overrides a run was launched with, and Hydra's group choices (defaults included).

    Hydra writes both under ``.hydra/``. Without them, a single run's ``command`` in run.json still
    lists its overrides; a sweep job's command holds the whole sweep (``algo=sac,td3``), which says
    nothing about the job, so it counts as unknown.
    """
    hydra_dir = run_dir / ".hydra"
    choices: dict = {}
    try:
        hydra_cfg = OmegaConf.load(hydra_dir / "hydra.yaml")
        found = OmegaConf.select(hydra_cfg, "hydra.runtime.choices")
        choices = {} if found is None else dict(OmegaConf.to_container(found))
    except Exception:  # missing or unreadable: the config's <group>.name stands in
        pass
    try:
        overrides = OmegaConf.to_container(OmegaConf.load(hydra_dir / "overrides.yaml"))
        if isinstance(overrides, list):
            return [str(o) for o in overrides], choices
    except Exception:
        pass
    tokens = str(record.get("command") or "").split()
    if len(tokens) < 2 or tokens[1] != "train" or any(t in ("-m", "--multirun") for t in tokens):
        return None, choices
    # the CLI rewrites demos=<id> to demos.dataset=<id> before Hydra sees it; do the same here
    return [f"demos.dataset={t.split('=', 1)[1]}" if t.startswith("demos=") else t
            for t in tokens[2:] if "=" in t and not t.startswith("-")], choices


def _ignored(key: str) -> bool:
    return key.startswith("hydra") or any(key == k or key.startswith(k + ".") for k in IGNORED)


def _override_key(override: str) -> str | None:
    """``algo=sac`` -> ``algo``; ``+algo.x=1`` -> ``algo.x``; ``~algo.x`` -> ``algo.x``."""
    key = override.split("=", 1)[0].lstrip("+~").strip()
    return key or None


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = json.dumps(v) if isinstance(v, list) else v
    return out


MISSING = object()  # a key a run does not have (shown in no label of that run)


def _is_group(run: RunRecord, key: str) -> bool:
    """A config group (algo, env, preset, ...) rather than a value: its value is a choice."""
    return key in run.choices or ("." not in key and isinstance(run.config.get(key), dict))


def _value(run: RunRecord, flat: dict, key: str):
    """What ``key`` was in this run: a group's choice, a value, or a sub-tree (as JSON)."""
    if _is_group(run, key):
        name = run.config.get(key, {}).get("name") if isinstance(run.config.get(key), dict) else None
        return run.choices.get(key) or name or MISSING
    if key in flat:
        return flat[key]
    sub = {k[len(key) + 1:]: v for k, v in flat.items() if k.startswith(key + ".")}
    return json.dumps(sub, sort_keys=True, default=str) if sub else MISSING


def _varying(values: list[dict], keys: list[str]) -> list[str]:
    return [k for k in keys if len({repr(v.get(k, MISSING)) for v in values}) > 1]


def _labels_by_overrides(runs: list[RunRecord], flat: list[dict]) -> list[str]:
    """Label by the overrides that differ. Where a group choice differs (algo=sac vs algo=td3), a
    sub-key of that group (algo.lr) is shown only for the runs that set it: the other runs' values
    come with their choice, and listing them would bring back the expanded keys."""
    keys: list[str] = []
    explicit = []
    for run in runs:
        mine = {k: o.split("=", 1)[1] if "=" in o else None for o in run.overrides
                if (k := _override_key(o)) and not _ignored(k)}
        explicit.append(mine)
        keys += [k for k in mine if k not in keys]
    values = []
    for run, f, mine in zip(runs, flat, explicit):
        v = {k: _value(run, f, k) for k in keys}
        # a group Hydra recorded no choice for (no .hydra/hydra.yaml): the value as written
        v.update({k: mine[k] for k in keys if v[k] is MISSING and mine.get(k) is not None})
        values.append(v)
    varied_groups = {k for k in _varying(values, keys) if any(_is_group(r, k) for r in runs)}
    for v, mine in zip(values, explicit):
        for k in keys:
            if k.split(".")[0] in varied_groups and k not in varied_groups and k not in mine:
                v[k] = MISSING
    shown = _varying(values, keys)
    return [" ".join(f"{k}={v[k]}" for k in shown if v[k] is not MISSING) for v in values]


def _labels_by_config(flat: list[dict]) -> list[str]:
    """Label by the config keys that differ; a group's ``name`` that differs stands in for the
    keys under it (algo.name=sac_her, not algo.alpha_lr=... algo.autotune_alpha=...)."""
    keys = sorted({k for f in flat for k in f if not _ignored(k)})
    varying = _varying(flat, keys)
    named = {k[: -len(".name")] for k in varying if k.endswith(".name")}
    varying = [k for k in varying if not any(k.startswith(g + ".") and k != g + ".name" for g in named)]
    return [" ".join(f"{k}={f.get(k)}" for k in varying) for f in flat]


def _labels_by_keys(runs: list[RunRecord], flat: list[dict], group_by: list[str]) -> list[str]:
    """Label (and so group) by the keys the user named; a group's name (``algo``) means its
    ``algo.name`` (or Hydra's choice, for a group without one, such as ``preset``)."""
    resolved = []
    for key in group_by:
        if "." not in key and any(f"{key}.name" in f for f in flat):
            resolved.append((key, f"{key}.name"))
        elif any(_value(r, f, key) is not MISSING for r, f in zip(runs, flat)):
            resolved.append((key, key))
        else:
            groups = sorted({k[: -len(".name")] for f in flat for k in f if k.endswith(".name") and k.count(".") == 1})
            varied = [k for k in _varying(flat, sorted({k for f in flat for k in f}))
                      if not _ignored(k) and not k.endswith(".name")]
            valid = groups + [k for k in varied if k not in groups][:8]
            raise LfdError(f"group_by: no run has the key '{key}'; valid keys include: {', '.join(valid)}")
    labels = []
    for run, f in zip(runs, flat):
        parts = []
        for shown, key in resolved:
            value = _value(run, f, key)
            parts.append(f"{shown}={'-' if value is MISSING else value}")
        labels.append(" ".join(parts))
    return labels


def group_runs(runs: list[RunRecord], group_by: list[str] | None = None) -> dict[str, list[RunRecord]]:
    flat = [_flatten(r.config) for r in runs]
    if group_by:
        labels = _labels_by_keys(runs, flat, group_by)
    elif all(r.overrides is not None for r in runs):
        labels = _labels_by_overrides(runs, flat)
    else:  # one run without its overrides: labels from overrides would not compare like with like
        labels = _labels_by_config(flat)
    groups: dict[str, list[RunRecord]] = {}
    for run, f, label in zip(runs, flat, labels):
        label = label or f"algo={f.get('algo.name')} env={f.get('env.name')}"  # nothing differs
        groups.setdefault(label, []).append(run)
    if group_by:  # returns of different envs never pool (their scales differ): a group_by group splits by env
        split: dict[str, list[RunRecord]] = {}
        for label, members in groups.items():
            ids = {m.env_id for m in members}
            for m in members:
                split.setdefault(label if len(ids) == 1 else f"{label} env.id={m.env_id}", []).append(m)
        groups = split
    return groups


def build_report(paths: list[Path], metric: str = "eval/return", x: str = "step", allow_running: bool = False,
                 group_by: list[str] | None = None, last: int = 1):
    if x not in ("step", "wall_time"):
        raise LfdError(f"x must be step or wall_time, got '{x}'")
    if last < 1:
        raise LfdError(f"last must be >= 1 (how many final evaluations each run's score averages), got {last}")
    runs = find_runs(paths)
    by_status: dict[str, list[RunRecord]] = {}
    for run in runs:
        by_status.setdefault(run.status, []).append(run)
    running = by_status.get("running", [])
    if running and not allow_running:
        raise LfdError(f"{len(running)} of {len(runs)} runs are still running ({running[0].path}"
                       f"{', ...' if len(running) > 1 else ''}); wait for them, or pass allow_running=true "
                       "to report the finished ones")
    finished = by_status.get("done", [])
    if not finished:
        raise LfdError(f"none of the {len(runs)} runs finished: " +
                       ", ".join(f"{len(v)} {k}" for k, v in sorted(by_status.items())))
    common = set.intersection(*(r.metrics for r in finished))
    partial = set.union(*(r.metrics for r in finished)) - common
    if metric not in common:
        having = [r for r in finished if metric in r.metrics]
        if not having:
            raise LfdError(f"no finished run logs '{metric}'; metrics common to all: {', '.join(sorted(common))}")
        finished = having
    notes = []
    if partial:
        notes.append(f"metrics not logged by every run (left out of comparisons): {', '.join(sorted(partial))}")
    for status in ("failed", "lost", "interrupted", "unreadable", "corrupt"):
        if by_status.get(status):
            notes.append(f"{len(by_status[status])} {status} run(s), not in the statistics: " +
                         ", ".join(str(r.path) for r in by_status[status]))
    rows, curves = [], {}
    for label, members in group_runs(finished, group_by).items():
        if not group_by:  # same overrides, different configs (e.g. defaults changed between versions)
            flat = [_flatten(r.config) for r in members]
            mixed = [k for k in _varying(flat, sorted({k for f in flat for k in f})) if not _ignored(k)]
            if mixed:
                notes.append(f"group '{label}' mixes runs whose configs differ in {', '.join(mixed[:5])}"
                             f"{', ...' if len(mixed) > 5 else ''} (group_by= to split them)")
        # A run's score: the mean of its last `last` values (fewer where the run logged fewer).
        finals = np.array([r.series(metric, x)[1][-last:].mean() for r in members])
        lo, hi = bootstrap_ci(finals)
        env_id = members[0].env_id
        seeds = [r.config.get("seed") for r in members]
        repeated = sorted({s for s in seeds if seeds.count(s) > 1}, key=str)
        if repeated:  # a rerun of a seed is not a new sample of the seed distribution: say so, keep both
            notes.append(f"group '{label}' holds more than one run of seed {', '.join(map(str, repeated))}: each "
                         "counts as a run in its statistics (report one run per seed, or pass only the ones to count)")
        row = {"group": label, "env_id": env_id, "runs": len(members), "mean": float(finals.mean()),
               # the sample std over runs (ddof 1, as over seeds one estimates the spread); 0 for one run
               "std": float(finals.std(ddof=1)) if len(finals) > 1 else 0.0,
               "iqm": iqm(finals), "iqm_ci_low": lo, "iqm_ci_high": hi,
               "final_step": int(min(r.series(metric, "step")[0][-1] for r in members)),
               "seeds": sorted(seeds, key=str),
               "per_run": {str(r.path): float(v) for r, v in zip(members, finals)}}
        norm = normalise(env_id, row["iqm"]) if metric == "eval/return" else None
        row["iqm_normalised"] = norm
        rows.append(row)
        curves[label] = curve_band([r.series(metric, x) for r in members])
    return {"metric": metric, "x": x, "last": last, "rows": rows, "notes": notes, "curves": curves,
            "status": {k: len(v) for k, v in by_status.items()}}


def provenance(command: list[str]) -> dict:
    """The command that made a report, lfd's version, and the commit of the checkout lfd runs from
    (None for an installed wheel), so a report.json kept as a result says how to remake it."""
    import subprocess

    import lfd

    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(lfd.__file__).resolve().parent,
                                capture_output=True, text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {"command": " ".join(command), "commit": commit, "lfd_version": lfd.__version__}


def write_report(report: dict, out: Path) -> list[Path]:
    """report.csv, report.md, report.json and the curves' plots under ``out``; an unwritable ``out`` is one line."""
    from lfd.errors import LfdError

    try:
        return _write_report(report, out)
    except OSError as exc:
        raise LfdError(f"cannot write the report to {out} ({exc.strerror or exc}); pass out=<a writable directory>") from None


def _write_report(report: dict, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    columns = ["group", "env_id", "runs", "mean", "std", "iqm", "iqm_ci_low", "iqm_ci_high", "iqm_normalised",
               "final_step"]
    with open(out / "report.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(report["rows"])
    last = report.get("last", 1)
    scored = "last evaluation" if last == 1 else f"mean of the last {last} evaluations"
    md = [f"Final `{report['metric']}` ({scored} of each run); IQM with a 95% bootstrap interval.", "",
          "| group | runs | mean | std | IQM [95% CI] | normalised IQM | at step |", "|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        norm = "-" if r["iqm_normalised"] is None else f"{r['iqm_normalised']:.3f}"
        md.append(f"| {r['group']} | {r['runs']} | {r['mean']:.4g} | {r['std']:.3g} | {r['iqm']:.4g} "
                  f"[{r['iqm_ci_low']:.4g}, {r['iqm_ci_high']:.4g}] | {norm} | {r['final_step']} |")
    md += [""] + [f"- {n}" for n in report["notes"]]
    (out / "report.md").write_text("\n".join(md) + "\n")
    plain = {k: v for k, v in report.items() if k != "curves"}
    plain["curves"] = {k: {"x": g.tolist(), "mean": m.tolist(), "low": lo.tolist(), "high": hi.tolist()}
                       for k, (g, m, lo, hi) in report["curves"].items()}
    (out / "report.json").write_text(json.dumps(plain, indent=2))
    return [out / "report.csv", out / "report.md", out / "report.json", *plot_curves(report, out)]


def _legend_label(label: str, runs: int, width: int = 60) -> str:
    """``algo=sac (n=3)``; a long label wrapped at spaces so the legend stays narrower than the plot."""
    import textwrap

    return "\n".join(textwrap.wrap(f"{label} (n={runs})", width, break_on_hyphens=False)) or label


def plot_curves(report: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")  # files only: no display needed
    import matplotlib.pyplot as plt

    runs = {r["group"]: r["runs"] for r in report["rows"]}
    with plt.rc_context({"svg.fonttype": "none"}):  # SVG text stays text: searchable, editable
        return _plot(plt, report, runs, out)


def _plot(plt, report: dict, runs: dict, out: Path) -> list[Path]:
    # Fixed margins and no tight_layout: tight_layout would shrink the axes to make room for a long
    # legend. The legend goes below the axes instead and bbox_inches="tight" grows the image to fit it.
    fig = plt.figure(figsize=(7, 4.5))
    ax = fig.add_axes((0.12, 0.14, 0.84, 0.76))
    for label, (grid, mean, lo, hi) in report["curves"].items():
        (line,) = ax.plot(grid, mean, label=_legend_label(label, runs.get(label, 0)))
        ax.fill_between(grid, lo, hi, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("env steps" if report["x"] == "step" else "wall time (s)")
    ax.set_ylabel(report["metric"])
    ax.set_title("mean over seeds, 95% bootstrap band")
    ax.grid(alpha=0.3)
    labels = [_legend_label(k, runs.get(k, 0)) for k in report["curves"]]
    ncol = 1 if any(len(line) > 28 for text in labels for line in text.splitlines()) else min(len(labels), 3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=max(ncol, 1), fontsize=8, frameon=False)
    paths = [out / "curves.png", out / "curves.svg"]
    for p in paths:
        fig.savefig(p, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return paths


def expected_jobs(sweep_dir: Path) -> int | None:
    """How many jobs a basic-sweeper sweep launched (the product of its swept values), from the
    multirun.yaml Hydra writes first; None where that cannot be known (Optuna trials, intervals, globs)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import Glob

    path = sweep_dir / "multirun.yaml"
    if not path.is_file():
        return None
    cfg = OmegaConf.load(path)
    if "BasicSweeper" not in str(OmegaConf.select(cfg, "hydra.sweeper._target_")):
        return None
    count = 1
    for override in OverridesParser.create().parse_overrides(list(cfg.hydra.overrides.task)):
        if override.is_sweep_override():
            if not override.is_discrete_sweep() or isinstance(override.value(), Glob):  # glob(): Hydra's loader's
                return None
            count *= len(list(override.sweep_string_iterator()))
    return count


def sweep_status(paths: list[Path]) -> dict[str, list[str]]:
    """Every job under ``paths`` by status (done, failed, running, lost, interrupted), plus
    ``missing``: jobs a sweep launched that never wrote a run.json (a launcher that lost them)."""
    out: dict[str, list[str]] = {}
    runs = find_runs(paths, allow_none=True)  # a sweep whose jobs never started still lists them as missing
    for run in runs:
        out.setdefault(run.status, []).append(run.path.name)
    for sweep in paths:
        expected = expected_jobs(sweep)
        found = sum(1 for run in runs if sweep in run.path.parents)
        if expected is not None and expected > found:
            out["missing"] = out.get("missing", []) + [f"({expected - found} of {expected} jobs wrote no run.json)"]
    if not out:
        raise LfdError(f"no lfd runs (no run.json) and no sweep record under {', '.join(str(p) for p in paths)}")
    return out
