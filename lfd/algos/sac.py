"""Soft Actor-Critic with automatic entropy tuning.

Haarnoja, Zhou, Abbeel, Levine (2018), "Soft Actor-Critic: Off-Policy Maximum Entropy Deep RL with a
Stochastic Actor"; and Haarnoja et al. (2018b), "Soft Actor-Critic Algorithms and Applications" for the
learned temperature alpha with target entropy -dim(A).

    y      = r + gamma (1 - terminated) (min_i Q'_i(s', a') - alpha log pi(a'|s')),  a' ~ pi(.|s')
    L_Q    = sum_i mean (Q_i(s, a) - y)^2
    L_pi   = mean (alpha log pi(a~|s) - min_i Q_i(s, a~)),                         a~ ~ pi(.|s)
    L_alpha = -mean log(alpha) (log pi(a~|s) + target_entropy)

As a residual policy (lfd/algos/residual.py) a~ is clip(b(s) + r~), r~ = scale tanh(u) the residual's
sample and b the batch's base action; log pi stays the density of tanh(u) in its own [-1, 1] units,
so target_entropy = -dim(A) asks the residual for the relative spread a plain SAC policy has (its
exploration shrinks with algo.residual_scale), and the clip at the bounds is not in log pi. The
algo.residual_l2 penalty is on the mean residual scale tanh(mu(s)), so it leaves the spread to alpha.

Pixel observations (model=cnn, ``obs_shape`` given): one conv encoder f (lfd/models/cnn.py) in front of
both, as in SAC-AE (Yarats et al. 2019) and DrQ (Kostrikov et al. 2020): convolutions c, then a head
(Linear, LayerNorm, tanh) each. The critic reads f(s) = h_Q(c(s)) and its loss trains c and h_Q with the
critic's optimiser; the actor reads its own trunk h_pi(c(s)) on the detached convolutions, so L_pi
trains h_pi and the actor's MLP and never reaches c (DrQ ties only the conv layers); the target critic
reads its own target encoder f' (Polyak-averaged with the critic's tau), and a' is drawn from
pi(.|h_pi(c(s')))).

The asymmetric actor-critic (algo.asymmetric, ``state_dim`` given; Pinto et al. 2018): the critics and
target critics read the env's state x (batch.state, batch.next_state) through their MLPs, no encoder;
the actor reads f(s). With no critic reading f, the actor's loss trains it (f joins the actor's
optimiser; no target encoder: a' is drawn from pi(.|f(s'))), plus algo.aux_weight times algo.aux's
loss ||g(f(s)) - x||^2 (an MLP head g predicting the state, or a field of it: algo.aux), so DrQ-style
sharing is not possible. The critics' state is normalised by a running normaliser of its own. The
Q-filtered BC term on demo rows (sac_her_demos; Nair et al. 2018) joins the actor's loss: with the
asymmetric critic it trains f too, the filter asking the state-reading critic.

Goal envs and proprio from pixels (``vector_dim`` > 0): the policy input is [frames, proprio, desired goal];
every head reads [f(frames), the normalised vectors], the critic's and actor's alike (the vectors carry no
encoder graph), so HER's relabelled goal reaches both beside the image features. The asymmetric critics
read [normalised state, the normalised desired goal] (``goal_dim``), no frames.
"""

from __future__ import annotations

import math

import torch

from lfd.algos.common import (TanhGaussianActor, actor_step, adam, attach_encoder, build_actor_critic, build_encoder,
                               asymmetric_inputs, encode_batch, encoder_state, load_encoder_state, actor_input,
                               plus_aux_loss, plus_base, polyak_update,
                               residual_actor_options, step_on, td_target, uses_bc, weighted_td_loss)
from lfd.data.storage import Batch


