"""Known-dynamics control (dynamics=true): iLQR swinging Pendulum-v1 up, LQR's region of attraction.

    python scripts/bench/ilqr_lqr.py [horizon=120] [mpc_horizons=25,40,50] [roa_states=50]
        [roa_scales=0.05,0.1,0.2,0.3,0.5,0.75,1.0] [roa_steps=1000] [cli_episodes=10] [seed=0]

1. iLQR from hanging at rest (theta = pi, theta_dot = 0) on lfd's model of Pendulum-v1, with its
   cost (-reward: wrapped angle^2 + 0.1 theta_dot^2 + 0.001 u^2, and the last state's angle and
   speed terms once more):
   - one open-loop solve over ``horizon`` steps from controls drawn uniformly in [-1, 1] (as the
     reference's example starts): iterations, cost before and after, final angle;
   - MPC in the real env for one episode (200 steps) per horizon in ``mpc_horizons``: return,
     final angle, wall ms per MPC step, iLQR iterations per step;
   - `lfd train algo=ilqr env=pendulum` as typed: its evaluation from Pendulum's random starts.
   The reference, anassinator/ilqr's pendulum example (as the issue quotes it): 166 iterations,
   cost 1632 -> 706, final angle 0.043 rad at dt 0.02, N 300 (6 s). What differs: that model has
   the state (sin, cos, theta_dot) with its own Q and R, g = 9.80665, a tanh-squashed torque in
   [-1, 1] and no speed limit; lfd plans on Pendulum-v1 itself (g = 10, torque clipped to [-2, 2],
   speed to [-8, 8]) at its dt of 0.05 s, so 6 s is horizon=120, and the costs are on another
   scale (only iterations and the final angle compare).
2. LQR's region of attraction on InvertedDoublePendulum-v5: for each perturbation size s, the
   share of ``roa_states`` initial states (upright, with qpos and qvel each offset by U(-s, s))
   from which the LQR controller keeps the pendulum up (no termination) for ``roa_steps`` steps.
   The env's own resets use s = 0.1 on qpos (and N(0, 0.1) on qvel).

One process, a few minutes at most on one core.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, script_args, write_result  # noqa: E402

sys.path.insert(0, str(ROOT))
REFERENCE = {"source": "anassinator/ilqr examples/pendulum (as quoted in issue 15)", "iterations": 166,
             "cost_before": 1632, "cost_after": 706, "final_angle": 0.043, "dt": 0.02, "steps": 300}


def wrapped(theta: float) -> float:
    return float((theta + np.pi) % (2 * np.pi) - np.pi)


def pendulum():
    import gymnasium as gym

    from lfd.config import TrueDynamicsConfig
    from lfd.dynamics import build_dynamics

    env = gym.make("Pendulum-v1")
    env.reset(seed=0)
    return env, build_dynamics(TrueDynamicsConfig(), env)


def open_loop_swing_up(horizon: int, seed: int) -> dict:
    from lfd.algos.ilqr import solve
    from lfd.algos.planning import build_cost
    from lfd.config import ILQRConfig

    _, dynamics = pendulum()
    cfg = ILQRConfig()
    cost = build_cost(cfg, dynamics, cfg.terminal_weight)
    guess = np.random.default_rng(seed).uniform(-1, 1, (horizon, 1))
    start = time.perf_counter()
    solution = solve(dynamics, cost, np.array([np.pi, 0.0]), guess, cfg, max_iterations=1000)
    wall = time.perf_counter() - start
    final = solution.states[-1]
    return {"horizon": horizon, "seconds": horizon * dynamics.dt, "iterations": solution.iterations,
            "converged": solution.converged, "cost_before": solution.costs[0], "cost_after": solution.costs[-1],
            "final_angle": abs(wrapped(final[0])), "final_speed": float(final[1]),
            "monotone": all(b < a for a, b in zip(solution.costs, solution.costs[1:])), "wall_s": wall}


def mpc_from_hanging(horizon: int) -> dict:
    from lfd.algos.ilqr import ILQR
    from lfd.config import ILQRConfig
    from lfd.policy import PlanningPolicy

    env, dynamics = pendulum()
    env.unwrapped.state = np.array([np.pi, 0.0])
    policy = PlanningPolicy(ILQR(ILQRConfig(horizon=horizon), dynamics), env)
    obs, total, ms, iterations = env.unwrapped._get_obs(), 0.0, [], []
    for _ in range(200):
        obs, reward, *_ = env.step(policy.act(obs))
        total += float(reward)
        ms.append(policy.planner.metrics["plan_ms"])
        iterations.append(policy.planner.metrics["iterations"])
    theta, speed = env.unwrapped.state
    return {"horizon": horizon, "return": total, "final_angle": abs(wrapped(theta)), "final_speed": float(speed),
            "ms_per_step_mean": float(np.mean(ms)), "ms_per_step_median": float(np.median(ms)),
            "iterations_per_step": float(np.mean(iterations))}


def cli_pendulum(episodes: int) -> dict:
    import json
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "cli.main", "train", "algo=ilqr", "env=pendulum", f"runs_root={tmp}",
               f"trainer.eval_episodes={episodes}", "logger.live=plain", "logger.tensorboard=false"]
        start = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise SystemExit(proc.stderr[-2000:])
        (run_json,) = Path(tmp).rglob("run.json")
        rows = [json.loads(line) for line in (run_json.parent / "metrics.jsonl").read_text().splitlines()]
    final = rows[-1]
    return {"command": "lfd train algo=ilqr env=pendulum", "eval_episodes": episodes, "wall_s": wall,
            "eval_return": final["eval/return"], "eval_return_std": final["eval/return_std"],
            "eval_plan_ms": final["eval/plan_ms"], "eval_iterations": final["eval/iterations"]}


def lqr_region_of_attraction(scales: list[float], states: int, steps: int, seed: int) -> dict:
    import gymnasium as gym

    from lfd.algos.lqr import LQR
    from lfd.config import LQRConfig, TrueDynamicsConfig
    from lfd.dynamics import build_dynamics
    from lfd.policy import PlanningPolicy

    env = gym.make("InvertedDoublePendulum-v5", max_episode_steps=steps)
    dynamics = build_dynamics(TrueDynamicsConfig(), env)
    planner = LQR(LQRConfig(), dynamics)
    policy = PlanningPolicy(planner, env)
    rng = np.random.default_rng(seed)
    nq, nv = env.unwrapped.model.nq, env.unwrapped.model.nv
    out, ms = {}, []
    for scale in scales:
        held = 0
        for _ in range(states):
            env.reset(seed=int(rng.integers(1 << 30)))
            env.unwrapped.set_state(env.unwrapped.init_qpos + rng.uniform(-scale, scale, nq),
                                    env.unwrapped.init_qvel + rng.uniform(-scale, scale, nv))
            obs, length, terminated, truncated = env.unwrapped._get_obs(), 0, False, False
            while not (terminated or truncated):
                obs, _, terminated, truncated, _ = env.step(policy.act(obs))
                ms.append(planner.metrics["plan_ms"])
                length += 1
            held += int(not terminated and length == steps)
        out[str(scale)] = held / states
        print(f"LQR InvertedDoublePendulum-v5: perturbation U(-{scale}, {scale}): held {held}/{states} "
              f"for {steps} steps", flush=True)
    return {"env": "InvertedDoublePendulum-v5", "states_per_scale": states, "steps": steps,
            "perturbation": "qpos and qvel each + U(-s, s) about upright at rest", "held_fraction": out,
            "K": np.round(planner.gain, 4).tolist(), "ms_per_step_mean": float(np.mean(ms))}


def main() -> None:
    args = script_args()
    seed = int(args.get("seed", 0))
    open_loop = open_loop_swing_up(int(args.get("horizon", 120)), seed)
    print(f"iLQR open loop, Pendulum-v1 from hanging, {open_loop['horizon']} steps ({open_loop['seconds']:.1f} s): "
          f"{open_loop['iterations']} iterations, cost {open_loop['cost_before']:.1f} -> {open_loop['cost_after']:.1f} "
          f"(monotone: {open_loop['monotone']}), final angle {open_loop['final_angle']:.3f} rad, "
          f"{open_loop['wall_s']:.2f} s", flush=True)
    mpc = [mpc_from_hanging(int(h)) for h in args.get("mpc_horizons", "25,40,50").split(",")]
    for m in mpc:
        print(f"iLQR MPC, Pendulum-v1 from hanging, horizon {m['horizon']}: return {m['return']:.1f}, final angle "
              f"{m['final_angle']:.3f} rad, {m['ms_per_step_mean']:.2f} ms per step (median "
              f"{m['ms_per_step_median']:.2f}), {m['iterations_per_step']:.2f} iterations per step", flush=True)
    cli = cli_pendulum(int(args.get("cli_episodes", 10)))
    print(f"{cli['command']}: eval return {cli['eval_return']:.1f} +- {cli['eval_return_std']:.1f} over "
          f"{cli['eval_episodes']} random starts, {cli['eval_plan_ms']:.2f} ms per step ({cli['wall_s']:.0f} s)",
          flush=True)
    scales = [float(s) for s in args.get("roa_scales", "0.05,0.1,0.2,0.3,0.5,0.75,1.0").split(",")]
    roa = lqr_region_of_attraction(scales, int(args.get("roa_states", 50)), int(args.get("roa_steps", 1000)), seed)
    print(f"LQR K = {roa['K']}, {roa['ms_per_step_mean']:.3f} ms per step", flush=True)
    write_result("ilqr_lqr", {"ilqr_open_loop": open_loop, "ilqr_mpc_from_hanging": mpc, "ilqr_cli": cli,
                              "lqr_region_of_attraction": roa, "reference": REFERENCE})


if __name__ == "__main__":
    main()
