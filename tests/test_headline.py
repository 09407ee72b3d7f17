"""The design card's headline command works as typed: an algorithm that needs demos, given none,
on an env with a scripted expert, collects a default dataset once and goes on (issue 13)."""

from __future__ import annotations

import minari
import yaml


def test_needed_demos_are_collected_once_from_the_scripted_expert(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    first = lfd("train", "algo=gail", "env=cartpole", "preset=smoke")
    assert first.code == 0, first.err
    assert "demos: none given; collected cartpole/scripted-v0: 50 episodes of the scripted expert" in first.out
    assert minari.load_dataset("cartpole/scripted-v0").total_episodes == 50
    config = yaml.safe_load((first.run_dir / "config.yaml").read_text())
    assert config["demos"]["dataset"] == "cartpole/scripted-v0"  # the run says which demos it used
    second = lfd("train", "algo=gail", "env=cartpole", "preset=smoke", runs_root=tmp_path / "again")
    assert second.code == 0, second.err
    assert "demos: none given; using cartpole/scripted-v0" in second.out and "collected" not in second.out


def test_without_a_scripted_expert_the_error_stays_and_no_run_directory_is_left(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    result = lfd("train", "algo=bc", "env=hopper", "preset=smoke")
    assert result.code == 2 and "give demos=<dataset id>" in result.err
    assert list((tmp_path / "runs").rglob("*")) == []  # nothing for lfd report to count


def test_demos_collect_false_keeps_the_error(lfd):
    result = lfd("train", "algo=gail", "env=cartpole", "preset=smoke", "demos.collect=false")
    assert result.code == 2 and "give demos=<dataset id>" in result.err


def test_a_sweep_still_records_a_refused_job(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    result = lfd("train", "-m", "algo=bc", "env=hopper", "preset=smoke")
    assert result.code == 2
    (record,) = (tmp_path / "runs").rglob("run.json")
    assert '"status": "failed"' in record.read_text()
