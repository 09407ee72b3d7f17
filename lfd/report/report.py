"""`lfd report`: learning curves and final-performance tables for a sweep or any set of runs.

Runs are found by their ``run.json`` under each path given. Runs that differ only in ``seed`` form
one group; groups are labelled by the config keys whose values differ between them (e.g.
``algo.name=sac_her``). For each group: the number of finished runs, the mean, std and
interquartile mean (IQM, 95% bootstrap interval) of the last value of ``metric``, the normalised
score where the env's random and expert returns are known, and a mean learning curve with a 95%
bootstrap band. Outputs: a rich table on the terminal, ``report.csv``, ``report.md``,
``report.json`` and ``curves.png`` / ``curves.svg`` in ``out``.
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
            events = []
            if (run_dir / "metrics.jsonl").is_file():
                for line in (run_dir / "metrics.jsonl").read_text().splitlines():
                    try:
                        events.append(json.loads(line))
                    except json.JSONDecodeError:
                        break  # a line cut short by a crash ends the readable record
            runs.append(RunRecord(run_dir, job_status(record), config, events))
    if not runs and not allow_none:
        raise LfdError(f"no lfd runs (no run.json) under {', '.join(str(p) for p in paths)}")
    return runs


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = json.dumps(v) if isinstance(v, list) else v
    return out


def group_runs(runs: list[RunRecord]) -> dict[str, list[RunRecord]]:
    flat = [_flatten(r.config) for r in runs]
    keys = sorted({k for f in flat for k in f})
    varying = [k for k in keys if not k.startswith(IGNORED) and len({str(f.get(k)) for f in flat}) > 1]
    groups: dict[str, list[RunRecord]] = {}
    for run, f in zip(runs, flat):
        label = " ".join(f"{k}={f.get(k)}" for k in varying) or f"{f.get('algo.name')} {f.get('env.name')}"
        groups.setdefault(label, []).append(run)
    return groups


def build_report(paths: list[Path], metric: str = "eval/return", x: str = "step", allow_running: bool = False):
    if x not in ("step", "wall_time"):
        raise LfdError(f"x must be step or wall_time, got '{x}'")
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
    for status in ("failed", "lost", "interrupted", "unreadable"):
        if by_status.get(status):
            notes.append(f"{len(by_status[status])} {status} run(s), not in the statistics: " +
                         ", ".join(str(r.path) for r in by_status[status]))
    rows, curves = [], {}
    for label, members in group_runs(finished).items():
        finals = np.array([r.series(metric, x)[1][-1] for r in members])
        lo, hi = bootstrap_ci(finals)
        env_id = members[0].config.get("env", {}).get("id", "")
        row = {"group": label, "env_id": env_id, "runs": len(members), "mean": float(finals.mean()),
               "std": float(finals.std()), "iqm": iqm(finals), "iqm_ci_low": lo, "iqm_ci_high": hi,
               "final_step": int(min(r.series(metric, "step")[0][-1] for r in members)),
               "seeds": sorted(r.config.get("seed") for r in members)}
        norm = normalise(env_id, row["iqm"]) if metric == "eval/return" else None
        row["iqm_normalised"] = norm
        rows.append(row)
        curves[label] = curve_band([r.series(metric, x) for r in members])
    return {"metric": metric, "x": x, "rows": rows, "notes": notes, "curves": curves,
            "status": {k: len(v) for k, v in by_status.items()}}


def write_report(report: dict, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    columns = ["group", "env_id", "runs", "mean", "std", "iqm", "iqm_ci_low", "iqm_ci_high", "iqm_normalised",
               "final_step"]
    with open(out / "report.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(report["rows"])
    md = [f"Final `{report['metric']}` (last evaluation of each run); IQM with a 95% bootstrap interval.", "",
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


def plot_curves(report: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")  # files only: no display needed
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, (grid, mean, lo, hi) in report["curves"].items():
        (line,) = ax.plot(grid, mean, label=label)
        ax.fill_between(grid, lo, hi, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("env steps" if report["x"] == "step" else "wall time (s)")
    ax.set_ylabel(report["metric"])
    ax.set_title("mean over seeds, 95% bootstrap band")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths = [out / "curves.png", out / "curves.svg"]
    for p in paths:
        fig.savefig(p, dpi=120)
    plt.close(fig)
    return paths


def expected_jobs(sweep_dir: Path) -> int | None:
    """How many jobs a basic-sweeper sweep launched (the product of its swept values), from the
    multirun.yaml Hydra writes first; None where that cannot be known (Optuna trials, intervals)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    path = sweep_dir / "multirun.yaml"
    if not path.is_file():
        return None
    cfg = OmegaConf.load(path)
    if "BasicSweeper" not in str(OmegaConf.select(cfg, "hydra.sweeper._target_")):
        return None
    count = 1
    for override in OverridesParser.create().parse_overrides(list(cfg.hydra.overrides.task)):
        if override.is_sweep_override():
            if not override.is_discrete_sweep():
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
