"""`lfd train`: from a composed config to a finished run directory.

Everything the loop needs is built here and passed in: envs, agent, replay storage and sampler,
metric sinks and the live display. Resume rebuilds the same objects from the run's own
config.yaml and loads the latest checkpoint into them.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from lfd.build import build_agent, check_compatible, resolve_device
from lfd.data.priority import PrioritizedDemoMixSampler, PrioritizedSampler
from lfd.data.replay import DemoMixSampler, HerSampler, ReplayStorage, UniformSampler, demo_storage
from lfd.envs.make import EnvSpec, describe_space, make_env, make_vec_env
from lfd.errors import LfdError, one_of
from lfd.data.demos import load_demos, run_episode
from lfd.data.supervised import SupervisedData, split_episodes
from lfd.envs.experts import make_expert
from lfd.envs.make import policy_input
from lfd.loops.imitation import DAgger, OfflineBC
from lfd.loops.base import Interrupted
from lfd.loops.demo_resets import DemoResets
from lfd.loops.off_policy import OffPolicyTrainer
from lfd.loops.on_policy import OnPolicyTrainer
from lfd.reward import build_reward
from lfd.policy import Policy
from lfd.registry import ENV_LOOPS, lookup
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


def make_sampler(algo_cfg, storage: ReplayStorage, rng, env, device, total_steps: int = 100_000):
    replay_cfg = algo_cfg.replay
    if replay_cfg.n_step < 1:
        raise LfdError(f"algo.replay.n_step must be >= 1, got {replay_cfg.n_step}")
    extra_n = getattr(algo_cfg, "n_step_loss", 0)  # DQfD's J_n beside the 1-step loss
    if replay_cfg.sampler == "uniform":
        return UniformSampler(storage, rng, device, replay_cfg.n_step, algo_cfg.gamma, extra_n)
    if replay_cfg.sampler == "her":
        if replay_cfg.n_step > 1:
            raise LfdError("algo.replay.n_step > 1 is not combined with HER (relabelled rewards would need "
                           "recomputing along each k-step path); use n_step=1 or sampler=uniform|per")
        return HerSampler(storage, rng, env.unwrapped.compute_reward, replay_cfg.her_strategy,
                          replay_cfg.her_k, device)
    if replay_cfg.sampler == "per":
        return PrioritizedSampler(storage, rng, replay_cfg.per_alpha, replay_cfg.per_beta0, total_steps,
                                  replay_cfg.per_eps, algo_cfg.gamma, replay_cfg.n_step, device, extra_n)
    raise one_of("algo.replay.sampler", replay_cfg.sampler, ("uniform", "her", "per", "per_demos"))


def train(cfg, run_dir: Path, overrides: list[str]) -> dict:
    if cfg.resume:
        run_dir = Path(cfg.resume)
        cfg = resume_config(cfg, run_dir, overrides)
    entry = lookup(cfg.algo.name)
    if cfg.resume and entry.loop not in ENV_LOOPS:
        raise LfdError(f"resume is not supported for algo {cfg.algo.name} (imitation runs are short: rerun it)")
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
    agent, normalizer = build_agent(cfg, spec, device)
    policy = Policy(agent, spec, device)
    closers = [eval_env.close]
    if entry.loop in ENV_LOOPS:
        envs = make_vec_env(cfg.env)
        closers.append(envs.close)
        demos = run_demos(cfg, eval_env, normalizer) if cfg.demos.dataset else None
        demo_resets = make_demo_resets(cfg, demos, rng)
        reward_fn = build_reward(cfg, spec, demos, device)
        total = cfg.trainer.total_steps
    else:
        total = cfg.algo.max_updates
        if entry.loop == "dagger":
            total += cfg.algo.iterations * cfg.algo.updates_per_iteration
    if entry.loop == "off_policy":
        storage = ReplayStorage(cfg.algo.replay.capacity, envs.num_envs, spec.obs_shape, spec.stored_act_dim,
                                spec.goal_dim)
        per_demos = cfg.algo.replay.sampler == "per_demos"  # its pool holds the demos: built below
        sampler = None if per_demos else make_sampler(cfg.algo, storage, rng, eval_env, device, cfg.trainer.total_steps)
        if demos is not None:  # RL with demonstrations (Nair et al. 2018)
            if per_demos:  # DDPGfD: demos and agent data in one prioritised pool
                sampler = PrioritizedDemoMixSampler(
                    storage, demo_storage(demos, spec), rng, cfg.algo.replay.per_demo_bonus,
                    priority=cfg.algo.replay.per_demo_priority,
                    alpha=cfg.algo.replay.per_alpha, beta0=cfg.algo.replay.per_beta0,
                    beta_steps=cfg.trainer.total_steps, eps=cfg.algo.replay.per_eps, gamma=cfg.algo.gamma,
                    n_step=cfg.algo.replay.n_step, device=device, extra_n_step=getattr(cfg.algo, "n_step_loss", 0))
            elif cfg.algo.demo_share > 0:
                if cfg.algo.replay.sampler == "per":
                    raise LfdError("prioritised replay with a fixed demo share is not built; for priorities over "
                                   "demos and agent data use algo.replay.sampler=per_demos algo.demo_share=0, "
                                   "for a fixed share algo.replay.sampler=uniform or her")
                demo_sampler = make_sampler(cfg.algo, demo_storage(demos, spec), rng, eval_env, device)
                sampler = DemoMixSampler(sampler, demo_sampler, cfg.algo.demo_share)
    elif entry.loop == "on_policy" and cfg.algo.bc_warmstart_updates > 0 and checkpoint is None:
        bc_warmstart(cfg, agent, spec, demos, device)
    logger = MetricsLogger(run.path, cfg.logger, f"{cfg.algo.name}-{cfg.env.name}-s{cfg.seed}",
                           OmegaConf.to_container(cfg, resolve=True), resume=checkpoint is not None)
    closers.insert(0, logger.close)
    display = None
    try:
        if entry.loop == "off_policy":
            trainer = OffPolicyTrainer(cfg, run, envs, eval_env, spec, agent, policy, normalizer, storage,
                                       sampler, rng, logger, None, demo_resets, reward_fn)
        elif entry.loop == "on_policy":
            trainer = OnPolicyTrainer(cfg, run, envs, eval_env, spec, agent, policy, normalizer, rng, logger, None,
                                      demo_resets, reward_fn)
        else:
            trainer = build_imitation(cfg, entry.loop, run, agent, policy, normalizer, spec, eval_env, rng,
                                      logger, closers)
        if checkpoint is not None:
            state, _, replay = load_checkpoint(checkpoint, with_replay=True)
            trainer.load_state_dict(state, replay)
            log.info("resumed %s from %s (step %d)", run.path, checkpoint.name, trainer.counters.step)
            if cfg.trainer.save_replay and replay is None:
                log.warning("the checkpoint has no replay buffer: training continues with an empty one")
        start = trainer.counters.step if entry.loop in ENV_LOOPS else 0
        display = LiveDisplay(total, start, cfg.logger.live, title=f"{cfg.algo.name} {cfg.env.name}")
        trainer.display = display
        result = trainer.train()
    except BaseException as exc:
        status = "interrupted" if isinstance(exc, (KeyboardInterrupt, Interrupted)) else "failed"
        run.write_status(status, error=str(exc) or type(exc).__name__)
        raise
    finally:
        if display is not None:
            display.close()
        for close in closers:
            close()
    run.write_status("done", step=result["step"], final_eval=_summary(result))
    log.info("run %s: eval return %.3f, success %s after %d steps", run.path, result["return_mean"],
             result["success_rate"], result["step"])
    return result


def make_demo_resets(cfg, demos, rng):
    """Demo-state resets for a fraction algo.demo_reset_prob of training episodes, or None."""
    if getattr(cfg.algo, "demo_reset_prob", 0.0) <= 0:
        return None
    return DemoResets(demos, cfg.algo.demo_reset_prob, rng)


def bc_warmstart(cfg, agent, spec, demos, device) -> None:
    """Maximum-likelihood steps on the demos before an on-policy run's first rollout."""
    rows = demos.tensors(spec, device)
    generator = torch.Generator().manual_seed(cfg.seed)
    metrics = agent.bc_warmstart(rows["obs"], rows["action"], cfg.algo.bc_warmstart_updates, cfg.algo.batch_size,
                                 generator)
    log.info("BC warm start: %d updates, final NLL %.3f", cfg.algo.bc_warmstart_updates, metrics["bc_warmstart_nll"])


