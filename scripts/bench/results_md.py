"""Write bench/RESULTS.md from the result files in bench/results/ (the only way that file is made).

    python scripts/bench/results_md.py [prune=true]

One section per benchmark, from its latest result file (`<name>-<YYYYMMDD-HHMMSS>.json`): the
numbers it measured, the reference figure from the paper or peer beside them where one exists, the
command that reproduces it, and where it came from (commit, date, machine load). `prune=true` first
deletes every result file but the latest of each benchmark (git keeps the history), as issue 12's
protocol asks. Files written before the protocol (no `commit` key, one seed) are listed as such.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, ROOT, portable, script_args  # noqa: E402
STAMP = re.compile(r"^(?P<name>.+)-(?P<stamp>\d{8}-\d{6})(?P<rest>.*)$")

# The figure each benchmark is compared against: the paper's or the peer's, as their authors report it.
REFERENCES = {
    "fetch_reach_learning": "SB3 (RL Zoo settings) reaches success 1.0 from about 4,000 env steps",
    "fetch_reach_throughput": "targets: lfd >= 2x SB3 with 64x64 nets, >= 1x with 256x256x256 (same recipe, 1 thread)",
    "rl_demos_fetch": "Nair et al. (2018) solve PickAndPlace from 100 demos; their curves use 8+ workers and far more "
                      "env steps than this CPU budget",
    "rl_demos_fetch_ablations": "Nair et al. (2018), ablations: removing the BC loss or the Q-filter hurts; resets help most "
                                "on the harder tasks",
    "rl_demos_fetch_lam": "Zhu et al. (2018): a mix of GAIL and task reward beats either alone on their block tasks",
    "rl_demos_fetch_ablations2": "Nair et al. (2018): demo-state resets help most on the harder tasks, and HER alone "
                                 "(no demos) fails PickAndPlace in their budgets",
    "dqfd_classic": "Hester et al. (2018) report DQfD ahead of DQN early in training on Atari (no classic-control "
                    "numbers): here, steps to within 10% of the scripted expert",
    "bc_table": "Ho & Ermon (2016): GAIL beats BC at few trajectories; BC nears the expert as trajectories grow "
                "(their MuJoCo rows at 4 / 25 trajectories: Hopper 0.01 / 0.95, HalfCheetah -0.04 / 0.84)",
    "gail_table": "Ho & Ermon (2016): GAIL reaches about the expert (1.0 scaled) on CartPole, Acrobot, MountainCar "
                  "(1-10 trajectories, TRPO, far more env steps)",
    **{f"bc_table-{env}{part}": f"Ho & Ermon (2016), BC at 4 / 25 trajectories: {paper}"
       for env, paper in (("hopper", "Hopper 0.01 / 0.95"), ("halfcheetah", "HalfCheetah -0.04 / 0.84"))
       for part in ("", "-partial")},
    **{f"gail_table-{env}{part}": "Ho & Ermon (2016): GAIL at about the expert (1.0 scaled) on Hopper and HalfCheetah "
                                  "from 4 to 25 trajectories (TRPO, millions of env steps)"
       for env in ("hopper", "halfcheetah") for part in ("", "-partial")},
    "td3_hopper_peers": "CleanRL TD3 Hopper-v4 about 3,100 at 1M steps; Fujimoto et al. (2018) about 3,500 at 1M",
    "config_throughput": "target: the typed config costs no throughput (ratio about 1.0)",
    "dr_robustness-cartpole": "Packer et al. (2018): agents trained on the nominal env lose most under the extreme "
                              "(E) ranges, and training on the random ranges (R) narrows that gap",
    "dr_robustness-halfcheetah": "Packer et al. (2018): agents trained on the nominal env lose most under the extreme "
                                 "(E) ranges; plain training on the random ranges (R) generalises about as well as "
                                 "the specialised schemes (EPOpt, RL^2) they compare",
    "residual_fetch": "Silver et al. (2018): a residual on a flawed controller learns faster than RL from scratch and "
                      "ends above the controller",
    "residual_fetch_why": "Silver et al. (2018) keep the residual near its base with a zero start and a critic "
                          "burn-in; here: which setting stops the collapse",
    "pets": "Chua et al. (2018): PETS solves these tasks in a handful of episodes; targets from issue 15 "
            "(InvertedPendulum 1000 within 2k steps, Pendulum >= -200 within 5k)",
    "td3_sb3_parity": "issue 12: the same update rule gives the same networks up to rounding; the nudged-lfd "
                      "control shows how fast training amplifies rounding",
    "pets_oracle": "issue 15's target: InvertedPendulum 1000 within 2k env steps; here the planner has a perfect "
                   "model, so what it misses is the planner's and the reward's",
    "ilqr-reacher": "pets-reacher above: PETS (CEM) -5.5 and SAC -8.8 at 5k steps, 3 seeds, the same evaluator",
    "pets-reacher": "Chua et al. (2018) plan with each task's known cost (their Reacher is a 7-DOF arm); "
                    "issue 15 sets no target for the harder task",
    "mbpo": "Janner et al. (2019): MBPO solves InvertedPendulum within a few thousand env steps and reaches "
            "Hopper ~3,000 by 75-125k, where model-free SAC is far lower at equal steps",
    "mbpo-partial": "Janner et al. (2019): MBPO reaches Hopper ~3,000 by 75-125k env steps, where model-free SAC "
                    "is far lower at equal steps; these runs are still going (the budget is in the table's note)",
    "expert-hopper": "CleanRL's TD3 at 1M steps about 3.1k; D4RL's expert reference 3,234 (Fu et al. 2020)",
    "expert-halfcheetah": "CleanRL's TD3 at 1M steps about 9.6k; D4RL's expert reference 12,135 (Fu et al. 2020)",
    "mbpo-hopper": "Janner et al. (2019): MBPO reaches Hopper ~3,000 by 75-125k env steps (20 SAC updates per "
                   "env step), where model-free SAC is far lower at equal steps; the budget here is in the command",
    "mbpo-hopper-partial": "Janner et al. (2019): MBPO reaches Hopper ~3,000 by 75-125k env steps, where model-free "
                           "SAC is far lower at equal steps; these runs are still going",
    "mbpo-paper_ip": "Janner et al. (2019)'s InvertedPendulum settings (10 updates per step, 100k rollouts per "
                     "250-step epoch, target entropy -0.05); the mbpo table above has SAC at equal steps",
    "residual_physics": "Ajay et al. (2018), Zeng et al. (2019): a learned residual on an analytical simulator "
                        "predicts the real system better than either alone",
    "dynamics_kstep-train_mass": "Sanchez-Gonzalez et al. (2018): trained across systems with different "
                                 "parameters, the GN generalises to parameters it is given as inputs",
    "dynamics_kstep": "Sanchez-Gonzalez et al. (2018): the GN beats an MLP on multi-step prediction of their "
                      "MuJoCo systems and generalises to unseen body parameters it is given as inputs",
    "pets_model_throughput": "issue 15's ask: planning ms per env step and model samples per second against this "
                             "machine's matmul GFLOP/s",
    "pixel_replay_memory": "issue 17's ask: 100k 84x84x3 frame-stacked observations in replay within a stated "
                           "memory budget, frames shared between obs and next_obs",
    "hbc_table": "Mandlekar et al. (2020, IRIS/HBC) and robomimic (2021): on large noisy demo sets the subgoal "
                 "hierarchy and the recurrent policy beat plain BC",
    "pixels_throughput-fetch_reach": "issue 17's ask: rendering and training rates from pixels against the state",
    "pixels_throughput-inverted_pendulum": "issue 17's ask: rendering and training rates from pixels against the state",
    "friction_contact": "MuJoCo's documentation: with equal geom priorities a contact takes the larger friction "
                        "of its two geoms; with `contact: own` the object's sampled friction should be its contacts'",
    "pixels_pick_and_place": "Pinto et al. (2018) learn pick, push and move from pixels with the asymmetric critic "
                             "(and transfer them to a robot); from the state, lfd's recipe (rl_demos_fetch above) is at "
                             "0.60-0.75 success by 10k env steps",
    "rl_demos_fetch_dr": "issue 14: nominal vs dynamics randomisation vs ADR on the Nair et al. recipe. MuJoCo gives "
                         "a contact the larger friction of its two geoms, so object0's friction below 1 changes "
                         "its contacts only with `contact: own` (its sampled friction governs them: see README, "
                         "randomisation); the command says whether training (env.dynamics.object_friction.contact) "
                         "and the grid (grid_contact) used it",
    "headline": "the README's promise: the default command learns something in about a minute on a laptop CPU",
    "exploration_mountain_car": "RL Zoo's tuned DQN reaches -100.8 at 120k steps; issue 16 found plain DQN here never "
                                "within 10% of the scripted expert in 50k",
    "exploration_mountain_car-ppo": "the PPO rows of exploration_mountain_car (above), rerun after on-policy "
                                    "bonuses score a rollout as collected, before training on it (2986208); "
                                    "the PPO rows above predate that fix, its DQN rows stand",
    "exploration_mountain_car-ppo-separate": "the PPO rows of exploration_mountain_car-ppo (above), with the bonus's "
                                             "own value head (reward.intrinsic.value_head=separate: Burda et al. "
                                             "2018's V_I beside V_E, non-episodic)",
    "exploration_gail_mountain_car-separate": "exploration_gail_mountain_car's rows (above) with the bonus's own "
                                              "value head (reward.intrinsic.value_head=separate)",
    "exploration_mountain_car_continuous": "RL Zoo's SAC needs gSDE and tuned noise for 94.7 at 50k; issue 16's "
                                           "target: >= 90 within 50k with a bonus and default noise",
    "exploration_gail_mountain_car": "issue 16: GAIL from 4 demos scored 0.00 scaled; target >= 0.9 with a bonus",
    "exploration_fetch_push": "issue 16: TD3+HER vs TD3+HER+bonus without demos, success at equal steps (the HER "
                              "paper's FetchPush curves use 2 CPUs x 50 episodes per epoch for hundreds of epochs)",
    "exploration_noisy_tv": "Burda et al. (2018), Savinov et al. (2018): prediction-error curiosity is drawn to a "
                            "noisy TV; RND and episodic curiosity less so",
    "video_imitation": "Aytar et al. (2018) learn Montezuma's Revenge from one YouTube video with checkpoint "
                       "rewards alone; issue 17 asks for the video reward alone, mixed (lam 0.5) and the task reward "
                       "alone at equal env steps",
    "pixels_fetch_reach": "Pinto et al. (2018): the asymmetric critic (state) with a pixel actor learns about as fast "
                          "as from the state; DrQ (Kostrikov et al. 2020) closes most of the pixel gap by shifts",
    "shift_speed": "the gather it replaced (86d75ab), in the same run: the same crops, so the same training",
    "encoder_speed": "the NCHW input the encoder read until 500a303, in the same run: the same features (to float "
                     "rounding), so the same training",
    "ilqr_lqr": "anassinator/ilqr's pendulum example: 166 iterations, cost 1632 -> 706, final angle 0.043 rad "
                "(dt 0.02, N 300, torque squashed to [-1, 1], its own cost: only iterations and angle compare)",
}


def latest_files() -> dict[str, list[Path]]:
    """Benchmark name -> its result files (json files and report directories), oldest first."""
    found: dict[str, list[Path]] = {}
    for path in sorted(RESULTS.iterdir()):
        m = STAMP.match(path.stem if path.is_file() else path.name)
        if m is None:
            continue
        found.setdefault(m["name"], []).append(path)
    for name in found:
        found[name].sort(key=lambda p: STAMP.match(p.stem if p.is_file() else p.name)["stamp"])
    return found


def prune(found: dict[str, list[Path]]) -> None:
    import shutil

    for name, paths in found.items():
        jsons = [p for p in paths if p.suffix == ".json"]
        keep = {jsons[-1]} if jsons else {paths[-1]}
        stamp = STAMP.match(max(keep).stem)["stamp"]
        for p in paths:
            if p in keep or stamp in p.name:  # the latest json and what was written beside it (.md, report dir)
                continue
            shutil.rmtree(p) if p.is_dir() else p.unlink()
            print(f"removed {p.relative_to(ROOT)}")


def fmt(x, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):  # large values in full (1000, not 1e+03): returns are read at a glance
        return f"{x:.0f}" if abs(x) >= 10 ** digits else f"{x:.{digits}g}"
    return str(x)


def iqm_cell(h: dict) -> str:
    return f"{fmt(h['iqm'])} [{fmt(h['iqm_ci_low'])}, {fmt(h['iqm_ci_high'])}]"


# ------------------------------------------------------------------------------ per benchmark
def section_fetch_reach_learning(d: dict) -> list[str]:
    h = d["headline"]
    firsts = [r["first_step_at_0.95"] for r in d["runs"].values()]
    return ["| seeds | final success, IQM [95% CI] (mean of last 3 evals) | first step >= 0.95 per seed |",
            "|---|---|---|", f"| {h['seeds']} | {iqm_cell(h)} | {firsts} |"]


def section_fetch_reach_throughput(d: dict) -> list[str]:
    out = ["| nets | lfd sync steps/s | lfd async | SB3 | sync / SB3 | async / SB3 |", "|---|---|---|---|---|---|"]
    for net, r in d["results"].items():
        lfd = r["lfd"]
        out.append(f"| {net} | {fmt(lfd['sync']['sps'])} | {fmt(lfd.get('async', {}).get('sps'))} | "
                   f"{fmt(r['sb3']['sps'])} | {fmt(lfd['sync']['ratio_vs_sb3'])} | "
                   f"{fmt(lfd.get('async', {}).get('ratio_vs_sb3'))} |")
    return out


def section_variants(d: dict) -> list[str]:
    out = ["| variant | eval success, IQM [95% CI] (mean of last 3 evals) | at step | first step >= 0.9 per seed |",
           "|---|---|---|---|"]
    for name, v in d["variants"].items():
        h = v["headline"]
        out.append(f"| {name} (`{' '.join(v['overrides'])}`) | {iqm_cell(h)} | {h['final_step']} | "
                   f"{list(v['first_step_at_0.9'].values())} |")
    return out


def fmt_sps(sps: dict | None) -> str:
    return "-" if not sps else ", ".join(f"{seed} {rate:.1f}" for seed, rate in sps.items() if rate is not None)


def mean_at(curves: dict, step: int) -> float:
    """The mean over seeds of the curves' last column at ``step`` (curves: seed -> [[step, ..., value]])."""
    return float(np.mean([row[-1] for rows in curves.values() for row in rows if row[0] == step]))


