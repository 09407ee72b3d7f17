"""`lfd dynamics eval <run_dir|checkpoint> horizon=1,5,20`: how far a run's learned model can be trusted.

Loads the learned dynamics model a run checkpointed (algo=pets: the agent's model; algo=mbpo: the
model beside SAC), collects held-out episodes in the run's env (seeds disjoint from training's and
evaluation's: ``seed + 2,000,000 + episode``), acting with the run's own policy (``actions=policy``)
or uniformly at random (``actions=random``), and reports the open-loop k-step error for each horizon
k: from every state s_t of an episode with k steps after it, the model is stepped k times on the
actions that were taken (its mean prediction: the elites' mean for an ensemble), and its s_{t+k} is
compared with the real one. Next to it, the "no motion" baseline s_{t+k} = s_t.

Two errors per horizon: ``raw`` is the mean squared error in the model's own units (the observation;
the simulator state for dynamics=residual), averaged over dimensions; ``normalised`` divides each
dimension's squared error by that dimension's variance over all held-out states first (so a model
that predicted the held-out mean everywhere would score about 1, whatever the units), then averages.
The table is printed and written to ``<run>/dynamics_eval.json`` (``out=DIR`` elsewhere); a model
that diverges scores its non-finite predictions as 1e6 (as scripts/bench/residual_physics.py does).

Compare residual_physics.py's ``k_step_mse`` on random segments: this is the same measure on a
trained run's own model and env.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from omegaconf import OmegaConf

from lfd.errors import LfdError

HELD_OUT_SEED_OFFSET = 2_000_000  # training resets at seed + step, evaluation at seed + 1,000,000 + episode
ACTIONS = ("policy", "random")
DIVERGED = 1e6  # a non-finite prediction counts as this (in every coordinate)
MODEL_LOOPS = ("planning", "mbpo")  # the loops whose runs checkpoint a learned model


@dataclass
class DynamicsEvalConfig:
    path: str = ""  # a run directory (its latest checkpoint) or one checkpoints/step_<n>/ directory
    horizon: list[int] = field(default_factory=lambda: [1, 5, 20])  # k of the open-loop k-step errors
    episodes: int = 5  # held-out episodes
    seed: Optional[int] = None  # null: the run's seed + 2,000,000 (episode i resets with seed + i)
    actions: str = "policy"  # policy: the run's own (deterministic); random: uniform in the action bounds
    out: Optional[str] = None  # the directory for dynamics_eval.json; null: the run dir (or checkpoint dir)
    threads: int = 1


def parse_args(args: list[str]) -> DynamicsEvalConfig:
    positional = [a for a in args if "=" not in a]
    options = dict(a.split("=", 1) for a in args if "=" in a)
    valid = [k for k in DynamicsEvalConfig.__dataclass_fields__ if k != "path"]
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise LfdError(f"lfd dynamics eval: unknown option(s) {', '.join(unknown)}; valid: {', '.join(valid)}")
    if len(positional) != 1:
        raise LfdError("lfd dynamics eval takes one run directory or checkpoint: "
                       "lfd dynamics eval runs/pets/<env>/<stamp> horizon=1,5,20")
    cfg = DynamicsEvalConfig(path=positional[0])
    if "horizon" in options:
        cfg.horizon = parse_horizons(options["horizon"])
    for key in ("episodes", "seed", "threads"):
        if key in options:
            value = options[key]
            if not value.isdigit() or (key != "seed" and int(value) < 1):
                raise LfdError(f"{key} must be a whole number{' >= 1' if key != 'seed' else ''}, got '{value}'")
            setattr(cfg, key, int(value))
    if "actions" in options:
        if options["actions"] not in ACTIONS:
            raise LfdError(f"actions must be one of {', '.join(ACTIONS)}, got '{options['actions']}'")
        cfg.actions = options["actions"]
    cfg.out = options.get("out")
    return cfg


def parse_horizons(text: str) -> list[int]:
    parts = [p.strip() for p in text.strip("[]").split(",") if p.strip()]
    if not parts or not all(p.isdigit() and int(p) >= 1 for p in parts):
        raise LfdError(f"horizon= takes whole numbers >= 1, comma-separated (e.g. horizon=1,5,20), got '{text}'")
    return sorted({int(p) for p in parts})


def check_writable(out_dir: Path) -> Path:
    """``out_dir/dynamics_eval.json`` can be written: proved before any episode is collected."""
    path = out_dir / "dynamics_eval.json"
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / f".dynamics_eval-write-test-{time.time_ns()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise LfdError(f"cannot write {path} ({exc.strerror or exc}); pass out=<a writable directory>") from None
    return path


def saved_model_state(run_cfg, state: dict, ckpt: Path) -> dict:
    """The checkpointed model's weights; a one-line error for a run without a learned model."""
    from lfd.registry import lookup

    algo, model = run_cfg.algo.name, run_cfg.dynamics.name
    loop = lookup(algo).loop
    if loop not in MODEL_LOOPS or model in ("none", "true"):
        why = (f"its dynamics={model} is the env's own, not learned" if model == "true" else "it learns no model")
        raise LfdError(f"{ckpt}: this {algo} run has no learned dynamics model to evaluate ({why}); lfd dynamics eval "
                       "reads algo=pets (dynamics=ensemble|mlp|residual) and algo=mbpo runs")
    saved = state.get("agent", {}).get("model") if loop == "planning" else state.get("model")
    if saved is None:
        raise LfdError(f"{ckpt}: the checkpoint holds no model weights (is it from an older lfd?)")
    return saved


