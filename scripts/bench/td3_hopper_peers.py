"""lfd's TD3 against stable-baselines3's TD3 on Hopper-v5: same hyperparameters, same evaluator, side by side.

    python scripts/bench/td3_hopper_peers.py [seeds=0,1,2] [steps=300000] [eval_every=10000] [eval_episodes=10]
    python scripts/bench/td3_hopper_peers.py collect=true [seeds=...]   # the curves so far, from bench/work

Issue 12 found lfd's TD3 and SAC sitting near a return of 330 for 70-130k steps on Hopper with no
peer beside them. Both sides here use the common MuJoCo recipe (nets [256, 256], Adam 3e-4, batch
256, gamma 0.99, tau 0.005, policy delay 2, target noise 0.2 clipped at 0.5, Gaussian exploration
noise 0.1, 10,000 uniform random steps first, one update per env step, a 1M replay) on one torch
thread, and evaluate `eval_episodes` deterministic episodes every `eval_every` env steps on the same
episode seeds (lfd's evaluation seeds: seed + 1,000,000 + i). For each seed the two sides run at the
same time (two processes: this machine's two cores), so a slow spell hits both.

The lfd run lives in bench/work/td3_hopper_peers/lfd-s<seed>/ (checkpointed every 25k steps, so
`lfd train resume=<run dir>` continues it); SB3 appends each evaluation to
bench/work/td3_hopper_peers/sb3-s<seed>.jsonl as it goes and saves its model and replay buffer
every 25k steps to sb3-s<seed>-checkpoint/, so rerunning the script continues both sides where a
session's end stopped them (SB3's exploration-noise RNG restarts from the seed on resume). `collect=true` writes the result from
whatever those hold (a run the session's end cut short is reported as partial, with its last step).
Headline: per side, the IQM over seeds of the mean of each seed's last 3 evaluations, with a
bootstrap 95% interval (lfd.report.stats, the statistics `lfd report` uses). Beside it: each seed's
first evaluation at >= 1000 (when it left the ~330 plateau where Hopper policies stand still), and
exact one-sided Mann-Whitney p-values that lfd's final scores are lower and its escapes later.

Internal mode: `td3_hopper_peers.py _sb3 seed=S steps=N eval_every=E eval_episodes=K` trains SB3 once.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, eval_curve, script_args, write_result  # noqa: E402

EVAL_SEED_OFFSET = 1_000_000  # lfd.loops.base.EVAL_SEED_OFFSET
WORK = ROOT / "bench" / "work" / "td3_hopper_peers"
LAST_K = 3
ESCAPE = 1000.0  # an eval return that says a seed has left the ~330 standing plateau (issue 12)
CHECKPOINT_EVERY = 25_000  # both sides checkpoint this often (lfd: trainer.checkpoint_every)
LFD = ["algo=td3", "env=hopper", "model=mlp", "algo.learning_starts=10000", "algo.batch_size=256",
       "algo.actor_lr=3e-4", "algo.critic_lr=3e-4", "algo.gamma=0.99", "algo.tau=0.005", "algo.policy_delay=2",
       "algo.target_noise=0.2", "algo.target_noise_clip=0.5", "algo.exploration_noise=0.1",
       "algo.replay.capacity=1000000", "threads=1"]


def sb3_child(seed: int, steps: int, eval_every: int, episodes: int) -> None:
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    torch.set_num_threads(1)
    out, saved = WORK / f"sb3-s{seed}.jsonl", WORK / f"sb3-s{seed}-checkpoint"
    eval_env = gym.make("Hopper-v5")

    def evaluate(model) -> float:
        returns = []
        for i in range(episodes):
            obs, _ = eval_env.reset(seed=seed + EVAL_SEED_OFFSET + i)
            done, total = False, 0.0
            while not done:
                action, _ = model.predict(obs, deterministic=True)
                obs, reward, term, trunc, _ = eval_env.step(action)
                total += float(reward)
                done = term or trunc
            returns.append(total)
        return float(np.mean(returns))

    class Evaluator(BaseCallback):
        def __init__(self):
            super().__init__()
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                row = {"step": self.num_timesteps, "wall_time": wall_before + time.perf_counter() - self.t0,
                       "eval/return": evaluate(self.model)}
                with open(out, "a") as f:
                    f.write(json.dumps(row) + "\n")
            if self.num_timesteps % CHECKPOINT_EVERY == 0:  # model and replay, so a later session continues
                saved.mkdir(exist_ok=True)
                self.model.save(saved / "model.zip")
                self.model.save_replay_buffer(saved / "replay.pkl")
                (saved / "step").write_text(str(self.num_timesteps))
            return True

    env = gym.make("Hopper-v5")
    if (saved / "step").exists():  # continue from the last checkpoint; evaluations after it are redone
        done_steps = int((saved / "step").read_text())
        model = TD3.load(saved / "model.zip", env=env, device="cpu")
        model.load_replay_buffer(saved / "replay.pkl")
        rows = [json.loads(line) for line in out.read_text().splitlines() if line.strip()] if out.exists() else []
        rows = [r for r in rows if r["step"] <= done_steps]
        out.write_text("".join(json.dumps(r) + "\n" for r in rows))
        wall_before = rows[-1]["wall_time"] if rows else 0.0
    else:
        done_steps, wall_before = 0, 0.0
        out.write_text("")
        model = TD3("MlpPolicy", env, learning_rate=3e-4, buffer_size=1_000_000, learning_starts=10_000,
                    batch_size=256, tau=0.005, gamma=0.99, train_freq=1, gradient_steps=1, policy_delay=2,
                    target_policy_noise=0.2, target_noise_clip=0.5,
                    action_noise=NormalActionNoise(np.zeros(3), 0.1 * np.ones(3)),
                    policy_kwargs=dict(net_arch=[256, 256]), seed=seed, device="cpu")
    if done_steps < steps:
        model.learn(total_timesteps=steps - done_steps, callback=Evaluator(), reset_num_timesteps=done_steps == 0)


def lfd_run_dir(seed: int) -> Path | None:
    runs = sorted((WORK / f"lfd-s{seed}").glob("td3/hopper/*/run.json"))
    return runs[-1].parent if runs else None


def start_lfd(seed: int, steps: int, eval_every: int, episodes: int) -> subprocess.Popen:
    existing = lfd_run_dir(seed)
    if existing is not None:  # continue the run a previous session started
        args = [f"resume={existing}", f"trainer.total_steps={steps}"]
    else:
        args = [*LFD, f"seed={seed}", f"trainer.total_steps={steps}", f"trainer.eval_every={eval_every}",
                f"trainer.eval_episodes={episodes}", "trainer.log_every=5000", "trainer.checkpoint_every=25000",
                f"runs_root={WORK / f'lfd-s{seed}'}"]
    cmd = [sys.executable, "-m", "cli.main", "train", *args, "logger.live=plain", "logger.tensorboard=false"]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=open(WORK / f"lfd-s{seed}.log", "a"))


def start_sb3(seed: int, steps: int, eval_every: int, episodes: int) -> subprocess.Popen:
    cmd = [sys.executable, str(Path(__file__).resolve()), "_sb3", f"seed={seed}", f"steps={steps}",
           f"eval_every={eval_every}", f"eval_episodes={episodes}"]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=open(WORK / f"sb3-s{seed}.log", "a"))


def curves(seeds: list[int]) -> dict:
    out = {"lfd": {}, "sb3": {}}
    for seed in seeds:
        run = lfd_run_dir(seed)
        if run is not None and (run / "metrics.jsonl").exists():
            status = json.loads((run / "run.json").read_text()).get("status")
            out["lfd"][seed] = {"curve": eval_curve(run), "status": status,
                                "run_dir": str(run.relative_to(ROOT))}
        sb3 = WORK / f"sb3-s{seed}.jsonl"
        if sb3.exists() and sb3.read_text().strip():
            rows = [json.loads(line) for line in sb3.read_text().splitlines() if line.strip()]
            out["sb3"][seed] = {"curve": [(r["step"], r["wall_time"], r["eval/return"]) for r in rows]}
    return out


def summarise(found: dict, steps: int) -> dict:
    import numpy as np

    from lfd.report.stats import bootstrap_ci, iqm

    summary = {}
    for side, per_seed in found.items():
        finals = {s: float(np.mean([v for _, _, v in r["curve"][-LAST_K:]])) for s, r in per_seed.items() if r["curve"]}
        last_steps = {s: r["curve"][-1][0] for s, r in per_seed.items() if r["curve"]}
        if not finals:
            continue
        values = np.array(list(finals.values()))
        lo, hi = bootstrap_ci(values)
        summary[side] = {"final_mean_last3": finals, "last_step": last_steps, "iqm": iqm(values),
                         "iqm_ci": [lo, hi], "complete": all(v >= steps for v in last_steps.values()),
                         # when each seed left the ~330 plateau issue 12 found (None: never)
                         "first_step_at_escape": {s: next((step for step, _, v in r["curve"] if v >= ESCAPE), None)
                                                  for s, r in per_seed.items()}}
        print(f"{side}: IQM of the last {LAST_K} evaluations over seeds {sorted(finals)}: {iqm(values):.0f} "
              f"[{lo:.0f}, {hi:.0f}]; last steps {last_steps}", flush=True)
    if "lfd" in summary and "sb3" in summary:
        summary["ratio_lfd_over_sb3"] = summary["lfd"]["iqm"] / summary["sb3"]["iqm"]
        print(f"lfd / SB3 IQM: {summary['ratio_lfd_over_sb3']:.2f}")
        summary["lfd_below_sb3_p"] = one_sided_p(summary, "final_mean_last3", lower_is_worse=True)
        summary["lfd_escapes_later_p"] = one_sided_p(summary, "first_step_at_escape", lower_is_worse=False)
        print(f"one-sided exact Mann-Whitney p: lfd's final scores below SB3's {summary['lfd_below_sb3_p']:.3f}; "
              f"lfd leaves the plateau (first eval >= {ESCAPE:.0f}) later {summary['lfd_escapes_later_p']:.3f}")
    return summary


def one_sided_p(summary: dict, key: str, lower_is_worse: bool) -> float:
    """Exact one-sided Mann-Whitney U p-value that lfd's per-seed ``key`` is worse than SB3's (finals:
    lower; escape steps: higher, a seed that never escaped counting as the latest)."""
    from scipy.stats import mannwhitneyu

    def values(side):
        return [float("inf") if v is None else v for v in summary[side][key].values()]

    return float(mannwhitneyu(values("lfd"), values("sb3"), alternative="less" if lower_is_worse else "greater",
                              method="exact").pvalue)


def main() -> None:
    args = script_args([a for a in sys.argv[1:] if a != "_sb3"])
    steps, eval_every = int(args.get("steps", 300_000)), int(args.get("eval_every", 10_000))
    episodes = int(args.get("eval_episodes", 10))
    if sys.argv[1:2] == ["_sb3"]:
        sb3_child(int(args["seed"]), steps, eval_every, episodes)
        return
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    sys.path.insert(0, str(ROOT))
    WORK.mkdir(parents=True, exist_ok=True)
    if args.get("collect", "false") != "true":
        for seed in seeds:  # both sides of one seed at once: two processes, two cores
            procs = [start_lfd(seed, steps, eval_every, episodes), start_sb3(seed, steps, eval_every, episodes)]
            codes = [p.wait() for p in procs]
            if any(codes):
                print(f"seed {seed}: exit codes lfd {codes[0]}, sb3 {codes[1]} (logs in {WORK})", flush=True)
    found = curves(seeds)
    for side, per_seed in found.items():
        for seed, r in per_seed.items():
            print(f"{side} s{seed}: " + " ".join(f"{s // 1000}k:{v:.0f}" for s, _, v in r["curve"]), flush=True)
    write_result("td3_hopper_peers", {"env": "Hopper-v5", "steps": steps, "eval_every": eval_every,
                                      "eval_episodes": episodes, "seeds": seeds, "lfd_overrides": LFD,
                                      "headline": f"IQM over seeds of the mean of the last {LAST_K} evaluations",
                                      "summary": summarise(found, steps), "curves": found})


if __name__ == "__main__":
    main()
