"""What a user sees: plain progress lines, sweep output, paths at 80 columns, prompt Ctrl-C on-policy."""

from __future__ import annotations

import io
import json
import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

from conftest import QUIET

ROOT = Path(__file__).resolve().parents[1]


def test_plain_mode_prints_one_line_per_event(lfd):
    # log and eval fall on the same steps (100, 200, 300): each step gets one progress line and one
    # eval line, not the progress line twice
    result = lfd("train", "algo=sac", "env=pendulum", "preset=smoke", "trainer.log_every=100",
                 "trainer.eval_every=100")
    assert result.code == 0, result.err
    lines = [line for line in result.out.splitlines() if line.startswith("sac pendulum step ")]
    assert lines[0] == "sac pendulum step 0/300 | started"
    assert len(lines) == len(set(lines)), lines
    for step in (100, 200, 300):
        at = [line for line in lines if line.startswith(f"sac pendulum step {step}/300 |")]
        assert len(at) == 2, at
        assert sum("steps/s" in line for line in at) == 1 and sum("eval return" in line for line in at) == 1
        assert not any("steps/s" in line and "eval return" in line for line in at)


def test_sweep_prints_its_directory_first_tags_job_lines_and_no_joblib_banner(tmp_path):
    # a subprocess: the joblib launcher's workers write to the inherited stdout, not to pytest's capture
    sweep = tmp_path / "sweep"
    proc = subprocess.run([sys.executable, "-m", "cli.main", "train", "-m", "algo=ppo", "env=cartpole",
                           "preset=smoke", "seed=0,1", "hydra/launcher=lfd_local", f"hydra.sweep.dir={sweep}",
                           f"runs_root={tmp_path}", *QUIET],
                          capture_output=True, text=True, cwd=ROOT, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stderr.splitlines()[0].startswith(f"sweep {sweep}: ")  # before any job ran
    assert proc.stderr.splitlines()[-1] == f"sweep {sweep}: 2 done"
    out = proc.stdout
    assert "Joblib.Parallel(" not in out + proc.stderr
    assert "Launching jobs, sweep output dir" in out and "#1 : algo=ppo" in out  # the launcher's other lines stay
    progress = [line for line in out.splitlines() if " step " in line and "ppo cartpole" in line]
    assert progress and all(re.match(r"\[[01]-ppo-cartpole-s[01]\] ppo cartpole step ", line) for line in progress)
    assert any(line.startswith("[1-ppo-cartpole-s1] ") for line in progress)
    assert "No OpenGL_accelerate" not in out  # PyOpenGL's import notice is kept out of the job log


def test_single_run_lines_have_no_job_tag(lfd):
    # a sweep earlier in this process must not leave its last job's tag behind
    assert lfd("train", "-m", "algo=ppo", "env=cartpole", "preset=smoke", "seed=5").code == 0
    result = lfd("train", "algo=ppo", "env=cartpole", "preset=smoke")
    assert result.code == 0, result.err
    assert "\nppo cartpole step 0/300 | started" in "\n" + result.out and "[0-ppo" not in result.out


def long_dir(tmp_path: Path) -> Path:
    path = tmp_path / ("a_directory_name_long_enough_that_the_path_exceeds_eighty_columns" * 2)
    path.mkdir()
    return path


def test_paths_are_printed_whole_at_80_columns(lfd, tmp_path, monkeypatch):
    from test_sweeps import fake_run

    monkeypatch.setenv("COLUMNS", "80")
    root = long_dir(tmp_path)
    fake_run(root, "a", 0, [1.0, 2.0])
    out = root / "report_out"
    result = lfd("report", str(root), f"out={out}")
    assert result.code == 0, result.err
    assert str(out / "report.csv") in result.out and str(out / "curves.svg") in result.out

    from rich.console import Console

    from cli.main import _print_summary

    buffer = io.StringIO()
    path = str(root / "fetch_reach" / "scripted-v0")
    _print_summary(Console(file=buffer, width=80), "collected fetch_reach/scripted-v0",
                   {"dataset_id": "fetch_reach/scripted-v0", "path": path, "episodes": 3})
    text = buffer.getvalue()
    assert f"path: {path}" in text and "episodes" in text and "fetch_reach/scripted-v0" in text


def wait_for_line(proc, text: str, timeout: float) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        ready, _, _ = select.select([proc.stdout], [], [], 0.2)
        if ready and text in proc.stdout.readline():
            return True
    return False


def test_ctrl_c_stops_an_on_policy_rollout_promptly(tmp_path):
    root = tmp_path / "runs"
    # one rollout of 200k CartPole steps would take minutes: the stop must not wait for its end
    cmd = [sys.executable, "-m", "cli.main", "train", "algo=ppo", "env=cartpole", "algo.n_steps=200000",
           "trainer.total_steps=400000", f"runs_root={root}", *QUIET]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env={**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"})
    # the display's start line: the loop is about to install its handler
    if not wait_for_line(proc, "ppo cartpole step 0/400000 | started", 60):
        proc.kill()
        raise AssertionError(f"no start line: {proc.communicate()[1][-2000:]}")
    time.sleep(1.5)  # well into the rollout
    sent = time.time()
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()  # (a no-op once it has exited) never leave a training process behind
    assert time.time() - sent < 5, f"took {time.time() - sent:.1f} s to stop"
    assert proc.returncode == 130 and "checkpoint saved" in err, err
    (run,) = [p.parent for p in root.rglob("run.json")]
    assert json.loads((run / "run.json").read_text())["status"] == "interrupted"
    # the discarded partial rollout is not counted: the checkpoint is the state before it
    assert (run / "checkpoints" / "latest").read_text().strip() == "step_0"
    state = __import__("torch").load(run / "checkpoints" / "step_0" / "state.pt", weights_only=True)
    assert state["counters"]["step"] == 0 and state["counters"]["updates"] == 0


def test_a_run_whose_output_pipes_close_trains_on_to_done(tmp_path):
    """The reader of stdout and stderr goes away (a benchmark's parent killed, `| head` exits): the run
    trains to its end and writes everything to its directory; before, the next progress line raised
    BrokenPipeError and the run ended as failed, without a checkpoint since the last one."""
    root = tmp_path / "runs"
    cmd = [sys.executable, "-m", "cli.main", "train", "algo=sac", "env=pendulum", "preset=smoke",
           "trainer.log_every=50", "trainer.eval_every=150", f"runs_root={root}", *QUIET]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env={**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"})
    try:
        if not wait_for_line(proc, "sac pendulum step 0/300 | started", 60):
            raise AssertionError(f"no start line: {proc.communicate()[1][-2000:]}")
        proc.stdout.close()
        proc.stderr.close()
        proc.wait(timeout=120)
    finally:
        proc.kill()
    (run,) = [p.parent for p in root.rglob("run.json")]
    record = json.loads((run / "run.json").read_text())
    assert record["status"] == "done", record.get("error")
    assert "standard output was closed" in (run / "train.log").read_text()
    assert json.loads((run / "metrics.jsonl").read_text().splitlines()[-1])["step"] == 300
