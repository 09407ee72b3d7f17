"""Twin Delayed DDPG.

Fujimoto, van Hoof, Meger (2018), "Addressing Function Approximation Error in Actor-Critic Methods".
Three changes to DDPG: twin critics with the minimum in the target, target policy smoothing
(clipped noise on the target action), and actor/target updates every ``policy_delay`` critic steps.

    a'  = clip(mu'(s') + clip(eps, -c, c), -1, 1),  eps ~ N(0, sigma)
    y   = r + gamma (1 - terminated) min_i Q'_i(s', a')
    L_Q = sum_i mean (Q_i(s, a) - y)^2;   L_mu = -mean Q_1(s, mu(s))

As a residual policy (lfd/algos/residual.py) mu(s) is clip(b(s) + mu_r(s)) with the base action b
of the batch (``batch.base_action``, ``batch.next_base_action``); the smoothing noise is on the total.

Pixel observations (model=cnn, ``obs_shape`` given): one conv encoder f = h_Q(c(.)) (lfd/models/cnn.py),
trained by L_Q only (the critic's optimiser); mu reads its own trunk h_mu (Linear, LayerNorm, tanh) on
the detached convolutions c(s), so L_mu trains h_mu and never reaches c (SAC-AE, DrQ: only the conv
layers are shared); the target critic reads the target encoder's f'(s') and the target actor the target
trunk on the target convolutions, each Polyak-averaged with the targets.

The asymmetric actor-critic (algo.asymmetric, ``state_dim`` given; Pinto et al. 2018): the critics and
target critics read the env's state x (batch.state, batch.next_state) through their MLPs, no encoder;
mu reads f(s) and the target actor f'(s'). With no critic reading f, L_mu trains it (f joins the actor's
optimiser, every policy_delay updates), plus algo.aux_weight times algo.aux's ||g(f(s)) - x||^2 (an MLP
head g predicting the state, or a field of it: algo.aux); DrQ-style sharing is not possible. The critics'
state is normalised by a running normaliser of its own.

Demonstrations (td3_her_demos from pixels): the Q-filtered BC term on demo rows (Nair et al. 2018) joins L_mu,
so it trains what L_mu trains: with the asymmetric critic f too (the actor's encoder), the filter asking the
state-reading critic; with the shared encoder mu's trunk and MLP only (c stays the critic's, as above).

Goal envs and proprio from pixels (``vector_dim`` > 0): the policy input is [frames, proprio, desired goal];
every head reads [f(frames), the normalised vectors]; the asymmetric critics read [normalised state, the
normalised desired goal] (``goal_dim``), no frames.
"""

from __future__ import annotations


import torch

from lfd.algos.common import (DeterministicActor, actor_step, attach_encoder, build_actor_critic, build_encoder,
                               batch_states, critic_state, encode_batch, encoder_state, join, load_encoder_state,
                               noisy_action, actor_input, plus_aux_loss, plus_base, polyak_update,
                               residual_actor_options, split_batch, step_on, td_target, weighted_td_loss)
from lfd.data.storage import Batch


