"""The live display: a rich progress bar on a terminal, plain periodic lines otherwise.

Plain mode prints one line per event: a start line, a progress line (steps/s, eta) at each
metrics log and an evaluation line at each evaluation. The loops call :meth:`LiveDisplay.update`
from both their log and their eval paths, and both often fall on the same step: a line that
repeated every field at every call printed each evaluation step twice.
"""

from __future__ import annotations

import logging
import sys
import time

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

# The job a sweep process is running (e.g. "3-sac-pendulum-s1"), set by `lfd train`'s Hydra task
# for each multirun job: its lines then say which job they belong to when parallel jobs interleave.
JOB_TAG: str | None = None


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.3g}"


class LiveDisplay:
    def __init__(self, total: int, start: int, mode: str = "auto", title: str = "train"):
        self.console = Console(stderr=False)
        if JOB_TAG:
            title = f"[{JOB_TAG}] {title}"
        self.total, self.start_step, self.title = total, start, title
        rich = self.console.is_terminal if mode == "auto" else mode == "rich"
        self.t0 = time.perf_counter()
        self.fields = {"sps": None, "ret": None, "success": None}
        self.progress = None
        if rich:
            self.progress = Progress(
                # markup=False: the job tag's brackets are text, not rich markup
                TextColumn(title, markup=False, style="bold"), BarColumn(), MofNCompleteColumn(),
                TextColumn("{task.fields[sps]} steps/s"), TimeRemainingColumn(),
                TextColumn("eval return {task.fields[ret]} success {task.fields[success]}"),
                console=self.console, transient=False)
            self.task = self.progress.add_task(title, total=total, completed=start,
                                               **{k: _fmt(v) for k, v in self.fields.items()})
            self.progress.start()
        else:
            # Something to see at once: the first progress line comes only after trainer.log_every
            # steps (or a whole on-policy rollout). Also tells a test the training loop is starting.
            self._print(f"{title} step {start}/{total} | started")

    def update(self, step: int, sps: float | None = None, eval_return=None, eval_success=None) -> None:
        if sps is not None:
            self.fields["sps"] = sps
        evaluated = eval_return is not None
        if evaluated:
            self.fields["ret"], self.fields["success"] = eval_return, eval_success
        if self.progress is not None:
            self.progress.update(self.task, completed=step, **{k: _fmt(v) for k, v in self.fields.items()})
            return
        head = f"{self.title} step {step}/{self.total}"
        if evaluated:  # an evaluation: its result only (the progress line of this step came already)
            success = "" if eval_success is None else f" success {_fmt(eval_success)}"
            self._print(f"{head} | eval return {_fmt(eval_return)}{success}")
            return
        elapsed = time.perf_counter() - self.t0
        rate = (step - self.start_step) / elapsed if elapsed > 0 else 0.0
        eta = max(self.total - step, 0) / rate if rate > 0 else float("nan")
        self._print(f"{head} | {_fmt(self.fields['sps'])} steps/s | eta {eta:.0f}s")

    @staticmethod
    def _print(line: str) -> None:
        try:
            print(line, file=sys.stdout, flush=True)
        except BrokenPipeError:
            stdout_gone()

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()


def stdout_gone() -> None:
    """Whoever read the run's standard output is gone (``| head`` exited, the parent that captured it
    died): point file descriptor 1 at /dev/null and train on. train.log and metrics.jsonl still record
    everything, so nothing is lost; before, the next progress line ended the run as failed."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    logging.getLogger(__name__).warning("standard output was closed; the run goes on (its train.log and "
                                        "metrics.jsonl record it)")


class DropJoblibBanner(logging.Filter):
    """hydra-joblib-launcher logs its whole ``Joblib.Parallel(n_jobs=..., ..., mmap_mode=r)`` argument
    list at INFO before every sweep. This filter (attached in conf/train.yaml's hydra_logging) drops
    that one record and keeps the launcher's other lines (the sweep directory, one line per job)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("Joblib.Parallel(")
