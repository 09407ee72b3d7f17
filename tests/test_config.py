"""The config groups and the CLI's answers to bad input (one line, non-zero exit, no traceback)."""

from __future__ import annotations


import gymnasium as gym
import pytest
import yaml

from cli.main import conf_dir
from lfd.envs.make import register_robotics
from lfd.registry import ALGORITHMS

CONF = conf_dir()


def test_algo_configs_match_the_registry():
    files = {p.stem for p in (CONF / "algo").glob("*.yaml")}
    assert files == set(ALGORITHMS)
    for path in (CONF / "algo").glob("*.yaml"):
        data = yaml.safe_load(path.read_text())
        # bc, bc_rnn and dagger are global-package files: they also set their budget (trainer.*)
        assert data.get("algo", data)["name"] == path.stem


def test_every_env_config_names_a_registered_gymnasium_id():
    register_robotics()
    for path in (CONF / "env").glob("*.yaml"):
        data = yaml.safe_load(path.read_text())
        if path.stem in ("gym", "fetch"):
            continue
        assert data["name"] == path.stem
        gym.spec(data["id"])  # raises if gymnasium does not know it


def test_cfg_job_prints_every_hyperparameter(lfd):
    result = lfd("train", "algo=td3", "env=hopper", "algo.batch_size=512", "--cfg", "job")
    assert result.code == 0
    cfg = yaml.safe_load(result.out)
    assert cfg["algo"]["batch_size"] == 512
    assert cfg["algo"]["policy_delay"] == 2  # declared in the schema, visible without a YAML entry
    assert cfg["env"]["id"] == "Hopper-v5"


def test_fetch_is_an_alias_of_pick_and_place(lfd):
    result = lfd("train", "env=fetch", "--cfg", "job")
    assert yaml.safe_load(result.out)["env"]["id"] == "FetchPickAndPlace-v4"


