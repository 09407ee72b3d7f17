"""The benchmark scripts' shared helpers (scripts/bench/common.py) that shape what a result file says."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts" / "bench"))
from common import portable  # noqa: E402


def test_a_results_command_names_no_machines_paths():
    command = ("python scripts/bench/dr_robustness.py nominal_from=/work/wt-peers/bench/work/td3_hopper_peers "
               "runs=paper/s0:/work/main/bench/work/x/s0,paper/s1:bench/work/x/s1 replay_from=/home/u/lfd/bench/work/c")
    assert portable(command) == ("python scripts/bench/dr_robustness.py nominal_from=bench/work/td3_hopper_peers "
                                 "runs=paper/s0:bench/work/x/s0,paper/s1:bench/work/x/s1 replay_from=bench/work/c")
    assert portable("python scripts/bench/bc_table.py expert=/work/wt-s34/bench/expert_policies/hopper/checkpoints/"
                    "step_5") == "python scripts/bench/bc_table.py expert=bench/expert_policies/hopper/checkpoints/step_5"
    assert portable("python scripts/bench/a.py demos=/data/demos seeds=0,1") == \
        "python scripts/bench/a.py demos=/data/demos seeds=0,1"  # a path outside any checkout's bench/ stays


def _fake_lfd(calls: list, fail: set):
    """A stand-in for common.run_lfd: records each call, makes the run directory a real `lfd train` would
    (a resume continues its own), and stops the jobs named in ``fail`` at step 5 with a checkpoint."""
    import json

    def run(overrides, runs_root, env=None):
        calls.append((runs_root.name, overrides))
        resumed = [o.split("=", 1)[1] for o in overrides if o.startswith("resume=")]
        run_dir = Path(resumed[0]) if resumed else runs_root / "sac" / "pendulum" / f"stamp{len(calls)}"
        (run_dir / "checkpoints" / "latest").mkdir(parents=True, exist_ok=True)
        stopped = runs_root.name in fail
        steps = int(next(o.split("=")[1] for o in overrides if o.startswith("trainer.total_steps=")))
        (run_dir / "run.json").write_text(json.dumps({"status": "interrupted" if stopped else "done",
                                                      "step": 5 if stopped else steps}))
        if stopped:
            raise RuntimeError("killed")
        return run_dir
    return run


def test_runs_with_a_work_dir_span_sessions(monkeypatch, tmp_path):
    """compare_at_equal_steps(work=...): a call that leaves a job unfinished writes no result and says so;
    the same call again keeps the finished runs and continues the stopped one with resume=."""
    import pytest

    import common

    calls: list = []
    monkeypatch.setattr(common, "run_lfd", _fake_lfd(calls, fail={"sac_pendulum_s1"}))
    args = {"work": str(tmp_path / "runs"), "parallel": "1"}
    variants = {"sac": lambda env, steps: ["algo=sac"]}
    shared = lambda env, steps, seed: [f"env={env}", f"trainer.total_steps={steps}", f"seed={seed}"]  # noqa: E731
    with pytest.raises(SystemExit, match="sac/pendulum/s1 did not finish"):
        common.compare_at_equal_steps("t", args, variants, {"pendulum": 10}, {"pendulum": None}, [0, 1], shared)
    assert [c[0] for c in calls] == ["sac_pendulum_s0", "sac_pendulum_s1"]

    calls.clear()
    monkeypatch.setattr(common, "run_lfd", _fake_lfd(calls, fail=set()))
    monkeypatch.setattr(common, "write_result", lambda name, result: result)
    monkeypatch.setattr(common, "seed_report", lambda dirs, last=1: {"runs": len(dirs)})
    monkeypatch.setattr(common, "eval_curve", lambda d, key="eval/return": [(10, 1.0, -150.0)])
    monkeypatch.setattr(common, "metrics", lambda d: [{"wall_time": 1.0}])
    result = common.compare_at_equal_steps("t", args, variants, {"pendulum": 10}, {"pendulum": None}, [0, 1], shared)
    assert len(calls) == 1 and calls[0][0] == "sac_pendulum_s1"  # s0 had finished: kept as it was
    assert calls[0][1][0].startswith("resume=") and calls[0][1][1] == "trainer.total_steps=10"
    assert result["envs"]["pendulum"]["sac"]["report"] == {"runs": 2}


def test_benchmark_scripts_take_key_value_arguments_and_help(capsys):
    """Every script reads its arguments through common.script_args: key=value pairs (a value may hold '='),
    --help prints the script's docstring, a bare word is one line and exit status 2, not a traceback."""
    import subprocess

    import pytest

    from common import script_args

    assert script_args(["seeds=0,1", "extra=a=b"]) == {"seeds": "0,1", "extra": "a=b"}
    with pytest.raises(SystemExit) as bad:
        script_args(["seeds=0", "oops"])
    assert bad.value.code == 2 and "not oops" in capsys.readouterr().err
    script = Path(__file__).resolve().parents[1] / "scripts" / "bench" / "mbpo.py"
    shown = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True)
    assert shown.returncode == 0 and shown.stdout.startswith("MBPO (algo=mbpo") and not shown.stderr


