"""Metric sinks: ``metrics.jsonl`` always; TensorBoard and wandb when the logger config asks."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import torch

from lfd.errors import LfdError
from lfd.runs.checkpoint import write_atomic


class MeanAccumulator:
    """Sums metric tensors without converting them each update; ``pop()`` gives the means."""

    def __init__(self):
        self.sums: dict[str, Any] = {}
        self.counts: dict[str, int] = {}

    def add(self, metrics: dict) -> None:
        for key, value in metrics.items():
            self.sums[key] = self.sums.get(key, 0.0) + value
            self.counts[key] = self.counts.get(key, 0) + 1

    def pop(self) -> dict[str, float]:
        out = {k: float(v) / self.counts[k] for k, v in self.sums.items()}
        self.sums, self.counts = {}, {}
        return out


def _clean(value: Any):
    if isinstance(value, torch.Tensor):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN/inf; null says "not a number" honestly
    return value


class MetricsLogger:
    """One JSON object per event, flushed as written, so a crash loses nothing logged so far."""

    def __init__(self, run_dir: Path, logger_cfg, run_name: str, config: dict, resume: bool | int):
        """``resume``: False for a new run; True, or the step of the checkpoint resumed from, to append.
        With a step, the rows logged after that checkpoint (the run went on past it before it was
        killed) are dropped first, so that no step is logged twice."""
        self.path = run_dir / "metrics.jsonl"
        resume_step = None if isinstance(resume, bool) else int(resume)
        if resume_step is not None and self.path.exists():
            truncate_metrics(self.path, resume_step)
        self.file = open(self.path, "a" if resume is not False else "w", buffering=1)
        self.tb = None
        if logger_cfg.tensorboard:
            from torch.utils.tensorboard import SummaryWriter  # imported only when used: slow import

            # purge_step: TensorBoard hides the events after the checkpoint, as metrics.jsonl drops them.
            purge = None if resume_step is None else resume_step + 1
            self.tb = SummaryWriter(str(run_dir / "tb"), purge_step=purge)
        self.wandb = None
        if logger_cfg.wandb.mode != "disabled":
            import wandb

            os.environ.setdefault("WANDB_SILENT", "true")
            self.wandb = wandb.init(project=logger_cfg.wandb.project, entity=logger_cfg.wandb.entity,
                                    mode=logger_cfg.wandb.mode, dir=str(run_dir), name=run_name,
                                    config=config, resume="allow" if resume else None)

    def log(self, step: int, wall_time: float, metrics: dict) -> None:
        metrics = {k: _clean(v) for k, v in metrics.items()}
        try:
            self.file.write(json.dumps({"step": step, "wall_time": round(wall_time, 3), **metrics}) + "\n")
        except OSError as exc:  # a full disk: one line, not a traceback from deep in the loop
            raise LfdError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        if self.tb is not None:
            for key, value in metrics.items():
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    self.tb.add_scalar(key, value, step)
        if self.wandb is not None:
            self.wandb.log(metrics, step=step)

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()
        if self.wandb is not None:
            self.wandb.finish()


def truncate_metrics(path: Path, step: int) -> None:
    """Keep the rows with ``step <= step`` (and no torn line), replacing the file atomically.

    A run killed after its last checkpoint logged rows that its resume logs again; kept, they
    made steps repeat or go backwards and ``lfd report`` count them twice. A torn last line
    (killed mid-write) would otherwise swallow the first row appended after it.
    """
    kept = []
    for line in Path(path).read_text().splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if isinstance(row, dict) and row.get("step", 0) <= step:
            kept.append(line + "\n")
    try:
        write_atomic(Path(path), "".join(kept))
    except OSError as exc:
        raise LfdError(f"cannot rewrite {path} for the resume: {exc.strerror or exc}") from None


def read_metrics(path: Path) -> list[dict]:
    """All events in a metrics.jsonl (a torn last line from a crash is skipped)."""
    events = []
    for line in Path(path).read_text().splitlines():
        try:
            events.append(json.loads(line))
        except ValueError:
            continue
    return events
