"""SAC+HER training throughput on FetchReach-v4: lfd against stable-baselines3, side by side.

    python scripts/bench/fetch_reach_throughput.py [steps=3000] [repeats=3] [nets=64x64,256x256x256]
        [modes=sync,async] [raw_steps=3000]

Both sides run the same recipe (the RL Zoo's FetchReach SAC+HER: lr 1e-3, gamma 0.95, batch 256,
HER future k=4, 1000 random steps first, one update per env step, observations normalised) on one
torch thread, each in a fresh subprocess so neither's imports or thread pools touch the other. lfd and
SB3 runs alternate `repeats` times, so a slow spell on the machine hits both; medians are reported.

For each net size it reports
  * the raw env ceiling: random-action env steps/s with no learning at all;
  * lfd's training steps/s (env.vector_mode sync and async) and SB3's, after learning starts;
  * lfd / SB3, and each training rate as a fraction of the raw env ceiling.
For 256x256x256 it also checks whether lfd's update is compute-bound: the machine's 1-thread matmul
GFLOP/s against the GFLOP/s lfd's SAC update achieves (its matmul FLOPs counted analytically).

Targets: 64x64 lfd >= 2x SB3 (overhead-bound: the framework around the nets is what's measured);
256x256x256 lfd >= 1x SB3 (compute-bound: both sides mostly wait on the same matmuls).

Internal mode, used by the script itself: `fetch_reach_throughput.py _sb3 net=64x64 steps=3000`
trains SB3 once and prints one line `SB3_RESULT {json}`.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (SB3_TAG, best_seconds, metrics, raw_env_rate, run_lfd, sb3_child_result, script_args,  # noqa: E402
                    train_sps, write_result)

ENV_ID = "FetchReach-v4"
LEARNING_STARTS = 1000
BATCH = 256
LOG_EVERY = 500
# FetchReach sizes as lfd sees them: policy input = observation (10) ++ desired goal (3); 4-dim action.
OBS_DIM, ACT_DIM = 13, 4


def parse_net(net: str) -> list[int]:
    return [int(w) for w in net.split("x")]


def window_median(rates: list[float]) -> float:
    """The same statistic as common.train_sps: median of per-window rates, the first dropped."""
    return statistics.median(rates[1:] if len(rates) > 2 else rates)


# ------------------------------------------------------------------------------ raw env ceiling
def raw_env_sps(steps: int) -> float:
    """Random-action env steps/s (resets included): what training could reach with free updates."""
    return raw_env_rate(ENV_ID, steps)


# ------------------------------------------------------------------------------------------ lfd
def lfd_once(net: str, mode: str, steps: int, runs_root: Path) -> dict:
    model = ["model=mlp_small"] if net == "64x64" else [f"model.hidden=[{','.join(map(str, parse_net(net)))}]"]
    run = run_lfd(["algo=sac_her", "env=fetch_reach", *model, f"algo.batch_size={BATCH}",
                   f"trainer.total_steps={steps}", f"algo.learning_starts={LEARNING_STARTS}",
                   "trainer.eval_every=0", f"trainer.log_every={LOG_EVERY}",
                   f"trainer.checkpoint_every={steps}", "threads=1", f"env.vector_mode={mode}",
                   # Only the final evaluation runs (eval_every=0), outside the timed windows; one
                   # episode keeps the wall time of each repeat down without touching the measurement.
                   "trainer.eval_episodes=1"], runs_root)
    rows = [m for m in metrics(run) if "sps" in m]
    # Whole-span rate after learning starts, the same statistic SB3's callback gives (for a
    # like-for-like check of the windowed median, which is the headline number).
    start = [m for m in rows if m.get("updates", 0) == 0][-1]
    end = rows[-1]
    overall = (end["step"] - start["step"]) / (end["wall_time"] - start["wall_time"])
    return {"sps": train_sps(run), "sps_overall": overall}


# ------------------------------------------------------------------------------------------ SB3
def sb3_once(net: str, steps: int) -> dict:
    """Train SB3 in a fresh interpreter (this script's `_sb3` mode) and read its result line."""
    return sb3_child_result(__file__, [f"net={net}", f"steps={steps}"])


def sb3_child(net: str, steps: int) -> None:
    """Body of the `_sb3` mode: one SB3 SAC+HER run with the RL Zoo's FetchReach settings."""
    import gymnasium as gym
    import gymnasium_robotics
    import torch
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)  # as lfd's threads=1
    gym.register_envs(gymnasium_robotics)

    class Timer(BaseCallback):
        """perf_counter at learning_starts, every LOG_EVERY steps after it, and when training ends.

        _on_step runs after each env step; SB3 trains after each one-step rollout once
        num_timesteps > learning_starts, so the span from step 1000 to _on_training_end holds
        exactly the (steps - 1000) training iterations, each an env step plus a gradient step.
        """

        def __init__(self):
            super().__init__()
            self.marks: list[tuple[int, float]] = []

        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n >= LEARNING_STARTS and n % LOG_EVERY == 0:
                self.marks.append((n, time.perf_counter()))
            return True

        def _on_training_end(self) -> None:
            self.marks.append((self.num_timesteps, time.perf_counter()))

    # VecNormalize(norm_obs) as in the RL Zoo's FetchReach config (lfd normalises observations too);
    # rewards are left alone, as lfd does.
    env = VecNormalize(DummyVecEnv([lambda: gym.make(ENV_ID)]), norm_obs=True, norm_reward=False)
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
                learning_rate=1e-3, gamma=0.95, batch_size=BATCH, buffer_size=1_000_000,
                learning_starts=LEARNING_STARTS, train_freq=1, gradient_steps=1,
                policy_kwargs=dict(net_arch=parse_net(net)), seed=0, device="cpu", verbose=0)
    timer = Timer()
    model.learn(total_timesteps=steps, callback=timer)
    (n0, t0), (n1, t1) = timer.marks[0], timer.marks[-1]
    # Per-window rates too, so SB3 can also be read with lfd's windowed-median statistic.
    # The final mark (training end) can share its step with the last _on_step mark: skip empty windows.
    windows = [(b[0] - a[0]) / (b[1] - a[1]) for a, b in zip(timer.marks, timer.marks[1:]) if b[0] > a[0]]
    print(SB3_TAG + json.dumps({"sps": (n1 - n0) / (t1 - t0), "sps_windows": window_median(windows),
                                "threads": torch.get_num_threads()}), flush=True)


