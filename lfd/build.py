"""Builds the objects a run needs from its config: shared by ``lfd train``, ``lfd eval`` and resume."""

from __future__ import annotations

import numpy as np
import torch

from lfd.config import plain
from lfd.envs.make import EnvSpec
from lfd.errors import LfdError, one_of
from lfd.models.normalizer import RunningNormalizer
from lfd.registry import ENV_LOOPS, lookup
from lfd.reward import check_reward_config

RANDOMISATIONS = ("none",)


def resolve_device(name: str) -> torch.device:
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise LfdError(f"device={name} asked for, but torch sees no CUDA device; use device=cpu")
    try:
        return torch.device(name)
    except RuntimeError:
        raise LfdError(f"unknown device '{name}'; examples: cpu, cuda, cuda:0") from None


def check_compatible(cfg, spec: EnvSpec) -> None:
    """Errors for combinations that cannot work, before any env step or network is built."""
    entry = lookup(cfg.algo.name)
    check_reward_config(cfg)
    adversary = getattr(cfg.algo, "adversary", "gail")
    if adversary in ("airl", "gcl") and entry.loop != "on_policy":
        raise LfdError(f"algo.adversary={adversary} needs the policy's log-probabilities of demo actions: use an on-policy "
                       f"algo (airl, ppo, trpo), not {cfg.algo.name}")
    if cfg.reward.name != "task" and entry.loop not in ENV_LOOPS:
        raise LfdError(f"reward={cfg.reward.name} needs an algorithm that learns from rewards; {cfg.algo.name} "
                       "imitates actions directly (use reward=task)")
    if getattr(cfg.algo, "bc_warmstart_updates", 0) > 0 and not cfg.demos.dataset:
        raise LfdError("algo.bc_warmstart_updates > 0 clones demonstrations: give demos=<dataset id>")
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
    if entry.loop == "offline" and not cfg.demos.dataset:
        raise LfdError(f"algo {cfg.algo.name} learns from demonstrations: give demos=<dataset id> "
                       "(make one with `lfd demos collect`)")
    demo_share, bc_weight = getattr(cfg.algo, "demo_share", 0.0), getattr(cfg.algo, "bc_weight", 0.0)
    resets = getattr(cfg.algo, "demo_reset_prob", 0.0)
    if (demo_share > 0 or bc_weight > 0 or resets > 0) and not cfg.demos.dataset:
        raise LfdError(f"algo {cfg.algo.name} uses demonstrations (demo_share={demo_share}, bc_weight={bc_weight}, "
                       f"demo_reset_prob={resets}): give demos=<dataset id>")
    sampler = getattr(getattr(cfg.algo, "replay", None), "sampler", None)
    if sampler == "per_demos" and not cfg.demos.dataset:
        raise LfdError("algo.replay.sampler=per_demos puts demonstrations in the prioritised pool: give demos=<id>")
    if sampler == "per_demos" and demo_share > 0:
        raise LfdError("algo.replay.sampler=per_demos decides the demo share by priority: set algo.demo_share=0")
    if bc_weight > 0 and demo_share <= 0 and sampler != "per_demos":
        raise LfdError("algo.bc_weight > 0 needs demo rows in each batch: set algo.demo_share (e.g. 0.125)")
    if resets > 0 and cfg.env.vector_mode != "sync":
        raise LfdError("algo.demo_reset_prob > 0 restores simulator states in-process: use env.vector_mode=sync")
    if not 0.0 <= resets <= 1.0:
        raise LfdError(f"algo.demo_reset_prob must be in [0, 1], got {resets}")
    replay = getattr(cfg.algo, "replay", None)
    if replay is not None and replay.sampler == "her" and not spec.goal:
        raise LfdError(f"algo {cfg.algo.name} uses HER, which needs a goal-conditioned env; "
                       f"{cfg.env.id} has no achieved/desired goal: use algo={cfg.algo.name.removesuffix('_her')}")


def build_agent(cfg, spec: EnvSpec, device: torch.device):
    """The agent and the input normaliser it owns."""
    check_compatible(cfg, spec)
    normalizer = RunningNormalizer(spec.obs_dim, clip=cfg.env.normalize_clip,
                                   enabled=cfg.env.normalize_obs, device=device)
    entry = lookup(cfg.algo.name)
    extra = {"discrete": spec.discrete} if entry.actions == "any" else {}  # BC: Gaussian or categorical
    agent = entry.agent(plain(cfg.algo), plain(cfg.model), spec.obs_dim, spec.act_dim, normalizer, device, **extra)
    return agent, normalizer
