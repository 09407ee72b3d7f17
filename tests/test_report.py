"""`lfd report`'s group labels: what the user varied, not every config key that follows from it."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd.report.report import build_report


def labels(paths, **kwargs) -> dict[str, int]:
    """group label -> number of runs in it."""
    return {r["group"]: r["runs"] for r in build_report(list(paths), **kwargs)["rows"]}


@pytest.fixture(scope="module")
def two_algos(tmp_path_factory):
    """A real 2x2 sweep (sac, td3 x seeds 0, 1) on Pendulum, a few hundred steps a job (~8 s)."""
    from cli.main import main

    root = tmp_path_factory.mktemp("two_algos")
    sweep = root / "sweep"
    code = main(["train", "-m", f"runs_root={root}", f"hydra.sweep.dir={sweep}", "logger.live=plain",
                 "logger.tensorboard=false", "algo=sac,td3", "seed=0,1", "env=pendulum", "preset=smoke"])
    assert code == 0
    return sweep


def test_groups_are_labelled_by_the_differing_override(lfd, two_algos, tmp_path):
    result = lfd("report", str(two_algos), f"out={tmp_path / 'out'}")
    assert result.code == 0, result.err
    rows = list(csv.DictReader(open(tmp_path / "out" / "report.csv")))
    assert {r["group"]: int(r["runs"]) for r in rows} == {"algo=sac": 2, "algo=td3": 2}
    assert "algo=sac" in result.out and "algo.alpha_lr" not in result.out  # not the keys sac brings
    svg = (tmp_path / "out" / "curves.svg").read_text()
    assert "algo=sac (n=2)" in svg and "algo=td3 (n=2)" in svg  # the seed count in the legend


def test_group_by_names_the_keys(lfd, two_algos, tmp_path):
    assert labels([two_algos], group_by=["algo.name"]) == {"algo.name=sac": 2, "algo.name=td3": 2}
    assert labels([two_algos], group_by=["algo"]) == {"algo=sac": 2, "algo=td3": 2}  # algo means algo.name
    assert labels([two_algos], group_by=["env"]) == {"env=pendulum": 4}  # one group across algorithms
    assert labels([two_algos], group_by=["algo", "seed"]) == \
        {"algo=sac seed=0": 1, "algo=sac seed=1": 1, "algo=td3 seed=0": 1, "algo=td3 seed=1": 1}
    result = lfd("report", str(two_algos), "group_by=algo.name", f"out={tmp_path / 'out'}")
    assert result.code == 0, result.err
    rows = list(csv.DictReader(open(tmp_path / "out" / "report.csv")))
    assert sorted(r["group"] for r in rows) == ["algo.name=sac", "algo.name=td3"]


def test_group_by_an_unknown_key_is_a_one_line_error(lfd, two_algos):
    result = lfd("report", str(two_algos), "group_by=algo,nonexistent.key")
    assert result.code == 2
    assert result.err.count("\n") == 1 and result.err.startswith("error: ")
    assert "nonexistent.key" in result.err and "algo" in result.err  # the bad key and some good ones


# ------------------------------------------------------------------ runs written by hand (fast)
def fake_run(root: Path, name: str, config: dict, final: float, overrides: list[str] | None = None,
             choices: dict | None = None, command: str | None = None) -> Path:
    """A finished run directory as lfd train leaves it: config.yaml, run.json, metrics.jsonl, and
    (where given) Hydra's .hydra/overrides.yaml and hydra.yaml."""
    run = root / name
    run.mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    record = {"status": "done", "seed": config.get("seed", 0)}
    if command:
        record["command"] = command
    (run / "run.json").write_text(json.dumps(record))
    (run / "metrics.jsonl").write_text(json.dumps({"step": 100, "eval/return": final}) + "\n")
    if overrides is not None:
        (run / ".hydra").mkdir()
        (run / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
        if choices is not None:
            (run / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump({"hydra": {"runtime": {"choices": choices}}}))
    return run


SAC = {"name": "sac", "lr": 0.0003, "alpha_lr": 0.001, "autotune_alpha": True}
TD3 = {"name": "td3", "lr": 0.0003, "policy_delay": 2}
ENV = {"name": "pendulum", "id": "Pendulum-v1"}


def cfg(algo: dict, seed: int = 0, **changes) -> dict:
    return {"algo": {**algo, **changes}, "env": ENV, "seed": seed}


def test_allow_running_takes_true_or_false(lfd, two_algos):
    result = lfd("report", str(two_algos), "allow_running=maybe")  # was read as false
    assert result.code == 2 and result.err == "error: allow_running= takes true or false, got 'maybe'\n"


def test_an_unwritable_out_is_a_one_line_error(lfd, two_algos, tmp_path):
    blocker = tmp_path / "a_file"  # a directory under a regular file cannot exist, even for root
    blocker.write_text("")
    result = lfd("report", str(two_algos), f"out={blocker / 'report'}")
    assert result.code == 2, result.err  # was FileNotFoundError's traceback
    assert result.err == f"error: cannot write the report to {blocker / 'report'} (Not a directory); " \
                         "pass out=<a writable directory>\n"


def test_a_default_choice_is_named_and_a_sub_key_shows_only_where_set(tmp_path):
    """A run that kept the default algo is labelled by Hydra's recorded choice; algo.policy_delay=3,
    set on one td3 run, labels that run only, not the sac run (which has no policy_delay at all)."""
    fake_run(tmp_path, "a", cfg(SAC), 1.0, ["seed=0"], {"algo": "sac", "env": "pendulum"})
    fake_run(tmp_path, "b", cfg(TD3), 2.0, ["algo=td3", "seed=0"], {"algo": "td3", "env": "pendulum"})
    fake_run(tmp_path, "c", cfg(TD3, seed=1, policy_delay=3), 3.0,
             ["algo=td3", "algo.policy_delay=3", "seed=1"], {"algo": "td3", "env": "pendulum"})
    assert labels([tmp_path]) == {"algo=sac": 1, "algo=td3": 1, "algo=td3 algo.policy_delay=3": 1}


def test_a_swept_value_is_the_label_and_equal_spellings_are_one_group(tmp_path):
    """Values come from each run's config, so 1e-3 and 0.001 on the command line are one group."""
    fake_run(tmp_path, "a", cfg(SAC, lr=0.001), 1.0, ["algo=sac", "algo.lr=1e-3", "seed=0"], {"algo": "sac"})
    fake_run(tmp_path, "b", cfg(SAC, seed=1, lr=0.001), 1.0, ["algo=sac", "algo.lr=0.001", "seed=1"], {"algo": "sac"})
    fake_run(tmp_path, "c", cfg(SAC, lr=0.0003), 2.0, ["algo=sac", "seed=0", "logger.live=plain"], {"algo": "sac"})
    assert labels([tmp_path]) == {"algo.lr=0.001": 2, "algo.lr=0.0003": 1}


def test_the_command_in_run_json_stands_in_for_overrides_yaml(tmp_path):
    fake_run(tmp_path, "a", cfg(SAC), 1.0, command="lfd train algo=sac seed=0 runs_root=/tmp/r")
    fake_run(tmp_path, "b", cfg(TD3, seed=3), 2.0, command="lfd train algo=td3 seed=3")
    assert labels([tmp_path]) == {"algo=sac": 1, "algo=td3": 1}


def test_without_overrides_the_group_name_stands_in_for_its_keys(tmp_path):
    """The config-key fallback: algo.name=td3, not algo.alpha_lr=None algo.autotune_alpha=None ...;
    a key outside the group that differs is still shown."""
    fake_run(tmp_path, "a", cfg(SAC), 1.0)
    fake_run(tmp_path, "b", cfg(TD3), 2.0)
    fake_run(tmp_path, "c", {**cfg(TD3), "env": {**ENV, "max_episode_steps": 50}}, 3.0)
    assert labels([tmp_path]) == {"algo.name=sac env.max_episode_steps=None": 1,
                                  "algo.name=td3 env.max_episode_steps=None": 1,
                                  "algo.name=td3 env.max_episode_steps=50": 1}


def test_runs_with_the_same_overrides_but_different_configs_are_noted(tmp_path):
    """Same command line, different defaults (say, two lfd versions): one group, and a note."""
    fake_run(tmp_path, "a", cfg(SAC), 1.0, ["algo=sac", "seed=0"], {"algo": "sac"})
    fake_run(tmp_path, "b", cfg(SAC, seed=1, alpha_lr=0.01), 2.0, ["algo=sac", "seed=1"], {"algo": "sac"})
    report = build_report([tmp_path])
    assert [r["group"] for r in report["rows"]] == ["algo=sac env=pendulum"]
    assert any("mixes runs" in n and "algo.alpha_lr" in n for n in report["notes"])
    assert not any("mixes" in n for n in build_report([tmp_path], group_by=["algo"])["notes"])


def test_group_by_never_pools_the_returns_of_two_envs(tmp_path):
    """group_by=algo over Pendulum and CartPole runs: one row per env (their return scales differ), each
    normalised by its own env."""
    cartpole = {"name": "cartpole", "id": "CartPole-v1"}
    fake_run(tmp_path, "a", cfg(SAC), -150.0)
    fake_run(tmp_path, "b", cfg(SAC, seed=1), -160.0)
    fake_run(tmp_path, "c", {"algo": SAC, "env": cartpole, "seed": 0}, 490.0)
    rows = {r["group"]: r for r in build_report([tmp_path], group_by=["algo"])["rows"]}
    assert set(rows) == {"algo=sac env.id=Pendulum-v1", "algo=sac env.id=CartPole-v1"}
    assert rows["algo=sac env.id=Pendulum-v1"]["runs"] == 2 and rows["algo=sac env.id=CartPole-v1"]["iqm"] == 490.0
    assert rows["algo=sac env.id=CartPole-v1"]["env_id"] == "CartPole-v1"
    assert labels([tmp_path / "a", tmp_path / "b"], group_by=["algo"]) == {"algo=sac": 2}  # one env: as before


def test_std_is_over_runs_with_ddof_1_and_a_repeated_seed_is_noted(tmp_path):
    fake_run(tmp_path, "a", cfg(SAC), 1.0, ["algo=sac", "seed=0"], {"algo": "sac"})
    fake_run(tmp_path, "b", cfg(SAC, seed=1), 3.0, ["algo=sac", "seed=1"], {"algo": "sac"})
    report = build_report([tmp_path])
    assert report["rows"][0]["std"] == pytest.approx(np.sqrt(2.0))  # values 1, 3: sample std sqrt(2), not 1
    assert not any("more than one run of seed" in n for n in report["notes"])
    fake_run(tmp_path, "c", cfg(SAC, seed=1), 3.5, ["algo=sac", "seed=1"], {"algo": "sac"})  # seed 1 rerun
    report = build_report([tmp_path])
    assert report["rows"][0]["runs"] == 3 and report["rows"][0]["seeds"] == [0, 1, 1]
    assert any("more than one run of seed 1" in n for n in report["notes"])
    one = tmp_path / "one"
    fake_run(one, "a", cfg(SAC), 2.0)
    assert build_report([one])["rows"][0]["std"] == 0.0
