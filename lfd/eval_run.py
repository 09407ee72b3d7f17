"""`lfd eval <run_dir|checkpoint>`: rebuild env and policy from what is on disk, and evaluate.

The env is wrapped as the run was trained (a run that observed its parameter factors still gets
them) and is nominal unless ``randomisation=<option>`` asks for a randomisation
(:mod:`lfd.envs.randomise.compose`); ``robustness=`` hands over to :mod:`lfd.robustness`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shlex
from dataclasses import dataclass, field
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
    # randomisation=<option> and randomisation.<key>=<value> as given (composed by lfd.envs.randomise.compose);
    # empty: the nominal env
    randomisation: list[str] = field(default_factory=list)
    robustness: Optional[str] = None  # a grid '<param>:<low>:<high>:<points>[,...]' or 'packer' (lfd.robustness)
    # robustness= only: the contact rule of its friction (geom_friction) parameters, max (MuJoCo's: a contact
    # takes the larger friction of its two geoms) or own (their sampled friction is their contacts'); null:
    # each parameter's own, from the run's config (so a run trained with contact: own is judged with it)
    contact: Optional[str] = None


def parse_eval_args(args: list[str]) -> EvalConfig:
    from lfd.config import check_ranges, conf_dir
    from lfd.envs.randomise.compose import compose, is_randomisation_arg
    from lfd.robustness import parse_robustness

    # Taken out before omegaconf sees them: randomisation= is a group choice with dotted keys under
    # it, and a grid's 'a:1:2:3' is not for YAML to read.
    randomisation = [a for a in args if is_randomisation_arg(a)]
    robustness = [a.split("=", 1)[1] for a in args if a.startswith("robustness=")]
    rest = [a for a in args if not is_randomisation_arg(a) and not a.startswith("robustness=")]
    positional = [a for a in rest if "=" not in a]
    dotlist = [a for a in rest if "=" in a]
    if len(positional) > 1:
        raise LfdError(f"lfd eval takes one run directory or checkpoint, got {len(positional)}: {positional}")
    schema = OmegaConf.structured(EvalConfig)
    try:
        cfg = OmegaConf.merge(schema, OmegaConf.from_dotlist(dotlist))
    except Exception as exc:  # omegaconf's errors carry the key; keep their first line
        from omegaconf.errors import ConfigKeyError

        if not isinstance(exc, ConfigKeyError):  # a value of the wrong type (deterministic=maybe): name its key
            raise LfdError(f"lfd eval: {getattr(exc, 'full_key', None) or '?'}: {str(exc).splitlines()[0]}") from None
        raise LfdError(f"lfd eval: {str(exc).splitlines()[0]}; valid keys: "
                       f"{', '.join(EvalConfig.__dataclass_fields__)}") from None
    if positional:
        cfg.path = positional[0]
    if not cfg.path:
        raise LfdError("lfd eval needs a run directory or checkpoint: lfd eval runs/<algo>/<env>/<stamp>")
    ecfg = OmegaConf.to_object(cfg)
    check_ranges(ecfg)  # episodes >= 1, seed >= 0, threads >= 1
    ecfg.randomisation, ecfg.robustness = randomisation, (robustness[-1] if robustness else None)
    if ecfg.robustness is not None:
        if randomisation:
            raise LfdError("robustness= sets the parameters itself: give it without randomisation=")
        if ecfg.video:
            raise LfdError("robustness= writes tables and plots, not videos: drop video=true")
        parse_robustness(ecfg.robustness)  # malformed: one line now, before the checkpoint is read
    if ecfg.contact is not None:
        from lfd.envs.randomise.dynamics import check_contact

        if ecfg.robustness is None:
            raise LfdError("contact= sets the contact rule of a robustness study's friction parameters: "
                           "give it with robustness=")
        check_contact("contact", ecfg.contact)
    if randomisation:
        compose(randomisation, conf_dir())  # a misspelt option or key: the same
    return ecfg


def result_name(checkpoint: str, episodes: int, video: bool, deterministic: bool,
                randomisation: Optional[str] = None) -> str:
    """``eval_step_300_20episodes[_<randomisation>][_video][_sampled]``: what the evaluation was,
    readable in a listing."""
    return (f"eval_{checkpoint}_{episodes}episodes" + (f"_{randomisation}" if randomisation else "")
            + ("_video" if video else "") + ("" if deterministic else "_sampled"))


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


def evaluate_checkpoint(ecfg: EvalConfig, args: Optional[list[str]] = None, progress=None) -> dict:
    """Evaluate as ``ecfg`` says; ``args`` (the command line) is recorded by robustness studies."""
    if ecfg.video:
        os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported by an env
    from lfd.config import from_saved
    from lfd.envs.make import check_saved_env_id
    from lfd.loops.base import EVAL_SEED_OFFSET
    from lfd.runs.checkpoint import read_meta, resolve_checkpoint

    torch.set_num_threads(ecfg.threads)
    ckpt = resolve_checkpoint(ecfg.path)
    meta = read_meta(ckpt)  # the env is made from it before load_policy reads the weights
    if "config" not in meta:
        raise LfdError(f"{ckpt}/meta.json has no config: not an lfd checkpoint")
    # before gym.make (or the typed config) could import anything
    check_saved_env_id(OmegaConf.create(meta["config"]).env.id, ckpt / "meta.json")
    run_cfg = from_saved(meta["config"], strict=False)  # a checkpoint of an older lfd still evaluates
    run_dir = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt
    out_dir = Path(ecfg.out) if ecfg.out else (run_dir if Path(ecfg.path).resolve() == run_dir.resolve() else ckpt)
    seed = run_cfg.seed + EVAL_SEED_OFFSET if ecfg.seed is None else ecfg.seed
    if ecfg.robustness is not None:
        return evaluate_robustness(ecfg, run_cfg, ckpt, meta, out_dir, seed, args, progress)
    params, rcfg, record = eval_randomisation(ecfg.randomisation, run_cfg, ckpt)
    # named by the step it holds, not its directory: a checkpoint handed over may have been renamed
    json_path = reserve_result_file(out_dir, result_name(f"step_{meta['step']}", ecfg.episodes, ecfg.video,
                                                         ecfg.deterministic, record["label"]))
    try:
        result = evaluate_once(ecfg, run_cfg, ckpt, params, rcfg, seed, json_path)
        result.update(checkpoint=str(ckpt), step=meta["step"], algo=meta["algo"], env_id=meta["env_id"],
                      deterministic=ecfg.deterministic, seed=seed, randomisation=record)
        json_path.write_text(json.dumps(result, indent=2))
    except BaseException:  # no empty record left behind by a failed or interrupted evaluation
        json_path.unlink(missing_ok=True)
        raise
    result["eval_json"] = str(json_path)
    return result


def evaluate_once(ecfg: EvalConfig, run_cfg, ckpt: Path, params, rcfg, seed: int, json_path: Path) -> dict:
    from lfd.envs.randomise.evaluation import build_eval_env
    from lfd.policy import load_policy
    from lfd.runs.evaluate import evaluate

    ev = build_eval_env(run_cfg, params, rcfg, render_mode="rgb_array" if ecfg.video else None)
    try:
        policy = load_policy(ckpt, ev.env, ecfg.device)
        video_path = json_path.with_suffix(".mp4") if ecfg.video else None  # the pair share a name
        unwrapped = ev.env.unwrapped
        return evaluate(policy, ev.env, ecfg.episodes, seed, ecfg.deterministic, video_path,
                        fps=int(round(1.0 / unwrapped.dt)) if hasattr(unwrapped, "dt") else 30)
    finally:
        ev.close()


def eval_randomisation(args: list[str], run_cfg, ckpt: Path) -> tuple[list, object, dict]:
    """(the dynamics parameters to draw per episode, the randomisation config, its record for the json)."""
    from lfd.config import as_dict, conf_dir
    from lfd.envs.randomise import dynamics_params
    from lfd.envs.randomise.compose import compose, label, split_args
    from lfd.robustness import describe

    if not args:
        return [], None, {"label": None, "nominal": True, "observe": run_cfg.randomisation.observe}
    rcfg = compose(args, conf_dir())
    options, overrides = split_args(args)
    trained = run_cfg.randomisation.observe
    if not any(o.startswith("observe=") for o in overrides):  # as trained, unless asked otherwise
        rcfg = dataclasses.replace(rcfg, observe=trained)
    if rcfg.observe != trained:  # the policy's input size is fixed by training
        raise LfdError(f"randomisation.observe={str(rcfg.observe).lower()}: this run was trained with "
                       f"randomisation.observe={str(run_cfg.randomisation.observe).lower()}, and its policy's "
                       "input is fixed by that")
    if rcfg.adr is not None:
        params = adr_params(run_cfg, ckpt)
    else:  # no params of its own: the run's (its randomisation.params, else env.dynamics)
        own = rcfg.params or run_cfg.randomisation.params
        params = dynamics_params(dataclasses.replace(rcfg, params=own), run_cfg.env)
    record = {"label": label(args), "nominal": False, "options": options, "overrides": overrides,
              "observe": rcfg.observe, "params": [describe(p) for p in params],
              "config": as_dict(rcfg)}
    return params, rcfg, record


def adr_params(run_cfg, ckpt: Path) -> list:
    """The run's ADR parameters over the ranges its training had reached at this checkpoint."""
    from lfd.envs.randomise import dynamics_params
    from lfd.runs.checkpoint import load_checkpoint

    state, _, _ = load_checkpoint(ckpt)
    if "adr" not in state or run_cfg.randomisation.adr is None:
        raise LfdError(f"randomisation=adr evaluates over the ranges ADR reached in training; checkpoint {ckpt} "
                       "has none (it was not trained with randomisation=adr): use randomisation=dynamics")
    params = dynamics_params(run_cfg.randomisation, run_cfg.env)
    labels, bounds = list(state["adr"]["labels"]), state["adr"]["bounds"]
    if labels != [p.label for p in params]:
        raise LfdError(f"checkpoint {ckpt}: its ADR parameters {labels} are not its config's "
                       f"{[p.label for p in params]}")
    return [dataclasses.replace(p, low=float(lo), high=float(hi), exclude=None) for p, (lo, hi) in zip(params, bounds)]


def evaluate_robustness(ecfg: EvalConfig, run_cfg, ckpt: Path, meta: dict, out_dir: Path, seed: int,
                        args: Optional[list[str]], progress) -> dict:
    from lfd.policy import load_policy
    from lfd.robustness import Study, run_study

    command = "lfd eval " + (shlex.join(args) if args is not None else f"{shlex.quote(ecfg.path)} "
                             f"robustness={ecfg.robustness} episodes={ecfg.episodes}")
    study = Study(run_cfg, ckpt, meta, lambda env: load_policy(ckpt, env, ecfg.device), ecfg.episodes, seed,
                  ecfg.deterministic, out_dir, command, progress, ecfg.contact)
    return run_study(study, ecfg.robustness)
