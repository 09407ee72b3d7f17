"""`lfd train`: from a composed config to a finished run directory.

:func:`train` is a short composition of named builders: the typed config, the envs, the run
directory, the agent, the demos, the reward, the sampler and the loop; each is passed into the
loop, which owns nothing it did not receive. Resume rebuilds the same objects from the run's own
config.yaml and loads the latest checkpoint into them.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from lfd.algos.residual import saved_base
from lfd.build import build_agent, build_policy, check_compatible, resolve_device, uses_demos
from lfd.config import BCRNNConfig, HBCConfig, ImitationRewardConfig, as_dict, from_saved, typed
from lfd.data.demos import load_demos
from lfd.data.samplers import build_sampler
from lfd.data.storage import ReplayStorage
from lfd.data.supervised import SupervisedData, split_episodes
from lfd.demos_cmd import default_demos
from lfd.envs.episode import run_episode
from lfd.envs.make import (EnvSpec, check_saved_env_id, describe_space, make_env, make_vec_env, policy_input,
                           randomise_args)
from lfd.envs.randomise import dynamics_params
from lfd.envs.randomise.adr import ADR
from lfd.errors import LfdError
from lfd.loops.base import Interrupted
from lfd.loops.demo_resets import DemoResets
from lfd.loops.imitation import DAggerLoop, OfflineBCLoop
from lfd.loops.off_policy import OffPolicyLoop
from lfd.loops.on_policy import OnPolicyLoop
from lfd.loops.planning import PlanningLoop
from lfd.policy import PlanningPolicy, make_expert
from lfd.registry import ENV_LOOPS, lookup
from lfd.rewards import build_reward
from lfd.runs.checkpoint import load_checkpoint, read_meta, resolve_checkpoint
from lfd.runs.metrics import MetricsLogger
from lfd.runs.progress import LiveDisplay
from lfd.runs.run_dir import Run, is_run_dir, load_run_config
from lfd.seeding import seed_everything

log = logging.getLogger("lfd")

# What a resumed run may change: how long it goes on and how it reports, not what it learns.
RESUMABLE = ("trainer.total_steps", "trainer.log_every", "trainer.eval_every", "trainer.eval_episodes",
             "trainer.checkpoint_every", "trainer.keep_checkpoints", "logger", "device", "threads")
GROUPS = ("algo", "env", "model", "reward", "randomisation", "dynamics", "logger", "preset")
SUBSAMPLE_STREAM = 20  # demos.subsample's offsets: a generator of their own, seeded by (seed, this)


def train(cfg, run_dir: Path, overrides: list[str]) -> dict:
    """Train one run. ``cfg`` is Hydra's composed config; it is validated and typed here, once."""
    if cfg.resume:
        run_dir = Path(cfg.resume)
        cfg = from_saved(resume_config(cfg, run_dir, overrides), strict=False)
    else:
        cfg = typed(cfg)
    entry = lookup(cfg.algo.name)
    if cfg.resume and entry.loop not in ENV_LOOPS:
        raise LfdError(f"resume is not supported for algo {cfg.algo.name} (imitation runs are short: rerun it)")
    device = setup_torch(cfg)
    if not cfg.demos.dataset and cfg.demos.collect and not cfg.resume and uses_demos(cfg):
        cfg.demos.dataset = default_demos(cfg, log)  # None (no scripted expert): check_compatible says why
    rng = seed_everything(cfg.seed)
    adr = build_adr(cfg)
    # Evaluation sees the nominal env unless randomisation.evaluate (the wrapper still appends the
    # nominal parameters with randomisation.observe, so the policy's input size is the same).
    eval_env = make_env(cfg.env, randomise=randomise_args(cfg.randomisation, cfg.env, active=cfg.randomisation.evaluate))
    spec = EnvSpec.of(eval_env)
    check_compatible(cfg, spec)
    run = Run(run_dir, cfg, env_meta(spec, eval_env))
    checkpoint = resolve_checkpoint(run_dir) if cfg.resume else None  # before anything is written into the run dir
    closers = [eval_env.close]
    display, loop, started = None, None, False
    try:
        agent, normalizer = build_agent(cfg, spec, device, eval_env, resumed_residual_base(cfg, checkpoint))
        resumed_step = None if checkpoint is None else read_meta(checkpoint)["step"]
        logger = MetricsLogger(run.path, cfg.logger, f"{cfg.algo.name}-{cfg.env.name}-s{cfg.seed}", as_dict(cfg),
                               resume=False if resumed_step is None else resumed_step)
        closers.insert(0, logger.close)
        parts = dict(cfg=cfg, run=run, eval_env=eval_env, spec=spec, agent=agent,
                     policy=build_policy(cfg, agent, spec, device, eval_env),
                     normalizer=normalizer, rng=rng, logger=logger, device=device, closers=closers,
                     resumed=checkpoint is not None, adr=adr)
        loop = LOOP_BUILDERS[entry.loop](**parts)
        if checkpoint is not None:
            restore(loop, checkpoint, cfg)
        # a resume rewrites it too: config.yaml says what the run is now (trainer.total_steps=400 when a 200-step
        # run was continued to 400), so lfd report labels and groups it by what it did
        run.write_config()
        # From here the run has started: it records how it ends (a failure while building it, e.g. a
        # dataset without simulator states, leaves no run.json, and the CLI removes the directory).
        run.write_status("running", resumed_from=resumed_step)
        started = True
        start = loop.counters.step if entry.loop in ENV_LOOPS else 0
        display = LiveDisplay(cfg.trainer.total_steps, start, cfg.logger.live, title=f"{cfg.algo.name} {cfg.env.name}")
        loop.display = display
        result = loop.train()
    except BaseException as exc:
        if started or checkpoint is not None:
            status = "interrupted" if isinstance(exc, (KeyboardInterrupt, Interrupted)) else "failed"
            progress = {"step": loop.step} if loop is not None and loop.step else {}  # (the README promises it)
            run.write_status(status, error=str(exc) or type(exc).__name__, **progress)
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