def section_pixel_variants(d: dict) -> list[str]:
    """section_variants for a run from pixels (rl_demos_fetch.py pixels=<size>): its settings, and each
    variant's eval success at every evaluation (mean over seeds) with its training env steps/s per seed."""
    out = [f"From pixels: `{' '.join(d['pixels'] + d.get('extra', []))}`, {d['demos']} demos collected from pixels.", "",
           *section_variants(d)]
    for name, v in d["variants"].items():
        steps = sorted({step for c in v["curves"].values() for step, *_ in c})
        out += ["", f"{name}: eval success by env step, mean over seeds ({len(v['curves'])}); training env steps/s per "
                    f"seed (median of the log lines): {fmt_sps(v.get('train_sps_median'))}", "",
                "| env step | " + " | ".join(str(x) for x in steps) + " |", "|---|" + "---|" * len(steps),
                "| success | " + " | ".join(f"{mean_at(v['curves'], x):.2f}" for x in steps) + " |"]
    return out


def section_variants_grid(d: dict) -> list[str]:
    """section_variants, plus each variant's robustness grid (success, the mean over seeds) where it was run."""
    out = section_variants(d)
    for name, v in d["variants"].items():
        grids = list(v.get("grids", {}).values())
        if not grids:
            continue
        (rows, cols) = grids[0]["axes"]
        mean = np.mean([np.asarray(g["success_rate"], dtype=float) for g in grids], axis=0)
        out += ["", f"{name}: eval success over {rows['label']} (rows) x {cols['label']} (columns), scale factors, "
                    f"mean of {len(grids)} seeds x {grids[0]['episodes']} episodes; overall {mean.mean():.3f}", "",
                "| | " + " | ".join(f"{x:.3g}" for x in cols["values"]) + " |",
                "|---|" + "---|" * len(cols["values"])]
        out += [f"| {r:.3g} | " + " | ".join(f"{x:.2f}" for x in row) + " |" for r, row in zip(rows["values"], mean)]
    for name, v in d["variants"].items():
        if v.get("adr_range_curves"):
            out += [""] + adr_growth(name, v["adr_range_curves"])
    return out


