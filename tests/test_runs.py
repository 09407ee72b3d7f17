"""Every algo through the real CLI, and what a run directory holds afterwards."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
import torch
import yaml

from conftest import read_jsonl
from lfd.registry import ALGORITHMS
from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint


OFF_POLICY = sorted(name for name, entry in ALGORITHMS.items() if entry.loop == "off_policy")
IMITATION = sorted(name for name, entry in ALGORITHMS.items() if entry.loop in ("offline", "dagger"))


@pytest.mark.parametrize("algo", IMITATION)
def test_every_imitation_algo_runs_end_to_end(lfd, algo, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=fetch_reach", "episodes=3").code == 0
    demos = [] if algo == "dagger" else ["demos=fetch_reach/scripted-v0"]
    result = lfd("train", f"algo={algo}", "env=fetch_reach", "preset=smoke", *demos)
    assert result.code == 0, result.err
    events = read_jsonl(result.run_dir / "metrics.jsonl")
    assert [e["step"] for e in events if "train/bc_loss" in e] == [100, 200, 300]
    assert [e["step"] for e in events if "eval/return" in e][-1] == 300
    status = json.loads((result.run_dir / "run.json").read_text())
    assert status["status"] == "done" and status["step"] == 300
    assert (result.run_dir / "checkpoints" / "latest").read_text().strip() == "step_300"


@pytest.mark.parametrize("algo", OFF_POLICY)
def test_every_algo_runs_end_to_end(lfd, algo, tmp_path, monkeypatch):
    discrete = ALGORITHMS[algo].actions == "discrete"
    env = "fetch_reach" if "_her" in algo or algo == "ddpgfd" else "cartpole" if discrete else "pendulum"
    demos = []
    if algo.endswith("_demos") or algo in ("dqfd", "ddpgfd", "gail_sac"):
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
        assert lfd("demos", "collect", f"env={env}", "episodes=3").code == 0
        demos = [f"demos={env}/scripted-v0"]
    result = lfd("train", f"algo={algo}", f"env={env}", "preset=smoke", *demos)
    assert result.code == 0, result.err
    run = result.run_dir
    assert run.parts[-3:-1] == (algo, env) and run.name.endswith("-s0")
    events = read_jsonl(run / "metrics.jsonl")
    train_lines = [e for e in events if "sps" in e]
    evals = [e for e in events if "eval/return" in e]
    train_lines = [e for e in train_lines if e["step"] > 0]  # (step 0: DQfD's demo pre-training)
    assert [e["step"] for e in train_lines] == [100, 200, 300]
    assert train_lines[-1]["updates"] == 200  # one update per env step after learning_starts=100
    assert ("train/td_loss" if discrete else "train/critic_loss") in train_lines[-1]
    assert all("wall_time" in e for e in events)
    assert [e["step"] for e in evals] == [200, 300]
    if env == "fetch_reach":
        assert "eval/success" in evals[-1] and "train/success" in train_lines[-1]
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "done" and status["step"] == 300 and status["algo"] == algo
    assert (run / "config.yaml").is_file() and (run / ".hydra" / "overrides.yaml").is_file()
    assert (run / "checkpoints" / "latest").read_text().strip() == "step_300"
    state, meta, replay = load_checkpoint(resolve_checkpoint(run), with_replay=True)
    assert meta["step"] == 300 and meta["algo"] == algo and meta["config"]["algo"]["name"] == algo
    assert int(replay["rows_written"]) == 300
    assert not (run / "checkpoints" / "step_200" / "replay.pt").exists()  # only the newest keeps replay


def test_vectorised_envs_count_every_step(lfd):
    result = lfd("train", "algo=sac", "env=pendulum", "preset=smoke", "env.num_envs=4")
    assert result.code == 0, result.err
    events = read_jsonl(result.run_dir / "metrics.jsonl")
    last = [e for e in events if "sps" in e][-1]
    assert last["step"] == 300 and last["updates"] == 200


def test_async_envs_give_the_same_numbers_as_sync(lfd, tmp_path):
    """The loop runs updates while async envs simulate, in the same order as with sync envs."""
    args = ["train", "algo=td3", "env=pendulum", "preset=smoke", "env.num_envs=2"]
    sync = lfd(*args, "env.vector_mode=sync", runs_root=tmp_path / "sync")
    asyn = lfd(*args, "env.vector_mode=async", runs_root=tmp_path / "async")
    assert sync.code == asyn.code == 0, asyn.err
    strip = lambda events: [{k: v for k, v in e.items() if k not in ("wall_time", "sps")} for e in events]  # noqa: E731
    assert strip(read_jsonl(sync.run_dir / "metrics.jsonl")) == strip(read_jsonl(asyn.run_dir / "metrics.jsonl"))


def test_same_seed_same_metrics_other_seed_other_metrics(lfd, tmp_path):
    def run(seed, root):
        result = lfd("train", "algo=sac_her", "preset=smoke", f"seed={seed}", runs_root=tmp_path / root)
        assert result.code == 0, result.err
        return [{k: v for k, v in e.items() if k not in ("wall_time", "sps")}
                for e in read_jsonl(result.run_dir / "metrics.jsonl")]

    first, again, other = run(3, "a"), run(3, "b"), run(4, "c")
    assert first == again
    assert first != other


def test_resume_continues_the_same_run(lfd):
    first = lfd("train", "algo=td3", "env=pendulum", "preset=smoke")
    run = first.run_dir
    resumed = lfd("train", f"resume={run}", "trainer.total_steps=500")
    assert resumed.code == 0, resumed.err
    assert first.run_dirs == [run]  # no second directory
    events = read_jsonl(run / "metrics.jsonl")
    steps = [e["step"] for e in events if "sps" in e]
    assert steps == [100, 200, 300, 400, 500]
    updates = [e["updates"] for e in events if "sps" in e]
    assert updates == [0, 100, 200, 300, 400]  # counters continue; no new random warm-up
    assert json.loads((run / "run.json").read_text())["step"] == 500
    state, _, replay = load_checkpoint(resolve_checkpoint(run), with_replay=True)
    assert int(replay["rows_written"]) == 500 and state["counters"]["step"] == 500
    # the run directory says what the run now is: its config the new length, run.json the resume
    assert yaml.safe_load((run / "config.yaml").read_text())["trainer"]["total_steps"] == 500
    record = json.loads((run / "run.json").read_text())
    assert [r["from_step"] for r in record["resumes"]] == [300]
    from lfd.report.report import build_report

    assert build_report([run], group_by=["trainer.total_steps"])["rows"][0]["group"] == "trainer.total_steps=500"


def test_resume_refuses_a_conflicting_override(lfd):
    run = lfd("train", "algo=td3", "env=pendulum", "preset=smoke").run_dir
    for override, key in [("algo.gamma=0.5", "algo.gamma"), ("algo=sac", "algo"), ("seed=7", "seed")]:
        result = lfd("train", f"resume={run}", override)
        assert result.code == 2 and f"conflicts with the run's {key}=" in result.err


def test_corrupt_and_half_written_checkpoints(lfd):
    run = lfd("train", "algo=sac", "env=pendulum", "preset=smoke").run_dir
    ckpts = run / "checkpoints"
    # A crash mid-write leaves a temporary directory and the old pointer: loading ignores it.
    (ckpts / ".step_400.tmp").mkdir()
    (ckpts / ".step_400.tmp" / "state.pt").write_bytes(b"partial")
    assert resolve_checkpoint(run).name == "step_300"
    # A dangling pointer falls back to the newest complete checkpoint.
    (ckpts / "latest").write_text("step_999\n")
    assert resolve_checkpoint(run).name == "step_300"
    # A truncated state file is one clear error, in eval and in resume.
    data = (ckpts / "step_300" / "state.pt").read_bytes()
    (ckpts / "step_300" / "state.pt").write_bytes(data[: len(data) // 2])
    result = lfd("eval", str(run), "episodes=1")
    assert result.code == 2 and "corrupt or truncated" in result.err
    result = lfd("train", f"resume={run}", "trainer.total_steps=400")
    assert result.code == 2 and "corrupt or truncated" in result.err


def test_checkpoint_round_trip_gives_identical_actions(lfd):
    from omegaconf import OmegaConf

    from lfd.build import build_agent
    from lfd.envs.make import EnvSpec, make_env
    from lfd.policy import Policy

    run = lfd("train", "algo=sac_her", "preset=smoke").run_dir
    state, meta, _ = load_checkpoint(resolve_checkpoint(run))
    cfg = OmegaConf.create(meta["config"])
    env = make_env(cfg.env)
    spec = EnvSpec.of(env)
    obs = [env.reset(seed=i)[0] for i in range(5)]
    actions = []
    for _ in range(2):
        agent, normalizer = build_agent(cfg, spec, torch.device("cpu"))
        agent.load_state_dict(state["agent"])
        normalizer.load_state_dict(state["normalizer"])
        actions.append([Policy(agent, spec, torch.device("cpu")).act(o) for o in obs])
    fresh, _ = build_agent(cfg, spec, torch.device("cpu"))
    untrained = [Policy(fresh, spec, torch.device("cpu")).act(o) for o in obs]
    for a, b, c in zip(*actions, untrained):
        assert (a == b).all() and not (a == c).all()
    assert normalizer.count > 0  # the normaliser's statistics came from the checkpoint


def test_eval_rebuilds_from_a_run_dir_or_a_lone_checkpoint(lfd, tmp_path):
    run = lfd("train", "algo=sac_her", "preset=smoke").run_dir
    result = lfd("eval", str(run), "episodes=3")
    assert result.code == 0, result.err
    report = json.loads((run / "eval_step_300_3episodes.json").read_text())
    assert report["episodes"] == 3 and len(report["returns"]) == 3 and report["step"] == 300
    assert report["success_rate"] is not None and "return mean" in result.out
    # A checkpoint handed to someone else, without its run directory, is enough.
    lone = tmp_path / "handed_over"
    shutil.copytree(run / "checkpoints" / "step_300", lone)
    result = lfd("eval", str(lone), "episodes=3")
    assert result.code == 0, result.err
    assert json.loads((lone / "eval_step_300_3episodes.json").read_text())["returns"] == report["returns"]


def test_eval_video(lfd):
    run = lfd("train", "algo=sac_her", "preset=smoke").run_dir
    result = lfd("eval", str(run), "episodes=1", "video=true")
    assert result.code == 0, result.err
    video = run / "eval_step_300_1episodes_video.mp4"  # beside its eval_step_300_1episodes_video.json
    assert video.is_file() and video.stat().st_size > 1000


def test_installed_entry_point_and_help():
    out = subprocess.run([shutil.which("lfd") or "lfd", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "lfd train" in out.stdout
    out = subprocess.run([sys.executable, "-m", "cli.main", "train", "--help"], capture_output=True, text=True)
    # lfd's help (tests/test_help.py): the groups a user picks and what each key means
    assert out.returncode == 0 and "config groups" in out.stdout and "trainer.total_steps" in out.stdout


def test_a_sweep_reports_a_failed_job_and_runs_the_others(lfd):
    result = lfd("train", "-m", "algo=sac,sac_her", "env=pendulum", "preset=smoke")
    assert result.code == 2 and "1 done, 1 failed" in result.err and "failed: 1-sac_her-pendulum-s0" in result.err
    statuses = {p.name.split("-")[1]: json.loads((p / "run.json").read_text())["status"] for p in result.run_dirs}
    assert statuses == {"sac": "done", "sac_her": "failed"}


def test_video_without_a_working_gl_is_one_line(lfd, tmp_path):
    run = lfd("train", "algo=sac_her", "preset=smoke").run_dir
    out = subprocess.run([sys.executable, "-m", "cli.main", "eval", str(run), "episodes=1", "video=true"],
                         capture_output=True, text=True, env={**__import__("os").environ, "MUJOCO_GL": "osmesa"})
    if out.returncode == 0:  # a machine with OSMesa installed renders
        assert (run / "eval_step_300_1episodes_video.mp4").is_file()
    else:
        assert out.returncode == 2 and "MUJOCO_GL=osmesa" in out.stderr and "Traceback" not in out.stderr
        assert out.stderr.strip().count("\n") == 0


def test_video_of_an_env_gymnasium_draws_with_pygame_names_pygame_when_it_is_missing():
    """Classic-control envs render with pygame, not MuJoCo's GL: the error says which to install."""
    import gymnasium as gym
    from gymnasium.error import DependencyNotInstalled

    from lfd.errors import LfdError
    from lfd.runs.evaluate import _render

    class NoPygame(gym.Wrapper):
        def render(self):
            raise DependencyNotInstalled("pygame is not installed")

    with pytest.raises(LfdError, match=r"cannot render Pendulum-v1: gymnasium draws it with pygame, which is not "
                                       r"installed: pip install \"gymnasium\[classic_control\]\""):
        _render(NoPygame(gym.make("Pendulum-v1", render_mode="rgb_array")))