# ----------------------------------------------------------------------------- compute-bound check
def linear_flops(dims: list[int], batch: int, input_grad_first: bool) -> dict:
    """Matmul FLOPs of one MLP with layer sizes dims[0..L]: forward, weight grads, input grads.

    A (B x m) @ (m x n) product costs 2 B m n. Backward repeats it twice per layer (grad wrt the
    weights, grad wrt the layer's input), except the first layer's input grad when the network's
    input needs no gradient. Elementwise work (activations, Adam, polyak, the normaliser) is not
    counted: it is memory-bound and small next to the matmuls at this size.
    """
    per_layer = [2 * batch * a * b for a, b in zip(dims, dims[1:])]
    fwd = sum(per_layer)
    return {"fwd": fwd, "wgrad": fwd, "igrad": fwd if input_grad_first else fwd - per_layer[0]}


def sac_update_flops(hidden: list[int], batch: int = BATCH) -> dict:
    """Matmul FLOPs of one lfd SAC update (lfd.algos.sac.SAC.update), counted term by term."""
    actor_dims = [OBS_DIM, *hidden, 2 * ACT_DIM]  # mean and log-std per action dim
    critic_dims = [OBS_DIM + ACT_DIM, *hidden, 1]
    a_data = linear_flops(actor_dims, batch, input_grad_first=False)  # actor on replay obs
    c_data = linear_flops(critic_dims, batch, input_grad_first=False)  # critic on replay (obs, action)
    # In the actor loss the critic's input holds the actor's action, so its first layer needs input grads.
    c_act = linear_flops(critic_dims, batch, input_grad_first=True)
    parts = {
        # no_grad target: a' ~ pi(s'), then both target critics on (s', a').
        "target": a_data["fwd"] + 2 * c_data["fwd"],
        # both critics forward and backward (weights, and inputs of all but the first layer).
        "critic_loss": 2 * (c_data["fwd"] + c_data["wgrad"] + c_data["igrad"]),
        # actor forward, both critics forward, back through the critics to the action (input grads
        # only: step_on asks autograd for the actor's parameters alone), then actor backward.
        "actor_loss": a_data["fwd"] + 2 * (c_act["fwd"] + c_act["igrad"]) + a_data["wgrad"] + a_data["igrad"],
    }
    parts["total"] = sum(parts.values())
    return parts


