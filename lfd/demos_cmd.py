"""`lfd demos collect | info | validate`."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from lfd.data.collect import collect
from lfd.data.minari_io import (check_dataset_id, check_spaces, dataset_exists, dataset_info, minari_root,
                                open_dataset, read_episodes, write_dataset)
from lfd.envs.frames import frame_args
from lfd.envs.sim_state import has_states, restore_sim_state
from lfd.data.demos import pixel_camera
from lfd.envs.experts import NoisyActions
from lfd.policy import load_policy, make_expert
from lfd.envs.make import make_env, randomise_args
from lfd.errors import LfdError


def collect_command(cfg, progress=None) -> dict:
    """Roll out the expert, keep (successful) episodes, write the dataset; returns a summary."""
    from lfd.envs.pixels import pixels_args

    video = getattr(cfg, "video", False)
    pixels = pixels_args(cfg.env)
    if video and pixels is not None:
        raise LfdError("video=true records a frame beside each state observation; with env.obs=pixels the "
                       "observations are the frames already: drop video=true")
    frames = frame_args(cfg.frames.width, cfg.frames.height, cfg.frames.camera) if video else None
    env = make_env(cfg.env, randomise=randomise_args(cfg.randomisation, cfg.env), frames=frames)
    if pixels is not None:
        expert, act = pixel_expert(cfg, env)
    else:
        expert = make_expert(cfg.expert.name, env, cfg.env.id, cfg.expert.path, cfg.expert.noise, cfg.seed)
        act = expert.act
    dataset_id = cfg.dataset or f"{cfg.env.name}/{cfg.expert.name}-v0"
    check_dataset_id(dataset_id)  # before rolling anything out
    root = minari_root(cfg.root)
    if (root / dataset_id).exists():  # before rolling anything out
        raise LfdError(f"dataset {dataset_id} already exists under {root}; pick another id "
                       "(dataset=<namespace>/<name>-v<N>) or delete it")
    buffers, stats = collect(env, act, cfg.episodes, cfg.seed,
                             cfg.success_only, cfg.max_attempts, progress, frames=video)
    expert_success = float(np.mean(stats.successes)) if stats.successes else None
    description = json.dumps({"made_by": "lfd demos collect", "expert": dataclasses.asdict(cfg.expert),
                              "env": cfg.env.id, "success_only": cfg.success_only, "attempts": stats.attempts,
                              "success_rate": expert_success, "sim_states": has_states(buffers[0].infos),
                              "frames": None if frames is None else {**frames, "shape": [frames["height"], frames["width"], 3]},
                              # env.obs=pixels: the observations are these frames (BC from pixels checks them)
                              "pixels": None if pixels is None else {**pixels, "camera": pixel_camera(env)},
                              "kept_success_rate": 1.0 if cfg.success_only and stats.successes else expert_success,
                              "randomisation": randomisation_record(cfg)})
    path = write_dataset(dataset_id, buffers, env, root, f"lfd-{cfg.expert.name}", description)
    env.close()
    return {"dataset_id": dataset_id, "path": str(path), "episodes": stats.episodes, "attempts": stats.attempts,
            "steps": stats.steps, "expert_success_rate": expert_success,
            "return_mean": float(np.mean(stats.returns)), "seconds": stats.seconds,
            "steps_per_s": stats.steps / max(stats.seconds, 1e-9),
            "attempted_steps_per_s": stats.steps * stats.attempts / max(stats.episodes, 1) / max(stats.seconds, 1e-9)}


def pixel_expert(cfg, env):
    """The expert for a pixel env (env.obs=pixels) and its ``act(obs)``: scripted experts, and checkpoints trained
    on states, act on the env's own state observation (PixelObservation.state_observation) while the dataset
    records the frames; a checkpoint trained on pixels acts on them; a random expert on nothing."""
    if cfg.expert.name == "checkpoint":
        if not cfg.expert.path:
            raise LfdError("expert=checkpoint needs expert.path=<run dir or checkpoint>")
        policy = load_policy(cfg.expert.path)  # its own env's spaces: states, or pixels
        if policy.spec.pixels:
            check_spaces_of(policy, env)
        elif cfg.env.id != policy.cfg.env.id:
            raise LfdError(f"expert.path was trained on {policy.cfg.env.id}, not {cfg.env.id}")
        expert = NoisyActions(policy, env.action_space, cfg.expert.noise, np.random.default_rng(cfg.seed)) \
            if cfg.expert.noise > 0 else policy
        if policy.spec.pixels:
            return expert, expert.act
    else:
        expert = make_expert(cfg.expert.name, env, cfg.env.id, cfg.expert.path, cfg.expert.noise, cfg.seed)
    return expert, lambda obs: expert.act(env.get_wrapper_attr("state_observation"))


def check_spaces_of(policy, env) -> None:
    theirs = policy.meta.get("observation_space")
    from lfd.envs.make import describe_space

    if theirs is not None and theirs != describe_space(env.observation_space):
        raise LfdError("expert.path was trained on other pixel observations than this env's env.pixels settings give")


def randomisation_record(cfg) -> dict | None:
    """What a dataset collected under randomisation keeps of it: enough to rebuild the parameters
    (``lfd demos validate`` restores each step's recorded values through them)."""
    from lfd.envs.randomise import dynamics_params, is_active

    if not is_active(cfg.randomisation):
        return None
    params = dynamics_params(cfg.randomisation, cfg.env)
    return {"name": cfg.randomisation.name, "labels": [p.label for p in params],
            "params": {p.label: {"field": list(p.fields), "names": None if p.names is None else list(p.names),
                                 "range": [p.low, p.high], "mode": p.mode} for p in params}}


DEFAULT_EPISODES = 50  # the dataset `lfd train` collects itself when an algorithm needs demos and none are given


def default_demos(cfg, log) -> str | None:
    """For a run that needs demos but was given none: the scripted expert's dataset for this env,
    ``<env.name>/scripted-v0`` under Minari's root, collected once (DEFAULT_EPISODES episodes) and
    reused after. None where lfd has no scripted expert for the env (the caller's error stands)."""
    from lfd.config import CollectConfig, ExpertConfig
    from lfd.envs.experts import has_scripted_expert

    if not has_scripted_expert(cfg.env.id):
        return None
    dataset_id = f"{cfg.env.name}/scripted-v0"
    root = minari_root(cfg.demos.root)
    if dataset_exists(dataset_id, root):
        log.info("demos: none given; using %s under %s (pass demos=<id> to choose another)", dataset_id, root)
        return dataset_id
    summary = collect_command(CollectConfig(env=cfg.env, expert=ExpertConfig(), episodes=DEFAULT_EPISODES,
                                            dataset=dataset_id, root=cfg.demos.root))
    score = (f"success {summary['expert_success_rate']:.2f}" if summary["expert_success_rate"] is not None
             else f"return {summary['return_mean']:.1f}")
    log.info("demos: none given; collected %s: %d episodes of the scripted expert (%d steps, %s) in %.1f s "
             "under %s; later runs reuse it (pass demos=<id> to choose another)", dataset_id, summary["episodes"],
             summary["steps"], score, summary["seconds"], root)
    return dataset_id


def info_command(dataset_id: str, root: str | None = None) -> dict:
    return dataset_info(dataset_id, root)


def _recorded_randomisation(dataset, env_cfg):
    """A dataset collected under dynamics randomisation: the wrapper that can restore its parameters."""
    from lfd.config import RandomisationConfig

    from lfd.data.minari_io import _lfd_description

    record = _lfd_description(dataset.storage.metadata).get("randomisation")
    if not isinstance(record, dict) or not record or not record.get("params"):
        return None
    return randomise_args(RandomisationConfig(name="dynamics", dynamics=True, params=record["params"]), env_cfg)


def validate_command(dataset_id: str, env_cfg, root: str | None = None, episodes: int | None = 5) -> dict:
    """Spaces match the env, and replaying recorded states with recorded actions reproduces the
    recorded next observations (the check that demo-state resets will work).

    Replays the first ``episodes`` episodes (None: all of them); the summary says how many of the
    dataset's episodes that was, so a pass on 5 is not read as a pass on every one.
    """
    dataset = open_dataset(dataset_id, minari_root(root))
    env = make_env(env_cfg, randomise=_recorded_randomisation(dataset, env_cfg))
    check_spaces(dataset, env, dataset_id)
    total = dataset.total_episodes
    wanted = total if episodes is None else min(episodes, total)
    worst, checked, replayed = 0.0, 0, 0
    states_ok = True
    for ep in read_episodes(dataset, dataset_id, list(range(wanted))):
        if not has_states(ep.infos):
            states_ok = False
            break
        replayed += 1
        env.reset(seed=0)
        for t in range(0, len(ep.actions), max(1, len(ep.actions) // 10)):
            restore_sim_state(env, {k: v[t] for k, v in ep.infos.items()}, elapsed_steps=t)
            obs, *_ = env.step(ep.actions[t])
            recorded = ep.observations
            if isinstance(obs, dict):
                diff = max(float(np.max(np.abs(obs[k] - recorded[k][t + 1]))) for k in obs)
            else:
                diff = float(np.max(np.abs(obs - recorded[t + 1])))
            worst, checked = max(worst, diff), checked + 1
    env.close()
    ok = states_ok and worst < 1e-3
    return {"dataset_id": dataset_id, "env_id": env_cfg.id, "spaces_match": True, "sim_states": states_ok,
            "replayed_episodes": replayed, "dataset_episodes": total,
            "replayed_steps": checked, "max_replay_error": worst, "valid": ok}
