"""Builds the objects a run needs from its typed config: shared by ``lfd train``, ``lfd eval`` and resume."""

from __future__ import annotations

import numpy as np
import torch

from lfd.algos.common import aux_range, aux_target
from lfd.algos.residual import PolicyBase, ResidualAgent, ScriptedBase, saved_base
from lfd.config import (ActorCriticConfig, BCRNNConfig, HBCConfig, EnsembleDynamicsConfig, OffPolicyConfig, OnPolicyConfig,
                        ILQRConfig, PETSConfig, as_dict, extra_n_step, from_saved)
from lfd.envs.experts import has_continuous_scripted_expert
from lfd.envs.make import EnvSpec
from lfd.errors import LfdError, one_of
from lfd.models.cnn import AUGMENTATIONS
from lfd.models.normalizer import RunningNormalizer
from lfd.registry import ALGORITHMS, ENV_LOOPS, lookup
from lfd.rewards import check_reward_config
from lfd.rewards.intrinsic import separate_intrinsic_value

RANDOMISATIONS = ("none", "dynamics", "observation", "action", "visual", "adr")
RESIDUAL_BASES = ("none", "scripted", "checkpoint")  # algo.residual (lfd/algos/residual.py)


def resolve_device(name: str) -> torch.device:
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise LfdError(f"device={name} asked for, but torch sees no CUDA device; use device=cpu")
    try:
        device = torch.device(name)
    except RuntimeError:
        raise LfdError(f"unknown device '{name}'; examples: cpu, cuda, cuda:0") from None
    try:  # a device type torch knows but this machine lacks (mps, xpu) fails here, not at the first update
        torch.zeros(1, device=device)
    except Exception:  # torch's own message is a page long (the list of its backends)
        raise LfdError(f"device={name} cannot be used here: this torch build or machine has no working "
                       f"{device.type} backend; use device=cpu") from None
    return device


def replays_demos(algo) -> bool:
    """An off-policy algo that samples demo rows from their own replay (demo share, BC loss, PER over demos)."""
    if not isinstance(algo, OffPolicyConfig):
        return False
    bc_weight = algo.bc_weight if isinstance(algo, ActorCriticConfig) else 0.0
    return algo.demo_share > 0 or bc_weight > 0 or algo.replay.sampler == "per_demos"


def uses_demos(cfg) -> str | None:
    """Why this run needs demos=<id> (a short reason), or None when it does not."""
    algo = cfg.algo
    if lookup(algo.name).loop == "offline":
        return f"algo={algo.name} clones demonstrations"
    if cfg.reward.name in ("imitation", "mix"):
        return f"reward={cfg.reward.name} trains a discriminator against demonstrations"
    if replays_demos(algo):
        return f"algo={algo.name} replays demonstrations"
    if isinstance(algo, (OffPolicyConfig, OnPolicyConfig)) and algo.demo_reset_prob > 0:
        return "algo.demo_reset_prob > 0 starts episodes from demonstration states"
    if isinstance(algo, OnPolicyConfig) and algo.bc_warmstart_updates > 0:
        return "algo.bc_warmstart_updates > 0 clones demonstrations"
    return None


# env.obs=pixels with model=cnn: the conv encoder in front of each of these (others refuse in one line)
PIXEL_ALGOS = ("sac", "td3", "sac_her", "td3_her", "sac_her_demos", "td3_her_demos", "ppo", "trpo", "dqn",
               "bootstrapped_dqn", "bc")


