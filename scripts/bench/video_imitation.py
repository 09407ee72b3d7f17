"""Imitation from a single demo video (issue 17; Aytar et al. 2018) on FetchPush-v4: frames only, no
actions, no states. SAC+HER at equal env steps with the video reward alone (lam = 1), mixed with the
sparse task reward (lam = 0.5), and the sparse task reward alone (lam = 0), over seeds.

    python scripts/bench/video_imitation.py [steps=50000] [seeds=0,1,2] [variants=lam1,lam0.5,lam0]
        [form=checkpoint|dense] [size=48] [eval_every=5000] [name=video_imitation] [work=<runs dir>]
        [extra overrides ...]

The script collects its demo video itself: one successful episode of lfd's scripted push expert with
``video=true`` at size x size (a close view of the table, ``env.kwargs.default_camera_config``: the
default Fetch view shows the block as a few pixels), kept under bench/work/<name>/minari and reused.
Every run renders its own frames with the same camera beside the state observation (the policy sees
the state). Extra `key=value` arguments that contain a dot go to every `lfd train`
(e.g. reward.checkpoint.alpha=0.8 reward.embedding.steps=1000).
The runs live under ``work`` (default bench/work/<name>/runs) and checkpoint every 5000 steps: the same
command again, in a later session, keeps the finished runs and continues the stopped ones (`lfd train
resume=`), so the 9 runs (about 4 core-hours here) may span sessions.
Headline per variant: `lfd report`'s IQM over seeds of each seed's mean eval success over its last 3
evaluations (20 episodes each), with a bootstrap 95% interval; the mean checkpoints reached per
training episode (form=checkpoint, over the last 100 episodes) beside it, at the end and at every log line.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (ROOT, collect_demos, continue_jobs, fmt_row, lfd_overrides, metrics, script_args,  # noqa: E402
                    variant_report, write_result)

# A close view of the table (the block and the goal are visible at 48x48); Fetch's own default is 2.5 m away.
CAMERA = "+env.kwargs.default_camera_config={distance:1.0,azimuth:150.0,elevation:-35.0,lookat:[1.3,0.75,0.45]}"
DATASET = "fetch_push/video-v0"


def variant(name: str, form: str) -> list[str]:
    if not name.startswith("lam"):
        raise SystemExit(f"unknown variant '{name}'; valid: lam<value in [0, 1]>, e.g. lam1, lam0.5, lam0")
    return ["reward=video", f"reward.video={DATASET}", f"reward.form={form}", f"reward.lam={float(name[3:])}"]


def logged(run: Path, key: str) -> list[list]:
    """[step, value] of every log line of the run that has ``key``."""
    return [[m["step"], m[key]] for m in metrics(run) if key in m]


def last_logged(run: Path, key: str):
    values = logged(run, key)
    return values[-1][1] if values else None


def main() -> None:
    args = script_args()
    name, form, size = args.get("name", "video_imitation"), args.get("form", "checkpoint"), int(args.get("size", 48))
    steps = int(args.get("steps", 50_000))
    seeds = [int(s) for s in args.get("seeds", "0,1,2").split(",")]
    names = args.get("variants", "lam1,lam0.5,lam0").split(",")
    extra = lfd_overrides(args)
    work = ROOT / "bench" / "work" / name
    work.mkdir(parents=True, exist_ok=True)
    environ = {"MINARI_DATASETS_PATH": str(work / "minari")}
    dataset = f"fetch_push/video{size}-v0"
    collect_demos(["env=fetch_push", "episodes=1", "video=true", f"frames.width={size}", f"frames.height={size}",
                   f"dataset={dataset}", CAMERA], environ, reuse_existing=True)
    jobs = {}
    for v in names:
        overrides = [o.replace(DATASET, dataset) for o in variant(v, form)]
        for seed in seeds:
            jobs[f"{v}/s{seed}"] = ["algo=sac_her", "env=fetch_push", *overrides, CAMERA, f"seed={seed}",
                                    f"trainer.total_steps={steps}", f"trainer.eval_every={args.get('eval_every', 5000)}",
                                    "trainer.eval_episodes=20", f"trainer.log_every={max(100, min(2500, steps // 4))}",
                                    "trainer.checkpoint_every=5000", *extra]
    done = continue_jobs(jobs, Path(args.get("work", work / "runs")).resolve(), environ)
    results = {}
    for v in names:
        if (report := variant_report(done, v)) is None:
            continue
        runs, headline, curves = report
        reached = {seed: last_logged(r, "train/video/checkpoints_per_episode") for seed, r in runs.items()}
        results[v] = {"overrides": variant(v, form), "headline": headline, "checkpoints_per_episode": reached,
                      "video_reward_mean": {seed: last_logged(r, "train/video/reward_mean") for seed, r in runs.items()},
                      "checkpoint_curves": {seed: logged(r, "train/video/checkpoints_per_episode")
                                            for seed, r in runs.items()},
                      "curves": curves}
        print(f"{v:8s} {fmt_row(headline)}; checkpoints per episode (last log): {reached}", flush=True)
    write_result(name, {"env": "fetch_push", "algo": "sac_her", "form": form, "frame_size": size, "steps": steps,
                        "seeds": seeds, "extra": extra, "dataset": dataset, "variants": results})


if __name__ == "__main__":
    main()