# ---------------------------------------------------------------------------------- builders
def resume_config(cfg, run_dir: Path, overrides: list[str]):
    """The run's saved config, with the overrides a resume may change; a conflicting one is an error."""
    if not is_run_dir(run_dir):
        raise LfdError(f"resume={run_dir} is not an lfd run directory (no config.yaml and run.json)")
    saved = load_run_config(run_dir)
    if not any(o.lstrip("+~").startswith("env.id=") for o in overrides):  # an env.id=... given now is trusted
        check_saved_env_id(OmegaConf.select(saved, "env.id"), run_dir / "config.yaml")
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


def resumed_residual_base(cfg, checkpoint: Path | None) -> dict | None:
    """A resumed residual run's checkpoint base, from its own checkpoint (not algo.residual_path,
    which may have moved since); None for every other run."""
    if checkpoint is None or getattr(cfg.algo, "residual", "none") != "checkpoint":
        return None
    return saved_base(load_checkpoint(checkpoint)[0]["agent"])


def setup_torch(cfg) -> torch.device:
    torch.set_num_threads(cfg.threads)
    if cfg.deterministic_torch:
        torch.use_deterministic_algorithms(True)
    return resolve_device(cfg.device)


def env_meta(spec: EnvSpec, env) -> dict:
    return {"obs_dim": spec.obs_dim, "act_dim": spec.act_dim,
            "observation_space": describe_space(env.observation_space),
            "action_space": describe_space(env.action_space)}


def build_demos(cfg, env, normalizer):
    """The run's demonstrations (demos=<id>), with the normaliser's statistics taken from them; or None."""
    if not cfg.demos.dataset:
        return None
    demos = load_demos(cfg.demos.dataset, env, cfg.demos.episodes, cfg.seed, cfg.demos.root)
    if cfg.demos.subsample > 1:  # offsets from their own stream: the run's rng draws as without subsampling
        total = len(demos)
        demos = demos.subsampled(cfg.demos.subsample, np.random.default_rng([cfg.seed, SUBSAMPLE_STREAM]))
        log.info("demos %s: demos.subsample=%d kept one transition in %d of each episode, %d of %d",
                 demos.dataset_id, cfg.demos.subsample, cfg.demos.subsample, len(demos), total)
    normalizer.update(demos.normalizer_rows())  # (pixels: the vectors beside the frames)
    return demos