def adr_growth(name: str, curves: dict, every: int = 10_000) -> list[str]:
    """ADR's ranges over training, per seed: each parameter's [low, high] (scale factors) every ``every`` env
    steps, and the boundary moves so far."""
    params = sorted({k[4:-4] for c in curves.values() for _, r in c for k in r if k.endswith("_low")})
    out = [f"{name}: ADR's ranges during training ([low, high] scale factors; moves: boundary changes so far)", "",
           "| seed | env step | " + " | ".join(params) + " | moves |", "|---|---|" + "---|" * (len(params) + 1)]
    for seed, curve in curves.items():
        for step, r in curve:
            if step % every == 0:
                bounds = [(r.get(f"adr/{p}_low", float("nan")), r.get(f"adr/{p}_high", float("nan"))) for p in params]
                cells = " | ".join(f"[{low:.3g}, {high:.3g}]" for low, high in bounds)
                out.append(f"| {seed} | {step // 1000}k | {cells} | {r.get('adr/moves', '-')} |")
    return out


def section_dqfd_classic(d: dict) -> list[str]:
    out = ["| env | variant | return, IQM [95% CI] | first step within 10% of expert, per seed | expert |",
           "|---|---|---|---|---|"]
    for env, r in d["results"].items():
        for name, v in r.items():
            if isinstance(v, dict) and "headline" in v:
                out.append(f"| {env} | {name} | {iqm_cell(v['headline'])} | "
                           f"{list(v['first_step_within_10pct_of_expert'].values())} | {fmt(r['expert_return'])} |")
    return out


# the overrides every MuJoCo imitation table passes (README); others are named above the table
STANDARD_TABLE_OVERRIDES = ("model=", "env.normalize_obs=", "demos.subsample=")


def section_gail_table(d: dict) -> list[str]:
    """The MuJoCo / classic-control imitation table, after a line for each way its demos or runs differ
    from the plain table (noise, subsampling, other overrides) and one naming the demonstrator checkpoints."""
    d4rl = any("d4rl_scaled_iqm" in row for t in d["table"].values() for row in t["rows"].values())
    sources = [(env, o.split("=", 1)) for env, t in d["table"].items() for o in t.get("source", []) if "=" in o]
    noisy = {env: v for env, (k, v) in sources if k == "expert.noise"}
    experts = {env: v for env, (k, v) in sources if k == "expert.path"}
    subsample = [o.split("=", 1)[1] for o in d.get("extra", []) if o.startswith("demos.subsample=")]
    others = [o for o in d.get("extra", []) if not o.startswith(STANDARD_TABLE_OVERRIDES)]
    notes = []
    if noisy:  # expert_noise=: the scale's 1 is the noisy demonstrator, not the checkpoint itself
        notes.append(f"Demos from the expert with Gaussian action noise ({', '.join(f'{e}: std {v}' for e, v in noisy.items())}"
                     " of the action range); the expert column is that noisy demonstrator's return.")
    if subsample:  # demos.subsample=: what the learner was given, as Ho & Ermon's MuJoCo datasets
        notes.append(f"Demos subsampled: one state-action pair in {subsample[-1]} of each trajectory (demos.subsample), "
                     "from an offset drawn per trajectory.")
    if others:  # what else this table changed from the defaults (an ablation's knob)
        notes.append(f"Also given to every `lfd train`: {' '.join(f'`{o}`' for o in others)}.")
    if experts:  # which checkpoint made the demos (a table may use an earlier, weaker one than the kept expert)
        notes.append(f"Demonstrator checkpoints: {', '.join(f'{e} `{v}`' for e, v in experts.items())}.")
    out = [line for note in notes for line in (note, "")]
    out += ["| env | trajectories | scaled return, IQM [95% CI] |" + (" D4RL-scaled [95% CI] |" if d4rl else "")
            + " return IQM | expert / random |", "|---|---|---|---|---|" + ("---|" if d4rl else "")]
    for env, t in d["table"].items():
        for n, row in t["rows"].items():
            cells = [f"{fmt(row[f'{k}_iqm'])} [{fmt(row[f'{k}_ci'][0])}, {fmt(row[f'{k}_ci'][1])}]"
                     if f"{k}_iqm" in row else "-" for k in ("scaled", "d4rl_scaled")[:1 + d4rl]]
            out.append(f"| {env} | {n} | {' | '.join(cells)} | {fmt(row['headline']['iqm'])} | "
                       f"{fmt(t['expert_return'])} / {fmt(t['random_return'])} |")
    return out