def load_model(run_cfg, saved: dict, env, ckpt: Path):
    from lfd.dynamics import build_dynamics

    model = build_dynamics(run_cfg.dynamics, env)
    if not getattr(model, "learned", False):
        raise LfdError(f"{ckpt}: dynamics={run_cfg.dynamics.name} is not a learned model")
    try:
        model.load_state_dict(saved)
    except (KeyError, RuntimeError, ValueError) as exc:
        raise LfdError(f"checkpoint {ckpt}: its model does not fit its own config ({type(exc).__name__})") from None
    if not getattr(model, "fitted", True):
        raise LfdError(f"{ckpt}: the model was never fitted (the run stopped before its first fit): train longer")
    return model


def predictor(model):
    """(states (B, n), actions (B, m)) -> next states (B, n), float64, through the model's mean prediction."""
    if hasattr(model, "predict_mean"):  # lfd/dynamics/learned.py: batched, the elites' mean
        def predict(x, u):
            with torch.no_grad():
                out = model.predict_mean(torch.as_tensor(x, dtype=torch.float32),
                                         torch.as_tensor(model.clip_action(u), dtype=torch.float32))
            return out[:, :-1].double().numpy()
        return predict
    if hasattr(model, "predict"):  # dynamics=residual: the simulator plus its correction
        return lambda x, u: model.predict(x, u)[0]
    return lambda x, u: np.stack([model.step(a, b) for a, b in zip(x, u)])  # any Dynamics, one row at a time


