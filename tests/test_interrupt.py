"""Ctrl-C during training: a consistent checkpoint, every metric kept, and resume carries on."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from conftest import QUIET, read_jsonl


def test_ctrl_c_saves_a_checkpoint_and_resume_finishes(tmp_path):
    root = tmp_path / "runs"
    cmd = [sys.executable, "-m", "cli.main", "train", "algo=sac", "env=pendulum", "trainer.total_steps=100000",
           "trainer.log_every=100", "trainer.eval_every=0", "algo.learning_starts=100", f"runs_root={root}", *QUIET]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.time() + 60
    metrics = None
    while time.time() < deadline:  # wait until training is under way
        found = list(root.rglob("metrics.jsonl"))
        if found and len(read_jsonl(found[0])) >= 3:
            metrics = found[0]
            break
        time.sleep(0.2)
    assert metrics is not None, proc.stderr.read() if proc.poll() is not None else "no metrics in 60 s"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "checkpoint saved" in err and "Traceback" not in err
    run = metrics.parent
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "interrupted"
    step = int((run / "checkpoints" / "latest").read_text().strip().removeprefix("step_"))
    assert step >= 300
    logged = [e["step"] for e in read_jsonl(metrics)]
    assert logged == sorted(logged) and logged[-1] <= step

    out = subprocess.run([sys.executable, "-m", "cli.main", "train", f"resume={run}",
                          f"trainer.total_steps={step + 200}"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert json.loads((run / "run.json").read_text())["status"] == "done"
    assert read_jsonl(metrics)[-1]["step"] == step + 200
