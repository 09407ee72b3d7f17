"""Issue 17: FetchReach-v4 from pixels. SAC+HER on frames (+ DrQ's shift) and the asymmetric SAC+HER (critics
on the state, actor on frames) against SAC+HER on the state: eval success against env steps, over seeds.

    MUJOCO_GL=egl python scripts/bench/pixels_fetch_reach.py [steps=20000] [seeds=0,1,2] [size=84]
        [device=cpu|cuda] [variants=state,pixels,asymmetric] [eval_every=1000] [eval_episodes=20]
        [learning_starts=1000] [hidden=1024,1024] [conv_layers=4] [conv_channels=32] [batch_size=256]
        [checkpoint_every=2500] [work=bench/work/pixels_fetch_reach/runs]

Variants (every one algo=sac_her with lfd's FetchReach recipe: gamma 0.95, lr 1e-3, future k=4, goals
normalised from relabelled episodes):

- ``state``: model=mlp_small on the state vector (the headline run: success 1.0 in about 5,000 steps);
- ``pixels``: env.obs=pixels (``size`` x ``size``, 3 stacked RGB frames from Fetch's external_camera_0,
  the goal marker hidden, the desired goal as a vector beside the image features), model=cnn and
  algo.augment=shift (DrQ);
- ``asymmetric``: as ``pixels``, with algo.asymmetric=true: the critics read the normalised state and goal,
  the actor the frames and goal (its loss trains the encoder).

The pixel runs use model=cnn's encoder (``conv_layers`` x ``conv_channels``) and heads of ``hidden``
(DrQ: 1024, 1024); replay holds every step (algo.replay.capacity=steps). Each job runs on 1 torch
thread; on a GPU machine give device=cuda (rendering stays on the CPU/EGL). A seed's score is the mean
of its last 3 evaluations; the headline is the IQM over seeds (lfd report). Results go to
bench/results/pixels_fetch_reach-*.json.

On this 2-core CPU a pixel run at DrQ's size trains at about 0.2 env steps/s, so the runs may span
sessions: they live under ``work`` and checkpoint (with their replay) every ``checkpoint_every`` env
steps, and the same command again keeps the finished runs and continues the stopped ones (`lfd train
resume=`); the result is written once every run has finished. Smaller ``size``, ``hidden``,
``conv_*`` and ``batch_size`` make a CPU-sized run (its settings are in the result).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, continue_jobs, fmt_row, script_args, train_sps, variant_report, write_result  # noqa: E402

VARIANTS = ("state", "pixels", "asymmetric")


def overrides(variant: str, args: dict) -> list[str]:
    steps = int(args["steps"])
    common = ["algo=sac_her", "env=fetch_reach", f"trainer.total_steps={steps}",
              f"trainer.eval_every={args['eval_every']}", f"trainer.log_every={args['eval_every']}",
              f"trainer.eval_episodes={args['eval_episodes']}",
              f"trainer.checkpoint_every={min(steps, int(args['checkpoint_every']))}",
              f"algo.learning_starts={args['learning_starts']}", f"algo.batch_size={args['batch_size']}",
              "threads=1", f"device={args['device']}"]
    if variant == "state":
        return [*common, "model=mlp_small"]
    size = int(args["size"])
    pixels = [*common, "env.obs=pixels", "model=cnn", f"env.pixels.width={size}", f"env.pixels.height={size}",
              f"model.hidden=[{args['hidden']}]", f"model.conv_layers={args['conv_layers']}",
              f"model.conv_channels={args['conv_channels']}", f"algo.replay.capacity={steps}", "algo.augment=shift"]
    return pixels + (["algo.asymmetric=true"] if variant == "asymmetric" else [])


def main(argv: list[str]) -> None:
    args = {"steps": "20000", "seeds": "0,1,2", "size": "84", "device": "cpu", "variants": ",".join(VARIANTS),
            "eval_every": "1000", "eval_episodes": "20", "learning_starts": "1000", "hidden": "1024,1024",
            "conv_layers": "4", "conv_channels": "32", "batch_size": "256", "checkpoint_every": "2500",
            "work": "bench/work/pixels_fetch_reach/runs", **script_args(argv)}
    seeds = [int(s) for s in args["seeds"].split(",")]
    variants = args["variants"].split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise SystemExit(f"variants: unknown {unknown}; valid: {', '.join(VARIANTS)}")
    environ = {"WANDB_MODE": "disabled", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    jobs = {f"{v}/s{seed}": [*overrides(v, args), f"seed={seed}"] for v in variants for seed in seeds}
    headline, runs = {}, {}
    done = continue_jobs(jobs, (ROOT / args["work"]).resolve(), environ)  # ROOT / an absolute path: that path
    for variant in variants:
        if (report := variant_report(done, variant)) is None:
            continue
        group, headline[variant], curves = report
        headline[variant].pop("per_run")
        for seed, run in group.items():
            key, curve = f"{variant}/{seed}", curves[seed]
            first = next((step for step, _, s in curve if s >= 0.95), None)
            try:  # the median of the log lines' rates after learning starts (none in a tiny smoke run)
                sps = round(train_sps(run), 2)
            except ValueError:
                sps = None
            runs[key] = {"overrides": jobs[key], "curve": curve, "first_step_at_0.95": first,
                         "final_success": curve[-1][2], "wall_time_s": curve[-1][1], "train_sps_median": sps}
            print(f"{key}: success " + " ".join(f"{s}:{v:.2f}" for s, _, v in curve)
                  + f" | first >= 0.95 at {first} | {sps} env steps/s", flush=True)
        print(f"{variant}: final eval success {fmt_row(headline[variant])}", flush=True)
    write_result("pixels_fetch_reach", {"benchmark": "pixels_fetch_reach", "args": args, "seeds": seeds,
                                        "variants": variants, "headline": headline, "runs": runs})


if __name__ == "__main__":
    main(sys.argv[1:])
