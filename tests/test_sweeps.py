"""Sweeps under the shipped launchers, `lfd sweep status`, and `lfd report`'s statistics and errors."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lfd.report.report import build_report
from lfd.report.stats import bootstrap_ci, curve_band, iqm

SMOKE = ["algo=ppo", "env=cartpole", "preset=smoke"]


def sweep_dir(runs_root: Path) -> Path:
    (only,) = (runs_root / "multirun").iterdir()
    return only


def test_joblib_sweep_then_report(lfd, tmp_path):
    result = lfd("train", "-m", *SMOKE, "seed=0,1", "hydra/launcher=lfd_local")
    assert result.code == 0, result.err
    sweep = sweep_dir(result.runs_root)
    jobs = sorted(p.name for p in sweep.iterdir() if (p / "run.json").exists())
    assert jobs == ["0-ppo-cartpole-s0", "1-ppo-cartpole-s1"]
    seeds = [json.loads((sweep / j / "run.json").read_text())["seed"] for j in jobs]
    assert seeds == [0, 1] and "2 done" in result.err
    report = lfd("report", str(sweep))
    assert report.code == 0, report.err
    out = sweep / "report"
    for name in ("report.csv", "report.md", "report.json", "curves.png", "curves.svg"):
        assert (out / name).stat().st_size > 0
    saved = json.loads((out / "report.json").read_text())  # it says how to remake it
    assert saved["command"] == f"lfd report {sweep}" and saved["lfd_version"] and "commit" in saved
    (row,) = list(csv.DictReader(open(out / "report.csv")))
    finals = [json.loads((sweep / j / "run.json").read_text())["final_eval"]["return_mean"] for j in jobs]
    assert int(row["runs"]) == 2 and float(row["mean"]) == pytest.approx(np.mean(finals))


def test_failing_job_is_reported_failed(lfd, tmp_path):
    result = lfd("train", "-m", "algo=ppo", "env=gym", "env.id=CartPole-v1,NoSuchEnv-v0", "preset=smoke")
    assert result.code == 2
    sweep = sweep_dir(result.runs_root)
    assert "1 done, 1 failed" in result.err and "lfd sweep status" in result.err
    status = lfd("sweep", "status", str(sweep))
    assert status.code == 1
    assert "failed" in status.out and "done" in status.out
    report = lfd("report", str(sweep))
    assert report.code == 0 and "1 failed run(s)" in report.out


def test_submitit_local_sweep(lfd):
    result = lfd("train", "-m", *SMOKE, "seed=3,4", "hydra/launcher=submitit_local")
    assert result.code == 0, result.err
    sweep = sweep_dir(result.runs_root)
    assert sorted(p.name for p in sweep.iterdir() if (p / "run.json").exists()) == \
        ["0-ppo-cartpole-s3", "1-ppo-cartpole-s4"]


def test_optuna_sweeper_maximises_the_final_eval(lfd):
    result = lfd("train", "-m", "hydra/sweeper=lfd_optuna", "hydra.sweeper.n_trials=2", *SMOKE,
                 "algo.lr=tag(log, interval(1e-4, 3e-3))")
    assert result.code == 0, result.err
    sweep = sweep_dir(result.runs_root)
    best = (sweep / "optimization_results.yaml").read_text()
    finals = [json.loads(p.read_text())["final_eval"]["return_mean"] for p in sweep.glob("*/run.json")]
    assert len(finals) == 2 and f"best_value: {max(finals)}" in best


@pytest.mark.slow
def test_ray_sweep_on_a_local_instance(tmp_path):
    """The ray launcher starts a local Ray instance in the sweep's process and stops it at exit
    (1-2 minutes here: Ray's start-up). Needs pip install -e ".[ray]"."""
    proc = subprocess.run([sys.executable, "-m", "cli.main", "train", "-m", *SMOKE, "seed=0,1",
                           "hydra/launcher=ray", "+hydra.launcher.ray.init.num_cpus=2",
                           "+hydra.launcher.ray.init.include_dashboard=false", f"runs_root={tmp_path}",
                           "logger.live=plain", "logger.tensorboard=false"],
                          capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1], timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "2 done" in proc.stderr


# ------------------------------------------------------------------------------ report statistics
def fake_run(root: Path, name: str, seed: int, values: list[float], algo="ppo", status="done", env_id="CartPole-v1",
             extra_metric: str | None = None, pid: int | None = None) -> Path:
    run = root / name
    run.mkdir(parents=True)
    (run / "config.yaml").write_text(f"algo:\n  name: {algo}\nenv:\n  name: cartpole\n  id: {env_id}\nseed: {seed}\n")
    record = {"status": status, "seed": seed}
    if pid is not None:
        record["pid"] = pid
    (run / "run.json").write_text(json.dumps(record))
    lines = []
    for i, v in enumerate(values):
        event = {"step": 1000 * (i + 1), "wall_time": 10.0 * (i + 1), "eval/return": v}
        if extra_metric:
            event[extra_metric] = 1.0
        lines.append(json.dumps(event))
    (run / "metrics.jsonl").write_text("\n".join(lines) + "\n")
    return run


def test_iqm_and_bootstrap_against_hand_computed_values():
    assert iqm([1.0, 2.0, 3.0, 10.0]) == 2.5  # drop 1 from each end of 4
    assert iqm([5.0, 1.0, 9.0, 3.0, 7.0, 100.0, -50.0, 4.0]) == pytest.approx(np.mean([3.0, 4.0, 5.0, 7.0]))
    lo, hi = bootstrap_ci([1.0, 2.0, 3.0, 10.0])
    assert 1.0 <= lo <= 2.5 <= hi <= 10.0
    assert bootstrap_ci([4.0]) == (4.0, 4.0)
    grid, mean, lo, hi = curve_band([(np.array([0.0, 2.0]), np.array([0.0, 2.0])),
                                     (np.array([0.0, 1.0, 3.0]), np.array([2.0, 4.0, 6.0]))])
    assert grid.tolist() == [0.0, 1.0, 2.0]  # up to the shorter run's end
    assert mean.tolist() == [1.0, 2.5, 3.5]  # run 1 interpolated at x=1: 1.0; run 2 at x=2: 5.0
    assert np.all(lo <= mean) and np.all(mean <= hi)


def test_report_groups_seeds_and_normalises(tmp_path):
    for seed, final in enumerate([100.0, 200.0, 300.0, 500.0]):
        fake_run(tmp_path, f"a{seed}", seed, [10.0, final], algo="ppo")
    for seed in range(2):
        fake_run(tmp_path, f"b{seed}", seed, [20.0, 400.0], algo="trpo")
    report = build_report([tmp_path])
    rows = {r["group"]: r for r in report["rows"]}
    assert set(rows) == {"algo.name=ppo", "algo.name=trpo"}
    ppo = rows["algo.name=ppo"]
    assert ppo["runs"] == 4 and ppo["mean"] == 275.0 and ppo["iqm"] == 250.0
    assert ppo["std"] == pytest.approx(np.std([100.0, 200.0, 300.0, 500.0], ddof=1))  # the sample std over runs
    assert ppo["iqm_normalised"] == pytest.approx((250.0 - 16.8) / (500.0 - 16.8))
    assert ppo["final_step"] == 2000 and ppo["seeds"] == [0, 1, 2, 3]
    grid, mean, _, _ = report["curves"]["algo.name=ppo"]
    assert grid.tolist() == [1000.0, 2000.0] and mean.tolist() == [10.0, 275.0]


def test_report_scores_each_run_by_the_mean_of_its_last_k_evaluations(lfd, tmp_path):
    fake_run(tmp_path, "a0", 0, [0.0, 10.0, 20.0, 90.0])  # one lucky last evaluation
    fake_run(tmp_path, "a1", 1, [40.0])  # fewer evaluations than k: their mean
    report = build_report([tmp_path], last=3)
    (row,) = report["rows"]
    assert sorted(row["per_run"].values()) == [40.0, pytest.approx(40.0)]  # (10 + 20 + 90) / 3 and 40
    assert build_report([tmp_path])["rows"][0]["mean"] == 65.0  # last=1: the final evaluation alone
    out = lfd("report", str(tmp_path), "last=3", f"out={tmp_path / 'out'}")
    assert out.code == 0, out.err
    assert "mean of the last 3 evaluations" in (tmp_path / "out" / "report.md").read_text()
    assert lfd("report", str(tmp_path), "last=0").code == 2


def test_a_metrics_file_torn_in_the_middle_is_corrupt_and_left_out(tmp_path):
    fake_run(tmp_path, "good", 0, [1.0, 2.0])
    bad = fake_run(tmp_path, "bad", 1, [1.0, 2.0, 3.0])
    lines = (bad / "metrics.jsonl").read_text().splitlines()
    lines[1] = lines[1][5:]  # two writers interleaved: a torn row with rows after it
    (bad / "metrics.jsonl").write_text("\n".join(lines) + "\n")
    torn_last = fake_run(tmp_path, "crashed", 2, [1.0, 4.0])
    with open(torn_last / "metrics.jsonl", "a") as f:
        f.write('{"step": 3000, "eval/ret')  # cut short by a crash: the rows before it stand
    report = build_report([tmp_path])
    (row,) = report["rows"]
    assert row["runs"] == 2 and row["seeds"] == [0, 2]
    assert any("1 corrupt run(s)" in n and "bad" in n for n in report["notes"])


def test_report_errors_and_notes(lfd, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    result = lfd("report", str(empty))
    assert result.code == 2 and "no lfd runs" in result.err
    fake_run(tmp_path / "s", "a", 0, [1.0, 2.0], extra_metric="train/only_here")
    fake_run(tmp_path / "s", "b", 1, [1.0, 3.0])
    fake_run(tmp_path / "s", "c", 2, [1.0], status="running", pid=__import__("os").getpid())
    running = lfd("report", str(tmp_path / "s"))
    assert running.code == 2 and "1 of 3 runs are still running" in running.err
    ok = lfd("report", str(tmp_path / "s"), "allow_running=true", f"out={tmp_path / 'out'}")
    assert ok.code == 0, ok.err
    assert "not logged by every run" in ok.out and "train/only_here" in ok.out
    missing = lfd("report", str(tmp_path / "s"), "allow_running=true", "metric=eval/success")
    assert missing.code == 2 and "no finished run logs 'eval/success'" in missing.err
    bad = lfd("report", str(tmp_path / "s"), "colour=red")
    assert bad.code == 2 and "unknown option" in bad.err


def test_a_job_that_never_wrote_its_run_json_is_missing_not_silent(lfd):
    result = lfd("train", "-m", *SMOKE, "seed=0,1")
    assert result.code == 0, result.err
    sweep = sweep_dir(result.runs_root)
    import shutil

    shutil.rmtree(sweep / "1-ppo-cartpole-s1")  # as if a launcher lost the job before it started
    status = lfd("sweep", "status", str(sweep))
    assert status.code == 1 and "missing" in status.out and "1 of 2 jobs wrote no run.json" in status.out


def test_sweep_status_of_a_directory_that_does_not_exist_is_an_error(lfd, tmp_path):
    result = lfd("sweep", "status", str(tmp_path / "no-such-sweep"))
    assert result.code == 2 and "does not exist" in result.err
    (tmp_path / "empty").mkdir()
    empty = lfd("sweep", "status", str(tmp_path / "empty"))
    assert empty.code == 2 and "no lfd runs" in empty.err


def test_a_glob_sweeps_job_count_is_unknown_not_a_traceback(tmp_path):
    """glob(...) is expanded by Hydra's config loader alone: the job count is left unknown (None), while
    choice and range sweeps multiply as before."""
    from omegaconf import OmegaConf

    from lfd.report.report import expected_jobs

    def sweep(name: str, task: list[str]):
        (tmp_path / name).mkdir()
        OmegaConf.save({"hydra": {"sweeper": {"_target_": "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"},
                                  "overrides": {"task": task}}}, tmp_path / name / "multirun.yaml")
        return tmp_path / name

    assert expected_jobs(sweep("glob", ["algo=glob(sa*)", "seed=0,1"])) is None
    assert expected_jobs(sweep("plain", ["algo=sac,td3", "seed=range(0,3)"])) == 6