@pytest.mark.parametrize("args, message", [
    (["algo=nope"], "Could not find 'algo/nope'"),
    (["env=nope"], "Available options in 'env'"),
    (["algo.batchsize=3"], "algo.batchsize"),
    (["algo.batch_size=abc"], "could not be converted to Integer"),
    (["typo_key=1"], "unknown config key typo_key: no schema declares it"),
    # lfd eval's options given to lfd train: the error says where they belong.
    (["robustness=packer"], "robustness is an option of lfd eval"),
    (["episodes=5"], "episodes is an option of lfd eval"),
    (["env=gym"], "env.id"),
    (["env=gym", "env.id=NoSuchEnv-v0"], "gymnasium does not know env id 'NoSuchEnv-v0'"),
    # Box2D is an extra: the error names it (where Box2D is installed this runs, and the test says so).
    pytest.param(["env=gym", "env.id=LunarLanderContinuous-v3", "algo=sac"], 'pip install -e ".[box2d]"',
                 marks=pytest.mark.skipif(__import__("importlib").util.find_spec("Box2D") is not None,
                                          reason="Box2D is installed here")),
    (["algo=sac_her", "env=hopper"], "needs a goal-conditioned env"),
    (["algo=sac", "env=cartpole"], "needs continuous actions"),
    (["env.vector_mode=threads", "algo=sac", "env=pendulum"], "env.vector_mode"),
    (["model.activation=swish", "algo=sac", "env=pendulum"], "model.activation"),
    (["algo.replay.her_strategy=past"], "her_strategy"),
    (["algo.replay.n_step=3"], "not combined with HER"),
    (["algo.replay.sampler=rank", "algo=sac", "env=pendulum"], "algo.replay.sampler"),
    # Hydra's own advice for a misspelt key is to add it with '+': that key is refused too.
    (["+algo.batchsize=512"], "unknown config key algo.batchsize"),
    (["+trainer.totalsteps=10"], "unknown config key trainer.totalsteps"),
    # lam means something only in the mix: elsewhere it is refused, naming where it belongs.
    (["reward=imitation", "reward.lam=0.3"], "it belongs to reward=mix"),
    (["reward=learned", "reward.lam=0.3"], "it belongs to reward=mix"),
    (["reward=task", "reward.lam=0.3"], "it belongs to reward=mix"),
    (["algo=ppo", "env=pendulum", "algo.tau=0.1"], "PPOConfig does not declare it"),
    # a key one level down: the error names where it lives
    (["randomisation=observation", "randomisation.noise_std=0.01"],
     "did you mean randomisation.observation.noise_std or randomisation.action.noise_std?"),
    (["algo=sac", "env=pendulum", "algo.capacity=1000"], "did you mean algo.replay.capacity?"),
    # a misspelt key: the error names the key it most likely meant, at its full path
    (["trainer.total_stpes=5"], "TrainerConfig does not declare it; did you mean trainer.total_steps?"),
    (["sed=3"], "unknown config key sed: no schema declares it; did you mean seed?"),
    # a group's key given without its group: where it lives
    (["bonus=rnd"], "unknown config key bonus: no schema declares it; did you mean reward.bonus?"),
    (["lam=0.5"], "did you mean reward.lam (under reward=mix|video)?"),
    (["algo=sac", "env=pendulum", "algo.replay.capcity=5"],
     "unknown config key algo.replay.capcity: ReplayConfig does not declare it; did you mean algo.replay.capacity?"),
    (["reward.lamm=0.5"], "did you mean reward.lam (under reward=mix"),
    # a key under a key that takes one value (randomisation.dynamics is a bool; the ranges go under params)
    (["randomisation=dynamics", "randomisation.dynamics.body_mass=[2,1]"],
     "randomisation.dynamics takes one value, not keys under it: randomisation.dynamics.body_mass=[2,1] has nowhere "
     "to go (keys here that take named entries: randomisation.params.<name>, randomisation.visual.<name>)"),
    # an unknown option in a list of options: Hydra named it without the valid ones
    (["randomisation=[dynamics,nosuch]"], "randomisation has no option 'nosuch'; options: action, adr, dynamics,"),
    # a value for a key that holds keys: name the keys inside (was 'bool is not a subclass of WandbConfig')
    (["logger.wandb=true"], "logger.wandb holds keys (mode, project, entity), not a value: set one of them, e.g. "
                            "logger.wandb.mode=..., rather than logger.wandb=true"),
    # Numbers out of range, at compose time.
    (["trainer.total_steps=0"], "trainer.total_steps must be >= 1, got 0"),
    (["trainer.total_steps=-5"], "trainer.total_steps must be >= 1, got -5"),
    (["algo.batch_size=0"], "algo.batch_size must be >= 1, got 0"),
    (["seed=-1"], "seed must be >= 0, got -1"),
    (["algo.actor_lr=-0.001"], "algo.actor_lr must be > 0"),
    (["algo.gamma=1.5"], "algo.gamma must be in [0, 1], got 1.5"),
    (["logger.live=nope"], "unknown logger.live 'nope'; valid: auto, plain, rich"),  # ran with plain lines
    (["logger.wandb.mode=nope"], "unknown logger.wandb.mode 'nope'; valid: disabled, offline, online"),
    (["trainer.objective=nope"], "unknown trainer.objective 'nope'; valid: return, success"),
    (["algo.replay.per_demo_priority=nope"], "unknown algo.replay.per_demo_priority 'nope'; valid: ddpgfd, dqfd"),
    (["model.hidden=[64,0]"], "model.hidden[1] must be >= 1, got 0"),  # a width of 0 was a ZeroDivisionError
    (["algo=gail", "reward.discriminator.hidden=[-3]"], "reward.discriminator.hidden[0] must be >= 1, got -3"),
    # demos.subsample keeps independent pairs: learners of consecutive demo steps are refused
    (["demos.subsample=0"], "demos.subsample must be >= 1, got 0"),
    (["algo=sac", "env=pendulum", "demos.subsample=20"], "demos.subsample=20 thins demonstrations: give demos="),
    (["algo=bc_rnn", "env=pendulum", "demos=p/x-v0", "demos.subsample=20"], "algo bc_rnn learns from consecutive"),
    (["algo=sac_her_demos", "env=fetch_reach", "demos=f/x-v0", "demos.subsample=20"],
     "algo sac_her_demos replays the demos along their episodes"),
    (["algo=gail_sac", "env=pendulum", "demos=p/x-v0", "demos.subsample=20", "algo.demo_reset_prob=0.5"],
     "demo-state resets restore each demo step's simulator state"),
])
def test_bad_train_input_is_one_line_and_exit_2(lfd, args, message):
    result = lfd("train", "preset=smoke", *args)
    assert result.code == 2
    assert message in result.err
    assert "Traceback" not in result.err + result.out
    assert result.err.strip().count("\n") == 0 and result.err.startswith("error: ")


