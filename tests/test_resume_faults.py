"""Resume after faults: a kill (SIGTERM, what Slurm sends), metrics written past the checkpoint,
a torn last line, an earlier failure, and a run that had already finished."""

from __future__ import annotations

import json
import shutil
import signal

from conftest import signal_a_training_run
from lfd.runs.metrics import read_metrics


def test_sigterm_saves_a_checkpoint_and_marks_the_run_interrupted(tmp_path):
    code, err, metrics = signal_a_training_run(tmp_path / "runs", signal.SIGTERM)
    assert code == 130, err
    assert "SIGTERM" in err and "checkpoint saved" in err and "Traceback" not in err
    run = metrics.parent
    step = int((run / "checkpoints" / "latest").read_text().strip().removeprefix("step_"))
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "interrupted" and status["step"] == step >= 300


def test_sighup_a_closed_terminal_is_handled_like_sigterm(tmp_path):
    code, err, metrics = signal_a_training_run(tmp_path / "runs", signal.SIGHUP)
    assert code == 130 and "SIGHUP" in err and "checkpoint saved" in err, err
    status = json.loads((metrics.parent / "run.json").read_text())
    assert status["status"] == "interrupted" and status["step"] >= 300


def _finished_run(lfd, *extra):
    result = lfd("train", "algo=sac", "env=pendulum", "preset=smoke", "trainer.checkpoint_every=100", *extra)
    assert result.code == 0, result.err
    return result.run_dir


def test_resume_drops_the_metrics_logged_after_the_checkpoint(lfd):
    run = _finished_run(lfd)
    ckpts = run / "checkpoints"
    # As if killed at step 340 with its last checkpoint at 200: rows after 200, and a torn line.
    shutil.rmtree(ckpts / "step_300")
    (ckpts / "latest").write_text("step_200\n")
    with open(run / "metrics.jsonl", "a") as f:
        f.write(json.dumps({"step": 320, "wall_time": 1.0, "sps": 1.0}) + "\n")
        f.write('{"step": 340, "wall_ti')  # killed mid-write
    result = lfd("train", f"resume={run}", "trainer.total_steps=400")
    assert result.code == 0, result.err
    raw = (run / "metrics.jsonl").read_text().splitlines()
    assert all(json.loads(line) for line in raw)  # no torn line left, none swallowed
    train_steps = [e["step"] for e in read_metrics(run / "metrics.jsonl") if "sps" in e]
    eval_steps = [e["step"] for e in read_metrics(run / "metrics.jsonl") if "eval/return" in e]
    assert train_steps == [100, 200, 300, 400]
    assert eval_steps == sorted(set(eval_steps)) and eval_steps[-1] == 400
    assert 300 not in eval_steps  # the first run's final eval at 300 came after the checkpoint


def test_a_successful_resume_clears_the_old_error(lfd):
    run = _finished_run(lfd)
    status = json.loads((run / "run.json").read_text())
    status.update(status="failed", error="killed by the OOM killer")
    (run / "run.json").write_text(json.dumps(status))
    result = lfd("train", f"resume={run}", "trainer.total_steps=400")
    assert result.code == 0, result.err
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "done" and "error" not in status and status["step"] == 400


def test_resuming_a_finished_run_does_not_evaluate_again(lfd):
    run = _finished_run(lfd)
    before = (run / "metrics.jsonl").read_text()
    result = lfd("train", f"resume={run}")
    assert result.code == 0, result.err
    assert (run / "metrics.jsonl").read_text() == before  # no duplicate final evaluation
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "done" and status["final_eval"]["step"] == 300