class SAC:
    def __init__(self, cfg, model_cfg, obs_dim: int, act_dim: int, normalizer, device: torch.device,
                 obs_shape: tuple | None = None, state_dim: int | None = None, vector_dim: int = 0,
                 goal_dim: int = 0, aux_range: tuple[int, int] | None = None):
        self.cfg, self.normalizer, self.device = cfg, normalizer, device
        # pixels: the heads read the encoder's features and the vectors beside the frames (vector_dim)
        obs_dim = build_encoder(self, model_cfg, obs_shape, device, vector_dim) or obs_dim
        actor = TanhGaussianActor(obs_dim, act_dim, list(model_cfg.hidden), model_cfg.activation,
                                  **residual_actor_options(cfg))
        build_actor_critic(self, actor, 2, obs_dim, act_dim, model_cfg, cfg, device, actor_target=False,  # asymmetric:
                           critic_obs_dim=None if state_dim is None else state_dim + goal_dim)  # state (+ goal)
        attach_encoder(self, cfg, state_dim, model_cfg, target=False, goal_dim=goal_dim, aux_range=aux_range)
        self.log_alpha = torch.tensor(math.log(cfg.init_alpha), device=device, requires_grad=True)
        self.target_entropy = float(-act_dim if cfg.target_entropy is None else cfg.target_entropy)
        self.alpha_opt = adam([self.log_alpha], cfg.alpha_lr)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False, base: torch.Tensor | None = None) -> torch.Tensor:
        x = self.normalizer(obs) if self.encoder is None else actor_input(self, obs)
        return plus_base(self.actor(x, deterministic)[0], base)

    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        n = batch.obs.shape[0]
        if self.encoder is None:
            both = self.normalizer(torch.cat([batch.obs, batch.next_obs]))
            obs, next_obs = both[:n], both[n:]
            critic_obs, target_next_obs, q_input = obs, next_obs, obs
        elif self.asymmetric:  # the critics read the state; the actor's features keep the encoder's graph
            obs, next_actor_obs, critic_obs, target_next_obs = asymmetric_inputs(self, batch, next_target=False)
            both = torch.cat([obs, next_actor_obs])
            q_input = critic_obs  # the critic reads the state in the actor's loss and the Q-filter
        else:  # pixels: the critic's features keep the encoder's graph; pi reads its trunk on detached convolutions
            features = encode_batch(self, batch)
            critic_obs, q_input, obs = features.critic, features.q_input, features.actor
            target_next_obs = features.next_critic
            both = torch.cat([obs, features.next_actor])
        alpha = self.log_alpha.detach().exp()
        # One actor pass over s and s' (as SB3, the policy's actions are drawn before the critic
        # step): a~ for the actor loss keeps its graph, a' for the target is detached.
        actions, log_probs = self.actor(both)
        action, log_prob = plus_base(actions[:n], batch.base_action), log_probs[:n]
        with torch.no_grad():
            next_action = plus_base(actions[n:].detach(), batch.next_base_action)
            next_log_prob = log_probs[n:].detach()
            next_q = self.critic_target(target_next_obs, next_action).min(0).values - alpha * next_log_prob
            target = td_target(batch, self.cfg.gamma, next_q)
        q = self.critic(critic_obs, batch.action)
        critic_loss, self.td_error = weighted_td_loss(q, target, batch)
        step_on(critic_loss, self.critic_params, self.critic_opt)

        # The actor loss sees the critic after its step.
        q_policy = self.critic(q_input, action).min(0).values
        actor_loss = (alpha * log_prob - q_policy).mean()
        metrics = {"critic_loss": critic_loss.detach(), "q": q.detach().mean(),
                   "entropy": -log_prob.detach().mean(), "alpha": alpha}
        actor_loss = plus_aux_loss(self, actor_loss, obs, batch, metrics)  # algo.aux (asymmetric only)
        mean_action = q_mean = mean_residual = None
        if uses_bc(self, batch) or batch.base_action is not None:
            mean_residual = self.actor(obs, deterministic=True)[0]  # (a residual policy's L2 is on its mean)
        if uses_bc(self, batch):  # BC clones (and the Q-filter judges) the policy's mean, not a sample of it
            mean_action = plus_base(mean_residual, batch.base_action)
            q_mean = self.q_now(q_input, mean_action)
        actor_step(self, actor_loss, batch, q_input, mean_action, q_mean, metrics,
                   mean_residual if batch.base_action is not None else None)
        if self.cfg.autotune_alpha:
            alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            step_on(alpha_loss, [self.log_alpha], self.alpha_opt)
            metrics["alpha_loss"] = alpha_loss.detach()
        polyak_update(self.critic_target, self.critic, self.cfg.tau)
        if self.encoder_target is not None:
            polyak_update(self.encoder_target, self.encoder, self.cfg.tau)
        return metrics

    @torch.no_grad()
    def q_now(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The critic's current value of (s, a), for the Q-filter (after this update's critic step)."""
        return self.critic(obs, action).min(0).values

    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "critic_target": self.critic_target.state_dict(), "log_alpha": self.log_alpha.detach(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "alpha_opt": self.alpha_opt.state_dict(), **encoder_state(self)}

    def load_state_dict(self, state: dict) -> None:
        load_encoder_state(self, state)  # first: its one-line error for an older pixel checkpoint
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