class TD3:
    n_critics = 2

    def __init__(self, cfg, model_cfg, obs_dim: int, act_dim: int, normalizer, device: torch.device,
                 obs_shape: tuple | None = None, state_dim: int | None = None, vector_dim: int = 0,
                 goal_dim: int = 0, aux_range: tuple[int, int] | None = None):
        self.cfg, self.normalizer, self.device = cfg, normalizer, device
        # pixels: the heads read the encoder's features and the vectors beside the frames (vector_dim)
        obs_dim = build_encoder(self, model_cfg, obs_shape, device, vector_dim) or obs_dim
        actor = DeterministicActor(obs_dim, act_dim, list(model_cfg.hidden), model_cfg.activation,
                                   **residual_actor_options(cfg))
        build_actor_critic(self, actor, self.n_critics, obs_dim, act_dim, model_cfg, cfg, device, actor_target=True,
                           critic_obs_dim=None if state_dim is None else state_dim + goal_dim)  # asymmetric
        attach_encoder(self, cfg, state_dim, model_cfg, goal_dim=goal_dim, aux_range=aux_range)
        self.updates = 0

    def act(self, obs: torch.Tensor, deterministic: bool = False, base: torch.Tensor | None = None) -> torch.Tensor:
        x = self.normalizer(obs) if self.encoder is None else actor_input(self, obs)
        return noisy_action(self.actor, x, self.cfg.exploration_noise, deterministic, base)

    def target_action(self, next_obs: torch.Tensor, next_base: torch.Tensor | None = None) -> torch.Tensor:
        action = plus_base(self.actor_target(next_obs), next_base)
        noise = (self.cfg.target_noise * torch.randn_like(action)).clamp(
            -self.cfg.target_noise_clip, self.cfg.target_noise_clip)
        return (action + noise).clamp(-1.0, 1.0)

    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        if self.encoder is None:
            obs, next_obs = self.normalizer(batch.obs), self.normalizer(batch.next_obs)
            critic_obs, next_critic_obs, q_input = obs, next_obs, obs
        elif self.asymmetric:  # the critics read the state; mu's features of s are made at its step
            state, next_state = batch_states(batch)
            (frames, vector), (next_frames, next_vector) = split_batch(self, batch)
            critic_obs, next_critic_obs = critic_state(self, state, vector), critic_state(self, next_state, next_vector)
            q_input = critic_obs  # what the critic reads for the actor's loss and the Q-filter: the state
            with torch.no_grad():
                next_obs = join(self.encoder_target(next_frames), next_vector)  # the target actor's f'(s')
        else:  # pixels: the critic's features keep the encoder's graph; mu reads its trunk on detached convolutions
            features = encode_batch(self, batch, target_actor=True)
            critic_obs, q_input, obs = features.critic, features.q_input, features.actor
            next_obs, next_critic_obs = features.next_actor, features.next_critic
        with torch.no_grad():
            next_action = self.target_action(next_obs, batch.next_base_action)
            next_q = self.critic_target(next_critic_obs, next_action).min(0).values
            target = td_target(batch, self.cfg.gamma, next_q)
        q = self.critic(critic_obs, batch.action)
        critic_loss, self.td_error = weighted_td_loss(q, target, batch)
        step_on(critic_loss, self.critic_params, self.critic_opt)
        metrics = {"critic_loss": critic_loss.detach(), "q": q.detach().mean()}

        self.updates += 1
        if self.updates % self.cfg.policy_delay == 0:
            if self.asymmetric:  # f(s) with the encoder's graph: L_mu (and the aux loss) train it
                obs = join(self.encoder(frames), vector)
            residual = self.actor(obs)  # the action itself, without a base
            policy_action = plus_base(residual, batch.base_action)
            q_policy = self.critic(q_input, policy_action)[0]
            actor_loss = plus_aux_loss(self, -q_policy.mean(), obs, batch, metrics)  # algo.aux (asymmetric only)
            actor_step(self, actor_loss, batch, q_input, policy_action, q_policy, metrics,
                       residual if batch.base_action is not None else None)
            polyak_update(self.critic_target, self.critic, self.cfg.tau)
            polyak_update(self.actor_target, self.actor, self.cfg.tau)
            if self.encoder_target is not None:
                polyak_update(self.encoder_target, self.encoder, self.cfg.tau)
            if self.actor_trunk_target is not None:
                polyak_update(self.actor_trunk_target, self.actor_trunk, self.cfg.tau)
        return metrics

    @torch.no_grad()
    def q_now(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The critic's current value of (s, a), for the Q-filter (after this update's critic step)."""
        return self.critic(obs, action)[0]

    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "actor_target": self.actor_target.state_dict(),
                "critic": self.critic.state_dict(), "critic_target": self.critic_target.state_dict(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "updates": torch.tensor(self.updates), **encoder_state(self)}

    def load_state_dict(self, state: dict) -> None:
        load_encoder_state(self, state)  # first: its one-line error for an older pixel checkpoint
        for name in ("actor", "actor_target", "critic", "critic_target", "actor_opt", "critic_opt"):
            getattr(self, name).load_state_dict(state[name])
        self.updates = int(state["updates"])