def build_demo_resets(cfg, demos, rng):
    """Demo-state resets for a fraction algo.demo_reset_prob of training episodes, or None."""
    if cfg.algo.demo_reset_prob <= 0:
        return None
    if "randomisation" in (demos.states or {}) and not (cfg.randomisation.dynamics or cfg.randomisation.adr):
        raise LfdError(f"demos {demos.dataset_id} were collected under dynamics randomisation: demo-state resets "
                       "restore their parameters, so the run must randomise the same ones (randomisation=dynamics), "
                       "or set algo.demo_reset_prob=0")
    return DemoResets(demos, cfg.algo.demo_reset_prob, rng)


def build_adr(cfg):
    """randomisation=adr's shared ranges (None otherwise); its bad settings are refused here, before a run dir."""
    if cfg.randomisation.adr is None:
        dynamics_params(cfg.randomisation, cfg.env)  # a bad parameter spec: one line now, not in a worker
        return None
    return ADR(dynamics_params(cfg.randomisation, cfg.env), cfg.randomisation.adr)


def training_randomise(cfg, run, adr=None):
    """The training envs' randomisation: each episode's parameters go to <run>/randomisation.jsonl."""
    return randomise_args(cfg.randomisation, cfg.env, adr=adr, log_path=run.path / "randomisation.jsonl")


def build_envs(cfg, closers, run=None, adr=None, reward=None):
    """The training envs; they render a frame beside the state where the reward reads one (reward=video)."""
    from lfd.rewards.video import render_args

    envs = make_vec_env(cfg.env, training_randomise(cfg, run, adr) if run is not None else None,
                        frames=render_args(cfg, reward))
    closers.append(envs.close)
    return envs


def replay_frame_stack(env_cfg, spec) -> int:
    """Pixels: replay shares frames between stacks (lfd.data.storage.ReplayStorage), so it needs their
    number; 0 (whole observations) for state."""
    from lfd.envs.pixels import pixels_args

    args = pixels_args(env_cfg)
    # an env whose own observations are images (env.obs=state, a uint8 (C, H, W) Box: not PixelObservation's
    # stacks) is kept whole: lfd does not know how, or whether, its channels stack frames
    return args["frame_stack"] if spec.pixels and args is not None else 0


def build_off_policy(cfg, run, eval_env, spec, agent, policy, normalizer, rng, logger, device, closers, resumed,
                     adr=None):
    demos = build_demos(cfg, eval_env, normalizer)
    state_normalizer = getattr(agent, "state_normalizer", None)
    if demos is not None and demos.state is not None and state_normalizer is not None:
        state_normalizer.update(demos.state)  # the asymmetric critic reads demo rows' states too
    reward = build_reward(cfg, spec, demos, device)
    envs = build_envs(cfg, closers, run, adr, reward)
    storage = ReplayStorage(cfg.algo.replay.capacity, envs.num_envs, spec.obs_shape, spec.stored_act_dim,
                            spec.goal_dim, obs_dtype=spec.obs_dtype,
                            state_dim=spec.state_dim if getattr(cfg.algo, "asymmetric", False) else 0,
                            proprio_dim=spec.proprio_dim,
                            scalars=reward.collected_fields if reward is not None else (),
                            frame_stack=replay_frame_stack(cfg.env, spec))
    sampler = build_sampler(cfg.algo, storage, demos, spec, eval_env, rng, device, cfg.trainer.total_steps)
    loop = OffPolicyLoop(cfg, run, envs, eval_env, spec, agent, policy, normalizer, storage, sampler, rng, logger,
                         None, build_demo_resets(cfg, demos, rng), reward)
    loop.adr = adr
    return loop


def build_on_policy(cfg, run, eval_env, spec, agent, policy, normalizer, rng, logger, device, closers, resumed,
                    adr=None):
    demos = build_demos(cfg, eval_env, normalizer)
    reward = build_reward(cfg, spec, demos, device)
    envs = build_envs(cfg, closers, run, adr, reward)
    if cfg.algo.bc_warmstart_updates > 0 and not resumed:
        bc_warmstart(cfg, agent, spec, demos, device)
    loop = OnPolicyLoop(cfg, run, envs, eval_env, spec, agent, policy, normalizer, rng, logger, None,
                        build_demo_resets(cfg, demos, rng), reward)
    loop.adr = adr
    return loop


