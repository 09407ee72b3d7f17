"""Faults and bad input (issue 12): divergence, a full disk, code named by files on disk, damaged
datasets and unwritable directories each end with one line, a failed status and a sound run dir."""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import pytest
import torch

from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint


def status_of(run: Path) -> dict:
    return json.loads((run / "run.json").read_text())


def one_line(err: str) -> str:
    """The CLI's message: one 'error: ...' line and no traceback."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, err
    return lines[0]


def assert_all_finite(state, where=""):
    if isinstance(state, torch.Tensor):
        if state.is_floating_point():
            assert torch.isfinite(state).all(), where
    elif isinstance(state, dict):
        for k, v in state.items():
            assert_all_finite(v, f"{where}.{k}")


# ------------------------------------------------------------------------------------ divergence
@pytest.mark.parametrize("lr", [["algo=sac", "algo.actor_lr=1e6", "algo.critic_lr=1e6"], ["algo=ppo", "algo.lr=1e6"]],
                         ids=["sac", "ppo"])
def test_a_diverging_run_stops_with_one_line_and_fails(lfd, lr):
    result = lfd("train", *lr, "env=pendulum", "preset=smoke")
    assert result.code == 2
    line = one_line(result.err)
    assert "diverged at step" in line and "not finite" in line
    run = result.run_dir
    status = status_of(run)
    assert status["status"] == "failed" and "diverged" in status["error"] and status["step"] > 0
    for ckpt in (run / "checkpoints").glob("step_*"):  # whatever was saved is finite
        assert_all_finite(load_checkpoint(ckpt)[0])


def _poison_after(monkeypatch, cls, updates: int):
    """``cls.update`` sets one weight to NaN after ``updates`` calls: a deterministic divergence."""
    original, calls = cls.update, {"n": 0}

    def update(self, batch):
        calls["n"] += 1
        metrics = original(self, batch)
        if calls["n"] == updates:
            with torch.no_grad():
                network = self.actor if hasattr(self, "actor") else self.policy  # SAC's actor, BC's policy
                next(network.parameters()).view(-1)[0] = float("nan")
        return metrics

    monkeypatch.setattr(cls, update.__name__, update)


def test_nan_weights_after_a_checkpoint_keep_the_last_finite_one(lfd, monkeypatch):
    from lfd.algos.sac import SAC

    # learning_starts=100, one update per step (the first at step 100): update 150 runs at step 249,
    # after step_200 was saved, and the next step's action is NaN.
    _poison_after(monkeypatch, SAC, 150)
    result = lfd("train", "algo=sac", "env=pendulum", "preset=smoke")
    assert result.code == 2
    line = one_line(result.err)
    assert "diverged at step 250" in line and "actor" in line
    run = result.run_dir
    assert (run / "checkpoints" / "latest").read_text().strip() == "step_200"
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["latest", "step_200"]
    assert_all_finite(load_checkpoint(resolve_checkpoint(run))[0])
    status = status_of(run)
    assert status["status"] == "failed" and status["step"] == 250
    assert "final_eval" not in status


def test_nan_weights_in_behaviour_cloning_stop_the_run(lfd, monkeypatch, tmp_path):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=pendulum", "episodes=2").code == 0
    from lfd.algos.bc import BC

    _poison_after(monkeypatch, BC, 150)
    result = lfd("train", "algo=bc", "env=pendulum", "demos=pendulum/scripted-v0", "preset=smoke")
    assert result.code == 2
    assert "diverged at step 200" in one_line(result.err)
    run = result.run_dir
    assert status_of(run)["status"] == "failed"
    assert not list((run / "checkpoints").glob("step_*")) if (run / "checkpoints").exists() else True


# ------------------------------------------------------------------------------------- full disk
def test_a_full_disk_at_a_checkpoint_is_one_line_and_leaves_no_partial_dir(lfd, monkeypatch):
    real_save, calls = torch.save, {"n": 0}

    def save(obj, f, *args, **kwargs):
        if Path(f).name == "state.pt":
            calls["n"] += 1
            if calls["n"] == 2:  # the second checkpoint (step_300)
                raise OSError(errno.ENOSPC, "No space left on device")
        return real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", save)
    result = lfd("train", "algo=sac", "env=pendulum", "preset=smoke")
    assert result.code == 2
    line = one_line(result.err)
    assert "step_300" in line and "No space left on device" in line
    run = result.run_dir
    ckpts = run / "checkpoints"
    assert not list(ckpts.glob(".step_*")), list(ckpts.iterdir())
    assert (ckpts / "latest").read_text().strip() == "step_200"
    status = status_of(run)
    assert status["status"] == "failed" and "No space left" in status["error"] and status["step"] == 300


# --------------------------------------------------------------------------- code named on disk
def _evil_module(tmp_path: Path, monkeypatch, name: str) -> Path:
    """A module on sys.path that leaves a marker when imported (gym.make('<name>:Env') imports it)."""
    marker = tmp_path / f"{name}.imported"
    (tmp_path / "mods").mkdir(exist_ok=True)
    (tmp_path / "mods" / f"{name}.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    monkeypatch.syspath_prepend(str(tmp_path / "mods"))
    return marker


def _set_env_id(run: Path, env_id: str) -> None:
    """Edit what is on disk: every checkpoint's meta.json and the run's config.yaml."""
    for meta_path in run.glob("checkpoints/step_*/meta.json"):
        meta = json.loads(meta_path.read_text())
        meta["env_id"] = meta["config"]["env"]["id"] = env_id
        meta_path.write_text(json.dumps(meta))
    config = run / "config.yaml"
    config.write_text(config.read_text().replace("id: Pendulum-v1", f"id: {env_id}"))


def test_an_env_id_from_disk_never_imports_a_module(lfd, tmp_path, monkeypatch):
    marker = _evil_module(tmp_path, monkeypatch, "evilmod_disk")
    run = lfd("train", "algo=sac", "env=pendulum", "preset=smoke").run_dir
    _set_env_id(run, "evilmod_disk:Pendulum-v1")
    for args in (("eval", str(run), "episodes=1"), ("eval", str(run / "checkpoints" / "step_300"), "episodes=1"),
                 ("train", f"resume={run}", "trainer.total_steps=400")):
        result = lfd(*args)
        assert result.code == 2, args
        assert "evilmod_disk:Pendulum-v1" in one_line(result.err), args
        assert not marker.exists(), args
    from lfd.policy import load_policy
    from lfd.errors import LfdError

    with pytest.raises(LfdError, match="would import"):
        load_policy(run)
    assert not marker.exists()


def test_an_env_module_named_on_the_command_line_is_imported(lfd, tmp_path, monkeypatch):
    marker = _evil_module(tmp_path, monkeypatch, "usermod_cli")
    result = lfd("train", "algo=sac", "env=gym", "env.id=usermod_cli:Pendulum-v1", "preset=smoke")
    assert result.code == 0, result.err
    assert marker.exists()  # the user named it: allowed


def test_an_unknown_env_module_on_the_command_line_is_one_line(lfd):
    result = lfd("train", "algo=sac", "env=gym", "env.id=nosuchmod_lfd:Foo-v0", "preset=smoke")
    assert result.code == 2
    assert "nosuchmod_lfd" in one_line(result.err)


# ------------------------------------------------------------------------------- damaged datasets
@pytest.fixture
def pendulum_demos(lfd, tmp_path, monkeypatch) -> Path:
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    assert lfd("demos", "collect", "env=pendulum", "episodes=2").code == 0
    return root / "pendulum" / "scripted-v0"


def test_validate_on_a_truncated_hdf5_is_one_line(lfd, pendulum_demos):
    data = pendulum_demos / "data" / "main_data.hdf5"
    os.truncate(data, data.stat().st_size // 2)
    result = lfd("demos", "validate", "pendulum/scripted-v0", "env=pendulum")
    assert result.code == 2
    assert "corrupt or unreadable" in one_line(result.err)


def test_info_with_a_malformed_lfd_description_still_reports(lfd, pendulum_demos):
    meta_path = pendulum_demos / "data" / "metadata.json"
    meta = json.loads(meta_path.read_text())
    meta["description"] = '{"made_by": "lfd demos collect", "success_rate": '  # cut short
    meta_path.write_text(json.dumps(meta))
    result = lfd("demos", "info", "pendulum/scripted-v0")
    assert result.code == 0, result.err
    assert "Traceback" not in result.err and "pendulum/scripted-v0" in result.out


# ---------------------------------------------------------------- checkpoints, run dirs, paths
def test_resume_with_tensors_that_do_not_fit_is_one_line(lfd):
    run = lfd("train", "algo=sac", "env=pendulum", "preset=smoke").run_dir
    path = run / "checkpoints" / "step_300" / "state.pt"
    state = torch.load(path, weights_only=True)
    key = next(iter(state["agent"]["actor"]))
    state["agent"]["actor"][key] = torch.zeros(3, 3)
    torch.save(state, path)
    result = lfd("train", f"resume={run}", "trainer.total_steps=400")
    assert result.code == 2
    line = one_line(result.err)
    assert "does not fit" in line and "step_300" in line


@pytest.fixture
def read_only(monkeypatch):
    """Make writes under a directory fail as they would on a read-only directory (chmod does not
    stop root, which the tests may run as). Returns a function that takes the directory."""
    import builtins
    import io

    real_open = builtins.open
    blocked = []

    def guarded(file, mode="r", *args, **kwargs):
        if isinstance(file, (str, os.PathLike)) and any(c in mode for c in "wax+") \
                and any(os.path.abspath(file).startswith(str(b)) for b in blocked):
            raise PermissionError(errno.EACCES, "Permission denied", str(file))
        return real_open(file, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", guarded)
    monkeypatch.setattr(io, "open", guarded)
    return blocked.append


def test_resume_on_a_read_only_run_dir_is_one_line_before_any_work(lfd, read_only, monkeypatch):
    run = lfd("train", "algo=sac", "env=pendulum", "preset=smoke").run_dir
    before = (run / "metrics.jsonl").read_text(), (run / "run.json").read_text()
    import lfd.train as train_module

    monkeypatch.setattr(train_module, "make_env", lambda *a, **k: pytest.fail("resume started work"))
    read_only(run)
    result = lfd("train", f"resume={run}", "trainer.total_steps=400")
    assert result.code == 2
    assert "not writable" in one_line(result.err)
    assert ((run / "metrics.jsonl").read_text(), (run / "run.json").read_text()) == before


def test_eval_on_a_read_only_run_dir_is_one_line_before_evaluating(lfd, read_only, monkeypatch):
    run = lfd("train", "algo=sac", "env=pendulum", "preset=smoke").run_dir
    import lfd.runs.evaluate as evaluate_module

    monkeypatch.setattr(evaluate_module, "evaluate", lambda *a, **k: pytest.fail("evaluated"))
    read_only(run)
    result = lfd("eval", str(run), "episodes=1")
    assert result.code == 2
    assert "cannot write the evaluation" in one_line(result.err)


def test_a_run_dir_under_a_regular_file_is_one_line(lfd, tmp_path):
    (tmp_path / "a_file").write_text("")
    result = lfd("train", "algo=sac", "env=pendulum", "preset=smoke", f"hydra.run.dir={tmp_path / 'a_file' / 'run'}")
    assert result.code == 2
    assert "hydra.run.dir" in one_line(result.err)


def test_partial_checkpoint_dirs_are_removed_on_resume(lfd):
    run = lfd("train", "algo=sac", "env=pendulum", "preset=smoke").run_dir
    partial = run / "checkpoints" / ".step_250.tmp"  # (a step this resume will not save again)
    partial.mkdir()
    (partial / "state.pt").write_bytes(b"partial")
    result = lfd("train", f"resume={run}", "trainer.total_steps=400")
    assert result.code == 0, result.err
    assert not partial.exists()
    shutil.rmtree(run)