def collect(env, model, act, episodes: int, seed: int, rng: np.random.Generator):
    """Held-out episodes: per episode the model's states (T + 1, n) and the actions taken (T, m)."""
    low, high = env.action_space.low, env.action_space.high
    paths = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        if act is not None and hasattr(act, "reset"):
            act.reset()
        states, actions, done = [model.read_state(env, obs)], [], False
        while not done:
            action = rng.uniform(low, high).astype(np.float32) if act is None else act.act(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            states.append(model.read_state(env, obs))  # before any reset: the episode's real last state
            actions.append(np.asarray(action, dtype=np.float64))
            done = terminated or truncated
        paths.append((np.asarray(states, dtype=np.float64), np.asarray(actions)))
    return paths


def k_step_errors(predict, paths, k: int, variance: np.ndarray) -> dict:
    """Open-loop k-step squared errors from every start with k steps after it, model and no-motion."""
    starts = [(p, t) for p, (_, actions) in enumerate(paths) for t in range(len(actions) - k + 1)]
    if not starts:
        return {"windows": 0, "model": None, "no_motion": None}
    x0 = np.stack([paths[p][0][t] for p, t in starts])
    target = np.stack([paths[p][0][t + k] for p, t in starts])
    x = x0
    for j in range(k):
        x = predict(x, np.stack([paths[p][1][t + j] for p, t in starts]))
        x = np.nan_to_num(x, nan=DIVERGED, posinf=DIVERGED, neginf=-DIVERGED)
    out = {"windows": len(starts)}
    for name, guess in (("model", x), ("no_motion", x0)):
        squared = (guess - target) ** 2
        per_dim = (squared / variance).mean(0)
        out[name] = {"normalised": float(per_dim.mean()), "raw": float(squared.mean()),
                     "normalised_per_dimension": [round(float(v), 6) for v in per_dim]}
    return out


def evaluate_dynamics(ecfg: DynamicsEvalConfig, progress=None) -> dict:
    from lfd.config import from_saved
    from lfd.envs.make import check_saved_env_id
    from lfd.envs.randomise.evaluation import build_eval_env
    from lfd.runs.checkpoint import load_checkpoint, read_meta, resolve_checkpoint
    from lfd.seeding import seed_everything

    torch.set_num_threads(ecfg.threads)
    ckpt = resolve_checkpoint(ecfg.path)  # a missing directory: one line
    meta = read_meta(ckpt)
    if "config" not in meta:
        raise LfdError(f"{ckpt}/meta.json has no config: not an lfd checkpoint")
    check_saved_env_id(OmegaConf.create(meta["config"]).env.id, ckpt / "meta.json")
    run_cfg = from_saved(meta["config"], strict=False)
    run_dir = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt
    out_dir = Path(ecfg.out) if ecfg.out else (run_dir if Path(ecfg.path).resolve() == run_dir.resolve() else ckpt)
    state, _, _ = load_checkpoint(ckpt)
    saved = saved_model_state(run_cfg, state, ckpt)  # a run with no model: said before anything is written
    json_path = check_writable(out_dir)  # before the episodes (the expensive part)
    seed = run_cfg.seed + HELD_OUT_SEED_OFFSET if ecfg.seed is None else ecfg.seed
    ev = build_eval_env(run_cfg, [], None)
    try:
        model = load_model(run_cfg, saved, ev.env, ckpt)
        act = None
        if ecfg.actions == "policy":
            from lfd.policy import load_policy

            act = load_policy(ckpt, ev.env)
        if progress is not None:
            progress(f"collecting {ecfg.episodes} held-out episodes of {run_cfg.env.id} ({ecfg.actions} actions, "
                     f"seeds {seed}..{seed + ecfg.episodes - 1})")
        rng = seed_everything(seed)  # the random actions, and a sampling planner's draws: the seed reproduces them
        paths = collect(ev.env, model, act, ecfg.episodes, seed, rng)
    finally:
        ev.close()
    states = np.concatenate([s for s, _ in paths])
    variance = np.maximum(states.var(0), 1e-8)  # a constant coordinate: its raw error, not a division by 0
    predict = predictor(model)
    result = {"checkpoint": str(ckpt), "step": meta["step"], "algo": meta["algo"], "env_id": meta["env_id"],
              "dynamics": run_cfg.dynamics.name, "actions": ecfg.actions, "episodes": ecfg.episodes, "seed": seed,
              "transitions": int(sum(len(a) for _, a in paths)),
              "episode_lengths": [len(a) for _, a in paths], "state_names": getattr(model, "state_names", ""),
              "horizons": {str(k): k_step_errors(predict, paths, k, variance) for k in ecfg.horizon}}
    json_path.write_text(json.dumps(result, indent=2))
    result["json"] = str(json_path)
    return result