def bc_warmstart(cfg, agent, spec, demos, device) -> None:
    """Maximum-likelihood steps on the demos before an on-policy run's first rollout."""
    rows = demos.tensors(spec, device)
    generator = torch.Generator().manual_seed(cfg.seed)
    metrics = agent.bc_warmstart(rows["obs"], rows["action"], cfg.algo.bc_warmstart_updates, cfg.algo.batch_size,
                                 generator)
    log.info("BC warm start: %d updates, final NLL %.3f", cfg.algo.bc_warmstart_updates, metrics["bc_warmstart_nll"])


def _imitation_parts(run, agent, policy, normalizer, eval_env, rng, logger) -> dict:
    return dict(run=run, agent=agent, policy=policy, normalizer=normalizer, eval_env=eval_env, rng=rng,
                logger=logger, display=None)


def build_offline(cfg, run, eval_env, spec, agent, policy, normalizer, rng, logger, device, closers, resumed,
                  adr=None):
    """BC, BC-RNN and HBC from demos, with whole episodes held out for early stopping."""
    demos = build_demos(cfg, eval_env, normalizer)
    window = cfg.algo.window if isinstance(cfg.algo, BCRNNConfig) else 1
    horizon = cfg.algo.subgoal_horizon if isinstance(cfg.algo, HBCConfig) else None  # hbc: future observations
    train_data, holdout = split_episodes(demos, spec, cfg.algo.holdout_fraction, rng, window, horizon)
    return OfflineBCLoop(cfg, train_data=train_data, holdout=holdout,
                         **_imitation_parts(run, agent, policy, normalizer, eval_env, rng, logger))


def build_dagger(cfg, run, eval_env, spec, agent, policy, normalizer, rng, logger, device, closers, resumed,
                 adr=None):
    """DAgger's first data: demos=<id> if given, else algo.initial_expert_episodes of the expert."""
    demos = build_demos(cfg, eval_env, normalizer)
    env = make_env(cfg.env, randomise=training_randomise(cfg, run))  # its rollouts are training data
    closers.append(env.close)
    expert = make_expert(cfg.expert.name, env, cfg.env.id, cfg.expert.path, 0.0, cfg.seed)
    if demos is not None:
        data = SupervisedData(demos.obs, spec.to_stored_action(demos.actions), demos.episode_starts)
    else:
        data = SupervisedData(np.zeros((0, spec.obs_dim)), np.zeros((0, spec.stored_act_dim)), np.zeros(0, np.int64))
        for i in range(cfg.algo.initial_expert_episodes):
            episode = run_episode(env, expert.act, seed=cfg.seed + 20_000 + i)
            data.extend(policy_input(episode.observation_arrays())[:-1],
                        spec.to_stored_action(np.stack(episode.actions)))
        normalizer.update(data.obs)
    return DAggerLoop(cfg, train_data=data, expert=expert, env=env, spec=spec,
                      **_imitation_parts(run, agent, policy, normalizer, eval_env, rng, logger))


def build_planning(cfg, run, eval_env, spec, agent, policy, normalizer, rng, logger, device, closers, resumed,
                   adr=None):
    """A planner acting in every training env: one copy per env, each on a model of that env."""
    from lfd.dynamics import build_dynamics

    envs = build_envs(cfg, closers, run, adr)
    log.info("%s (dynamics=%s)", agent.describe(), cfg.dynamics.name)
    if cfg.demos.dataset and not resumed and getattr(agent, "learns", False):  # a resumed run's data holds them
        demos = build_demos(cfg, eval_env, normalizer)  # (a planner reads raw observations: the statistics are unused)
        params = agent.dynamics.physical_parameters(eval_env)  # demos come from the env as built (dynamics=gn)
        agent.record(demos.obs, demos.actions, demos.rewards, demos.next_obs,
                     None if params is None else np.repeat(params[None], len(demos.obs), 0))
        log.info("pets: its data starts with %d transitions of %d demo episodes (%s); the first model fit uses them",
                 len(demos), demos.num_episodes, demos.dataset_id)

    def make_actor(env):  # a learned model is one, shared: fitted on every env's transitions
        model = agent.dynamics if agent.dynamics.learned else build_dynamics(cfg.dynamics, env)
        return PlanningPolicy(agent.spawn(model), env)

    loop = PlanningLoop(cfg, run, envs, eval_env, spec, agent, policy, normalizer, rng, logger, None, make_actor)
    loop.adr = adr
    return loop