def _mbpo_result(path: Path, name: str, finals: list[float], commit: str) -> Path:
    """A result file as mbpo.py writes it, reduced to what results_md reads."""
    import json

    iqm = sorted(finals)[len(finals) // 2]
    report = {"iqm": iqm, "iqm_ci_low": min(finals), "iqm_ci_high": max(finals)}
    mbpo = {"report": report, "final_returns": finals, "first_step_at_target": [None] * len(finals)}
    out = path / f"{name}-20261222-000000.json"
    out.write_text(json.dumps({"commit": commit, "envs": {"inverted_pendulum": {
        "steps": 3000, "target": 1000.0, "mbpo": mbpo}}}))
    return out


def test_the_mbpo_leave_one_out_table_scores_each_variant_against_the_papers_settings(tmp_path):
    import results_md

    paper = _mbpo_result(tmp_path, "mbpo-paper_ip", [1000.0, 1000.0, 1000.0], "aaa")
    entropy = _mbpo_result(tmp_path, "mbpo-ip_paper_entropy_default", [250.0, 1000.0, 500.0], "bbb")
    table = results_md.section_mbpo_leave_one_out({"mbpo-paper_ip": [paper],
                                                   "mbpo-ip_paper_entropy_default": [entropy]})
    rows = [line for line in table if line.startswith("| ") and "reverted" not in line]
    assert len(rows) == 2 and rows[0].startswith("| none: the paper's four settings")
    assert "| 1 of 3 |" in rows[1] and "| 0.50 | bbb |" in rows[1]  # IQM 500 against the paper's 1000
    assert "[250, 1000]" in rows[1]  # large returns in full, not 1e+03
    assert results_md.section_mbpo_leave_one_out({"mbpo-paper_ip": [paper]}) == []  # nothing to compare


def stopped_run(runs_root: Path, evals: dict) -> Path:
    """A run stopped part-way under a benchmark job's runs root: run.json and its evaluations (step -> return)."""
    import json

    run_dir = runs_root / "algo" / "hopper" / "stamp"
    run_dir.mkdir(parents=True)
    (run_dir / "run.json").write_text(json.dumps({"status": "interrupted"}))
    (run_dir / "metrics.jsonl").write_text("".join(
        json.dumps({"step": s, "wall_time": 1.0, "eval/return": v}) + "\n" for s, v in evals.items()))
    return run_dir


def test_partial_compares_the_runs_so_far_at_the_last_step_all_reached_and_starts_nothing(monkeypatch, tmp_path):
    """compare_at_equal_steps(partial=true): reads each job's newest run under work=, scores every label at the
    last evaluated step every run of the env reached, and writes <name>-partial without running lfd train."""
    import common

    run = lambda key, evals: stopped_run(tmp_path / "runs" / key, evals)  # noqa: E731
    run("mbpo_hopper_s0", {2500: 200.0, 5000: 400.0, 7500: 900.0})
    run("sac_hopper_s0", {2500: 150.0, 5000: 250.0, 7500: 300.0, 10000: 350.0})
    run("sac_hopper_s1", {2500: 100.0, 5000: 200.0})  # mbpo_hopper_s1 has not started
    monkeypatch.setattr(common, "run_lfd", lambda *a, **k: (_ for _ in ()).throw(AssertionError("started a run")))
    written = {}
    monkeypatch.setattr(common, "write_result", lambda name, result: written.update({name: result}))
    args = {"work": str(tmp_path / "runs"), "partial": "true"}
    variants = {"mbpo": lambda env, steps: ["algo=mbpo"], "sac": lambda env, steps: ["algo=sac"]}
    shared = lambda env, steps, seed: [f"env={env}", f"trainer.total_steps={steps}", f"seed={seed}"]  # noqa: E731
    common.compare_at_equal_steps("mbpo", args, variants, {"hopper": 20000}, {"hopper": 3000.0}, [0, 1], shared)

    hopper = written["mbpo-partial"]["envs"]["hopper"]
    assert written["mbpo-partial"]["partial"] is True and (hopper["steps"], hopper["budget"]) == (5000, 20000)
    assert hopper["mbpo"]["final_returns"] == [400.0] and hopper["mbpo"]["last_step"] == [7500]
    assert hopper["sac"]["final_returns"] == [250.0, 200.0] and hopper["sac"]["report"]["runs"] == 2
    assert hopper["sac"]["report"]["iqm"] == 225.0 and hopper["sac"]["report"]["at_step"] == 5000
    assert hopper["mbpo"]["curves"] == [[(2500, 200.0), (5000, 400.0), (7500, 900.0)]]


def test_an_imitation_tables_partial_rows_are_scored_at_the_step_all_its_runs_reached(monkeypatch, tmp_path):
    """gail_table.py / bc_table.py with work= and partial=true: nothing is collected or trained; each row's
    seeds are scored by the mean of their last 3 evaluations up to the env's common step, then scaled."""
    import gail_table

    run = lambda key, evals: stopped_run(tmp_path / "work" / key, evals)  # noqa: E731
    run("hopper_4_s0", {10: 100.0, 20: 200.0, 30: 300.0, 40: 400.0, 50: 9999.0})
    run("hopper_4_s1", {10: 100.0, 20: 100.0, 30: 100.0, 40: 100.0})  # the env's runs all reached step 40
    run("hopper_25_s0", {10: 500.0, 20: 700.0, 30: 900.0, 40: 1100.0, 50: 1300.0})  # hopper_25_s1 not started
    for forbidden in ("collect_demos", "run_jobs", "continue_jobs"):
        monkeypatch.setattr(gail_table, forbidden, lambda *a, **k: (_ for _ in ()).throw(AssertionError(forbidden)))
    written = {}
    monkeypatch.setattr(gail_table, "write_result", lambda name, result: written.update({name: result}))
    monkeypatch.setattr(gail_table, "baseline_return", lambda env, kind, episodes, seed: 0.0)  # random: 0
    experts = {"hopper": (["expert=checkpoint", "expert.path=x"], 1000.0)}
    gail_table.imitation_table("gail_sac", ["hopper"], [4, 25], {"hopper": 100}, [0, 1], 10, [], "gail_table-hopper",
                               experts, work=str(tmp_path / "work"), partial=True)

    table = written["gail_table-hopper-partial"]["table"]["hopper"]
    assert table["at_step"] == 40 and written["gail_table-hopper-partial"]["partial"] is True
    four, many = table["rows"][4], table["rows"][25]
    assert four["headline"]["runs"] == 2 and four["headline"]["iqm"] == (300.0 + 100.0) / 2  # (200+300+400)/3, 100
    assert four["scaled_iqm"] == 0.2 and four["last_step"] == {"s0": 50, "s1": 40}
    assert many["headline"]["runs"] == 1 and many["scaled_iqm"] == 0.9  # (700 + 900 + 1100) / 3 / 1000
    assert abs(many["d4rl_scaled_iqm"] - (900 - 20.272305) / (3234.3 - 20.272305)) < 1e-12  # D4RL's Hopper scale
    with pytest.raises(SystemExit, match="give its work="):
        gail_table.imitation_table("gail_sac", ["hopper"], [4], {"hopper": 100}, [0], 10, [], "t", experts,
                                   partial=True)
    with pytest.raises(SystemExit, match="no default budget for hopper: give steps=<env>:<env steps>"):
        gail_table.imitation_table("gail_sac", ["hopper"], [4], {}, [0], 10, [], "t", experts)
    import results_md

    lines = results_md.SECTIONS["gail_table-hopper-partial"](written["gail_table-hopper-partial"])
    assert lines[0].startswith("Partial: runs still going") and "scored at 40 of 100 steps" in lines[0]
    assert "| hopper | 4 | 0.2 [0.1, 0.3] | 0.0559 [0.0248, 0.087] |" in "\n".join(lines), lines


def test_an_experts_section_names_the_picked_checkpoint_and_its_scores():
    import results_md

    d = {"env": "hopper", "algo": "td3", "selection_seed": 5_000_000, "expert_checkpoint": "step_100000",
         "selection": {"step_50000": 300.0, "step_100000": 3212.5}, "eval_return": 3250.2, "eval_return_std": 12.1,
         "d4rl_normalised": 1.0}
    lines = results_md.SECTIONS["expert-hopper"](d)
    assert lines[0].startswith("td3 on hopper: picked `step_100000` on seeds from 5,000,000; evaluation return 3250")
    assert "D4RL-normalised 1" in lines[0] and "| step_50000 | 300 |" in lines


def test_an_experts_kept_copy_holds_no_replay_and_evaluates_like_the_run(lfd, tmp_path):
    """expert.py copies its pick into git's bench/expert_policies/: weights and config, no replay."""
    import numpy as np

    import expert
    from lfd.policy import load_policy

    result = lfd("train", "algo=td3", "env=pendulum", "preset=smoke", "trainer.eval_episodes=1")
    assert result.code == 0, result.err
    run = result.run_dir
    step = (run / "checkpoints" / "latest").read_text().strip()
    kept = expert.keep_policy(run, step, tmp_path / "kept" / "pendulum")
    assert sorted(p.name for p in kept.iterdir()) == ["meta.json", "state.pt"]
    assert (kept.parents[1] / "config.yaml").is_file() and (kept.parent / "latest").read_text() == step
    obs = np.random.default_rng(0).uniform(-1, 1, (5, 3)).astype(np.float32)
    original, copy = load_policy(run / "checkpoints" / step), load_policy(kept)
    assert np.array_equal(np.stack([original.act(o) for o in obs]), np.stack([copy.act(o) for o in obs]))


def test_an_imitation_table_collects_a_checkpoint_experts_demos_anew_on_every_call(monkeypatch, tmp_path):
    """Without work=, a second call with a checkpoint expert (perhaps another one) replaces the dataset the
    first left in bench/work/<name>/minari (it stopped with "already exists" before)."""
    import gail_table

    monkeypatch.setattr(gail_table, "ROOT", tmp_path)
    collected = []

    def collect(overrides, environ, reuse_existing=False):
        dataset = Path(environ["MINARI_DATASETS_PATH"]) / "hopper" / "expert-v0"
        if dataset.exists() and not reuse_existing:
            raise SystemExit("error: dataset hopper/expert-v0 already exists")
        dataset.mkdir(parents=True, exist_ok=True)
        collected.append([o for o in overrides if o.startswith("expert.path=")])

    monkeypatch.setattr(gail_table, "collect_demos", collect)
    monkeypatch.setattr(gail_table, "baseline_return", lambda env, kind, episodes, seed: 0.0)
    monkeypatch.setattr(gail_table, "run_jobs", lambda jobs, root, environ: {})
    monkeypatch.setattr(gail_table, "write_result", lambda name, result: None)
    for path in ("a", "b"):
        experts = {"hopper": (["expert=checkpoint", f"expert.path={path}"], 1000.0)}
        gail_table.imitation_table("bc", ["hopper"], [4], {"hopper": 100}, [0], 10, [], "bc_table-hopper", experts)
    assert collected == [["expert.path=a"], ["expert.path=b"]]


def test_a_noisy_checkpoint_expert_collects_with_noise_and_is_scaled_by_its_own_noisy_return(monkeypatch, tmp_path):
    """expert_noise=<std>: the demos' source carries expert.noise, and the scale's 1 is the noisy
    demonstrator's return on the evaluation seeds (not the deterministic checkpoint's `lfd eval`)."""
    import gail_table

    calls = []

    def noisy_return(env, kind, episodes, seed, path=None, noise=0.0):
        calls.append((kind, path, noise))
        return 7.0

    monkeypatch.setattr(gail_table, "baseline_return", noisy_return)
    monkeypatch.setattr(gail_table, "lfd_eval", lambda path, episodes: pytest.fail("evaluated without the noise"))
    ckpt = tmp_path / "step_10"
    args = {"expert": str(ckpt), "expert_noise": "0.2"}
    (source, expert), = gail_table.checkpoint_experts(args, ["hopper"], 10).values()
    assert source == ["expert=checkpoint", f"expert.path={ckpt}", "expert.noise=0.2"] and expert == 7.0
    assert calls == [("checkpoint", str(ckpt), 0.2)]


def test_baseline_return_adds_the_collectors_action_noise():
    """The noisy demonstrator's return is measured with the noise lfd demos collect adds: on Pendulum the
    scripted swing-up loses return under noise of the torque's full half-range, and noise 0 is the plain expert."""
    from common import baseline_return

    plain = baseline_return("pendulum", "scripted", 3, 0)
    assert baseline_return("pendulum", "scripted", 3, 0, noise=0.0) == plain
    assert baseline_return("pendulum", "scripted", 3, 0, noise=1.0) < plain - 50


def test_a_variant_of_an_imitation_table_renders_as_that_table_and_names_the_demonstrators_noise(monkeypatch, tmp_path):
    """name=bc_table-hopper-noisy (expert_noise=) gets the Hopper BC table's section and paper figure, with a
    line saying the expert column is the noisy demonstrator; a variant's -partial stays partial."""
    import results_md

    assert results_md.benchmark_kind("bc_table-hopper-noisy02") == "bc_table-hopper"
    assert results_md.benchmark_kind("gail_table-halfcheetah-noisy-partial") == "gail_table-halfcheetah-partial"
    assert results_md.benchmark_kind("bc_table-hopper-partial") == "bc_table-hopper-partial"
    assert results_md.benchmark_kind("bc_table-halfcheetah-noisy-sub20") == "bc_table-halfcheetah"  # a two-part variant
    assert results_md.benchmark_kind("gail_table-hopper-sub20-partial") == "gail_table-hopper-partial"
    monkeypatch.setattr(results_md, "ROOT", tmp_path)
    path = tmp_path / "bench" / "results" / "bc_table-hopper-noisy-20261225-081441.json"
    path.parent.mkdir(parents=True)
    row = {"scaled_iqm": 0.91, "scaled_ci": [0.82, 0.98], "headline": {"iqm": 2770.0}}
    table = {"expert_return": 3045.8, "random_return": 22.2, "rows": {"4": row},
             "source": ["expert=checkpoint", "expert.path=x", "expert.noise=0.1"]}
    path.write_text(json.dumps({"commit": "2adaca1", "command": "python scripts/bench/bc_table.py", "machine": {},
                                "table": {"hopper": table}}))
    text = results_md.render({"bc_table-hopper-noisy": [path]})
    assert "## bc_table-hopper-noisy" in text and "| hopper | 4 | 0.91 [0.82, 0.98] |" in text, text
    assert "hopper: std 0.1" in text and "noisy demonstrator's return" in text
    assert "Ho & Ermon (2016), BC at 4 / 25 trajectories: Hopper 0.01 / 0.95" in text
    assert "subsampled" not in text
    assert "Demonstrator checkpoints: hopper `x`." in text and "Also given" not in text
    lines = results_md.SECTIONS["bc_table-hopper"]({"extra": ["model=mlp", "demos.subsample=20", "algo.patience=99"],
                                                    "table": {"hopper": table}})
    notes = [line for line in lines if line and not line.startswith("|")]
    assert notes[1].startswith("Demos subsampled: one state-action pair in 20 of each trajectory"), lines
    assert notes[2] == "Also given to every `lfd train`: `algo.patience=99`.", lines  # model= is every table's
