"""Pieces the off-policy updates share: actors, target-network averaging, state round trips."""

from __future__ import annotations

import copy
import math
from typing import Iterable

import torch
import torch.nn.functional as F
from torch import nn

from lfd.models.mlp import QEnsemble, mlp

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # SAC's usual clamp on the Gaussian's log std
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class DeterministicActor(nn.Module):
    """a = scale * tanh(MLP(s)): actions in [-1, 1] (TD3, DDPG); a residual policy's actor has its
    own ``scale`` (algo.residual_scale) and starts at exactly 0 (``zero_output``)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], act: str, scale: float = 1.0,
                 zero_output: bool = False):
        super().__init__()
        self.net = mlp(obs_dim, hidden, act_dim, act)
        self.scale = scale
        if zero_output:
            zero_last_layer(self.net)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        action = torch.tanh(self.net(obs))
        return action if self.scale == 1.0 else self.scale * action


class TanhGaussianActor(nn.Module):
    """a = scale * tanh(u), u ~ N(mu(s), sigma(s)): SAC's squashed Gaussian policy (``scale`` and
    ``zero_output`` as for :class:`DeterministicActor`; log pi stays that of tanh(u), unscaled)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], act: str, scale: float = 1.0,
                 zero_output: bool = False):
        super().__init__()
        self.net = mlp(obs_dim, hidden, 2 * act_dim, act)
        self.scale = scale
        if zero_output:
            zero_last_layer(self.net)

    def forward(self, obs: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (action, log pi(action | obs))."""
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
        # u = mean + std * eps; log N(u; mean, std) needs only eps, not (u - mean) / std again.
        eps = torch.zeros_like(mean) if deterministic else torch.randn_like(mean)
        u = mean + log_std.exp() * eps
        # The tanh change of variables, log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)),
        # written in the form that stays finite for large |u|.
        log_prob = (-0.5 * eps.pow(2) - log_std - 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        action = torch.tanh(u)
        return action if self.scale == 1.0 else self.scale * action, log_prob - _HALF_LOG_2PI * mean.shape[-1]


def zero_last_layer(net: nn.Sequential) -> None:
    """Zero weights and bias of the output layer: the network's first output is exactly 0 for every
    input (a residual policy starts as its base), while the layer's gradient is not zero, so it learns."""
    with torch.no_grad():
        net[-1].weight.zero_()
        net[-1].bias.zero_()


def plus_base(action: torch.Tensor, base: torch.Tensor | None) -> torch.Tensor:
    """A residual policy's action: clip(base + residual) in [-1, 1]; without a base, the action itself."""
    return action if base is None else (base + action).clamp(-1.0, 1.0)


def residual_actor_options(cfg) -> dict:
    """The actor's output scale and zero start for a residual policy (algo.residual != none), else none."""
    if getattr(cfg, "residual", "none") == "none":
        return {}
    return {"scale": cfg.residual_scale, "zero_output": True}


def build_actor_critic(agent, actor: nn.Module, n_critics: int, obs_dim: int, act_dim: int, model_cfg, cfg,
                       device: torch.device, actor_target: bool, critic_obs_dim: int | None = None) -> None:
    """Give ``agent`` (TD3, DDPG, SAC) its actor (and target), ``n_critics`` critics in one ensemble
    with a target, their Adam optimisers and parameter lists. The actor is built before the critic,
    so a seed gives the same initial weights as it always did. ``critic_obs_dim``: what the critics
    read when it is not the actor's input (an asymmetric critic's state vector)."""
    agent.actor = actor.to(device)
    if actor_target:
        agent.actor_target = copy.deepcopy(agent.actor).requires_grad_(False)
    agent.critic = QEnsemble(n_critics, critic_obs_dim or obs_dim, act_dim, list(model_cfg.hidden), model_cfg.activation).to(device)
    agent.critic_target = copy.deepcopy(agent.critic).requires_grad_(False)
    agent.actor_opt = adam(agent.actor.parameters(), cfg.actor_lr)
    agent.critic_opt = adam(agent.critic.parameters(), cfg.critic_lr)
    agent.actor_params = list(agent.actor.parameters())
    agent.critic_params = list(agent.critic.parameters())


@torch.no_grad()
def noisy_action(actor: nn.Module, obs: torch.Tensor, noise: float, deterministic: bool,
                 base: torch.Tensor | None = None) -> torch.Tensor:
    """mu(s) (a residual policy: clip(base + mu(s))), plus Gaussian exploration noise of std ``noise``
    while collecting, kept in [-1, 1]. The noise is on the action the env gets, the total one."""
    action = plus_base(actor(obs), base)
    if not deterministic:
        action = (action + noise * torch.randn_like(action)).clamp(-1.0, 1.0)
    return action


@torch.no_grad()
def polyak_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau source, as one fused op over all parameters."""
    torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


def adam(params: Iterable[torch.Tensor], lr: float) -> torch.optim.Adam:
    # fused: one kernel for all parameters' moments and steps; about 3x faster than the default
    # per-tensor loop for small networks on a CPU, where updates are overhead-bound.
    return torch.optim.Adam(params, lr=lr, fused=True)


def adam_w(params: Iterable[torch.Tensor], lr: float, weight_decay: float = 0.0) -> torch.optim.AdamW:
    return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay, fused=True)


def step_on(loss: torch.Tensor, params: list[torch.Tensor], optimizer: torch.optim.Optimizer) -> None:
    """Gradient step on ``params`` only: autograd.grad computes no gradients for other networks
    the loss flows through (e.g. the critic inside an actor loss), and leaves theirs untouched."""
    grads = torch.autograd.grad(loss, params)
    for p, g in zip(params, grads):
        p.grad = g
    optimizer.step()


def td_target(batch, gamma: float, next_q: torch.Tensor) -> torch.Tensor:
    """y = r + discount (1 - terminated) next_q; discount is gamma, or gamma^k for k-step batches."""
    discount = gamma if batch.discount is None else batch.discount
    return batch.reward + discount * (1.0 - batch.terminated) * next_q


def n_step_td_target(batch, next_q: torch.Tensor) -> torch.Tensor:
    """The same target for the batch's attached n-step view: r_n + gamma^k (1 - terminated_n) next_q."""
    return batch.n_reward + batch.n_discount * (1.0 - batch.n_terminated) * next_q


def weighted_td_loss(q: torch.Tensor, target: torch.Tensor, batch) -> tuple[torch.Tensor, torch.Tensor]:
    """sum over critics of the (importance-weighted) mean squared TD error, and |TD error| per
    sample (mean over critics) for prioritised replay. ``q`` is (critics, batch)."""
    error = q - target
    weighted = error.pow(2) if batch.weight is None else error.pow(2) * batch.weight
    return weighted.mean(-1).sum(), error.detach().abs().mean(0)


def actor_step(agent, actor_loss: torch.Tensor, batch, obs: torch.Tensor, bc_action: torch.Tensor | None,
               q_bc_action: torch.Tensor | None, metrics: dict, residual: torch.Tensor | None = None) -> None:
    """The actor's gradient step, with Nair et al.'s Q-filtered BC term added where the batch has
    demo rows and ``algo.bc_weight > 0``: ``bc_action`` is the action the actor clones (TD3/DDPG:
    mu(s); SAC: its mean, tanh(mu(s))), ``q_bc_action`` the critic's value of it for the filter.
    ``actor_loss`` (the algorithm's own: -mean Q, or SAC's) is weighted by ``algo.q_weight``
    (Nair et al.'s lambda1) whenever demo rows are in the batch. While ``agent.freeze_actor`` is set
    (a residual policy's critic burn-in) the actor takes no step; a residual policy passes its
    ``residual`` (deterministic, before the base is added) for the ``algo.residual_l2`` penalty."""
    if getattr(agent, "freeze_actor", False):
        return
    if uses_bc(agent, batch):
        if agent.cfg.q_weight != 1.0:
            actor_loss = agent.cfg.q_weight * actor_loss
        bc, bc_metrics = bc_term(batch, bc_action, agent.q_now(obs, batch.action), q_bc_action.detach(),
                                 agent.cfg.q_filter)
        actor_loss = actor_loss + agent.cfg.bc_weight * bc
        metrics.update(bc_metrics)
    if residual is not None and agent.cfg.residual_l2 > 0:
        # mean of the squared residual over rows and action dimensions, in [-1, 1] action units (the HER
        # baselines' action_l2, which Silver et al.'s residual kept): it moves only where Q gains more
        penalty = residual.pow(2).mean()
        actor_loss = actor_loss + agent.cfg.residual_l2 * penalty
        metrics["residual_l2_loss"] = penalty.detach()
    step_on(actor_loss, agent.actor_params, agent.actor_opt)
    metrics["actor_loss"] = actor_loss.detach()


def uses_bc(agent, batch) -> bool:
    return batch.demo is not None and agent.cfg.bc_weight > 0


def bc_term(batch, policy_action: torch.Tensor, q_demo: torch.Tensor, q_policy: torch.Tensor,
            q_filter: bool) -> tuple[torch.Tensor, dict]:
    """Nair et al. (2018)'s behaviour-cloning loss on the batch's demo rows, with the Q-filter.

    L_BC = sum_demo ||pi(s) - a_demo||^2 * 1[Q(s, a_demo) > Q(s, pi(s))] / (demo rows), the mask
    applied only with ``q_filter``: the actor imitates a demonstrated action only where the critic
    judges it better than the actor's own.
    """
    demo = batch.demo
    n_demo = demo.sum().clamp(min=1.0)
    passes = (q_demo > q_policy).float().detach() if q_filter else torch.ones_like(demo)
    mask = demo * passes
    loss = (mask * (policy_action - batch.action).pow(2).sum(-1)).sum() / n_demo
    return loss, {"bc_loss": loss.detach(), "q_filter_pass": (mask.sum() / n_demo).detach()}


# -- pixel observations (model=cnn): one encoder, trained by the critic (SAC-AE, DrQ)
def build_encoder(agent, model_cfg, obs_shape: tuple | None, device: torch.device) -> int | None:
    """``agent.encoder`` (a :class:`lfd.models.cnn.PixelEncoder` for ``obs_shape``, or None for vector
    observations); returns the width the actor and critic heads read (None: keep obs_dim)."""
    agent.encoder = agent.encoder_target = agent.aux_head = None
    agent.asymmetric = False
    if obs_shape is None:
        return None
    from lfd.models.cnn import PixelEncoder

    agent.encoder = PixelEncoder(obs_shape, model_cfg.conv_layers, model_cfg.conv_channels,
                                 model_cfg.encoder_features).to(device)
    return agent.encoder.features


def attach_encoder(agent, cfg, state_dim: int | None = None, model_cfg=None, target: bool = True) -> None:
    """Give the encoder to the critic: its parameters join the critic's optimiser (only the critic's
    loss trains it; the actor reads detached features) and a target copy sits beside the target critic.

    With ``state_dim`` (algo.asymmetric: the critics read the state, not the encoder) it goes to the
    actor instead: its parameters, and those of algo.aux's head (an MLP of ``model.hidden`` from the
    features to the state), join the actor's optimiser, so the actor's loss and the aux loss train
    it; a target copy only where a target actor reads s' (``target``: TD3)."""
    if agent.encoder is None:
        return
    if state_dim is not None:
        agent.asymmetric = True
        if aux_target(cfg) == "state":
            device = next(agent.encoder.parameters()).device
            agent.aux_head = mlp(agent.encoder.features, list(model_cfg.hidden), state_dim,
                                 model_cfg.activation).to(device)
        if target:
            agent.encoder_target = copy.deepcopy(agent.encoder).requires_grad_(False)
        agent.actor_params = (list(agent.actor.parameters()) + list(agent.encoder.parameters())
                              + (list(agent.aux_head.parameters()) if agent.aux_head is not None else []))
        agent.actor_opt = adam(agent.actor_params, cfg.actor_lr)
        return
    agent.encoder_target = copy.deepcopy(agent.encoder).requires_grad_(False)
    agent.critic_params = list(agent.critic.parameters()) + list(agent.encoder.parameters())
    agent.critic_opt = adam(agent.critic_params, cfg.critic_lr)


def encode_batch(agent, batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pixel batches' features: (critic's s, with the encoder's graph; the actor's s, detached;
    the actor's s' (online encoder, no graph); the target critic's s' (target encoder)). With
    ``algo.augment=shift`` s and s' are randomly shifted first (DrQ), the same s for critic and actor."""
    obs, next_obs = augmented_frames(agent, batch)
    obs_critic = agent.encoder(obs)
    with torch.no_grad():
        next_actor = agent.encoder(next_obs)
        next_target = agent.encoder_target(next_obs)
    return obs_critic, obs_critic.detach(), next_actor, next_target


def augmented_frames(agent, batch) -> tuple[torch.Tensor, torch.Tensor]:
    """The batch's obs and next_obs frames, randomly shifted with ``algo.augment=shift`` (DrQ)."""
    obs, next_obs = batch.obs, batch.next_obs
    if getattr(agent.cfg, "augment", "none") == "shift":  # DrQ: a fresh random shift of s and of s'
        from lfd.models.cnn import random_shift

        obs, next_obs = random_shift(obs), random_shift(next_obs)
    return obs, next_obs


# -- the asymmetric actor-critic (algo.asymmetric, Pinto et al. 2018): the critics read the state,
# the actor the frames through the encoder, which the actor's loss (and algo.aux's) trains
AUX_TARGETS = ("none", "state")  # algo.aux (null is none)


def aux_target(cfg) -> str:
    """``algo.aux`` checked: none (also null) or state."""
    from lfd.errors import one_of

    aux = str(getattr(cfg, "aux", None) or "none").strip().lower()
    if aux not in AUX_TARGETS:
        raise one_of("algo.aux", aux, AUX_TARGETS)
    return aux


def asymmetric_inputs(agent, batch, next_target: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """(the actor's features of s, with the encoder's graph; its features of s', no graph: the target
    encoder's with ``next_target`` (TD3's target actor), else the online encoder's (SAC's a'))."""
    batch_states(batch)
    obs, next_obs = augmented_frames(agent, batch)
    with torch.no_grad():
        next_features = (agent.encoder_target if next_target else agent.encoder)(next_obs)
    return agent.encoder(obs), next_features


def batch_states(batch) -> tuple[torch.Tensor, torch.Tensor]:
    """The batch's state and next_state, what an asymmetric critic reads (one line if replay kept none)."""
    if batch.state is None or batch.next_state is None:
        from lfd.errors import LfdError

        raise LfdError("algo.asymmetric=true: the batch has no state/next_state (replay was built without them)")
    return batch.state, batch.next_state


def plus_aux_loss(agent, actor_loss: torch.Tensor, features: torch.Tensor, batch, metrics: dict) -> torch.Tensor:
    """The actor's loss plus ``algo.aux_weight`` times the aux head's mean squared error in predicting the
    state from the actor's features (algo.aux=state), logged as aux_loss; the loss itself without a head."""
    if agent.aux_head is None:
        return actor_loss
    aux = (agent.aux_head(features) - batch.state).pow(2).mean()
    metrics["aux_loss"] = aux.detach()
    return actor_loss + agent.cfg.aux_weight * aux


def encoder_state(agent) -> dict:
    if agent.encoder is None:
        return {}
    state = {"encoder": agent.encoder.state_dict()}
    if agent.encoder_target is not None:
        state["encoder_target"] = agent.encoder_target.state_dict()
    if agent.aux_head is not None:
        state["aux_head"] = agent.aux_head.state_dict()
    return state


def load_encoder_state(agent, state: dict) -> None:
    if agent.encoder is not None:
        agent.encoder.load_state_dict(state["encoder"])
        if agent.encoder_target is not None:
            agent.encoder_target.load_state_dict(state["encoder_target"])
        if agent.aux_head is not None:
            agent.aux_head.load_state_dict(state["aux_head"])
