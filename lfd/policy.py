"""The ``act(obs) -> action`` seam: a trained agent seen from the environment's side, and the
experts (scripted, a trained run, random) behind the same seam.

:class:`Policy` flattens goal observations, keeps the batch dimension the env gave, and maps the
networks' [-1, 1] actions to the env's bounds. Evaluation, DAgger and demo collection use this
seam for learned policies and experts alike (:func:`lfd.envs.episode.run_episode`).
:class:`PlanningPolicy` puts a planner (algo=lqr|ilqr) behind the same seam.
"""

from __future__ import annotations

import numpy as np
import torch

from lfd.envs.experts import NoisyActions, RandomExpert, ScriptedExpert
from lfd.envs.make import EnvSpec, policy_input
from lfd.errors import LfdError, one_of


class Policy:
    def __init__(self, agent, spec: EnvSpec, device: torch.device):
        self.agent, self.spec, self.device = agent, spec, device

    def reset(self) -> None:
        """Start of an episode: recurrent policies clear their observation history."""
        if hasattr(self.agent, "reset"):
            self.agent.reset()

    def act(self, obs, deterministic: bool = True) -> np.ndarray:
        x = policy_input(obs)
        # frames alone (C, H, W) are one observation; frames with vectors beside them are flattened (lfd.envs.make)
        single = x.ndim == (len(self.spec.obs_shape) if self.spec.pixels and not self.spec.vector_dim else 1)
        x = torch.as_tensor(x[None] if single else x, device=self.device)
        action = self.agent.act(x, deterministic).cpu().numpy()
        action = self.spec.to_env_action(action[0] if single else action)
        return action if self.spec.discrete else action.astype(np.float32)


class PlanningPolicy:
    """A planner (lfd/algos/planning.py) seen from the env's side. It is bound to one env: its
    model reads the planning state off that env (the simulator's own state, for dynamics=true), so
    ``act`` must be given that env's observations, one at a time. The planner's per-step metrics
    (planning ms, iLQR iterations, costs) accumulate in ``metrics`` until popped."""

    def __init__(self, planner, env):
        from lfd.runs.metrics import MeanAccumulator

        self.planner, self.env = planner, env
        self.agent = planner  # what a checkpoint holds (load_policy's callers read policy.agent)
        self.metrics = MeanAccumulator()

    def reset(self) -> None:
        self.planner.reset()

    def act(self, obs, deterministic: bool = True) -> np.ndarray:
        dynamics = self.planner.dynamics
        params = dynamics.physical_parameters(self.env)
        if params is not None:  # dynamics=gn plans for the masses of the env it acts in (one model may serve many)
            dynamics.assume(params)
        x = dynamics.read_state(self.env, obs)
        action = self.planner.act(x)
        self.metrics.add(self.planner.metrics)
        return action.astype(np.float32)


def load_policy(path, env=None, device: str = "cpu"):
    """A Policy rebuilt from an lfd run directory or checkpoint (config and weights from disk).

    Returns the policy; ``policy.cfg`` and ``policy.meta`` say what it was trained on. With ``env``
    given, its spaces must match the checkpoint's.
    """
    from lfd.algos.residual import saved_base
    from lfd.build import build_agent, build_policy, resolve_device
    from lfd.config import from_saved
    from lfd.envs.make import check_saved_env_id, make_env
    from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

    ckpt = resolve_checkpoint(path)
    state, meta, _ = load_checkpoint(ckpt)
    if "config" not in meta:
        raise LfdError(f"{ckpt}/meta.json has no config: not an lfd checkpoint")
    cfg = from_saved(meta["config"], strict=False)  # a checkpoint of an older lfd still evaluates
    if env is None:  # the env comes from disk: it must not make gym.make import a module
        check_saved_env_id(cfg.env.id, ckpt / "meta.json")
    probe = env if env is not None else make_env(cfg.env)
    spec = EnvSpec.of(probe)
    if (spec.obs_dim, spec.act_dim) != (meta.get("obs_dim", spec.obs_dim), meta.get("act_dim", spec.act_dim)):
        raise LfdError(f"checkpoint {ckpt} was trained on {meta['env_id']} (obs {meta.get('obs_dim')}, "
                       f"actions {meta.get('act_dim')}); this env has obs {spec.obs_dim}, actions {spec.act_dim}")
    dev = resolve_device(device)
    agent, normalizer = build_agent(cfg, spec, dev, probe, saved_base(state.get("agent")))  # a residual's base: from here
    try:
        agent.load_state_dict(state["agent"])
        normalizer.load_state_dict(state["normalizer"])
    except (KeyError, RuntimeError, ValueError) as exc:
        raise LfdError(f"checkpoint {ckpt} does not fit its own config ({exc.__class__.__name__}: {exc})") from None
    policy = build_policy(cfg, agent, spec, dev, probe)
    if env is None and not isinstance(policy, PlanningPolicy):  # a planner keeps the env it reads its state from
        probe.close()
    policy.cfg, policy.meta, policy.checkpoint = cfg, meta, ckpt
    return policy


EXPERT_KINDS = ("scripted", "checkpoint", "random")


def make_expert(kind: str, env, env_id: str, path: str | None = None, noise: float = 0.0, seed: int = 0):
    """The expert named by config: scripted, checkpoint (an lfd run dir or checkpoint), or random;
    wrapped in action noise when ``noise > 0``."""
    if kind == "scripted":
        expert = ScriptedExpert(env_id)
    elif kind == "random":
        expert = RandomExpert(env.action_space, seed)
    elif kind == "checkpoint":
        if not path:
            raise LfdError("expert=checkpoint needs expert.path=<run dir or checkpoint>")
        expert = load_policy(path, env)
    else:
        raise one_of("expert", kind, EXPERT_KINDS)
    return NoisyActions(expert, env.action_space, noise, np.random.default_rng(seed)) if noise > 0 else expert