def section_table_partial(d: dict) -> list[str]:
    """gail_table.py / bc_table.py partial=true: each env's rows at the last step all its runs reached."""
    notes = [f"{env}: scored at {t['at_step']} of {t['steps']} steps; last evaluated step per run: " +
             "; ".join(f"{n} trajectories {row['last_step']}" for n, row in t["rows"].items())
             for env, t in d["table"].items() if "at_step" in t]
    return ["Partial: runs still going (the same command without partial=true continues them). " + " ".join(notes),
            "", *section_gail_table(d)]


def section_expert(d: dict) -> list[str]:
    """scripts/bench/expert.py: the checkpoint picked on the selection seeds, scored on the evaluation seeds."""
    normalised = f", D4RL-normalised {fmt(d['d4rl_normalised'])}" if "d4rl_normalised" in d else ""
    trained = f" of {d['steps']:,} trained steps" if d.get("steps") else ""
    kept = f" Kept as `{d['kept']}` (the tables' `expert=`)." if d.get("kept") else ""
    out = [f"{d['algo']} on {d['env']}: picked `{d['expert_checkpoint']}`{trained} on seeds from {d['selection_seed']:,}; "
           f"evaluation return {fmt(d['eval_return'])} +- {fmt(d['eval_return_std'])}{normalised}.{kept}", "",
           "| checkpoint | selection return |", "|---|---|"]
    return out + [f"| {name} | {fmt(v)} |" for name, v in d["selection"].items()]


def section_td3_hopper_peers(d: dict) -> list[str]:
    out = ["| side | return, IQM [95% CI] (mean of last 3 evals) | per seed | first eval >= 1000 | last step "
           "| complete |", "|---|---|---|---|---|---|"]
    for side in ("lfd", "sb3"):
        s = d["summary"].get(side)
        if s:
            lo, hi = s["iqm_ci"]
            escape = s.get("first_step_at_escape", {})
            out.append(f"| {side} | {fmt(s['iqm'])} [{fmt(lo)}, {fmt(hi)}] | "
                       f"{', '.join(fmt(v) for v in s['final_mean_last3'].values())} | "
                       f"{', '.join('never' if v is None else f'{v // 1000}k' for v in escape.values()) or '-'} | "
                       f"{list(s['last_step'].values())} | {s['complete']} |")
    summary = d["summary"]
    if "ratio_lfd_over_sb3" in summary:
        out.append(f"\nlfd / SB3: {fmt(summary['ratio_lfd_over_sb3'])}")
    if "lfd_below_sb3_p" in summary:
        out.append(f"One-sided exact Mann-Whitney p: lfd's final scores lower {fmt(summary['lfd_below_sb3_p'])}, "
                   f"lfd's plateau escapes later {fmt(summary['lfd_escapes_later_p'])}.")
    return out + [""] + peer_curves(d["curves"])


def peer_curves(curves: dict, every: int = 20_000) -> list[str]:
    """Both sides' curves every ``every`` env steps: the IQM over the seeds evaluated at that step, with a
    bootstrap 95% interval (lfd.report.stats), and how many seeds that is."""
    sys.path.insert(0, str(ROOT))
    from lfd.report.stats import bootstrap_ci, iqm

    at = {side: {} for side in curves}  # side -> step -> [value per seed]
    for side, per_seed in curves.items():
        for r in per_seed.values():
            for step, _, value in r["curve"]:
                if step % every == 0:
                    at[side].setdefault(step, []).append(value)
    sides = [s for s in ("lfd", "sb3") if at.get(s)]
    out = ["| env steps | " + " | ".join(f"{s}: IQM [95% CI] (seeds)" for s in sides) + " |",
           "|---" * (len(sides) + 1) + "|"]
    for step in sorted(set().union(*(at[s] for s in sides))):
        cells = []
        for s in sides:
            v = at[s].get(step)
            lo, hi = bootstrap_ci(v) if v else (0, 0)
            cells.append(f"{iqm(v):.0f} [{lo:.0f}, {hi:.0f}] ({len(v)})" if v else "")
        out.append(f"| {step // 1000}k | " + " | ".join(cells) + " |")
    return out


def section_config_throughput(d: dict) -> list[str]:
    out = ["| job | baseline steps/s | this tree | ratio |", "|---|---|---|---|"]
    for job, r in d["results"].items():
        out.append(f"| {job} | {fmt(r['baseline_median_sps'])} | {fmt(r['current_median_sps'])} | {fmt(r['ratio'])} |")
    return out


def section_headline(d: dict) -> list[str]:
    out = ["| command | wall s | final return | final success |", "|---|---|---|---|"]
    for r in d["results"].values():
        f = r.get("final_eval") or {}
        out.append(f"| `{r['command']}` | {fmt(r.get('wall_s'))} | {fmt(f.get('return_mean'))} | "
                   f"{fmt(f.get('success_rate'))} |")
    return out


def section_ilqr_lqr(d: dict) -> list[str]:
    o = d["ilqr_open_loop"]
    out = ["| iLQR on Pendulum-v1 from hanging | iterations | cost before -> after | final angle (rad) | ms per step | return |",
           "|---|---|---|---|---|---|",
           f"| open loop, {o['horizon']} steps ({fmt(o['seconds'])} s) | {o['iterations']} | "
           f"{fmt(o['cost_before'], 4)} -> {fmt(o['cost_after'], 4)} | {fmt(o['final_angle'])} | - | - |"]
    for m in d["ilqr_mpc_from_hanging"]:
        out.append(f"| MPC, horizon {m['horizon']}, 200 steps | {fmt(m['iterations_per_step'])} per step | - | "
                   f"{fmt(m['final_angle'])} | {fmt(m['ms_per_step_mean'])} | {fmt(m['return'], 4)} |")
    c = d["ilqr_cli"]
    out.append(f"| `{c['command']}`, {c['eval_episodes']} random starts | {fmt(c['eval_iterations'])} per step | - | "
               f"- | {fmt(c['eval_plan_ms'])} | {fmt(c['eval_return'], 4)} |")
    r = d["lqr_region_of_attraction"]
    out += ["", f"LQR on {r['env']}: share of {r['states_per_scale']} initial states held for {r['steps']} steps "
            f"({r['perturbation']})", "", "| s | " + " | ".join(r["held_fraction"]) + " |",
            "|---|" + "---|" * len(r["held_fraction"]),
            "| held | " + " | ".join(fmt(v) for v in r["held_fraction"].values()) + " |"]
    return out