def compute_check(hidden: list[int]) -> dict:
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(0)
    # The machine's peak: the shapes the update multiplies, as plain mm and as the batched
    # (twin-critic) baddbmm lfd uses; the best is taken as this core's attainable matmul rate.
    shapes = {"mm 256x256 @ 256x256": (256, 256, 256, 1), "mm 256x512 @ 512x256": (256, 512, 256, 1),
              "bmm 2x(256x256 @ 256x256)": (256, 256, 256, 2)}
    matmul = {}
    for name, (m, k, n, groups) in shapes.items():
        if groups == 1:
            a, b, c = torch.randn(m, k), torch.randn(k, n), torch.empty(m, n)
            fn = lambda a=a, b=b, c=c: torch.mm(a, b, out=c)  # noqa: E731
        else:
            a, b, c = torch.randn(groups, m, k), torch.randn(groups, k, n), torch.empty(groups, m, n)
            fn = lambda a=a, b=b, c=c: torch.bmm(a, b, out=c)  # noqa: E731
        for _ in range(20):
            fn()
        best, _ = best_seconds(fn, calls=100, rounds=7)
        matmul[name] = 2 * groups * m * k * n / best / 1e9
    peak = max(matmul.values())

    from omegaconf import OmegaConf

    from lfd.algos.sac import SAC
    from lfd.config import ModelConfig, SACConfig
    from lfd.data.storage import Batch
    from lfd.models.normalizer import RunningNormalizer

    cfg = OmegaConf.structured(SACConfig)
    model_cfg = OmegaConf.structured(ModelConfig)
    model_cfg.hidden = list(hidden)
    agent = SAC(cfg, model_cfg, OBS_DIM, ACT_DIM, RunningNormalizer(OBS_DIM), torch.device("cpu"))
    batch = Batch(torch.randn(BATCH, OBS_DIM), torch.rand(BATCH, ACT_DIM) * 2 - 1, torch.randn(BATCH),
                  torch.randn(BATCH, OBS_DIM), torch.zeros(BATCH))
    for _ in range(10):  # warm-up: allocator, autograd graph caches
        agent.update(batch)
    best, median = best_seconds(lambda: agent.update(batch), calls=20, rounds=5)
    flops = sac_update_flops(hidden)
    achieved = flops["total"] / best / 1e9
    return {"hidden": hidden, "matmul_gflops": matmul, "peak_gflops": peak,
            "update_ms_best": best * 1e3, "update_ms_median": median * 1e3,
            "update_gflop": {k: v / 1e9 for k, v in flops.items()},
            "update_gflops": achieved, "fraction_of_peak": achieved / peak,
            # The update alone bounds training: env steps/s can't exceed 1 / update time.
            "update_bound_sps": 1.0 / best}


