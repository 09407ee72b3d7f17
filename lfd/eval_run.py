"""`lfd eval <run_dir|checkpoint>`: rebuild env and policy from what is on disk, and evaluate."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import torch
from omegaconf import OmegaConf

from lfd.errors import LfdError


@dataclass
class EvalConfig:
    path: str = ""  # a run directory (its latest checkpoint) or one checkpoints/step_<n>/ directory
    episodes: int = 10
    deterministic: bool = True  # the policy's mean action; false samples as in training
    seed: Optional[int] = None  # null: the run's evaluation seeds (seed + 1,000,000 + episode)
    video: bool = False  # an mp4 of the episodes through MuJoCo's offscreen renderer
    device: str = "cpu"
    threads: int = 1
    out: Optional[str] = None  # the directory for eval_*.json (and the mp4); null: the run dir (or checkpoint dir)


def parse_eval_args(args: list[str]) -> EvalConfig:
    positional = [a for a in args if "=" not in a]
    dotlist = [a for a in args if "=" in a]
    if len(positional) > 1:
        raise LfdError(f"lfd eval takes one run directory or checkpoint, got {len(positional)}: {positional}")
    schema = OmegaConf.structured(EvalConfig)
    try:
        cfg = OmegaConf.merge(schema, OmegaConf.from_dotlist(dotlist))
    except Exception as exc:  # omegaconf's errors carry the key; keep their first line
        raise LfdError(f"lfd eval: {str(exc).splitlines()[0]}; valid keys: "
                       f"{', '.join(EvalConfig.__dataclass_fields__)}") from None
    if positional:
        cfg.path = positional[0]
    if not cfg.path:
        raise LfdError("lfd eval needs a run directory or checkpoint: lfd eval runs/<algo>/<env>/<stamp>")
    if cfg.episodes < 1:
        raise LfdError(f"episodes must be >= 1, got {cfg.episodes}")
    return OmegaConf.to_object(cfg)


def result_name(checkpoint: str, episodes: int, video: bool, deterministic: bool) -> str:
    """``eval_step_300_20episodes[_video][_sampled]``: what the evaluation was, readable in a listing."""
    return (f"eval_{checkpoint}_{episodes}episodes" + ("_video" if video else "")
            + ("" if deterministic else "_sampled"))


def reserve_result_file(out_dir: Path, stem: str) -> Path:
    """Create ``<stem>.json`` (or ``<stem>-2.json``, ``-3``, ...) empty, never replacing a file.

    Every evaluation keeps its own record: a 10-episode video evaluation once replaced a
    20-episode one written to the same eval.json. Creating the file up front also proves the
    directory writable before minutes of evaluation, rather than failing after them.
    """
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        for k in range(1, 10_000):
            path = out_dir / (f"{stem}.json" if k == 1 else f"{stem}-{k}.json")
            try:
                with open(path, "x"):  # exclusive: two evaluations at once get two files
                    return path
            except FileExistsError:
                continue
    except OSError as exc:
        raise LfdError(f"cannot write the evaluation to {out_dir} ({exc.strerror or exc}); "
                       "pass out=<a writable directory>") from None
    raise LfdError(f"{out_dir} already holds 9999 results named {stem}-<k>.json; pass out=<another directory>")


def evaluate_checkpoint(ecfg: EvalConfig) -> dict:
    if ecfg.video:
        os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported by an env
    from lfd.envs.make import check_saved_env_id, make_env
    from lfd.loops.base import EVAL_SEED_OFFSET
    from lfd.policy import load_policy
    from lfd.runs.checkpoint import read_meta, resolve_checkpoint
    from lfd.runs.evaluate import evaluate

    torch.set_num_threads(ecfg.threads)
    ckpt = resolve_checkpoint(ecfg.path)
    meta = read_meta(ckpt)  # the env is made from it before load_policy reads the weights
    if "config" not in meta:
        raise LfdError(f"{ckpt}/meta.json has no config: not an lfd checkpoint")
    cfg = OmegaConf.create(meta["config"])
    run_dir = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt
    out_dir = Path(ecfg.out) if ecfg.out else (run_dir if Path(ecfg.path).resolve() == run_dir.resolve() else ckpt)
    # named by the step it holds, not its directory: a checkpoint handed over may have been renamed
    json_path = reserve_result_file(out_dir, result_name(f"step_{meta['step']}", ecfg.episodes, ecfg.video,
                                                         ecfg.deterministic))
    check_saved_env_id(cfg.env.id, ckpt / "meta.json")  # before gym.make could import anything
    try:
        env = make_env(cfg.env, render_mode="rgb_array" if ecfg.video else None)
        policy = load_policy(ckpt, env, ecfg.device)
        seed = cfg.seed + EVAL_SEED_OFFSET if ecfg.seed is None else ecfg.seed
        video_path = json_path.with_suffix(".mp4") if ecfg.video else None  # the pair share a name
        result = evaluate(policy, env, ecfg.episodes, seed, ecfg.deterministic, video_path,
                          fps=int(round(1.0 / env.unwrapped.dt)) if hasattr(env.unwrapped, "dt") else 30)
        env.close()
        result.update(checkpoint=str(ckpt), step=meta["step"], algo=meta["algo"], env_id=meta["env_id"],
                      deterministic=ecfg.deterministic, seed=seed)
        json_path.write_text(json.dumps(result, indent=2))
    except BaseException:  # no empty record left behind by a failed or interrupted evaluation
        json_path.unlink(missing_ok=True)
        raise
    result["eval_json"] = str(json_path)
    return result