def check_pixels(cfg, spec: EnvSpec) -> None:
    """model=cnn needs image observations and they need model=cnn; what pixels do not work with yet."""
    if cfg.model.name == "cnn" and not spec.pixels:
        raise LfdError(f"model=cnn reads images; env {cfg.env.name} ({cfg.env.id}) observes a vector of shape "
                       f"{spec.obs_shape}: use model=mlp, or env.obs=pixels on a MuJoCo env")
    augment = getattr(cfg.algo, "augment", "none")
    if augment not in AUGMENTATIONS:
        raise one_of("algo.augment", augment, AUGMENTATIONS)
    if augment != "none" and not spec.pixels:
        raise LfdError(f"algo.augment={augment} shifts image observations; env {cfg.env.name} observes a vector: "
                       "use algo.augment=none, or env.obs=pixels model=cnn")
    check_asymmetric(cfg, spec)
    if not spec.pixels:
        return
    if cfg.model.name != "cnn":
        raise LfdError(f"env.obs=pixels gives images of shape {spec.obs_shape}; model={cfg.model.name} is a fully "
                       "connected network for vectors: use model=cnn")
    algo = cfg.algo
    if algo.name not in PIXEL_ALGOS:
        raise LfdError(f"env.obs=pixels is supported with algo={'|'.join(PIXEL_ALGOS)} for now, not "
                       f"algo={algo.name}")
    # env.normalize_obs normalises the vectors beside the frames (goal, proprio) and an asymmetric critic's
    # state; frames are only scaled by 1/255 (lfd.models.cnn)
    replay = getattr(algo, "replay", None)
    samplers = ("uniform", "per", "her") if spec.goal else ("uniform", "per")
    unsupported = [
        # pixel demos (datasets collected with env.obs=pixels: lfd.data.demos) feed bc and the actor-critics' demo
        # replay, BC loss and demo-state resets; on-policy runs do not read them yet
        (isinstance(algo, OnPolicyConfig) and uses_demos(cfg) is not None,
         f"demonstrations with algo={algo.name} (BC warm starts and demo resets): use algo.bc_warmstart_updates=0 "
         "algo.demo_reset_prob=0, or an off-policy algo (td3_her_demos, sac_her_demos)"),
        (cfg.reward.name not in ("task", "video") or cfg.reward.bonus != "none",
         "learned rewards and bonuses: use reward=task (or reward=video)"),
        # frames are uint8 images: additive noise, a bias and appended factors are for state vectors; the
        # simulator's dynamics, visuals (lights, colours, camera, contrast), actions, latency and dropped frames apply
        (bool(cfg.randomisation.observation.noise_std or cfg.randomisation.observation.bias_std
              or cfg.randomisation.observe),
         "randomisation.observation.noise_std, bias_std or randomisation.observe (they perturb or extend state "
         "vectors): use randomisation=visual for the frames (lights, colours, camera, contrast), or latency and "
         "drop_prob"),
        (getattr(algo, "residual", "none") != "none", "a residual policy's base: use algo.residual=none"),
        (replay is not None and replay.n_step > 1, "n-step returns: use algo.replay.n_step=1"),
        (replay is not None and replay.sampler not in samplers,
         f"algo.replay.sampler={getattr(replay, 'sampler', None)}: use {'|'.join(samplers)}"),
    ]
    for bad, what in unsupported:
        if bad:
            raise LfdError(f"env.obs=pixels does not support {what} (not yet)")


def check_asymmetric(cfg, spec: EnvSpec) -> None:
    """algo.asymmetric (Pinto et al. 2018) needs frames for the actor and a state for the critic; algo.aux needs both."""
    algo = cfg.algo
    asymmetric, aux = bool(getattr(algo, "asymmetric", False)), aux_target(algo)
    if aux != "none" and not (asymmetric and spec.pixels):
        raise LfdError(f"algo.aux={aux} predicts the state from the actor's image features, which only the asymmetric "
                       "actor-critic has: use it with algo.asymmetric=true env.obs=pixels model=cnn, or algo.aux=null")
    if not asymmetric:
        return
    if not spec.pixels:
        raise LfdError(f"algo.asymmetric=true: an asymmetric critic needs image observations for the actor "
                       f"(env.obs=pixels model=cnn) and a state for the critic; env {cfg.env.name} observes a vector "
                       "(an MLP actor and critic both read it already): use algo.asymmetric=false, or env.obs=pixels")
    if spec.state_dim == 0:
        raise LfdError(f"algo.asymmetric=true: env {cfg.env.name} ({cfg.env.id}) puts no state vector in its info "
                       "(info['state']) for the critic to read: use algo.asymmetric=false")
    aux_range(algo, spec.goal, spec.state_dim)  # a Fetch field the state has (one line if not)


