"""Residual policies: the action is clip(base(s) + residual(s)), and TD3, DDPG or SAC learn the residual.

Silver, Allen, Tenenbaum, Kaelbling (2018), "Residual Policy Learning"; Johannink, Bahl, Nair, Luo,
Kumar, Loskyll, Aparicio Ojea, Solowjow, Levine (2019), "Residual Reinforcement Learning for Robot
Control". A fixed base controller -- lfd's scripted expert, or the policy of any lfd checkpoint (BC,
DAgger, an RL run, another residual run) -- acts, and the off-policy algorithm learns a correction
added to its action. The residual's output layer starts at zero, so the first policy *is* the base
(and the loop's warm-up steps act with it instead of at random); ``algo.residual_scale`` bounds the
residual to [-scale, scale]; ``algo.residual_burn_in`` trains the critic alone for that many updates
first (Silver et al.'s burn-in), so a random critic does not pull the policy off a good base; and
``algo.residual_l2`` adds the mean squared residual to the actor loss (the HER baselines' action_l2,
which on a residual policy is a cost of leaving the base).

Design. The base is a pure function of the policy input x = observation ++ desired goal, raw (before
the normaliser), which is exactly what replay stores and what every :class:`~lfd.data.storage.Batch`
carries in ``obs``, ``next_obs`` and ``n_next_obs``. It is evaluated wherever the policy is:

- acting (the training loop, evaluation, ``lfd eval``): ``act(x) = clip(b(x) + r(norm(x)))``, TD3's and
  DDPG's exploration noise added to that total;
- updates: :class:`ResidualAgent` computes b for every policy input of the batch and hands it over as
  ``batch.base_action``, ``next_base_action``, ``n_next_base_action``; the algorithm uses
  clip(b + r) wherever it used mu(s): the actor loss, the target action, the BC term on demo rows.

Replay stores the action the env was given -- the total one, noise included -- and the critic is
Q(s, a_total). That is what makes HER right: a relabelled row swaps the goal in obs and next_obs,
so b is computed for the relabelled goal g', and Q(s || g', a) values the action that was actually
applied, under g' -- HER's premise (an action's effect on the world does not depend on the goal it
was chosen for). A wrapper adding b(s, g) inside the env would store the residual alone, and a
relabelled row would then claim that b(s, g') + r was applied where b(s, g) + r was. The same
argument covers n-step targets (b at s_{t+k}), demo rows (their actions are total actions; the BC
term pulls clip(b + r) towards them) and prioritised replay: nothing goal-dependent is cached.

The scripted experts see the policy input as the networks do (float32, as replay keeps it), so the
action applied while acting and the one the update reasons about come from the same numbers. They
run on a whole batch at once (``lfd.envs.experts.BATCHED``); a checkpoint base is one no-grad
forward pass per batch. A checkpoint base's weights and config are stored in this run's
checkpoints, so ``lfd eval`` and resume rebuild it without ``algo.residual_path``.
"""

from __future__ import annotations

import torch

from lfd.envs.experts import ScriptedExpert
from lfd.envs.make import EnvSpec
from lfd.errors import LfdError


class ScriptedBase:
    """lfd's scripted expert for ``env_id`` as a base: raw policy inputs -> actions in [-1, 1] units."""

    kind = "scripted"

    def __init__(self, env_id: str, spec: EnvSpec):
        self.env_id, self.spec = env_id, spec
        self.expert = ScriptedExpert(env_id)
        self.observation_size = spec.obs_dim - spec.goal_dim  # the policy input is observation ++ goal

    @torch.no_grad()
    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        rows = x.cpu().numpy()
        if self.spec.goal:  # the experts read the goal dict's observation and desired goal
            rows = {"observation": rows[:, :self.observation_size], "desired_goal": rows[:, self.observation_size:]}
        action = self.spec.to_unit_action(self.expert.act(rows))
        return torch.as_tensor(action, dtype=torch.float32, device=x.device)

    def state_dict(self) -> dict:
        return {"kind": self.kind, "env_id": self.env_id}

    def load_state_dict(self, state: dict) -> None:
        if state.get("kind") != self.kind:
            raise LfdError(f"the checkpoint's residual base is '{state.get('kind')}', the config's is 'scripted'")


class PolicyBase:
    """A trained lfd policy (an agent with its normaliser) as a base: its deterministic action."""

    kind = "checkpoint"

    def __init__(self, agent, normalizer, config: dict, source: str):
        self.agent, self.normalizer, self.config, self.source = agent, normalizer, config, source

    @torch.no_grad()
    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return self.agent.act(x, deterministic=True).clamp(-1.0, 1.0)  # a BC mean may leave the box

    def state_dict(self) -> dict:
        """Everything needed to rebuild it: where it came from, its config and its weights."""
        return {"kind": self.kind, "source": self.source, "config": self.config,
                "agent": self.agent.state_dict(), "normalizer": self.normalizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        if state.get("kind") != self.kind:
            raise LfdError(f"the checkpoint's residual base is '{state.get('kind')}', the config's is 'checkpoint'")
        self.agent.load_state_dict(state["agent"])
        self.normalizer.load_state_dict(state["normalizer"])


def attach_base_actions(batch, base) -> None:
    """The base action at every policy input of ``batch`` (in one call): for the goal each row
    carries, so HER-relabelled rows get the base's action for their relabelled goal."""
    inputs = [batch.obs, batch.next_obs] + ([batch.n_next_obs] if batch.n_next_obs is not None else [])
    actions = base(torch.cat(inputs)).split(batch.obs.shape[0])
    batch.base_action, batch.next_base_action = actions[0], actions[1]
    if batch.n_next_obs is not None:
        batch.n_next_base_action = actions[2]


class ResidualAgent:
    """An off-policy learner (TD3, DDPG, DDPGfD, SAC) whose actor is the residual on top of ``base``.

    Behind the agent seam (``act``, ``update``, ``state_dict``), so the loop, replay, samplers,
    :class:`lfd.policy.Policy` and evaluation work unchanged; other attributes (``td_error``,
    ``device``, ``normalizer``, ...) are the learner's.
    """

    acts_during_warmup = True  # the loop acts with base + zero residual before learning_starts, not at random

    def __init__(self, learner, base, burn_in: int = 0):
        self.learner, self.base, self.burn_in = learner, base, burn_in
        self.updates = 0

    def __getattr__(self, name: str):
        if name == "learner":  # not set yet (e.g. while unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.learner, name)

    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        return self.learner.act(obs, deterministic, base=self.base(obs))

    def update(self, batch) -> dict:
        attach_base_actions(batch, self.base)
        self.learner.freeze_actor = self.updates < self.burn_in
        metrics = self.learner.update(batch)
        self.updates += 1
        # How far the policy has moved from its base: mean |residual| over the batch.
        metrics["residual_abs"] = self.learner.act(batch.obs, deterministic=True).abs().mean()
        return metrics

    def state_dict(self) -> dict:
        return {"residual": self.learner.state_dict(), "base": self.base.state_dict(),
                "residual_updates": torch.tensor(self.updates)}

    def load_state_dict(self, state: dict) -> None:
        self.learner.load_state_dict(state["residual"])
        self.base.load_state_dict(state["base"])
        self.updates = int(state["residual_updates"])


def saved_base(agent_state: dict) -> dict | None:
    """The base recorded in a residual agent's state dict (None for any other agent's)."""
    return agent_state.get("base") if isinstance(agent_state, dict) and "residual" in agent_state else None
