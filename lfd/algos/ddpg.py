"""Deep Deterministic Policy Gradient.

Lillicrap et al. (2016), "Continuous control with deep reinforcement learning". With DDPGfD's
settings (Vecerik et al. 2017, "Leveraging Demonstrations for Deep RL on Robotics Problems with
Sparse Rewards") it adds an n-step critic loss (batch.n_*) and reports lambda3 |grad_a Q|^2 per
sample for the priorities; the replay (demos in a prioritised pool, with a bonus) is the sampler's.

    y   = r + gamma (1 - terminated) Q'(s', mu'(s'))
    L_Q = mean (Q(s, a) - y)^2;   L_mu = -mean Q(s, mu(s));   polyak-averaged targets every step
"""

from __future__ import annotations

import copy

import torch

from lfd.algos.common import (DeterministicActor, adam, bc_term, n_step_td_target, polyak_update, step_on,
                               td_target, weighted_td_loss)
from lfd.data.replay import Batch
from lfd.models.mlp import QEnsemble


class DDPG:
    def __init__(self, cfg, model_cfg, obs_dim: int, act_dim: int, normalizer, device: torch.device):
        self.cfg, self.normalizer, self.device = cfg, normalizer, device
        hidden, act = list(model_cfg.hidden), model_cfg.activation
        self.actor = DeterministicActor(obs_dim, act_dim, hidden, act).to(device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic = QEnsemble(1, obs_dim, act_dim, hidden, act).to(device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = adam(self.actor.parameters(), cfg.actor_lr)
        self.critic_opt = adam(self.critic.parameters(), cfg.critic_lr)
        self.actor_params = list(self.actor.parameters())
        self.critic_params = list(self.critic.parameters())
        self.td_error, self.priority_extra = None, None

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        action = self.actor(self.normalizer(obs))
        if not deterministic:
            action = (action + self.cfg.exploration_noise * torch.randn_like(action)).clamp(-1.0, 1.0)
        return action

    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        obs, next_obs = self.normalizer(batch.obs), self.normalizer(batch.next_obs)
        with torch.no_grad():
            next_q = self.critic_target(next_obs, self.actor_target(next_obs))[0]
            target = td_target(batch, self.cfg.gamma, next_q)
        q = self.critic(obs, batch.action)[0]
        critic_loss, self.td_error = weighted_td_loss(q[None], target, batch)
        n_weight = getattr(self.cfg, "n_step_weight", 0.0)
        if batch.n_reward is not None and n_weight > 0:  # DDPGfD: L_1 + lambda1 L_n
            with torch.no_grad():
                n_next = self.normalizer(batch.n_next_obs)
                n_q = self.critic_target(n_next, self.actor_target(n_next))[0]
                n_target = n_step_td_target(batch, n_q)
            n_loss, _ = weighted_td_loss(q[None], n_target, batch)
            critic_loss = critic_loss + n_weight * n_loss
        step_on(critic_loss, self.critic_params, self.critic_opt)

        policy_action = self.actor(obs)
        q_policy = self.critic(obs, policy_action)[0]
        actor_loss = -q_policy.mean()
        metrics = {"critic_loss": critic_loss.detach(), "q": q.detach().mean()}
        grad_weight = getattr(self.cfg, "priority_grad_weight", 0.0)
        if grad_weight > 0:  # DDPGfD's priority term, |grad_a Q(s, mu(s))|^2 per sample
            (grad_a,) = torch.autograd.grad(q_policy.sum(), policy_action, retain_graph=True)
            self.priority_extra = (grad_weight * grad_a.pow(2).sum(-1)).detach().cpu().numpy()
        if batch.demo is not None and self.cfg.bc_weight > 0:
            bc, bc_metrics = bc_term(batch, policy_action, self.q_now(obs, batch.action), q_policy.detach(),
                                     self.cfg.q_filter)
            actor_loss = actor_loss + self.cfg.bc_weight * bc
            metrics.update(bc_metrics)
        step_on(actor_loss, self.actor_params, self.actor_opt)
        polyak_update(self.critic_target, self.critic, self.cfg.tau)
        polyak_update(self.actor_target, self.actor, self.cfg.tau)
        metrics["actor_loss"] = actor_loss.detach()
        return metrics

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