def section_dr_robustness(d: dict) -> list[str]:
    out = [f"{d['algo']} on {d['env']}, {d['steps']} env steps per seed; eval return per Packer et al. row "
           f"({d['episodes']} episodes, parameters drawn per episode), IQM over seeds [95% CI]:", "",
           "| trained | Default (D) | Random (R) | Extreme (E) | D / R / E per seed | grid: mean over its cells, per seed |",
           "|---|---|---|---|---|---|"]
    for v, r in d["variants"].items():
        rows = ("default", "random", "extreme")
        cells = [f"{fmt(r['packer'][row]['iqm'])} [{fmt(r['packer'][row]['ci'][0])}, {fmt(r['packer'][row]['ci'][1])}]"
                 for row in rows]
        per_seed = "; ".join(" / ".join(fmt(r["packer"][row]["per_seed"][i]) for row in rows)
                             for i in range(len(r["packer"]["default"]["per_seed"])))
        # (a one-axis grid's return_mean is a list, a two-axis grid's a list of rows)
        grid = ", ".join(fmt(float(np.mean(g["return_mean"]))) for g in r.get("grids", {}).values()) or "-"
        out.append(f"| {v} | " + " | ".join(cells) + f" | {per_seed} | {grid} |")
    if d.get("grid"):
        out += ["", f"Grid: `{d['grid']}` (factors on the nominal model), {max(d['episodes'] // 4, 3)} episodes a cell."]
    adr = d["variants"].get("adr", {}).get("adr_final_ranges")
    if adr:
        out += ["", "ADR's final ranges per seed: " + "; ".join(
            f"{s}: " + ", ".join(f"{k[4:]} {fmt(v)}" for k, v in r.items() if k != "adr/moves") for s, r in adr.items())]
    return out


def section_residual_fetch(d: dict) -> list[str]:
    out = [f"Base: the scripted expert under observation noise std {d['observation_noise']}; "
           f"{d['steps']} env steps per seed.", "",
           "| variant | eval success, IQM [95% CI] (mean of last 3 evals) | per-seed curve | last mean abs(residual) |",
           "|---|---|---|---|"]
    for v, r in d["variants"].items():
        curves = "; ".join(" ".join(f"{x:.2f}" for _, _, x in c) for c in r["curves"].values())
        out.append(f"| {v} | {iqm_cell(r['headline'])} | {curves} | "
                   f"{[fmt(x) for x in r.get('residual_abs_last', {}).values()] or '-'} |")
    return out


def section_pets(d: dict) -> list[str]:
    """A model-based algo against SAC at equal env steps (scripts/bench/common.py's compare_at_equal_steps:
    pets.py and mbpo.py)."""
    out = ["| env | steps | algo | final return, IQM [95% CI] (last eval) | per seed | first step at target "
           "| plan ms/step |", "|---|---|---|---|---|---|---|"]
    for env, e in d["envs"].items():
        for algo, r in e.items():  # pets (older files) or pets_<planner> per planner, mbpo, and sac
            if isinstance(r, dict) and "report" in r:
                finals = ", ".join(fmt(v) for v in r.get("final_returns", []))
                out.append(f"| {env} (target {fmt(e['target'])}) | {e['steps']} | {algo} | {iqm_cell(r['report'])} | "
                           f"{finals} | {r.get('first_step_at_target')} | {r.get('plan_ms_per_step', '-')} |")
    return out


def section_partial(d: dict) -> list[str]:
    """compare_at_equal_steps' partial=true: the runs so far, every label at the last step all runs reached."""
    notes = [f"{env}: compared at {e['steps']} of {e['budget']} env steps; last evaluated step per seed: " +
             "; ".join(f"{label} {r['last_step']}" for label, r in e.items() if isinstance(r, dict) and "report" in r)
             for env, e in d["envs"].items()]
    return ["Partial: runs still going (the same command without partial=true continues them). " + " ".join(notes),
            "", *section_pets(d)]


def section_td3_sb3_parity(d: dict) -> list[str]:
    """lfd's and SB3's TD3 updates from the same weights on the same batches, beside a nudged-lfd control."""
    out = [f"{d['updates']} updates on `{Path(d['replay']).name}` ({d['replay_rows']} rows); critic losses agree to "
           f"{fmt(d['critic_loss_relative_gap']['first_10_max'])} (relative) over the first 10 updates.", "",
           "| update | lfd vs SB3: max \\|mu diff\\| | lfd vs nudged lfd | lfd vs SB3: max \\|Q1 diff\\| / std | "
           "lfd vs nudged lfd |", "|---|---|---|---|---|"]
    for c in d["checks"]:
        a, b = c["lfd_vs_sb3"], c["lfd_vs_nudged_lfd"]
        out.append(f"| {c['update']} | {a['max_action_diff']:.1e} | {b['max_action_diff']:.1e} | "
                   f"{a['max_q1_diff_over_q1_std']:.1e} | {b['max_q1_diff_over_q1_std']:.1e} |")
    return out


def section_pets_oracle(d: dict) -> list[str]:
    """PETS' planner on the simulator itself: each episode's return and where it ended."""
    out = ["| horizon | returns | mean | fell with the cart at the rail |", "|---|---|---|---|"]
    for horizon, h in d["horizons"].items():
        returns = ", ".join(f"{e['return']:.0f}" for e in h["episodes"])
        out.append(f"| {horizon} | {returns} | {h['mean_return']:.0f} | {h['ended_at_rail']} of {len(h['episodes'])} |")
    return out


def section_mbpo_model_rows(d: dict) -> list[str]:
    """One mbpo run's model against its real rows (scripts/bench/mbpo_model_rows.py)."""
    dims = range(len(d["next_obs_std"]))
    cells = lambda key: " / ".join(f"{d[key][i]:.3g}" for i in dims)  # noqa: E731
    out = [f"Run `{d['run']}` (`{d['run_command']}`), {d['rows']} real rows of its step-{d['checkpoint_step']} "
           "checkpoint.", "", "| | per state dimension |", "|---|---|",
           f"| spread of s' (std) | {cells('next_obs_std')} |", f"| mean abs error, s' sampled | {cells('abs_error_sampled')} |",
           f"| mean abs error, elites' mean | {cells('abs_error_elite_mean')} |", "",
           f"Reward: real {d['reward_real_mean']:.3f}, sampled {d['reward_sampled_mean']:.3f} (std "
           f"{d['reward_sampled_std']:.3f}); the model's mean reward where the episode really ended: "
           f"{fmt(d['model_reward_at_real_terminations'])}."]
    if "termination_mismatch_sampled" in d:
        out += ["", f"Terminations: real {d['real_termination_rate']:.4f} of rows; the known termination disagrees "
                f"with the env on {d['termination_mismatch_sampled']:.4f} of rows on sampled s' and "
                f"{d['termination_mismatch_mean']:.4f} on the elites' mean."]
    return out


