"""Ctrl-C during training: a consistent checkpoint, every metric kept, and resume carries on."""

from __future__ import annotations

import json
import signal
import subprocess
import sys

from conftest import read_jsonl, signal_a_training_run


def test_ctrl_c_saves_a_checkpoint_and_resume_finishes(tmp_path):
    code, err, metrics = signal_a_training_run(tmp_path / "runs", signal.SIGINT)
    assert code == 130, err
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