# ------------------------------------------------------------------------------------------ main
def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "_sb3":
        args = dict(a.split("=", 1) for a in sys.argv[2:])
        sb3_child(args["net"], int(args["steps"]))
        return
    args = script_args()
    steps, repeats = int(args.get("steps", 3000)), int(args.get("repeats", 3))
    nets = args.get("nets", "64x64,256x256x256").split(",")
    modes = args.get("modes", "sync,async").split(",")
    raw_steps = int(args.get("raw_steps", 3000))
    if steps < LEARNING_STARTS + LOG_EVERY:
        sys.exit(f"steps must be at least {LEARNING_STARTS + LOG_EVERY} (learning_starts + one log window)")

    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for net in nets:
            raw = raw_env_sps(raw_steps)
            print(f"[{net}] raw env ceiling: {raw:.0f} steps/s", flush=True)
            lfd = {mode: [] for mode in modes}
            sb3 = []
            for r in range(repeats):
                # Alternate lfd and SB3 within each repeat so drifts in machine load hit both sides.
                for mode in modes:
                    lfd[mode].append(lfd_once(net, mode, steps, Path(tmp) / f"{net}-{mode}-{r}"))
                    print(f"[{net}] repeat {r + 1}/{repeats} lfd {mode}: {lfd[mode][-1]['sps']:.1f} steps/s "
                          f"(whole span {lfd[mode][-1]['sps_overall']:.1f})", flush=True)
                sb3.append(sb3_once(net, steps))
                print(f"[{net}] repeat {r + 1}/{repeats} sb3: {sb3[-1]['sps']:.1f} steps/s "
                      f"(windowed {sb3[-1]['sps_windows']:.1f})", flush=True)
            sb3_med = statistics.median(x["sps"] for x in sb3)
            out = {"raw_env_sps": raw,
                   "sb3": {"sps": sb3_med, "sps_windows": statistics.median(x["sps_windows"] for x in sb3),
                           "runs": sb3, "fraction_of_raw": sb3_med / raw},
                   "lfd": {}}
            for mode in modes:
                med = statistics.median(x["sps"] for x in lfd[mode])
                out["lfd"][mode] = {"sps": med, "sps_overall": statistics.median(x["sps_overall"] for x in lfd[mode]),
                                    "runs": lfd[mode], "ratio_vs_sb3": med / sb3_med, "fraction_of_raw": med / raw}
            if net == "256x256x256":
                out["compute_check"] = compute_check(parse_net(net))
            results[net] = out

    print_table(results, steps, repeats)
    targets = {"64x64": "lfd >= 2x SB3 training steps/s", "256x256x256": "lfd >= 1x SB3 training steps/s"}
    met = {net: {mode: r["lfd"][mode]["ratio_vs_sb3"] >= (2.0 if net == "64x64" else 1.0) for mode in r["lfd"]}
           for net, r in results.items() if net in targets}
    write_result("fetch_reach_throughput", {
        "benchmark": "fetch_reach_throughput", "env": ENV_ID, "steps": steps, "repeats": repeats,
        "learning_starts": LEARNING_STARTS, "batch_size": BATCH, "threads": 1,
        "statistic": "lfd: median of per-window (500-step) rates after learning starts (common.train_sps); "
                     "sb3: (steps - learning_starts) / time from learning_starts to training end; "
                     "both medians over repeats",
        "targets": targets, "targets_met": met, "results": results})


def print_table(results: dict, steps: int, repeats: int) -> None:
    print(f"\nFetchReach-v4 SAC+HER, {steps} steps ({LEARNING_STARTS} random first), batch {BATCH}, "
          f"1 torch thread, medians of {repeats}")
    print(f"{'net':<12} {'side':<10} {'train sps':>10} {'alt stat':>9} {'vs SB3':>7} {'of raw':>7}")
    for net, r in results.items():
        raw = r["raw_env_sps"]
        print(f"{net:<12} {'raw env':<10} {raw:>10.0f} {'':>9} {'':>7} {'1.00':>7}")
        for mode, x in r["lfd"].items():
            print(f"{'':<12} {'lfd ' + mode:<10} {x['sps']:>10.1f} {x['sps_overall']:>9.1f} "
                  f"{x['ratio_vs_sb3']:>6.2f}x {x['fraction_of_raw']:>7.3f}")
        s = r["sb3"]
        print(f"{'':<12} {'sb3':<10} {s['sps']:>10.1f} {s['sps_windows']:>9.1f} {'1.00x':>7} "
              f"{s['fraction_of_raw']:>7.3f}")
    print("(train sps: lfd windowed median, SB3 whole span after learning starts; alt stat: the other "
          "statistic for each side)")
    for net, r in results.items():
        c = r.get("compute_check")
        if not c:
            continue
        print(f"\ncompute-bound check, {net}, 1 thread:")
        for name, g in c["matmul_gflops"].items():
            print(f"  {name:<28} {g:7.1f} GFLOP/s")
        u = c["update_gflop"]
        print(f"  lfd SAC update: {c['update_ms_best']:.2f} ms best ({c['update_ms_median']:.2f} median), "
              f"{u['total']:.3f} GFLOP (target {u['target']:.3f}, critic {u['critic_loss']:.3f}, "
              f"actor {u['actor_loss']:.3f})")
        print(f"  achieved {c['update_gflops']:.1f} GFLOP/s = {c['fraction_of_peak']:.0%} of the "
              f"{c['peak_gflops']:.1f} GFLOP/s matmul peak; update alone bounds training at "
              f"{c['update_bound_sps']:.0f} steps/s")


if __name__ == "__main__":
    main()
