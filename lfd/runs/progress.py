"""The live display: a rich progress bar on a terminal, plain periodic lines otherwise."""

from __future__ import annotations

import sys
import time

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.3g}"


class LiveDisplay:
    def __init__(self, total: int, start: int, mode: str = "auto", title: str = "train"):
        self.console = Console(stderr=False)
        self.total, self.start_step, self.title = total, start, title
        rich = self.console.is_terminal if mode == "auto" else mode == "rich"
        self.t0 = time.perf_counter()
        self.fields = {"sps": None, "ret": None, "success": None}
        self.progress = None
        if rich:
            self.progress = Progress(
                TextColumn(f"[bold]{title}"), BarColumn(), MofNCompleteColumn(),
                TextColumn("{task.fields[sps]} steps/s"), TimeRemainingColumn(),
                TextColumn("eval return {task.fields[ret]} success {task.fields[success]}"),
                console=self.console, transient=False)
            self.task = self.progress.add_task(title, total=total, completed=start,
                                               **{k: _fmt(v) for k, v in self.fields.items()})
            self.progress.start()

    def update(self, step: int, sps: float | None = None, eval_return=None, eval_success=None) -> None:
        if sps is not None:
            self.fields["sps"] = sps
        if eval_return is not None:
            self.fields["ret"], self.fields["success"] = eval_return, eval_success
        if self.progress is not None:
            self.progress.update(self.task, completed=step, **{k: _fmt(v) for k, v in self.fields.items()})
            return
        elapsed = time.perf_counter() - self.t0
        rate = (step - self.start_step) / elapsed if elapsed > 0 else 0.0
        eta = (self.total - step) / rate if rate > 0 else float("nan")
        print(f"{self.title} step {step}/{self.total} | {_fmt(self.fields['sps'])} steps/s | eta {eta:.0f}s"
              f" | eval return {_fmt(self.fields['ret'])} success {_fmt(self.fields['success'])}",
              file=sys.stdout, flush=True)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