def check_compatible(cfg, spec: EnvSpec) -> None:
    """Errors for combinations that cannot work, before any env step or network is built (once per run)."""
    entry = lookup(cfg.algo.name)
    check_pixels(cfg, spec)
    if entry.loop == "mbpo" and cfg.reward.name == "video":  # said before the reward's own demands
        raise LfdError("algo mbpo: reward=video is fixed when a real transition is collected (the episode's "
                       "progress along the video), which a model rollout has none of: use reward=task, imitation, "
                       "mix or learned")
    check_reward_config(cfg)
    if cfg.reward.bonus != "none" and entry.loop not in ("off_policy", "on_policy"):
        raise LfdError(f"reward.bonus={cfg.reward.bonus} is a reward for an algorithm that learns from rewards in "
                       f"the env; {cfg.algo.name} does not (use reward.bonus=none, or sac, td3, dqn, ppo, ...)")
    if cfg.reward.name != "task" and entry.loop not in ENV_LOOPS:
        raise LfdError(f"reward={cfg.reward.name} needs an algorithm that learns from rewards; {cfg.algo.name} "
                       "imitates actions directly (use reward=task)")
    if cfg.randomisation.name not in RANDOMISATIONS:
        raise one_of("randomisation", cfg.randomisation.name, RANDOMISATIONS)
    if entry.actions == "continuous" and spec.discrete:
        raise LfdError(f"algo {cfg.algo.name} needs continuous actions; env {cfg.env.name} "
                       f"({cfg.env.id}) has {spec.act_dim} discrete actions")
    if entry.actions == "discrete" and not spec.discrete:
        raise LfdError(f"algo {cfg.algo.name} needs discrete actions; env {cfg.env.name} ({cfg.env.id}) has "
                       f"continuous ones: use sac, td3 or ddpg")
    if not spec.discrete and not (np.all(np.isfinite(spec.action_low)) and np.all(np.isfinite(spec.action_high))):
        raise LfdError(f"env {cfg.env.id} has unbounded actions; lfd's actors need a bounded Box")
    if entry.loop == "planning":
        _check_planner(cfg)
    elif entry.loop == "mbpo":
        _check_mbpo(cfg, spec)
    elif cfg.dynamics.name != "none":
        raise LfdError(f"dynamics={cfg.dynamics.name} is the model a planner plans with (algo=lqr|ilqr|pets); "
                       f"algo {cfg.algo.name} learns without a model: drop dynamics=")
    if entry.loop == "offline" and not cfg.demos.dataset:
        raise LfdError(f"algo {cfg.algo.name} learns from demonstrations: give demos=<dataset id> "
                       "(make one with `lfd demos collect`)")
    if isinstance(cfg.algo, HBCConfig):
        from lfd.algos.hbc import check_config

        check_config(cfg.algo)
    if isinstance(cfg.algo, OffPolicyConfig):
        _check_off_policy(cfg, spec)
    if isinstance(cfg.algo, OnPolicyConfig) and cfg.algo.bc_warmstart_updates > 0 and not cfg.demos.dataset:
        raise LfdError("algo.bc_warmstart_updates > 0 clones demonstrations: give demos=<dataset id>")
    if isinstance(cfg.algo, (OffPolicyConfig, OnPolicyConfig)):
        _check_demo_resets(cfg)
    if cfg.demos.subsample > 1:
        _check_subsample(cfg)


