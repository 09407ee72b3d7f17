"""`lfd eval` under randomisation, robustness grids and Packer et al.'s protocol (lfd.robustness)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

import lfd.runs.evaluate as evaluate_module
from lfd.config import EnvConfig, RandomisationConfig
from lfd.envs.randomise.dynamics import parse_params
from lfd.envs.randomise.evaluation import build_eval_env
from lfd.envs.randomise.packer import packer_params

CARTPOLE_DYNAMICS = {"force": {"field": "force_mag", "range": [0.5, 1.5]},
                     "length": {"field": "length", "range": [0.5, 1.5]},
                     "pole_mass": {"field": "masspole", "range": [0.5, 5.0]}}


def train(lfd, *extra):
    result = lfd("train", "algo=ppo", "env=cartpole", "preset=smoke", *extra)
    assert result.code == 0, result.err
    return result.run_dir


@pytest.fixture
def run_dir(lfd):
    """A finished CartPole PPO smoke run (~3 s), step 320."""
    return train(lfd)


@pytest.fixture
def episode_constants(monkeypatch):
    """CartPole's constants as each evaluation episode ended (the simulator it really ran)."""
    seen = []
    real = evaluate_module.run_episode

    def spy(env, act, seed, **kwargs):
        episode = real(env, act, seed, **kwargs)
        u = env.unwrapped
        seen.append({"force_mag": u.force_mag, "length": u.length, "masspole": u.masspole, "seed": seed})
        return episode

    monkeypatch.setattr(evaluate_module, "run_episode", spy)
    return seen


def read(path):
    return json.loads(path.read_text())


