"""Issue 17: behaviour cloning from pixels against behaviour cloning from the state, on FetchReach-v4, from the
same scripted episodes: eval success over seeds.

    MUJOCO_GL=egl python scripts/bench/pixels_bc.py [episodes=50] [updates=5000] [seeds=0,1,2] [size=84]
        [device=cpu|cuda] [variants=state,pixels] [eval_every=1000] [eval_episodes=20] [hidden=256,256]
        [conv_layers=4] [conv_channels=32]

The scripted expert's episodes are collected twice with the same seeds (``lfd demos collect``): once with
env.obs=state (the observation vectors), once with env.obs=pixels (``size`` x ``size``, 3 stacked RGB frames
from Fetch's external_camera_0, goal marker hidden, the desired goal beside them as a vector) while the expert
acts on the state; the scripted expert is deterministic, so both datasets hold the same trajectories.

- ``state``: algo=bc model=mlp_small on the state dataset;
- ``pixels``: algo=bc env.obs=pixels model=cnn (heads of ``hidden``) on the pixel dataset.

Both: ``updates`` gradient updates (trainer.total_steps counts updates for bc), held-out early stopping as
configured by algo=bc. A seed's score is the mean of its last 3 evaluations; the headline is the IQM over
seeds (lfd report). Datasets go to a temporary Minari root; results to bench/results/pixels_bc-*.json.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import collect_demos, fmt_row, run_jobs, script_args, variant_report, write_result  # noqa: E402

VARIANTS = ("state", "pixels")


def pixel_settings(args: dict) -> list[str]:
    size = int(args["size"])
    return ["env.obs=pixels", f"env.pixels.width={size}", f"env.pixels.height={size}"]


def overrides(variant: str, args: dict) -> list[str]:
    updates = int(args["updates"])
    common = ["algo=bc", "env=fetch_reach", f"demos=fetch_reach/{variant}-v0", f"trainer.total_steps={updates}",
              f"trainer.eval_every={args['eval_every']}", f"trainer.eval_episodes={args['eval_episodes']}",
              f"trainer.checkpoint_every={updates}", "threads=1", f"device={args['device']}"]
    if variant == "state":
        return [*common, "model=mlp_small"]
    return [*common, *pixel_settings(args), "model=cnn", f"model.hidden=[{args['hidden']}]",
            f"model.conv_layers={args['conv_layers']}", f"model.conv_channels={args['conv_channels']}"]


def main(argv: list[str]) -> None:
    args = {"episodes": "50", "updates": "5000", "seeds": "0,1,2", "size": "84", "device": "cpu",
            "variants": ",".join(VARIANTS), "eval_every": "1000", "eval_episodes": "20", "hidden": "256,256",
            "conv_layers": "4", "conv_channels": "32", **script_args(argv)}
    seeds = [int(s) for s in args["seeds"].split(",")]
    variants = args["variants"].split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise SystemExit(f"variants: unknown {unknown}; valid: {', '.join(VARIANTS)}")
    headline, runs = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        environ = {"WANDB_MODE": "disabled", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
                   "MINARI_DATASETS_PATH": str(Path(tmp) / "minari")}
        for variant in variants:  # the same seeds: the same scripted trajectories in both datasets
            collect_demos(["env=fetch_reach", f"episodes={args['episodes']}", f"dataset=fetch_reach/{variant}-v0",
                           *(pixel_settings(args) if variant == "pixels" else [])], environ)
        jobs = {f"{v}/s{seed}": [*overrides(v, args), f"seed={seed}"] for v in variants for seed in seeds}
        done = run_jobs(jobs, Path(tmp) / "runs", environ)
        for variant in variants:
            if (report := variant_report(done, variant)) is None:
                continue
            _, headline[variant], curves = report
            headline[variant].pop("per_run")
            for seed, curve in curves.items():
                key = f"{variant}/{seed}"
                runs[key] = {"overrides": jobs[key], "curve": curve, "final_success": curve[-1][2],
                             "wall_time_s": curve[-1][1]}
                print(f"{key}: success " + " ".join(f"{s}:{v:.2f}" for s, _, v in curve)
                      + f" | {curve[-1][1]:.0f} s", flush=True)
            print(f"{variant}: final eval success {fmt_row(headline[variant])}", flush=True)
    write_result("pixels_bc", {"benchmark": "pixels_bc", "args": args, "seeds": seeds, "variants": variants,
                               "headline": headline, "runs": runs})


if __name__ == "__main__":
    main(sys.argv[1:])