def _check_off_policy(cfg, spec: EnvSpec) -> None:
    algo = cfg.algo
    if algo.adversary in ("airl", "gcl"):
        raise LfdError(f"algo.adversary={algo.adversary} needs the policy's log-probabilities of demo actions: use an "
                       f"on-policy algo (airl, gcl, ppo, trpo), not {algo.name}")
    bc_weight = algo.bc_weight if isinstance(algo, ActorCriticConfig) else 0.0
    if (algo.demo_share > 0 or bc_weight > 0) and not cfg.demos.dataset:
        raise LfdError(f"algo {algo.name} uses demonstrations (demo_share={algo.demo_share}, bc_weight={bc_weight}): "
                       "give demos=<dataset id>")
    sampler = algo.replay.sampler
    if sampler == "per_demos" and not cfg.demos.dataset:
        raise LfdError("algo.replay.sampler=per_demos puts demonstrations in the prioritised pool: give demos=<id>")
    if sampler == "per_demos" and algo.demo_share > 0:
        raise LfdError("algo.replay.sampler=per_demos decides the demo share by priority: set algo.demo_share=0")
    if bc_weight > 0 and algo.demo_share <= 0 and sampler != "per_demos":
        raise LfdError("algo.bc_weight > 0 needs demo rows in each batch: set algo.demo_share (e.g. 0.125)")
    if sampler == "her" and not spec.goal:
        raise LfdError(f"algo {algo.name} uses HER, which needs a goal-conditioned env; "
                       f"{cfg.env.id} has no achieved/desired goal: use algo={algo.name.removesuffix('_her')}")
    _check_rescored_n_step(cfg)
    if isinstance(algo, ActorCriticConfig):
        _check_residual(cfg, spec)
    if algo.name == "bootstrapped_dqn":
        from lfd.algos.bootstrapped_dqn import check_config

        check_config(cfg)


def _check_rescored_n_step(cfg) -> None:
    """A reward other than the env's own (an imitation term, a mix, a video reward, a bonus) rescores each sampled
    transition's one-step reward. An n-step return sums the stored task rewards along its path, so it would
    keep the task reward (and a mix would add a one-step term to a k-step sum): refuse the pair until the
    path's steps are rescored one by one."""
    algo = cfg.algo
    if cfg.reward.name == "task" and cfg.reward.bonus == "none":
        return
    views = [f"algo.replay.n_step={algo.replay.n_step}"] if algo.replay.n_step > 1 else []
    if extra_n_step(algo) > 1:
        views.append(f"algo.n_step_loss={algo.n_step_loss} ({algo.name}'s J_n)")
    if views:
        reward = f"reward={cfg.reward.name}" + (f" reward.bonus={cfg.reward.bonus}" if cfg.reward.bonus != "none" else "")
        raise LfdError(f"{reward} rescores one-step rewards, but {' and '.join(views)} sums the stored task rewards "
                       f"over n steps, which would keep the task reward in them: set "
                       f"{' '.join(v.split(' ')[0].split('=')[0] + '=1' for v in views)}, or reward=task reward.bonus=none")


def _check_residual(cfg, spec: EnvSpec) -> None:
    """A residual policy's base must exist and act on this env (on-policy, BC, DAgger and DQN-style
    configs do not declare algo.residual: the config refuses it there, naming the algos that do)."""
    algo = cfg.algo
    if algo.residual not in RESIDUAL_BASES:
        raise one_of("algo.residual", algo.residual, RESIDUAL_BASES)
    if algo.residual_path and algo.residual != "checkpoint":
        raise LfdError(f"algo.residual_path names a base policy, which only algo.residual=checkpoint uses "
                       f"(algo.residual={algo.residual})")
    if algo.residual == "scripted" and not has_continuous_scripted_expert(cfg.env.id):
        raise LfdError(f"algo.residual=scripted: lfd has no scripted expert with continuous actions for {cfg.env.id} "
                       "(it has: Fetch{Reach,Push,PickAndPlace}-v4 and Dense, Pendulum-v1); "
                       "use algo.residual=checkpoint algo.residual_path=<a run on this env>")
    if algo.residual == "checkpoint" and not algo.residual_path:
        raise LfdError("algo.residual=checkpoint needs algo.residual_path=<run dir or checkpoint> (the base policy)")
    if algo.residual == "checkpoint" and not cfg.resume:  # a resumed run's checkpoint holds its base
        from lfd.runs.checkpoint import read_meta

        ckpt = base_checkpoint(algo.residual_path)
        check_base_fits(read_meta(ckpt), spec, ckpt)