def section_exploration(d: dict) -> list[str]:
    """One row per (algo, variant) of an exploration suite (scripts/bench/exploration.py)."""
    out = ["| algo | variant | eval return (Fetch: success), IQM [95% CI] (mean of last 3 evals) | at step | first eval at target, per seed "
           "| scaled IQM | TV on (last quarter), per seed |", "|---|---|---|---|---|---|---|"]
    for algo, variants in d["results"].items():
        for name, row in variants.items():
            h = row["headline"]
            tv = row.get("tv_on_fraction")
            out.append(f"| {algo} | {name} | {iqm_cell(h)} | {h['final_step']} | "
                       f"{list(row.get('first_step_at_target', {}).values()) or '-'} | {fmt(row.get('scaled_iqm'))} | "
                       f"{[fmt(v, 2) for v in tv.values()] if tv else '-'} |")
    return out


def section_residual_physics(d: dict) -> list[str]:
    a = d["args"]
    ks = sorted(next(iter(d["table"].values())), key=int)
    out = [f"{a['env']} with body masses x{a['mass']}; held-out open-loop k-step MSE, mean [min, max] over seeds "
           f"{a['seeds']}:", "", "| model | " + " | ".join(f"k={k}" for k in ks) + " |", "|---|" + "---|" * len(ks)]
    for model, row in d["table"].items():
        out.append(f"| {model} | " + " | ".join(f"{fmt(row[k]['mean'])} [{fmt(row[k]['min'])}, {fmt(row[k]['max'])}]"
                                              for k in ks) + " |")
    return out


def section_dynamics_kstep(d: dict) -> list[str]:
    a = d["args"]
    trained_on = (f"on copies of the env with body masses x U({a['train_mass'].replace(':', ', ')}), one per segment "
                  "(gn: told each row's masses)" if a.get("train_mass") else "on the env as shipped")
    out = [f"Held-out open-loop k-step MSE on (qpos, qvel), each dimension over its training variance, mean "
           f"[min, max] over seeds {a['seeds']}; every model fitted {trained_on} ({a['train_segments']} "
           f"random-action segments of {a['segment']} steps), tested on the env as shipped and on a copy with body masses "
           f"x{a['mass']} (gn: given the new masses; gn-nominal-masses: given the nominal ones):"]
    for env_id, rows in d["table"].items():
        ks = sorted(rows["gn"]["nominal"], key=int)
        columns = [(test, k) for test in ("nominal", "heavy") for k in ks]
        out += ["", f"{env_id}:", "", "| model | " + " | ".join(
            f"{'nominal' if test == 'nominal' else 'x' + a['mass']} k={k}" for test, k in columns) + " |",
            "|---|" + "---|" * len(columns)]
        for model, row in rows.items():
            out.append(f"| {model} | " + " | ".join(
                f"{fmt(row[test][k]['mean'])} [{fmt(row[test][k]['min'])}, {fmt(row[test][k]['max'])}]"
                if test in row else "-" for test, k in columns) + " |")
    return out


def section_pixel_replay_memory(d: dict) -> list[str]:
    out = [f"Replay for {d['size']}x{d['size']}x3 frames stacked {d['frame_stack']} ({d['frame_bytes']:,} bytes a frame), "
           f"filled with {d['fill']:,} transitions in episodes of {d['episode']} steps and scaled to "
           f"{d['capacity']:,}; sampling times are medians of {d['repeats']} batches of {d['batch']}:", "",
           "| layout | bytes / transition | frames / transition | GB at capacity | to_batch ms | add us |",
           "|---|---|---|---|---|---|"]
    for layout in ("whole_stacks", "shared_frames"):
        r = d[layout]
        out.append(f"| {layout} | {r['bytes_per_transition']:,} | {r['frames_per_transition']:.3f} | "
                   f"{r['gb_at_capacity']:.2f} | {1000 * r['to_batch_s']:.1f} | {1e6 * r['add_s']:.0f} |")
    out += ["", f"Memory whole / shared: {d['memory_ratio']}x; to_batch time shared / whole: {d['to_batch_ratio']}."]
    return out


def section_pixels_throughput(d: dict) -> list[str]:
    r, t = d["render"], d["train"]
    return [f"{d['env_id']}, {d['size']}x{d['size']} RGB frames stacked {d['frame_stack']}, {d['device']}, 1 torch "
            f"thread; training: `{d['algo']}` (pixels: model=cnn at its defaults; state: an MLP), the median env "
            f"steps/s of the log lines after learning starts at {d['learning_starts']} ({d['steps']} steps, a line "
            f"every {d['log_every']}); load average before {d['load_average_before']}, after "
            f"{d['load_average_after']}:", "",
            "| measure | state | pixels | pixels / state |", "|---|---|---|---|",
            f"| env steps/s, random actions (frames/s) | {fmt(r['state_sps'])} | {fmt(r['pixels_sps'])} | "
            f"{fmt(r['pixels_over_state'])} |",
            f"| training env steps/s (one update per step) | {fmt(t['state_sps'])} | {fmt(t['pixels_sps'])} | "
            f"{fmt(t['pixels_over_state'])} |"]


def section_hbc_table(d: dict) -> list[str]:
    out = [f"Noisy scripted demos (action noise {d['noise']}, success only: {d['success_only']}), "
           f"{d['updates']} updates per run, final evaluation on {d['eval_episodes']} episodes:", "",
           "| algo | demos | eval success, IQM [95% CI] over seeds | per seed |", "|---|---|---|---|"]
    for row in d["table"].values():
        out.append(f"| {row['algo']} | {row['demos']} | {iqm_cell(row)} | "
                   f"{[round(x, 3) for x in row['per_run'].values()]} |")
    return out


def section_friction_contact(d: dict) -> list[str]:
    out = [f"lfd's scripted expert, {d['episodes']} episodes per cell on fixed seeds; the object's friction factor "
           "against the friction MuJoCo gave its contacts (median over contact steps) and the expert's success:", "",
           "| env | factor | max rule: contact friction | max rule: success | contact own: contact friction | "
           "contact own: success |", "|---|---|---|---|---|---|"]
    for env_id, modes in d["cells"].items():
        for factor in modes["max"]:
            m, o = modes["max"][factor], modes["own"][factor]
            out.append(f"| {env_id} | {factor} | {fmt(m['contact_friction_median'])} | {fmt(m['success'])} | "
                       f"{fmt(o['contact_friction_median'])} | {fmt(o['success'])} |")
    return out