def run_demos(cfg, env, normalizer):
    """The run's demonstrations (demos=<id>), with the normaliser's statistics taken from them."""
    demos = load_demos(cfg.demos.dataset, env, cfg.demos.episodes, cfg.seed, cfg.demos.root)
    normalizer.update(demos.obs)
    return demos


def build_imitation(cfg, loop: str, run, agent, policy, normalizer, spec, eval_env, rng, logger, closers):
    """BC, BC-RNN (offline, from demos) and DAgger (from an expert, optionally seeded with demos)."""
    window = getattr(cfg.algo, "window", 1)
    demos = None
    if cfg.demos.dataset:
        demos = run_demos(cfg, eval_env, normalizer)
    common = dict(run=run, agent=agent, policy=policy, normalizer=normalizer, eval_env=eval_env, rng=rng,
                  logger=logger, display=None)
    if loop == "offline":
        train_data, holdout = split_episodes(demos, spec, cfg.algo.holdout_fraction, rng, window)
        return OfflineBC(cfg, train_data=train_data, holdout=holdout, **common)
    env = make_env(cfg.env)
    closers.append(env.close)
    expert = make_expert(cfg.expert.name, env, cfg.env.id, cfg.expert.path, 0.0, cfg.seed)
    if demos is not None:
        data = SupervisedData(demos.obs, spec.to_stored_action(demos.actions), demos.episode_starts, window)
    else:  # DAgger's round 0: expert-only episodes
        data = SupervisedData(np.zeros((0, spec.obs_dim)), np.zeros((0, spec.stored_act_dim)), np.zeros(0, np.int64))
        for i in range(cfg.algo.initial_expert_episodes):
            obs, actions, *_ = run_episode(env, expert.act, seed=cfg.seed + 20_000 + i)
            data.extend(policy_input(obs)[:-1], spec.to_stored_action(actions))
        normalizer.update(data.obs)
    return DAgger(cfg, train_data=data, expert=expert, env=env, spec=spec, **common)


def _summary(result: dict) -> dict:
    return {k: result[k] for k in ("return_mean", "return_std", "success_rate", "length_mean", "step")}