def base_checkpoint(path: str):
    from lfd.runs.checkpoint import resolve_checkpoint

    try:
        return resolve_checkpoint(path)
    except LfdError as exc:
        raise LfdError(f"algo.residual_path: {exc}") from None


def check_base_fits(meta: dict, spec: EnvSpec, ckpt) -> None:
    """A checkpoint can be a residual's base only if it acts on this env: same input and action sizes,
    continuous actions."""
    if "config" not in meta:
        raise LfdError(f"algo.residual_path: {ckpt}/meta.json has no config: not an lfd checkpoint")
    if meta.get("action_space", {}).get("type") == "Discrete":
        raise LfdError(f"algo.residual_path: {ckpt} acts with discrete actions; a residual's base needs "
                       "continuous ones")
    # A recurrent policy acts on its observation history, which replay batches do not carry.
    algo = meta["config"].get("algo", {}).get("name", "?")
    if algo in ALGORITHMS and issubclass(ALGORITHMS[algo].schema, (BCRNNConfig, HBCConfig)):
        raise LfdError(f"algo.residual_path: {ckpt} is a recurrent policy ({algo}); a residual's base must act "
                       "on one observation (bc, dagger or an RL run)")
    trained = (meta.get("obs_dim"), meta.get("act_dim"))
    if trained != (spec.obs_dim, spec.act_dim):
        raise LfdError(f"algo.residual_path: {ckpt} was trained on {meta.get('env_id')} (obs {trained[0]}, actions "
                       f"{trained[1]}); this env has obs {spec.obs_dim}, actions {spec.act_dim}: the base must act "
                       "on it")


LEARNED_MODELS = ("ensemble", "mlp", "residual", "gn")  # dynamics= a planner fits to its own transitions


def _check_planner(cfg) -> None:
    """Planners: a model to plan with, their own cost, and training envs whose states they can read.
    (Whether lfd knows the env's dynamics, and the setpoint's size, are checked as the planner is built.)"""
    name, pets = cfg.algo.name, isinstance(cfg.algo, PETSConfig)
    learned, can_learn = cfg.dynamics.name in LEARNED_MODELS, pets or isinstance(cfg.algo, ILQRConfig)
    models = "|".join(LEARNED_MODELS)
    if cfg.dynamics.name == "none":
        model = (f"dynamics={models} (learned) or true (the simulator itself)" if pets
                 else "dynamics=true (the env's own)" + (f" or {models} (learned)" if can_learn else ""))
        raise LfdError(f"algo {name} plans with a model of the dynamics: {model}")
    if learned and not can_learn:
        raise LfdError(f"algo {name} plans on known dynamics (dynamics=true); dynamics={cfg.dynamics.name} is "
                       "learned, for algo=pets or algo=ilqr")
    if pets:
        _check_pets(cfg)
    if cfg.demos.dataset and not learned:
        raise LfdError(f"algo {name} plans on known dynamics and learns nothing from data: drop demos= "
                       "(demos seed a learned model's data: algo=pets|ilqr|mbpo with a learned dynamics=)")
    if cfg.reward.name != "task":
        raise LfdError(f"algo {name} minimises its own cost (algo.cost); reward={cfg.reward.name} needs an "
                       "algorithm that learns from rewards")
    if cfg.env.vector_mode != "sync":
        raise LfdError(f"algo {name} reads each training env's state in-process: use env.vector_mode=sync")


def _check_pets(cfg) -> None:
    """Sizes that cannot work together, said before anything is built."""
    from lfd.algos.shooting import check_planner_config

    algo, model = cfg.algo, cfg.dynamics
    if isinstance(model, EnsembleDynamicsConfig) and model.elites > model.members:
        raise LfdError(f"dynamics.elites ({model.elites}) must be <= dynamics.members ({model.members})")
    check_planner_config(algo)