@pytest.mark.skipif(__import__("torch").backends.mps.is_available(), reason="this machine has an MPS device")
def test_a_device_torch_knows_but_this_machine_lacks_is_one_line(lfd):
    result = lfd("train", "preset=smoke", "algo=sac", "env=pendulum", "device=mps")  # was torch's traceback
    assert result.code == 2, result.err
    assert result.err == "error: device=mps cannot be used here: this torch build or machine has no working mps " \
                         "backend; use device=cpu\n"


@pytest.mark.parametrize("args, message", [
    # --cfg prints the config: a bad key or value is the same one line as for a run
    (["algo=pets", "env=pendulum", "planner=icem", "--cfg", "job"], "unknown config key planner"),
    (["--cfg=job", "algo.batch_size=-1"], "algo.batch_size must be >= 1, got -1"),
    (["algo=sac", "--cfg", "everything"], "--cfg takes job|hydra|all, got 'everything'"),
    # a sweep is checked at every value it gives each key, before any job starts
    (["-m", "seed=0,1", "foo=1,2"], "unknown config key foo"),
    (["-m", "seed=0,1", "algo.batch_size=64,0"], "algo.batch_size must be >= 1, got 0"),
    (["--multirun", "algo=sac,td3", "env=pendulum", "algo.policy_delay=2"],
     "SACConfig does not declare it; it belongs to algo=td3"),
    (["-m", "seed=range(0,2)", "trainer.total_steps=-1"], "trainer.total_steps must be >= 1, got -1"),
    # Hydra's own groups: a missing launcher was Hydra's dozen-line report after the sweep had begun
    (["-m", "seed=0,1", "hydra/launcher=nosuch"], "hydra/launcher has no option 'nosuch'; options: basic,"),
    (["-m", "seed=0,1", "hydra/nosuch=x"], "no config group hydra/nosuch (Hydra's groups: hydra/env,"),
    (["-m", "seed=0,1", "--cfg", "job"], "-m and --cfg do not go together"),  # was argparse's usage block
])
def test_bad_input_to_cfg_and_sweeps_is_one_line_and_exit_2_before_any_job(lfd, tmp_path, args, message):
    result = lfd("train", "preset=smoke", *args)
    assert result.code == 2, result.err
    assert message in result.err
    assert "Traceback" not in result.err + result.out and "HYDRA_FULL_ERROR" not in result.err
    assert result.err.strip().count("\n") == 0 and result.err.startswith("error: ")
    runs = tmp_path / "runs"
    assert not runs.exists() or not any(runs.iterdir())  # no sweep directory, no run directory


def test_cfg_without_its_value_is_one_line(capsys):
    from cli.main import main

    assert main(["train", "--cfg"]) == 2
    assert capsys.readouterr().err.strip() == "error: --cfg takes a value: job|hydra|all"


