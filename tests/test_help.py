"""`lfd train --help`: the groups a user picks and the meaning of every key, read from lfd/config.py."""

from __future__ import annotations

import re


def squeeze(text: str) -> str:
    """The help wraps long meanings to the terminal's width: compare with the wrapping undone."""
    return re.sub(r"\s+", " ", text)


def test_train_help_lists_user_groups_and_key_meanings(lfd, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    result = lfd("train", "--help")
    assert result.code == 0, result.err
    out = result.out
    assert "schema/" not in out and "preset_algo" not in out  # internal groups are not choices
    for group in ("algo", "env", "model", "reward", "randomisation", "logger", "expert", "preset"):
        assert re.search(rf"^  {group} +\S", out, re.M), group
    assert " sac_her* " in squeeze(out) and " fetch_reach* " in squeeze(out)  # the defaults are marked
    # the default algo's keys, with the value in effect and the comment from lfd/config.py
    assert re.search(r"^  algo\.replay\.her_k +4 +relabelled goals per real goal", out, re.M)
    assert re.search(r"^  algo\.batch_size +256", out, re.M)
    assert re.search(r"^  trainer\.total_steps +\d+ +env steps of the whole run", out, re.M)
    assert "env steps between evaluations (0: only at the end)" in squeeze(out)
    for key in ("env.num_envs", "logger.live", "demos.dataset", "seed", "device"):
        assert re.search(rf"^  {re.escape(key)} ", out, re.M), key
    assert "algo.clip" not in out  # PPO's key: not in SAC's config


def test_train_help_follows_the_chosen_algo(lfd, monkeypatch):
    monkeypatch.setenv("COLUMNS", "120")  # the meanings wrap to the terminal: fix its width
    ppo = lfd("train", "--help", "algo=ppo", "env=cartpole")
    assert ppo.code == 0, ppo.err
    assert re.search(r"^  algo\.batch_size +64 +minibatch size of the gradient steps", ppo.out, re.M)
    assert re.search(r"^  algo\.clip +0\.2 +epsilon of the clipped ratio", ppo.out, re.M)
    assert "algo.replay" not in ppo.out
    td3 = lfd("train", "--help", "algo=td3")
    assert re.search(r"^  algo\.policy_delay +2 +critic updates per actor/target update", td3.out, re.M)
    mix = lfd("train", "--help", "algo=ppo", "reward=mix")
    assert re.search(r"^  reward\.lam +0\.5 +weight of the imitation term", mix.out, re.M)
    assert "reward.discriminator.grad_penalty" in mix.out


def test_train_help_errors_and_hydra_help(lfd, capsys):
    bad = lfd("train", "--help", "algo=nope")
    assert bad.code == 2 and "algo/nope" in bad.err and bad.err.strip().count("\n") == 0
    misspelt = lfd("train", "--help", "trainer.total_stpes=1")  # the hints lfd train gives (was Hydra's '+' advice)
    assert misspelt.code == 2 and misspelt.err == ("error: unknown config key trainer.total_stpes: TrainerConfig does "
                                                   "not declare it; did you mean trainer.total_steps?\n")
    from cli.main import main

    assert main(["train", "--hydra-help"]) == 0  # (without the fixture's overrides) still Hydra's
    out = capsys.readouterr().out
    assert "Hydra" in out and "--multirun" in out and "algo.batch_size" not in out


def test_each_command_answers_help_about_itself(lfd):
    for command, own, other in ((["eval"], "robustness=", "dynamics eval"), (["report"], "group_by=", "robustness="),
                                (["dynamics", "eval"], "horizon=1,5,20", "group_by="),
                                (["demos", "info"], "demos info <dataset_id>", "demos validate"),
                                (["sweep"], "sweep status <dir>", "robustness=")):
        result = lfd(*command, "--help")
        assert result.code == 0 and result.err == "", (command, result.err)
        assert own in result.out and other not in result.out, command
        assert result.out.startswith(f"lfd {' '.join(command)} (lfd --help lists every command)")
    assert "lfd eval runs/sac_her/fetch_reach/<stamp> episodes=50" in lfd("eval", "--help").out  # its examples


def test_demos_collect_help_lists_every_key_with_its_value_and_meaning(lfd, monkeypatch):
    monkeypatch.setenv("COLUMNS", "120")
    result = lfd("demos", "collect", "--help", "env=pendulum", "expert=random", "episodes=7")
    assert result.code == 0, result.err  # before: a Hydra lexer error on "--help"
    out = result.out
    assert re.search(r"^  episodes +7 +episodes to keep", out, re.M)  # the overrides' values
    assert re.search(r"^  expert\.name +random +scripted \| checkpoint \| random", out, re.M)
    assert re.search(r"^  env\.id +Pendulum-v1 ", out, re.M)
    assert re.search(r"^  randomisation\.observation\.latency +0 +the policy sees", out, re.M)
    assert re.search(r"^  frames\.width +64 +frame width in pixels", out, re.M)
    # a value too long for its column stands on its own line, its meaning below in the meanings' column
    line = next(i for i, text in enumerate(out.splitlines()) if text.startswith("  env.dynamics "))
    below = out.splitlines()[line + 1]
    assert below.strip().startswith("What randomisation=dynamics") and len(below) - len(below.lstrip()) > 30
