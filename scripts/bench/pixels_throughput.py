"""Issue 17's first measurement: what pixels cost against state on InvertedPendulum-v5 (or FetchReach-v4).

    MUJOCO_GL=egl python scripts/bench/pixels_throughput.py [env=inverted_pendulum|fetch_reach] [steps=3000]
        [render_steps=2000] [size=84] [device=cpu] [learning_starts=500] [log_every=500]

Two numbers, each for env.obs=pixels and env.obs=state, and their ratio (pixels / state):

1. rendering: env steps/s of one env stepped with random actions (no learning), i.e. frames/s of
   MuJoCo's offscreen renderer at ``size`` x ``size`` with 3 stacked frames, against plain stepping;
2. training: the median env steps/s `lfd train algo=sac` logs after learning starts (1 torch thread,
   only the final evaluation, no checkpoints), model=cnn on pixels and model=mlp on state, with
   ``algo.learning_starts=500`` and ``steps`` env steps each (smoke runs may lower learning_starts and
   log_every; the median is over the log lines after learning starts). On ``env=fetch_reach`` it is
   algo=sac_her (goals kept as vectors beside the frames, from Fetch's external_camera_0), and the
   state side uses model=mlp_small (the 64x64 nets of the Zoo recipe lfd's FetchReach runs use).

Run it on a quiet machine: the result records the load average before and after (a busy core
halves the numbers). Results go to bench/results/pixels_throughput-<env>-*.json.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, run_lfd, script_args, train_sps, write_result  # noqa: E402

# env group -> (gymnasium id, algo, the state side's model)
ENVS = {"inverted_pendulum": ("InvertedPendulum-v5", "sac", "mlp"),
        "fetch_reach": ("FetchReach-v4", "sac_her", "mlp_small")}


def render_rate(env_id: str, obs: str, steps: int, size: int) -> float:
    """Env steps/s of one env under random actions (pixels: each step renders a frame)."""
    from omegaconf import OmegaConf

    from lfd.envs.make import make_env

    cfg = OmegaConf.create({"id": env_id, "kwargs": {}, "max_episode_steps": None, "obs": obs,
                            "pixels": {"width": size, "height": size, "camera": None, "frame_stack": 3,
                                       "grayscale": False, "proprio": False}})
    env = make_env(cfg)
    try:
        env.reset(seed=0)
        env.action_space.seed(0)
        start = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        return steps / (time.perf_counter() - start)
    finally:
        env.close()


def train_rate(env: str, obs: str, steps: int, size: int, device: str, runs_root: Path, learning_starts: int = 500,
               log_every: int = 500) -> float:
    _, algo, state_model = ENVS[env]
    model = (["model=cnn", f"env.pixels.width={size}", f"env.pixels.height={size}"] if obs == "pixels"
             else [f"model={state_model}"])
    run_dir = run_lfd([f"algo={algo}", f"env={env}", f"env.obs={obs}", *model, f"trainer.total_steps={steps}",
                       f"algo.learning_starts={learning_starts}", "trainer.eval_every=0", "trainer.eval_episodes=1",
                       "trainer.checkpoint_every=0", "trainer.save_replay=false", f"trainer.log_every={log_every}",
                       "threads=1", f"device={device}"], runs_root,
                      {"WANDB_MODE": "disabled", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    return train_sps(run_dir)


def main(argv: list[str]) -> None:
    args = script_args(argv)
    steps, render_steps = int(args.get("steps", 3000)), int(args.get("render_steps", 2000))
    size, device = int(args.get("size", 84)), args.get("device", "cpu")
    env = args.get("env", "inverted_pendulum")
    if env not in ENVS:
        raise SystemExit(f"env={env}: one of {', '.join(ENVS)}")
    env_id, algo, _ = ENVS[env]
    starts, log_every = int(args.get("learning_starts", 500)), int(args.get("log_every", 500))
    if steps < starts + 2 * log_every:
        raise SystemExit(f"steps={steps}: the training rate needs log lines after learning starts: steps >= "
                         f"learning_starts + 2 log_every ({starts + 2 * log_every})")
    os.environ.setdefault("MUJOCO_GL", "egl")
    load_before = os.getloadavg()
    runs_root = ROOT / "bench" / "work" / "pixels_throughput"
    result: dict = {"env": env, "env_id": env_id, "algo": algo, "size": size, "frame_stack": 3, "device": device,
                    "steps": steps, "render_steps": render_steps, "learning_starts": starts, "log_every": log_every}
    for kind, measure in (("render", lambda obs: render_rate(env_id, obs, render_steps, size)),
                          ("train", lambda obs: train_rate(env, obs, steps, size, device, runs_root, starts,
                                                           log_every))):
        rates = {obs: measure(obs) for obs in ("state", "pixels")}
        ratio = rates["pixels"] / rates["state"]
        result[kind] = {"state_sps": round(rates["state"], 1), "pixels_sps": round(rates["pixels"], 1),
                        "pixels_over_state": round(ratio, 3)}
        label = "frames/s (env steps/s, no learning)" if kind == "render" else f"training env steps/s ({algo})"
        print(f"{kind}: {label}: state {rates['state']:.0f}, pixels {rates['pixels']:.0f}, "
              f"pixels / state {ratio:.3f}", flush=True)
    result["load_average_before"] = [round(x, 2) for x in load_before]
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    write_result(f"pixels_throughput-{env}", result)


if __name__ == "__main__":
    main(sys.argv[1:])
