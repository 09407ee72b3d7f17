"""Builds the objects a run needs from its typed config: shared by ``lfd train``, ``lfd eval`` and resume."""

from __future__ import annotations

import numpy as np
import torch

from lfd.config import ActorCriticConfig, OffPolicyConfig, OnPolicyConfig, PlannerConfig
from lfd.envs.make import EnvSpec
from lfd.errors import LfdError, one_of
from lfd.models.normalizer import RunningNormalizer
from lfd.registry import ENV_LOOPS, lookup
from lfd.rewards import check_reward_config

RANDOMISATIONS = ("none", "dynamics", "observation", "action", "visual", "adr")


def resolve_device(name: str) -> torch.device:
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise LfdError(f"device={name} asked for, but torch sees no CUDA device; use device=cpu")
    try:
        return torch.device(name)
    except RuntimeError:
        raise LfdError(f"unknown device '{name}'; examples: cpu, cuda, cuda:0") from None


def uses_demos(cfg) -> str | None:
    """Why this run needs demos=<id> (a short reason), or None when it does not."""
    algo = cfg.algo
    if lookup(algo.name).loop == "offline":
        return f"algo={algo.name} clones demonstrations"
    if cfg.reward.name in ("imitation", "mix"):
        return f"reward={cfg.reward.name} trains a discriminator against demonstrations"
    if isinstance(algo, OffPolicyConfig):
        bc_weight = algo.bc_weight if isinstance(algo, ActorCriticConfig) else 0.0
        if algo.demo_share > 0 or bc_weight > 0 or algo.replay.sampler == "per_demos":
            return f"algo={algo.name} replays demonstrations"
    if isinstance(algo, (OffPolicyConfig, OnPolicyConfig)) and algo.demo_reset_prob > 0:
        return "algo.demo_reset_prob > 0 starts episodes from demonstration states"
    if isinstance(algo, OnPolicyConfig) and algo.bc_warmstart_updates > 0:
        return "algo.bc_warmstart_updates > 0 clones demonstrations"
    return None


def check_compatible(cfg, spec: EnvSpec) -> None:
    """Errors for combinations that cannot work, before any env step or network is built (once per run)."""
    entry = lookup(cfg.algo.name)
    check_reward_config(cfg)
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
    elif cfg.dynamics.name != "none":
        raise LfdError(f"dynamics={cfg.dynamics.name} is the model a planner plans with (algo=lqr|ilqr); "
                       f"algo {cfg.algo.name} learns without a model: drop dynamics=")
    if entry.loop == "offline" and not cfg.demos.dataset:
        raise LfdError(f"algo {cfg.algo.name} learns from demonstrations: give demos=<dataset id> "
                       "(make one with `lfd demos collect`)")
    if isinstance(cfg.algo, OffPolicyConfig):
        _check_off_policy(cfg, spec)
    if isinstance(cfg.algo, OnPolicyConfig) and cfg.algo.bc_warmstart_updates > 0 and not cfg.demos.dataset:
        raise LfdError("algo.bc_warmstart_updates > 0 clones demonstrations: give demos=<dataset id>")
    if isinstance(cfg.algo, (OffPolicyConfig, OnPolicyConfig)):
        _check_demo_resets(cfg)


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


def _check_planner(cfg) -> None:
    """Planners: a model to plan with, their own cost, and training envs whose states they can read.
    (Whether lfd knows the env's dynamics, and the setpoint's size, are checked as the planner is built.)"""
    name = cfg.algo.name
    if cfg.dynamics.name == "none":
        raise LfdError(f"algo {name} plans with a model of the dynamics: dynamics=true (the env's own)")
    if cfg.reward.name != "task":
        raise LfdError(f"algo {name} minimises its own cost (algo.cost); reward={cfg.reward.name} needs an "
                       "algorithm that learns from rewards")
    if cfg.env.vector_mode != "sync":
        raise LfdError(f"algo {name} reads each training env's state in-process: use env.vector_mode=sync")


def _check_demo_resets(cfg) -> None:
    resets = cfg.algo.demo_reset_prob
    if resets > 0 and not cfg.demos.dataset:
        raise LfdError(f"algo {cfg.algo.name} starts episodes from demo states (demo_reset_prob={resets}): "
                       "give demos=<dataset id>")
    if resets > 0 and cfg.env.vector_mode != "sync":
        raise LfdError("algo.demo_reset_prob > 0 restores simulator states in-process: use env.vector_mode=sync")


def build_agent(cfg, spec: EnvSpec, device: torch.device, env=None):
    """The agent and the input normaliser it owns. A planner (algo=lqr|ilqr) is built on a model of
    ``env``'s dynamics (the `dynamics` group); its normaliser is off (it plans on true states)."""
    entry = lookup(cfg.algo.name)
    if entry.loop == "planning":
        from lfd.dynamics import build_dynamics

        if env is None:
            raise LfdError(f"algo {cfg.algo.name} plans on a model of an env: build it with the env")
        normalizer = RunningNormalizer(spec.obs_dim, enabled=False, device=device)
        return entry.agent(cfg.algo, build_dynamics(cfg.dynamics, env)), normalizer
    normalizer = RunningNormalizer(spec.obs_dim, clip=cfg.env.normalize_clip,
                                   enabled=cfg.env.normalize_obs, device=device)
    extra = {"discrete": spec.discrete} if entry.actions == "any" else {}  # BC: Gaussian or categorical
    agent = entry.agent(cfg.algo, cfg.model, spec.obs_dim, spec.act_dim, normalizer, device, **extra)
    return agent, normalizer


def build_policy(cfg, agent, spec: EnvSpec, device: torch.device, env):
    """The ``act(obs) -> action`` seam for ``agent`` acting in ``env``: a planner reads its state off
    that env (lfd.policy.PlanningPolicy); a learned agent maps observations (lfd.policy.Policy)."""
    from lfd.policy import PlanningPolicy, Policy

    if isinstance(cfg.algo, PlannerConfig):
        return PlanningPolicy(agent, env)
    return Policy(agent, spec, device)