def _check_mbpo(cfg, spec: EnvSpec) -> None:
    """MBPO: a probabilistic ensemble to roll out, flat observations, a uniform D_env, a model-row reward."""
    from lfd.algos.mbpo import TERMINATION_MODES, check_schedule, reward_for

    algo = cfg.algo
    if cfg.dynamics.name != "ensemble":
        raise LfdError(f"algo mbpo rolls out a learned probabilistic ensemble: dynamics=ensemble, not "
                       f"dynamics={cfg.dynamics.name}")
    if cfg.dynamics.elites > cfg.dynamics.members:
        raise LfdError(f"dynamics.elites ({cfg.dynamics.elites}) must be <= dynamics.members ({cfg.dynamics.members})")
    if spec.goal or len(spec.obs_shape) != 1:
        raise LfdError(f"algo mbpo models flat observations; {cfg.env.id} has {spec.obs_shape}"
                       + (" with goals" if spec.goal else ""))
    if algo.replay.sampler != "uniform" or algo.replay.n_step != 1:
        raise LfdError("algo mbpo mixes uniform 1-step batches of D_env and D_model: algo.replay.sampler=uniform, "
                       "algo.replay.n_step=1")
    if algo.demo_share > 0 or algo.bc_weight > 0 or algo.residual != "none":
        # (demos= alone seeds D_env: lfd/train.py's build_mbpo)
        raise LfdError("algo mbpo does not mix demos into SAC's batches or use a residual base yet: "
                       "drop algo.demo_share, algo.bc_weight and algo.residual (demos= alone seeds D_env)")
    check_schedule(algo.rollout_length)
    if algo.termination not in TERMINATION_MODES:
        raise one_of("algo.termination", algo.termination, TERMINATION_MODES)
    reward_for(algo.reward, cfg.env.id, dict(cfg.env.kwargs), spec.action_low, spec.action_high)  # one line if not


def _check_demo_resets(cfg) -> None:
    resets = cfg.algo.demo_reset_prob
    if resets > 0 and not cfg.demos.dataset:
        raise LfdError(f"algo {cfg.algo.name} starts episodes from demo states (demo_reset_prob={resets}): "
                       "give demos=<dataset id>")
    if resets > 0 and cfg.env.vector_mode != "sync":
        raise LfdError("algo.demo_reset_prob > 0 restores simulator states in-process: use env.vector_mode=sync")


def _check_subsample(cfg) -> None:
    """demos.subsample keeps independent transitions (lfd.data.demos.Demos.subsampled): refuse the
    learners that read a demo episode in order or restore its simulator states."""
    algo, n = cfg.algo, cfg.demos.subsample
    if not cfg.demos.dataset:
        raise LfdError(f"demos.subsample={n} thins demonstrations: give demos=<dataset id>")
    if isinstance(algo, (BCRNNConfig, HBCConfig)):
        raise LfdError(f"demos.subsample={n}: algo {algo.name} learns from consecutive demo steps, which "
                       "subsampling removes; use demos.subsample=1 (or algo=bc)")
    if replays_demos(algo):
        raise LfdError(f"demos.subsample={n}: algo {algo.name} replays the demos along their episodes (k-step "
                       "returns, HER goals), which subsampling breaks; use demos.subsample=1, or an algorithm "
                       "whose demos are only the discriminator's (gail_sac)")
    if isinstance(algo, (OffPolicyConfig, OnPolicyConfig)) and algo.demo_reset_prob > 0:
        raise LfdError(f"demos.subsample={n}: demo-state resets restore each demo step's simulator state, which "
                       "subsampled demos do not keep; use demos.subsample=1 or algo.demo_reset_prob=0")