@pytest.mark.parametrize("args, message", [
    (["-cp", "/nonexistent"], "-cp /nonexistent: no such directory"),
    (["--config-dir=/nonexistent"], "--config-dir /nonexistent: no such directory"),
    (["-cn", "nosuch"], "-cn nosuch: no nosuch.yaml in "),
    (["-cp"], "-cp takes a directory"),
    (["--info", "nosuch"], "--info takes all|config|defaults|defaults-tree|plugins|searchpath (or nothing), got 'nosuch'"),
    (["--info", "seed=1"], "got 'seed=1' (give overrides before --info)"),  # argparse takes it as --info's value
])
def test_bad_config_flags_are_one_line(capsys, args, message):
    """Hydra's -cp/-cd/-cn and --info: a screenful from Hydra (or its usage text) before."""
    from cli.main import main

    assert main(["train", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err, err


def test_train_arguments_are_read_once_into_overrides_and_flags(tmp_path, monkeypatch):
    """Each flag keeps its value (a config directory made absolute, --info's optional one only when
    given), overrides keep their order wherever they stand, and Hydra gets the overrides first."""
    from cli.train_args import parse_train_args

    (tmp_path / "mine").mkdir()
    monkeypatch.chdir(tmp_path)
    parsed = parse_train_args(["seed=1", "-cd", "mine", "algo=sac", "--info", "-c", "job", "env=pendulum"])
    assert parsed.overrides == ["seed=1", "algo=sac", "env=pendulum"]
    assert parsed.flags == ["--config-dir", str(tmp_path / "mine"), "--info", "--cfg", "job"]
    assert parsed.argv() == parsed.overrides + parsed.flags
    assert not parsed.composable  # a config directory of the user's: Hydra composes
    sweep = parse_train_args(["--multirun", "seed=0,1"])
    assert sweep.multirun and sweep.composable and sweep.flags == ["--multirun"]
    assert parse_train_args(["--info", "config"]).flags == ["--info", "config"]


@pytest.mark.parametrize("args, message", [
    (["--nosuch"], "lfd train has no flag '--nosuch' (Hydra's: --help, "),
    (["-m=1"], "-m takes no value, got '-m=1'"),
    (["--cfg=print"], "--cfg takes job|hydra|all, got 'print'"),
    (["-p"], "-p takes a value"),
])
def test_unknown_or_misused_flags_are_one_line(capsys, args, message):
    """Before, an unknown flag reached Hydra's argparse: its usage text and 'unrecognized arguments'."""
    from cli.main import main

    assert main(["train", "preset=smoke", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err, err


def test_config_dirs_are_read_from_the_working_directory(tmp_path, monkeypatch, capsys):
    """-cd adds a directory of the user's own options (an env here); a relative -cp is the user's
    directory, not one beside cli/ where Hydra would look."""
    import shutil

    from cli.main import main

    (tmp_path / "mine" / "env").mkdir(parents=True)
    (tmp_path / "mine" / "env" / "my_pendulum.yaml").write_text(
        (conf_dir() / "env" / "pendulum.yaml").read_text().replace("name: pendulum", "name: my_pendulum"))
    shutil.copytree(conf_dir(), tmp_path / "copy")
    monkeypatch.chdir(tmp_path)
    assert main(["train", "-cd", "mine", "--cfg", "job", "env=my_pendulum", "algo=sac"]) == 0
    assert "  name: my_pendulum\n" in capsys.readouterr().out
    assert main(["train", "-cp", "copy", "--cfg", "job", "seed=5"]) == 0
    assert "\nseed: 5\n" in capsys.readouterr().out
    # A bad option in the -cd directory is one line, as one in conf/ is (they were Hydra's tracebacks).
    (tmp_path / "mine" / "env" / "broken.yaml").write_text("name: broken\nid: Pendulum-v1\n  bad: [\n")
    (tmp_path / "mine" / "env" / "extra.yaml").write_text("name: extra\nid: Pendulum-v1\nnosuchkey: 3\n")
    for env, message in (("broken", "mapping values are not allowed here"),
                         ("extra", "unknown config key env.nosuchkey: EnvConfig does not declare it")):
        assert main(["train", "-cd", "mine", f"env={env}", "algo=sac"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and message in err and "\n" not in err, err


def test_cfg_job_takes_overrides_after_it(capsys):
    """Hydra's parser wants the overrides in one run before or after the flags; lfd puts them first."""
    from cli.main import main

    assert main(["train", "preset=smoke", "--cfg", "job", "trainer.total_steps=7", "seed=3"]) == 0
    printed = capsys.readouterr().out
    assert "  total_steps: 7\n" in printed and "\nseed: 3\n" in printed


def test_a_valid_sweep_and_cfg_job_still_pass_the_check():
    from cli.main import _sweep_jobs, check_overrides

    assert _sweep_jobs(["seed=0,1,2", "algo=sac,td3", "env=pendulum"]) == [
        ["seed=0", "algo=sac", "env=pendulum"], ["seed=1", "algo=sac", "env=pendulum"],
        ["seed=2", "algo=sac", "env=pendulum"], ["seed=0", "algo=td3", "env=pendulum"]]
    assert _sweep_jobs(["algo=glob(sa*)"]) is None  # Hydra expands globs itself
    assert check_overrides(["-m", "seed=0,1", "algo=sac,td3", "env=pendulum"]) is None  # checked, composed per job
    assert check_overrides(["--cfg", "job", "algo=sac", "env=pendulum"]) is None  # checked, printed by Hydra


def test_refused_input_leaves_no_run_directory(lfd, tmp_path):
    """Errors found while composing stop before Hydra makes a run directory (nothing for a report to count)."""
    for args in (["+algo.batchsize=512"], ["reward=imitation", "reward.lam=0.3"], ["trainer.total_steps=0"]):
        result = lfd("train", *args)
        assert result.code == 2
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").rglob("run.json"))


def test_bc_budget_is_trainer_total_steps_counted_in_updates(lfd, tmp_path, monkeypatch):
    """One budget key for every algorithm: algo=bc trainer.total_steps=300 stops at 300 updates,
    and trainer.eval_every schedules its evaluations (in updates)."""
    import json

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=pendulum", "episodes=2").code == 0
    result = lfd("train", "algo=bc", "env=pendulum", "demos=pendulum/scripted-v0", "trainer.total_steps=300",
                 "trainer.eval_every=100", "trainer.eval_episodes=1", "algo.check_every=50", "algo.patience=100")
    assert result.code == 0, result.err
    events = [json.loads(line) for line in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert max(e["step"] for e in events) == 300
    assert [e["step"] for e in events if "eval/return" in e] == [100, 200, 300]
    assert json.loads((result.run_dir / "run.json").read_text())["final_eval"]["step"] == 300
    assert yaml.safe_load((result.run_dir / "config.yaml").read_text())["trainer"]["total_steps"] == 300


def test_algo_error_lists_the_valid_options(lfd):
    result = lfd("train", "algo=nope")
    assert "sac_her" in result.err and "td3" in result.err


def test_unwritable_runs_root(lfd, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    result = lfd("train", "preset=smoke", runs_root=blocker / "runs")
    assert result.code == 2 and "not writable" in result.err


def test_resume_of_a_directory_that_is_not_a_run(lfd, tmp_path):
    result = lfd("train", f"resume={tmp_path}")
    assert result.code == 2 and "not an lfd run directory" in result.err


def test_unknown_command(lfd):
    result = lfd("fly")
    assert result.code == 2 and "unknown command 'fly'" in result.err


def test_eval_errors(lfd, tmp_path):
    assert "no such run directory" in lfd("eval", str(tmp_path / "missing")).err
    assert "holds no checkpoint" in lfd("eval", str(tmp_path)).err
    result = lfd("eval", str(tmp_path), "episodez=3")
    assert result.code == 2 and "episodez" in result.err