def test_tensorboard_wandb_offline_and_plain_progress_lines(lfd, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    result = lfd("train", "algo=sac", "env=pendulum", "preset=smoke", "logger.tensorboard=true",
                 "logger.wandb.mode=offline", "logger.live=auto")
    assert result.code == 0, result.err
    run = result.run_dir
    assert list((run / "tb").glob("events.out.tfevents.*"))
    assert list((run / "wandb").glob("offline-run-*"))
    # stdout is not a terminal here: the live display falls back to plain periodic lines
    lines = [line for line in result.out.splitlines() if line.startswith("sac pendulum step ")]
    assert any("step 300/300" in line and "steps/s" in line for line in lines)


def test_runs_started_in_the_same_second_get_their_own_directories(tmp_path):
    from lfd.runs.run_dir import claim_run_dir

    first = claim_run_dir(tmp_path / "td3" / "hopper", "20261215-120000", 0)
    second = claim_run_dir(tmp_path / "td3" / "hopper", "20261215-120000", 0)
    assert first.name == "20261215-120000-s0" and second.name == "20261215-120000.2-s0"
    assert first.is_dir() and second.is_dir()


def test_two_simultaneous_trains_write_two_run_directories(tmp_path):
    cmd = [sys.executable, "-m", "cli.main", "train", "algo=ppo", "env=cartpole", "preset=smoke",
           f"runs_root={tmp_path}", "logger.live=plain", "logger.tensorboard=false"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    assert all(p.wait(timeout=120) == 0 for p in procs), [p.stderr.read()[-500:] for p in procs]
    done = sorted((tmp_path / "ppo" / "cartpole").glob("*/run.json"))
    assert len(done) == 2
    assert all(json.loads(p.read_text())["status"] == "done" for p in done)


def test_the_envs_of_runs_with_neighbouring_seeds_start_from_different_states():
    """A vector env seeds env i with seed + i by default, so run seed=1's env 0 would be run seed=0's env 1."""
    from types import SimpleNamespace

    import gymnasium as gym
    import numpy as np

    from lfd.loops.base import EnvLoop

    starts = {}
    for seed in (0, 1):
        loop = SimpleNamespace(envs=gym.vector.SyncVectorEnv([lambda: gym.make("Pendulum-v1")] * 3), n=3,
                               cfg=SimpleNamespace(seed=seed), counters=SimpleNamespace(step=0))
        EnvLoop._begin(loop)
        starts[seed] = loop.obs
    assert len({tuple(row) for rows in starts.values() for row in rows.round(6)}) == 6  # six distinct starts
    single = gym.make("Pendulum-v1")
    np.testing.assert_array_equal(starts[0][0], single.reset(seed=0)[0])  # env 0 keeps the run's seed


def test_toy_text_envs_observe_one_hot_and_step_with_int_actions(lfd):
    """gymnasium's Discrete observations (FrozenLake's cell) are one-hot vectors to the networks (a cell
    index read as a number was a 0-D input, torch's traceback), and one env's discrete action is an int
    (FrozenLake indexes a dict with it; a 0-D array was unhashable)."""
    result = lfd("train", "algo=dqn", "env=gym", "env.id=FrozenLake-v1", "trainer.total_steps=300",
                 "algo.learning_starts=100", "trainer.eval_episodes=2")
    assert result.code == 0, result.err
    meta = json.loads((result.run_dir / "run.json").read_text())
    assert meta["obs_dim"] == 16 and meta["observation_space"]["shape"] == [16]


def test_an_env_without_a_time_limit_is_named_once_with_the_key_that_sets_one(caplog):
    from lfd.config import EnvConfig
    from lfd.envs.make import _warn_no_time_limit, make_env

    _warn_no_time_limit.cache_clear()
    with caplog.at_level("WARNING", logger="lfd"):
        make_env(EnvConfig(name="cw", id="CliffWalking-v1"))
        make_env(EnvConfig(name="cw", id="CliffWalking-v1"))
        make_env(EnvConfig(name="cw", id="CliffWalking-v1", max_episode_steps=100))
        make_env(EnvConfig(name="fl", id="FrozenLake-v1"))  # registered with a limit of 100
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "env CliffWalking-v1 has no time limit" in warnings[0]
    assert "set env.max_episode_steps=<N>" in warnings[0]