def section_pets_model_throughput(d: dict) -> list[str]:
    rows = d["rows"]
    base = any("baseline" in r for r in rows)
    out = [f"PETS' CEM planning on lfd's ensemble at its defaults ({rows[0]['model']['members']} members, "
           f"{rows[0]['model']['elites']} elites, {rows[0]['model']['layers']} x {rows[0]['model']['hidden']} SiLU), "
           f"{d['threads']} torch thread, random weights; the median of each side's runs; load average before "
           f"{d['load_average_before']}, after {d['load_average_after']}:", "",
           "| env | planner (population x particles, horizon, iterations) | plan ms / env step | model samples/s | "
           "model GFLOP/s | of the matmul peak |" + (" baseline ms / step | speedup |" if base else ""),
           "|---|---|---|---|---|---|" + ("---|---|" if base else "")]
    for r in rows:
        line = (f"| {r['env_id']} | {r['config']} ({r['population']} x {r['particles']}, {r['horizon']}, "
                f"{r['iterations']}) | {r['plan_ms_median']:.1f} | {r['model_samples_per_s'] / 1e6:.2f} M | "
                f"{r['model_gflops']:.1f} | {r['fraction_of_peak']:.0%} of {r['peak_gflops']:.1f} |")
        if base:
            b = r["baseline"]
            line += f" {b['plan_ms_median']:.1f} ({b['rev']}) | {b['speedup']:.2f}x |"
        out.append(line)
    return out