def build_mbpo(cfg, run, eval_env, spec, agent, policy, normalizer, rng, logger, device, closers, resumed,
               adr=None):
    """The off-policy loop's parts plus the model, D_model and the sampler that mixes D_env with it."""
    from lfd.algos.mbpo import MixedSampler
    from lfd.dynamics import build_dynamics
    from lfd.loops.mbpo import MBPOLoop, ModelBuffer, model_buffer_capacity

    demos = build_demos(cfg, eval_env, normalizer)
    # reward=imitation|mix|learned: every SAC batch, model rows included, is rescored by the reward's terms
    # (OffPolicyLoop._learn); the model's reward head predicts the task term
    reward = build_reward(cfg, spec, demos, device)
    adversarial = isinstance(cfg.reward, ImitationRewardConfig)  # reward=imitation|mix: a discriminator learns
    envs = build_envs(cfg, closers, run, adr)
    storage = ReplayStorage(cfg.algo.replay.capacity, envs.num_envs, spec.obs_shape, spec.stored_act_dim)
    if demos is not None and adversarial:
        log.info("mbpo: the demos (%s) are the discriminator's expert rows; they do not seed D_env, whose rows are "
                 "its policy rows", demos.dataset_id)
    elif demos is not None and not resumed:  # D_env starts with the demos (a resumed run's replay holds them)
        seeded = storage.prefill({"obs": demos.obs, "action": spec.to_stored_action(demos.actions),
                                  "reward": demos.rewards, "next_obs": demos.next_obs,
                                  "terminated": demos.terminations})
        log.info("mbpo: D_env starts with %d transitions of %d demo episodes (%s); the first model fit uses them",
                 seeded, demos.num_episodes, demos.dataset_id)
    real = build_sampler(cfg.algo, storage, None, spec, eval_env, rng, device, cfg.trainer.total_steps)
    model_buffer = ModelBuffer(model_buffer_capacity(cfg.algo), spec.obs_dim, spec.stored_act_dim)
    sampler = MixedSampler(real, model_buffer, cfg.algo.real_ratio, rng, device)
    loop = MBPOLoop(cfg, run, envs, eval_env, spec, agent, policy, normalizer, storage, sampler, rng, logger, None,
                    reward=reward, model=build_dynamics(cfg.dynamics, eval_env), model_buffer=model_buffer)
    loop.adr = adr
    return loop


# One builder per loop family (the registry names each algorithm's loop).
LOOP_BUILDERS = {"off_policy": build_off_policy, "on_policy": build_on_policy, "offline": build_offline,
                 "dagger": build_dagger, "planning": build_planning, "mbpo": build_mbpo}


def restore(loop, checkpoint: Path, cfg) -> None:
    state, _, replay = load_checkpoint(checkpoint, with_replay=True)
    try:
        loop.load_state_dict(state, replay)
    except (KeyError, RuntimeError, ValueError, TypeError, IndexError) as exc:  # shapes or keys that do not fit
        why = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())[:300]
        raise LfdError(f"checkpoint {checkpoint} does not fit the run's config ({type(exc).__name__}: {why})") from None
    log.info("resumed %s from %s (step %d)", loop.run.path, checkpoint.name, loop.counters.step)
    if isinstance(loop, OffPolicyLoop) and cfg.trainer.save_replay and replay is None:
        log.warning("the checkpoint has no replay buffer: training continues with an empty one")


def _summary(result: dict) -> dict:
    return {k: result[k] for k in ("return_mean", "return_std", "success_rate", "length_mean", "step")}
