"""Deep Deterministic Policy Gradient.

Lillicrap et al. (2016), "Continuous control with deep reinforcement learning". DDPGfD
(lfd/algos/ddpgfd.py) extends it through two hooks: ``extra_critic_loss`` and ``after_actor_forward``.

    y   = r + gamma (1 - terminated) Q'(s', mu'(s'))
    L_Q = mean (Q(s, a) - y)^2;   L_mu = -mean Q(s, mu(s));   polyak-averaged targets every step

As a residual policy (lfd/algos/residual.py) mu(s) is clip(b(s) + mu_r(s)) with the base action b
of the batch (``batch.base_action``, ``batch.next_base_action``).
"""

from __future__ import annotations


import torch

from lfd.algos.common import (DeterministicActor, actor_step, build_actor_critic, noisy_action, plus_base,
                               polyak_update, residual_actor_options, step_on, td_target, weighted_td_loss)
from lfd.data.storage import Batch


class DDPG:
    def __init__(self, cfg, model_cfg, obs_dim: int, act_dim: int, normalizer, device: torch.device):
        self.cfg, self.normalizer, self.device = cfg, normalizer, device
        actor = DeterministicActor(obs_dim, act_dim, list(model_cfg.hidden), model_cfg.activation,
                                   **residual_actor_options(cfg))
        build_actor_critic(self, actor, 1, obs_dim, act_dim, model_cfg, cfg, device, actor_target=True)
        self.td_error, self.priority_extra = None, None

    def act(self, obs: torch.Tensor, deterministic: bool = False, base: torch.Tensor | None = None) -> torch.Tensor:
        return noisy_action(self.actor, self.normalizer(obs), self.cfg.exploration_noise, deterministic, base)

    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        obs, next_obs = self.normalizer(batch.obs), self.normalizer(batch.next_obs)
        with torch.no_grad():
            next_q = self.critic_target(next_obs, plus_base(self.actor_target(next_obs), batch.next_base_action))[0]
            target = td_target(batch, self.cfg.gamma, next_q)
        q = self.critic(obs, batch.action)[0]
        critic_loss, self.td_error = weighted_td_loss(q[None], target, batch)
        critic_loss = critic_loss + self.extra_critic_loss(batch, q)
        step_on(critic_loss, self.critic_params, self.critic_opt)

        residual = self.actor(obs)  # the action itself, without a base
        policy_action = plus_base(residual, batch.base_action)
        q_policy = self.critic(obs, policy_action)[0]
        metrics = {"critic_loss": critic_loss.detach(), "q": q.detach().mean()}
        self.after_actor_forward(q_policy, policy_action)
        actor_step(self, -q_policy.mean(), batch, obs, policy_action, q_policy, metrics,
                   residual if batch.base_action is not None else None)
        polyak_update(self.critic_target, self.critic, self.cfg.tau)
        polyak_update(self.actor_target, self.actor, self.cfg.tau)
        return metrics

    def extra_critic_loss(self, batch: Batch, q: torch.Tensor) -> torch.Tensor | float:
        """Added to the 1-step critic loss before its step (DDPGfD: lambda1 L_n)."""
        return 0.0

    def after_actor_forward(self, q_policy: torch.Tensor, policy_action: torch.Tensor) -> None:
        """Called with Q(s, mu(s)) before the actor's step (DDPGfD: the priorities' gradient term)."""

    @torch.no_grad()
    def q_now(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The critic's current value of (s, a), for the Q-filter (after this update's critic step)."""
        return self.critic(obs, action)[0]

    def state_dict(self) -> dict:
        return {name: getattr(self, name).state_dict() for name in
                ("actor", "actor_target", "critic", "critic_target", "actor_opt", "critic_opt")}

    def load_state_dict(self, state: dict) -> None:
        for name, value in state.items():
            getattr(self, name).load_state_dict(value)