def build_agent(cfg, spec: EnvSpec, device: torch.device, env=None, base_state: dict | None = None):
    """The agent and the input normaliser it owns. A planner (algo=lqr|ilqr) is built on a model of
    ``env``'s dynamics (the `dynamics` group); its normaliser is off (it plans on true states). With
    algo.residual, the agent is the learner on top of its base controller (``base_state``: the base a
    checkpoint recorded, rebuilt from there)."""
    entry = lookup(cfg.algo.name)
    if entry.loop == "planning":
        from lfd.dynamics import build_dynamics

        if env is None:
            raise LfdError(f"algo {cfg.algo.name} plans on a model of an env: build it with the env")
        normalizer = RunningNormalizer(spec.obs_dim, enabled=False, device=device)
        return entry.agent(cfg.algo, build_dynamics(cfg.dynamics, env)), normalizer
    # pixels: the normaliser sees the vectors beside the frames (proprio, goal), never the frames
    normalizer = RunningNormalizer(spec.normalized_dim, clip=cfg.env.normalize_clip,
                                   enabled=cfg.env.normalize_obs, device=device)
    extra = {"discrete": spec.discrete} if entry.actions == "any" else {}  # BC: Gaussian or categorical
    if entry.loop == "on_policy" and separate_intrinsic_value(cfg):  # V_I beside V_E (Burda et al. 2018)
        extra["intrinsic_value"] = True
    if spec.pixels and cfg.model.name == "cnn":  # a conv encoder in front of the heads (check_pixels)
        extra["obs_shape"] = tuple(spec.obs_shape)
        if spec.vector_dim:  # proprio and the desired goal, beside the image features
            extra["vector_dim"] = spec.vector_dim
        if getattr(cfg.algo, "asymmetric", False):  # the critics read the state vector (check_asymmetric)
            extra.update(state_dim=spec.state_dim, goal_dim=spec.goal_dim,
                         aux_range=aux_range(cfg.algo, spec.goal, spec.state_dim))
    agent = entry.agent(cfg.algo, cfg.model, spec.obs_dim, spec.act_dim, normalizer, device, **extra)
    if getattr(cfg.algo, "residual", "none") != "none":
        agent = ResidualAgent(agent, build_base(cfg, spec, device, base_state), cfg.algo.residual_burn_in)
    return agent, normalizer


def build_base(cfg, spec: EnvSpec, device: torch.device, base_state: dict | None = None):
    """A residual policy's base: the scripted expert for env.id, or a checkpoint's policy, read from
    ``base_state`` when a checkpoint of this run recorded it, else from algo.residual_path."""
    if cfg.algo.residual == "scripted":
        return ScriptedBase(cfg.env.id, spec)
    if base_state is not None:
        return policy_base(base_state["config"], base_state, spec, device, base_state["source"])
    from lfd.runs.checkpoint import load_checkpoint

    ckpt = base_checkpoint(cfg.algo.residual_path)
    state, meta, _ = load_checkpoint(ckpt)
    check_base_fits(meta, spec, ckpt)
    return policy_base(meta["config"], state, spec, device, str(ckpt.resolve()))


def policy_base(config: dict, state: dict, spec: EnvSpec, device: torch.device, source: str) -> PolicyBase:
    """The base policy rebuilt from its config and its ``agent`` and ``normalizer`` weights."""
    base_cfg = from_saved(config, strict=False)
    agent, normalizer = build_agent(base_cfg, spec, device, base_state=saved_base(state["agent"]))  # bases nest
    try:
        agent.load_state_dict(state["agent"])
        normalizer.load_state_dict(state["normalizer"])
    except (KeyError, RuntimeError) as exc:
        raise LfdError(f"algo.residual_path: {source} does not fit its own config ({exc.__class__.__name__})") from None
    return PolicyBase(agent, normalizer, as_dict(base_cfg), source)


def build_policy(cfg, agent, spec: EnvSpec, device: torch.device, env):
    """The ``act(obs) -> action`` seam for ``agent`` acting in ``env``: a planner reads its state off
    that env (lfd.policy.PlanningPolicy); a learned agent maps observations (lfd.policy.Policy)."""
    from lfd.policy import PlanningPolicy, Policy

    if lookup(cfg.algo.name).loop == "planning":
        return PlanningPolicy(agent, env)
    return Policy(agent, spec, device)