# ------------------------------------------------------------------------------------ grids
def test_a_grid_writes_its_cells_table_and_heatmap(lfd, run_dir):
    result = lfd("eval", str(run_dir), "robustness=force_mag:0.2:2:3,length:0.5:1.5:2", "episodes=2")
    assert result.code == 0, result.err
    record = read(run_dir / "robustness.json")
    assert record["kind"] == "grid" and record["step"] == 320 and record["episodes"] == 2
    assert record["run"] == str(run_dir) and "robustness=force_mag:0.2:2:3,length:0.5:1.5:2" in record["command"]
    assert [a["param"] for a in record["axes"]] == ["force_mag", "length"]
    assert record["axes"][0]["values"] == pytest.approx([0.2, 1.1, 2.0])
    assert record["axes"][1]["values"] == pytest.approx([0.5, 1.5])
    assert np.shape(record["return_mean"]) == (3, 2) and record["success_rate"] is None  # CartPole has no is_success
    assert len(record["cells"]) == 6
    for cell in record["cells"]:
        i, j = cell["index"]
        expected = {"force_mag": [0.2, 1.1, 2.0][i], "length": [0.5, 1.5][j]}
        assert cell["values"] == pytest.approx(expected)
        assert cell["measured"] == pytest.approx(expected)  # read back from the simulator after the cell
        assert len(cell["returns"]) == 2 and cell["return_mean"] == pytest.approx(np.mean(cell["returns"]), abs=1e-3)
        assert record["return_mean"][i][j] == cell["return_mean"]
    assert (run_dir / "robustness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (run_dir / "robustness.md").read_text().splitlines()
    assert "| force_mag \\ length | 0.5 | 1.5 |" in table and len([r for r in table if r.startswith("| ")]) == 4
    assert "force_mag \\ length" in result.out and f"wrote {run_dir / 'robustness.png'}" in result.out


def test_each_cell_runs_the_simulator_with_its_values(lfd, run_dir, episode_constants):
    result = lfd("eval", str(run_dir), "robustness=force_mag:0.1:3:2", "episodes=3")
    assert result.code == 0, result.err
    forces = [e["force_mag"] for e in episode_constants]
    assert forces == pytest.approx([1.0] * 3 + [30.0] * 3)  # nominal 10 N scaled by each cell's factor
    assert {e["length"] for e in episode_constants} == {0.5}  # the rest stays nominal
    seeds = [e["seed"] for e in episode_constants]
    assert seeds[:3] == seeds[3:]  # every cell plays the same episodes
    record = read(run_dir / "robustness.json")
    weak, strong = record["cells"]
    assert weak["returns"] != strong["returns"]  # a 1 N push and a 30 N push are different tasks
    # 1-D: a line plot, and a second study gets its own files
    again = lfd("eval", str(run_dir), "robustness=force_mag:0.1:3:2", "episodes=1")
    assert again.code == 0, again.err
    assert (run_dir / "robustness-2.json").is_file() and (run_dir / "robustness-2.png").is_file()
    assert read(run_dir / "robustness.json")["episodes"] == 3  # the first one is kept


# ------------------------------------------------------------------------------ randomisation
def test_eval_under_dynamics_randomisation_reproduces(lfd, run_dir, episode_constants):
    first = lfd("eval", str(run_dir), "randomisation=dynamics", "episodes=4")
    second = lfd("eval", str(run_dir), "randomisation=dynamics", "episodes=4")
    assert first.code == 0 and second.code == 0, first.err + second.err
    a = read(run_dir / "eval_step_320_4episodes_dynamics.json")
    b = read(run_dir / "eval_step_320_4episodes_dynamics-2.json")
    assert a["returns"] == b["returns"]
    assert episode_constants[:4] == episode_constants[4:]  # the same parameters, episode by episode
    forces = [e["force_mag"] for e in episode_constants[:4]]
    assert len(set(forces)) == 4 and all(5.0 <= f <= 15.0 for f in forces)  # env.dynamics: force [0.5, 1.5]
    assert a["randomisation"]["options"] == ["dynamics"]
    assert [p["label"] for p in a["randomisation"]["params"]] == ["force", "length", "pole_mass"]
    nominal = lfd("eval", str(run_dir), "episodes=2")
    assert nominal.code == 0, nominal.err
    assert read(run_dir / "eval_step_320_2episodes.json")["randomisation"]["nominal"] is True
    assert [e["force_mag"] for e in episode_constants[8:]] == [10.0, 10.0]


def test_dotted_overrides_change_the_randomisation(lfd, run_dir, episode_constants):
    result = lfd("eval", str(run_dir), "randomisation=dynamics", "randomisation.params.masspole=[2,3]",
                 "randomisation.observation.noise_std=0.05", "episodes=3")
    assert result.code == 0, result.err
    record = read(run_dir / "eval_step_320_3episodes_dynamics.json")["randomisation"]
    assert [(p["label"], p["low"], p["high"]) for p in record["params"]] == [("masspole", 2.0, 3.0)]
    assert record["config"]["observation"]["noise_std"] == 0.05
    assert all(0.2 <= e["masspole"] <= 0.3 for e in episode_constants)
    assert {e["force_mag"] for e in episode_constants} == {10.0}


def test_a_run_that_observed_its_parameters_evaluates(lfd):
    run = train(lfd, "randomisation=dynamics", "randomisation.observe=true")  # observations of 4 + 3
    for args in ([], ["randomisation=dynamics"], ["randomisation=observation"], ["robustness=force:0.5:1.5:2"]):
        result = lfd("eval", str(run), "episodes=2", *args)
        assert result.code == 0, (args, result.err)
    cells = read(run / "robustness.json")["cells"]
    assert [c["measured"] for c in cells] == [{"force": 0.5}, {"force": 1.5}]
    packer = lfd("eval", str(run), "robustness=packer", "episodes=2")
    assert packer.code == 0, packer.err
    assert read(run / "robustness_packer.json")["trained_on"] == "R"  # env.dynamics are Packer's R ranges


def test_the_policy_sees_the_true_values_of_what_it_observed_and_nothing_of_the_rest():
    run_cfg = SimpleNamespace(env=EnvConfig(name="cartpole", id="CartPole-v1", dynamics=CARTPOLE_DYNAMICS),
                              randomisation=RandomisationConfig(name="dynamics", dynamics=True, observe=True))
    grid = parse_params({"force_mag": [0.1, 3.0], "gravity": [0.5, 2.0]})  # force is observed, gravity is not
    ev = build_eval_env(run_cfg, grid)
    ev.fix({"force_mag": 2.0, "gravity": 0.5})
    obs, _ = ev.env.reset(seed=0)
    assert obs.shape == (7,) and obs[4:] == pytest.approx([2.0, 1.0, 1.0])  # force, length, pole_mass factors
    assert ev.env.unwrapped.force_mag == pytest.approx(20.0) and ev.env.unwrapped.gravity == pytest.approx(4.9)
    assert ev.read_back() == pytest.approx({"force_mag": 2.0, "gravity": 0.5})
    ev.close()


def test_packer_extreme_draws_never_fall_in_the_random_range():
    run_cfg = SimpleNamespace(env=EnvConfig(name="cartpole", id="CartPole-v1", dynamics=CARTPOLE_DYNAMICS),
                              randomisation=RandomisationConfig())
    extreme, random = packer_params("CartPole-v1", "E"), packer_params("CartPole-v1", "R")
    assert [(p.label, p.low, p.high, p.exclude) for p in extreme][2] == ("masspole", 0.1, 10.0, (0.5, 5.0))
    ev = build_eval_env(run_cfg, extreme)
    draws = []
    for seed in range(40):
        ev.env.reset(seed=seed)
        draws.append(ev.read_back())
    ev.close()
    for p, r in zip(extreme, random):
        values = np.array([d[p.label] for d in draws])
        assert np.all((values >= p.low) & (values <= p.high)) and not np.any((values > r.low) & (values < r.high))
        assert values.min() < r.low and values.max() > r.high  # both sides of R are drawn


def test_packer_rows_follow_the_paper(lfd, run_dir):
    result = lfd("eval", str(run_dir), "robustness=packer", "episodes=2")
    assert result.code == 0, result.err
    record = read(run_dir / "robustness_packer.json")
    assert [r["condition"] for r in record["rows"]] == ["Default", "Random", "Extreme"]
    assert record["trained_on"] == "D" and record["preset"] == "CartPole"
    assert record["rows"][0]["params"] == [] and record["rows"][2]["params"][0]["exclude"] == [0.5, 1.5]
    assert "| trained on | Default (D) | Random (R) | Extreme (E) |" in (run_dir / "robustness_packer.md").read_text()


# --------------------------------------------------------------------------------- ADR, MuJoCo
def test_a_mujoco_grid_and_adr_ranges(lfd):
    from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

    trained = lfd("train", "algo=td3", "env=inverted_pendulum", "preset=smoke", "randomisation=adr")
    assert trained.code == 0, trained.err
    run = trained.run_dir
    grid = lfd("eval", str(run), "robustness=friction:0.5:1.5:2,mass:0.5:2:2", "episodes=1")
    assert grid.code == 0, grid.err
    record = read(run / "robustness.json")
    assert record["axes"][0]["fields"] == ["geom_friction"]  # the alias; 'mass' is the env's own label
    expected = [{"friction": f, "mass": m} for f in (0.5, 1.5) for m in (0.5, 2.0)]
    assert [c["measured"] for c in record["cells"]] == expected
    adr = lfd("eval", str(run), "randomisation=adr", "episodes=2")
    assert adr.code == 0, adr.err
    bounds = load_checkpoint(resolve_checkpoint(run))[0]["adr"]["bounds"]
    params = read(run / "eval_step_300_2episodes_adr.json")["randomisation"]["params"]
    assert [[p["low"], p["high"]] for p in params] == bounds


# --------------------------------------------------------------------------------- bad input
def test_bad_input_fails_with_one_line(lfd, run_dir, monkeypatch):
    from lfd.envs.randomise import packer

    cases = {
        "robustness=body_mass:0.5:2:3": "has no parameter 'body_mass'; its labels: force, length, pole_mass",
        "robustness=force_mag:1:2": "must be <param>:<low>:<high>:<points>",
        "robustness=force_mag:a:2:3": "must be numbers",
        "robustness=force_mag:1:2:2,length:1:2:2,masspole:1:2:2": "one or two parameters, got 3",
        "robustness=force_mag:1:2:1": "points must be >= 2",
        "robustness=force_mag:2:1:3": "low 2 > high 1",
        "robustness=force_mag:1:2:3 randomisation=dynamics": "without randomisation=",
        "randomisation=bogus": "unknown randomisation 'bogus'",
        "randomisation=adr": "not trained with randomisation=adr",
        "randomisation=dynamics randomisation.observe=true": "trained with randomisation.observe=false",
    }
    for args, message in cases.items():
        result = lfd("eval", str(run_dir), "episodes=1", *args.split())
        assert result.code == 2, args
        assert result.err.count("\n") == 1 and result.err.startswith("error: ") and message in result.err, result.err
        assert "Traceback" not in result.err
    monkeypatch.delitem(packer.PACKER_RANGES, "CartPole")  # as for an env without a preset
    result = lfd("eval", str(run_dir), "robustness=packer")
    assert result.code == 2 and result.err.count("\n") == 1 and "has presets for HalfCheetah, Hopper" in result.err
    assert not list(run_dir.glob("robustness*")) and not list(run_dir.glob("eval_*"))  # no record of a failure


def test_eval_contact_sets_the_contact_rule_of_friction_parameters(lfd, monkeypatch):
    """`lfd eval ... contact=own`: the grid's friction parameter governs its geoms' contacts (their
    priority is raised while a cell's sample is in the model), whatever the run was trained with;
    without it, the run's own rule (max: priorities untouched)."""
    from lfd import robustness

    trained = lfd("train", "algo=td3", "env=inverted_pendulum", "preset=smoke",
                  "env.dynamics.cart_friction={field: geom_friction, names: [cart], range: [0.5, 1.5]}")
    assert trained.code == 0, trained.err
    run = trained.run_dir
    priorities, evaluate = [], robustness.Study.evaluate

    def spy(self, policy, env):
        out = evaluate(self, policy, env)
        priorities.append(env.unwrapped.model.geom_priority.tolist())  # rail, cart, cpole after the cell
        return out

    monkeypatch.setattr(robustness.Study, "evaluate", spy)
    own = lfd("eval", str(run), "robustness=cart_friction:0.5:1.5:2", "contact=own", "episodes=1")
    assert own.code == 0, own.err
    record = read(run / "robustness.json")
    assert record["contact"] == "own" and record["axes"][0]["contact"] == "own"
    assert priorities == [[0, 1, 0], [0, 1, 0]]  # the cart's geom only, in both cells
    priorities.clear()
    default = lfd("eval", str(run), "robustness=cart_friction:0.5:1.5:2", "episodes=1")
    assert default.code == 0, default.err
    assert read(run / "robustness-2.json")["axes"][0]["contact"] == "max"
    assert priorities == [[0, 0, 0], [0, 0, 0]]
    for args, message in ((["contact=own"], "give it with robustness="),
                          (["robustness=mass:0.5:1:2", "contact=own"], "this study's are mass (body_mass)"),
                          (["robustness=cart_friction:0.5:1:2", "contact=min"], "contact must be max")):
        bad = lfd("eval", str(run), "episodes=1", *args)
        assert bad.code == 2 and bad.err.count("\n") == 1 and message in bad.err, bad.err
