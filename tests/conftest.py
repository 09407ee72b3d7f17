"""Shared fixtures. Every test runs offline, on 1 torch thread, in a temporary runs root."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)
os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("MUJOCO_GL", "egl")

from cli.main import main  # noqa: E402

QUIET = ["logger.live=plain", "logger.tensorboard=false"]


class CliResult:
    def __init__(self, code: int, out: str, err: str, runs_root: Path):
        self.code, self.out, self.err, self.runs_root = code, out, err, runs_root

    @property
    def run_dirs(self) -> list[Path]:
        return sorted(p.parent for p in self.runs_root.rglob("run.json"))

    @property
    def run_dir(self) -> Path:
        (only,) = self.run_dirs
        return only


@pytest.fixture(autouse=True)
def minari_root(tmp_path, monkeypatch):
    """Datasets go to the test's own directory (never ~/.minari): a run that needs demos and is
    given none collects a default dataset; a test may point MINARI_DATASETS_PATH elsewhere."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))


@pytest.fixture
def lfd(tmp_path, capsys):
    """Run the real CLI in this process: lfd("train", "algo=td3", ...) -> CliResult."""

    def run(*args: str, runs_root: Path | None = None) -> CliResult:
        root = runs_root or tmp_path / "runs"
        argv = list(args)
        if argv and argv[0] == "train" and not any(a.startswith("resume=") for a in argv):
            # (lfd train itself puts Hydra's flags after the overrides, wherever they are given)
            given = {a.split("=", 1)[0] for a in argv[1:]}
            quiet = [q for q in QUIET if q.split("=", 1)[0] not in given]
            argv = ["train", f"runs_root={root}", *quiet, *argv[1:]]
        code = main(argv)
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err, root)

    return run


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def final_eval(run_dir: Path) -> dict:
    """The final evaluation a finished run recorded in its run.json."""
    return json.loads((Path(run_dir) / "run.json").read_text())["final_eval"]


def signal_a_training_run(root: Path, signum) -> tuple[int, str, Path]:
    """Start a long SAC run in a subprocess, send it ``signum`` once it has logged a few lines, and
    return (exit code, stderr, its metrics.jsonl)."""
    import subprocess
    import sys
    import time

    cmd = [sys.executable, "-m", "cli.main", "train", "algo=sac", "env=pendulum", "trainer.total_steps=100000",
           "trainer.log_every=100", "trainer.eval_every=0", "algo.learning_starts=100", f"runs_root={root}", *QUIET]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline, metrics = time.time() + 60, None
    while time.time() < deadline:  # wait until training is under way
        found = list(Path(root).rglob("metrics.jsonl"))
        if found and len(read_jsonl(found[0])) >= 3:
            metrics = found[0]
            break
        time.sleep(0.2)
    assert metrics is not None, proc.stderr.read() if proc.poll() is not None else "no metrics in 60 s"
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err, metrics
