"""A self-describing run directory.

    <run>/config.yaml        the resolved config this run uses (what `lfd eval` and resume rebuild from)
    <run>/run.json           status (running | done | failed | interrupted), step, command, versions, times
    <run>/metrics.jsonl      one JSON object per log event
    <run>/checkpoints/       step_<n>/{state.pt, replay.pt, meta.json} and `latest`
    <run>/tb/                TensorBoard events;  <run>/.hydra/  Hydra's own record of the composition
    <run>/eval.json          written by `lfd eval`
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import sys
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

import lfd
from lfd.config import as_dict
from lfd.errors import LfdError
from lfd.runs.checkpoint import write_atomic, remove_partial_checkpoints, save_checkpoint

log = logging.getLogger("lfd")


def config_hash(config: dict) -> str:
    config = {k: v for k, v in config.items() if k != "resume"}
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


def is_run_dir(path: Path) -> bool:
    return (path / "config.yaml").is_file() and (path / "run.json").is_file()


def load_run_config(path: Path):
    try:
        return OmegaConf.load(path / "config.yaml")
    except Exception as exc:
        raise LfdError(f"cannot read {path / 'config.yaml'}: {exc.__class__.__name__}") from None


class Run:
    def __init__(self, path: Path, cfg, env_meta: dict):
        self.path = Path(path)
        self.cfg = cfg
        self.config = as_dict(cfg)
        self.checkpoints = self.path / "checkpoints"
        self.meta = {"lfd_version": lfd.__version__, "algo": cfg.algo.name, "env": cfg.env.name,
                     "env_id": cfg.env.id, "seed": cfg.seed, "config_hash": config_hash(self.config),
                     "torch": torch.__version__, **env_meta,
                     # The config travels with every checkpoint: one step_<n>/ handed to a colleague
                     # is enough to rebuild the env and the policy.
                     "config": self.config}
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            probe = self.path / ".write_test"
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            raise LfdError(f"cannot write the run directory {self.path}: {exc.strerror}; "
                           "set runs_root= to a writable place") from None
        if self.checkpoints.is_dir():  # a resume: what a crash mid-write left behind
            remove_partial_checkpoints(self.checkpoints)

    def write_config(self) -> None:
        write_atomic(self.path / "config.yaml", OmegaConf.to_yaml(self.config))

    def write_status(self, status: str, resumed_from: int | None = None, **extra) -> None:
        """Record ``status`` (and ``extra``) in run.json; ``resumed_from``: this call starts a resume from the
        checkpoint at that step, appended to ``resumes`` (the step, the command; ``command`` stays the first)."""
        record_path = self.path / "run.json"
        record = json.loads(record_path.read_text()) if record_path.exists() else {
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "command": " ".join(sys.argv),
            "host": platform.node(), "python": platform.python_version(),
            **{k: v for k, v in self.meta.items() if k != "config"}}  # config.yaml holds the config
        if status in ("running", "done"):
            record.pop("error", None)  # a resumed run that goes on (or finishes) has no error any more
        record.update(status=status, updated=time.strftime("%Y-%m-%dT%H:%M:%S"), pid=os.getpid(), **extra)
        if resumed_from is not None:
            record.setdefault("resumes", []).append({"from_step": int(resumed_from), "command": " ".join(sys.argv),
                                                     "time": time.strftime("%Y-%m-%dT%H:%M:%S")})
        try:
            write_atomic(record_path, json.dumps(record, indent=2))
        except OSError as exc:
            if status == "running":
                raise LfdError(f"cannot write {record_path}: {exc.strerror or exc}") from None
            # Recording how a run ended must not hide why it ended (a full disk, typically).
            log.warning("could not record status %s in %s: %s", status, record_path, exc.strerror or exc)

    def final_eval(self) -> dict | None:
        """The final evaluation run.json recorded when the run finished, or None."""
        try:
            return json.loads((self.path / "run.json").read_text()).get("final_eval")
        except (OSError, ValueError):
            return None

    def save_checkpoint(self, step: int, state: dict, replay: dict | None) -> Path:
        return save_checkpoint(self.checkpoints, step, state, self.meta, replay,
                               keep=self.cfg.trainer.keep_checkpoints)


def record_failure(path: Path, error: str) -> None:
    """Mark a run that failed, also one that failed before it could write anything else, so that
    a sweep's directory shows every job, failed ones included."""
    record_path = Path(path) / "run.json"
    try:
        record = json.loads(record_path.read_text()) if record_path.exists() else {
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "command": " ".join(sys.argv)}
        if record.get("status") in ("failed", "interrupted"):
            return  # the run recorded how it ended itself
        record.update(status="failed", error=error, updated=time.strftime("%Y-%m-%dT%H:%M:%S"))
        Path(path).mkdir(parents=True, exist_ok=True)
        write_atomic(record_path, json.dumps(record, indent=2))
    except OSError:
        pass  # the directory itself is unwritable: the error message on stderr is all there is


# What a run directory holds before its run.json exists: Hydra's record and log, and the sinks a
# run opens while it is being built.
UNSTARTED_ENTRIES = (".hydra", "train.log", "metrics.jsonl", "tb", "wandb", ".write_test")


def claim_run_dir(parent: Path, stamp: str, seed) -> Path:
    """A new run directory no other process holds: ``<stamp>-s<seed>``, or ``<stamp>.2-s<seed>``,
    ``.3``, ... when that exists. ``mkdir`` is atomic, so of two runs started in the same second
    each gets its own directory (an unstarted one is removed again by :func:`discard_unstarted`)."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    k = 1
    while True:
        path = parent / (f"{stamp}-s{seed}" if k == 1 else f"{stamp}.{k}-s{seed}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            k += 1


def discard_unstarted(path: Path, runs_root: Path | None = None) -> None:
    """Remove the directory of a run refused before it started (no run.json): a refused command
    leaves nothing behind for `lfd report` or `lfd sweep status` to count. Only the entries a run
    makes are removed, and the directory only if that leaves it empty; then its empty parents below
    ``runs_root`` (the <algo>/<env> levels)."""
    path = Path(path)
    if not path.is_dir() or (path / "run.json").exists():
        return
    import shutil

    for name in UNSTARTED_ENTRIES:
        entry = path / name
        if entry.is_dir():
            shutil.rmtree(entry, ignore_errors=True)
        elif entry.exists():
            entry.unlink(missing_ok=True)
    root = Path(runs_root).resolve() if runs_root is not None else None
    while True:
        try:
            path.rmdir()
        except OSError:
            return  # something else is in there: not ours to remove
        path = path.parent
        if root is None or path.resolve() == root or root not in path.resolve().parents:
            return
