"""`lfd train`: from a composed config to a finished run directory.

Everything the loop needs is built here and passed in: envs, agent, replay storage and sampler,
metric sinks and the live display. Resume rebuilds the same objects from the run's own
config.yaml and loads the latest checkpoint into them.
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch
from omegaconf import OmegaConf

from lfd.build import build_agent, check_compatible, resolve_device
from lfd.data.replay import HerSampler, ReplayStorage, UniformSampler
from lfd.envs.make import EnvSpec, describe_space, make_env, make_vec_env
from lfd.errors import LfdError, one_of
from lfd.loops.off_policy import Interrupted, OffPolicyTrainer
from lfd.policy import Policy
from lfd.registry import lookup
from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint
from lfd.runs.metrics import MetricsLogger
from lfd.runs.progress import LiveDisplay
from lfd.runs.run_dir import Run, is_run_dir, load_run_config
from lfd.seeding import seed_everything

log = logging.getLogger("lfd")

# What a resumed run may change: how long it goes on and how it reports, not what it learns.
RESUMABLE = ("trainer.total_steps", "trainer.log_every", "trainer.eval_every", "trainer.eval_episodes",
             "trainer.checkpoint_every", "trainer.keep_checkpoints", "logger", "device", "threads")
GROUPS = ("algo", "env", "model", "reward", "randomisation", "logger", "preset")


def resume_config(cfg, run_dir: Path, overrides: list[str]):
    """The run's saved config, with the overrides a resume may change; a conflicting one is an error."""
    if not is_run_dir(run_dir):
        raise LfdError(f"resume={run_dir} is not an lfd run directory (no config.yaml and run.json)")
    saved = load_run_config(run_dir)
    for override in overrides:
        key, _, value = override.lstrip("+~").partition("=")
        if key == "resume" or key.startswith("hydra"):
            continue
        if key.startswith(RESUMABLE):
            OmegaConf.update(saved, key, OmegaConf.select(cfg, key), force_add=True)
            continue
        if key == "preset":
            raise LfdError("resume: preset= cannot change a resumed run; set trainer.* keys instead")
        if key in GROUPS:
            ours, theirs = OmegaConf.select(cfg, f"{key}.name"), OmegaConf.select(saved, f"{key}.name")
        else:
            ours, theirs = OmegaConf.select(cfg, key), OmegaConf.select(saved, key)
        if ours != theirs:
            raise LfdError(f"resume: {override} conflicts with the run's {key}={theirs}; a resumed run "
                           f"keeps its config (only {', '.join(RESUMABLE)} may change)")
    saved.resume = str(run_dir)
    return saved


def make_sampler(replay_cfg, storage: ReplayStorage, rng, env, device):
    if replay_cfg.sampler == "uniform":
        return UniformSampler(storage, rng, device)
    if replay_cfg.sampler == "her":
        return HerSampler(storage, rng, env.unwrapped.compute_reward, replay_cfg.her_strategy,
                          replay_cfg.her_k, device)
    raise one_of("algo.replay.sampler", replay_cfg.sampler, ("uniform", "her"))


def train(cfg, run_dir: Path, overrides: list[str]) -> dict:
    if cfg.resume:
        run_dir = Path(cfg.resume)
        cfg = resume_config(cfg, run_dir, overrides)
    entry = lookup(cfg.algo.name)
    if entry.loop != "off_policy":
        raise LfdError(f"algo {cfg.algo.name}: loop {entry.loop} is not available yet")
    torch.set_num_threads(cfg.threads)
    device = resolve_device(cfg.device)
    if cfg.deterministic_torch:
        torch.use_deterministic_algorithms(True)
    rng = seed_everything(cfg.seed)

    eval_env = make_env(cfg.env)
    spec = EnvSpec.of(eval_env)
    check_compatible(cfg, spec)
    run = Run(run_dir, cfg, {"obs_dim": spec.obs_dim, "act_dim": spec.act_dim,
                             "observation_space": describe_space(eval_env.observation_space),
                             "action_space": describe_space(eval_env.action_space)})
    checkpoint = None
    if cfg.resume:
        checkpoint = resolve_checkpoint(run_dir)  # before anything is written into the run dir
    else:
        run.write_config()
    run.write_status("running")

    envs = make_vec_env(cfg.env)
    agent, normalizer = build_agent(cfg, spec, device)
    storage = ReplayStorage(cfg.algo.replay.capacity, envs.num_envs, spec.obs_shape, spec.act_dim, spec.goal_dim)
    sampler = make_sampler(cfg.algo.replay, storage, rng, eval_env, device)
    logger = MetricsLogger(run.path, cfg.logger, f"{cfg.algo.name}-{cfg.env.name}-s{cfg.seed}",
                           OmegaConf.to_container(cfg, resolve=True), resume=checkpoint is not None)
    display = None
    try:
        trainer = OffPolicyTrainer(cfg, run, envs, eval_env, spec, agent, Policy(agent, spec, device),
                                   normalizer, storage, sampler, rng, logger, None)
        if checkpoint is not None:
            state, _, replay = load_checkpoint(checkpoint, with_replay=True)
            trainer.load_state_dict(state, replay)
            log.info("resumed %s from %s (step %d)", run.path, checkpoint.name, trainer.counters.step)
            if cfg.trainer.save_replay and replay is None:
                log.warning("the checkpoint has no replay buffer: training continues with an empty one")
        display = LiveDisplay(cfg.trainer.total_steps, trainer.counters.step, cfg.logger.live,
                              title=f"{cfg.algo.name} {cfg.env.name}")
        trainer.display = display
        result = trainer.train()
    except BaseException as exc:
        status = "interrupted" if isinstance(exc, (KeyboardInterrupt, Interrupted)) else "failed"
        run.write_status(status, error=str(exc) or type(exc).__name__)
        raise
    finally:
        if display is not None:
            display.close()
        logger.close()
        envs.close()
        eval_env.close()
    run.write_status("done", step=trainer.counters.step, final_eval=_summary(result))
    log.info("run %s: eval return %.3f, success %s after %d steps", run.path, result["return_mean"],
             result["success_rate"], trainer.counters.step)
    return result


def _summary(result: dict) -> dict:
    return {k: result[k] for k in ("return_mean", "return_std", "success_rate", "length_mean", "step")}