def section_video_imitation(d: dict) -> list[str]:
    out = [f"FetchPush-v4 from one demo video ({d['frame_size']}x{d['frame_size']} frames, form={d['form']}), "
           f"SAC+HER, {d['steps']} env steps; the policy sees the state, only the reward reads frames.", "",
           "| variant | eval success, IQM [95% CI] (mean of last 3 evals) | at step | checkpoints reached per "
           "training episode, per seed (last 100 episodes) |", "|---|---|---|---|"]
    for name, v in d["variants"].items():
        h = v["headline"]
        reached = ", ".join("-" if x is None else f"{x:.2f}" for x in v["checkpoints_per_episode"].values())
        out.append(f"| {name} (`{' '.join(v['overrides'][2:])}`) | {iqm_cell(h)} | {h['final_step']} | {reached} |")
    curves = {name: v["checkpoint_curves"] for name, v in d["variants"].items() if v.get("checkpoint_curves")}
    if curves:
        steps = sorted({s for c in curves.values() for rows in c.values() for s, _ in rows
                        if s % max(d["steps"] // 5, 1) == 0})
        out += ["", "Checkpoints reached per training episode (mean over seeds) as training goes:", "",
                "| variant | " + " | ".join(f"{s // 1000}k" for s in steps) + " |", "|---|" + "---|" * len(steps)]
        for name, c in curves.items():
            cells = []
            for s in steps:
                values = [v for rows in c.values() for step, v in rows if step == s]
                cells.append(f"{np.mean(values):.2f}" if values else "-")
            out.append(f"| {name} | " + " | ".join(cells) + " |")
    return out


def section_shift_speed(d: dict) -> list[str]:
    out = [f"One CPU thread, median of {d['repeats']} calls on a float32 batch:", "",
           "| batch (B x C x H x W) | same output | gather ms | slices ms | speed-up |", "|---|---|---|---|---|"]
    out += [f"| {shape} | {r['same_output']} | {r['gather_ms']} | {r['slice_ms']} | {r['speedup']}x |"
            for shape, r in d["shapes"].items()]
    return out


def section_encoder_speed(d: dict) -> list[str]:
    out = [f"One CPU thread, batch {d['batch']} of {d['frames']} stacked RGB frames, median of {d['repeats']} calls "
           "each, timed in turn:", "",
           "| frames x convs x channels | same features | forward NCHW / channels-last ms | speed-up | "
           "forward+backward NCHW / channels-last ms | speed-up |", "|---|---|---|---|---|---|"]
    out += [f"| {size} | {r['same_features']} | {r['forward_nchw_ms']} / {r['forward_channels_last_ms']} | "
            f"{r['forward_speedup']}x | {r['forward_backward_nchw_ms']} / {r['forward_backward_channels_last_ms']} | "
            f"{r['forward_backward_speedup']}x |" for size, r in d["sizes"].items()]
    return out


def section_pixels_fetch_reach(d: dict) -> list[str]:
    a = d["args"]
    out = [f"FetchReach-v4, SAC+HER; pixel variants at {a['size']}x{a['size']}, {a['conv_layers']} convs x "
           f"{a['conv_channels']} channels, heads {a['hidden']}, batch {a.get('batch_size', 256)}, on {a['device']}.", "",
           "| variant | eval success, IQM [95% CI] (mean of last 3 evals) | at step | first step >= 0.95 per seed | "
           "env steps/s (median) |", "|---|---|---|---|---|"]
    for name in d["variants"]:
        h = d["headline"].get(name)
        if h is None:
            continue
        runs = [r for k, r in d["runs"].items() if k.split("/")[0] == name]
        out.append(f"| {name} | {iqm_cell(h)} | {h['final_step']} | {[r['first_step_at_0.95'] for r in runs]} | "
                   f"{[r['train_sps_median'] for r in runs]} |")
    return out


# MBPO on InvertedPendulum, one of Janner et al.'s four settings at a time reverted to lfd's default
# (each file's command names its mbpo.py arguments). Keyed by result name; the first is the baseline.
MBPO_LEAVE_ONE_OUT = {
    "mbpo-paper_ip": "none: the paper's four settings",
    "mbpo-ip_paper_entropy_default": "SAC's target entropy: -dim(a) = -1 (lfd's default), not -0.05",
    "mbpo-ip_paper_updates5": "SAC updates per env step: 5, not 10",
    "mbpo-ip_paper_rollouts20k": "model rollouts per 250 env steps: 20k, not 100k",
    "mbpo-ip_paper_epoch1000": "epoch length (D_model keeps one epoch of rollouts): 1000 env steps, not 250",
}


def section_mbpo_leave_one_out(found: dict[str, list[Path]]) -> list[str]:
    """One table over the MBPO_LEAVE_ONE_OUT files present: each variant's final return against the
    paper's settings (the ratio of IQMs), so which setting matters reads off one column."""
    rows = {}
    for name in MBPO_LEAVE_ONE_OUT:
        jsons = [p for p in found.get(name, []) if p.suffix == ".json"]
        if jsons:
            d = json.loads(jsons[-1].read_text())
            rows[name] = (d["envs"]["inverted_pendulum"], d.get("commit"))
    base = rows.get("mbpo-paper_ip")
    if base is None or len(rows) < 2:
        return []
    base_iqm = base[0]["mbpo"]["report"]["iqm"]
    out = ["## mbpo InvertedPendulum: the paper's settings, one reverted at a time", "",
           "Each row is one result file above (its own section has the command); a seed's score is its last "
           "evaluation, as in those tables.", "",
           "| setting reverted to lfd's default | env steps | final return, IQM [95% CI] | seeds at 1000 | "
           "first step at 1000 per seed | IQM / paper's | commit |", "|---|---|---|---|---|---|---|"]
    for name, (e, commit) in rows.items():
        r = e["mbpo"]
        solved = sum(v >= e["target"] for v in r["final_returns"])
        out.append(f"| {MBPO_LEAVE_ONE_OUT[name]} | {e['steps']} | {iqm_cell(r['report'])} | "
                   f"{solved} of {len(r['final_returns'])} | {r['first_step_at_target']} | "
                   f"{r['report']['iqm'] / base_iqm:.2f} | {commit} |")
    return [*out, ""]


SECTIONS = {"fetch_reach_learning": section_fetch_reach_learning,
            "video_imitation": section_video_imitation, "pixels_fetch_reach": section_pixels_fetch_reach,
            "shift_speed": section_shift_speed, "encoder_speed": section_encoder_speed,
            "friction_contact": section_friction_contact,
            "fetch_reach_throughput": section_fetch_reach_throughput,
            "rl_demos_fetch": section_variants, "rl_demos_fetch_ablations": section_variants,
            "rl_demos_fetch_lam": section_variants, "rl_demos_fetch_ablations2": section_variants,
            "dqfd_classic": section_dqfd_classic,
            "gail_table": section_gail_table, "bc_table": section_gail_table,
            **{f"{table}-{env}{part}": section_table_partial if part else section_gail_table
               for table in ("gail_table", "bc_table") for env in ("hopper", "halfcheetah") for part in ("", "-partial")},
            "td3_hopper_peers": section_td3_hopper_peers,
            "config_throughput": section_config_throughput, "headline": section_headline,
            "ilqr_lqr": section_ilqr_lqr, "dr_robustness-cartpole": section_dr_robustness,
            "dr_robustness-hopper": section_dr_robustness, "dr_robustness-halfcheetah": section_dr_robustness,
            "residual_fetch": section_residual_fetch,
            "residual_fetch_why": section_residual_fetch,
            "td3_sb3_parity": section_td3_sb3_parity, "pets_oracle": section_pets_oracle, "ilqr-reacher": section_pets,
            "pets": section_pets, "pets-reacher": section_pets, "mbpo": section_pets,
            "mbpo-hopper": section_pets, "expert-hopper": section_expert, "expert-halfcheetah": section_expert,
            **{f"{name}-partial": section_partial for name in ("pets", "pets-reacher", "mbpo", "mbpo-hopper")}, **{name: section_pets for name in MBPO_LEAVE_ONE_OUT},
            "mbpo_model_rows-defaults": section_mbpo_model_rows, "mbpo_model_rows-paper_ip": section_mbpo_model_rows, "pets_model_throughput": section_pets_model_throughput,
            "rl_demos_fetch_dr": section_variants_grid, "pixels_pick_and_place": section_pixel_variants,
            "residual_physics": section_residual_physics, "dynamics_kstep": section_dynamics_kstep,
            "dynamics_kstep-train_mass": section_dynamics_kstep,
            "pixel_replay_memory": section_pixel_replay_memory, "hbc_table": section_hbc_table,
            "pixels_throughput-fetch_reach": section_pixels_throughput,
            "pixels_throughput-inverted_pendulum": section_pixels_throughput,
            **{f"exploration_{suite}": section_exploration
               for suite in ("mountain_car", "mountain_car-ppo", "mountain_car-ppo-separate", "mountain_car_continuous",
                             "gail_mountain_car", "gail_mountain_car-separate", "noisy_tv", "fetch_push")}}


# A MuJoCo imitation table under another name= (a variant, e.g. bc_table-hopper-noisy for expert_noise=):
# the same table, with the same paper's figure; its -partial stays a partial table.
VARIANT_OF_TABLE = re.compile(r"^(?P<table>(gail|bc)_table-(hopper|halfcheetah))(?P<variant>-(?!partial$)[\w.-]+?)?"
                              r"(?P<partial>-partial)?$")


def benchmark_kind(name: str) -> str:
    """The SECTIONS / REFERENCES key of a result's benchmark name."""
    if (m := VARIANT_OF_TABLE.match(name)) and m["variant"]:
        return m["table"] + (m["partial"] or "")
    return name


def render(found: dict[str, list[Path]]) -> str:
    lines = ["# Benchmark results", "",
             "Generated by `python scripts/bench/results_md.py` from the latest file of each benchmark in "
             "`bench/results/` (never edited by hand). Headline numbers follow issue 12's protocol: final "
             "performance over seeds, each seed scored by the mean of its last 3 evaluations, aggregated by "
             "the interquartile mean (IQM) with a bootstrap 95% interval (`lfd report`). Files from before the "
             "protocol (single seed, no commit recorded) are listed at the end.", ""]
    legacy, untabled = [], []
    for name, paths in sorted(found.items()):
        jsons = [p for p in paths if p.suffix == ".json"]
        if not jsons:
            continue
        latest = jsons[-1]
        d = json.loads(latest.read_text())
        commit = d.get("commit") or d.get("lfd_commit")
        kind = benchmark_kind(name)
        section = SECTIONS.get(kind)
        if commit is None:
            legacy.append(f"- `{latest.relative_to(ROOT)}`" + (f" (`{d['command']}`)" if d.get("command") else ""))
            continue
        if section is None:  # a result with provenance that has no table here yet
            untabled.append(f"- `{latest.relative_to(ROOT)}` (`{d.get('command', '?')}`, commit {commit})")
            continue
        machine = d.get("machine", {})
        lines += [f"## {name}", ""]
        try:
            lines += section(d)
        except (KeyError, TypeError) as exc:  # a result written by an older version of its script
            legacy.append(f"- `{latest.relative_to(ROOT)}` (older format: {exc})")
            lines.pop(), lines.pop()
            continue
        if kind in REFERENCES:
            lines += ["", f"Reference: {REFERENCES[kind]}."]
        lines += ["", f"Reproduce: `{portable(d.get('command', '?'))}` (commit {commit}"
                  + (", uncommitted changes" if d.get("tree_dirty") else "")
                  + f"; {machine.get('date', '?')}, {machine.get('cpus', '?')} CPUs, load average "
                  f"{machine.get('load_average', '?')}; file `{latest.relative_to(ROOT)}`)", ""]
    lines += section_mbpo_leave_one_out(found)
    if untabled:
        lines += ["## Other results", "", "Written with provenance; no table in this file yet (read the JSON).", "",
                  *untabled, ""]
    if legacy:
        lines += ["## Before the protocol", "", "Single-seed or hand-assembled results kept for their curves; "
                  "not headline numbers.", "", *legacy, ""]
    return "\n".join(lines)


def main() -> None:
    args = script_args()
    found = latest_files()
    if args.get("prune", "false") == "true":
        prune(found)
        found = latest_files()
    out = ROOT / "bench" / "RESULTS.md"
    out.write_text(render(found))
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
