"""Pieces the off-policy updates share: actors, target-network averaging, state round trips."""

from __future__ import annotations

import copy
import math
from typing import Iterable, NamedTuple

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


# -- pixel observations (model=cnn): one set of convolutions, trained by the critic (SAC-AE, DrQ), each of
# actor and critic with its own head on them (the critic's is the encoder's; the actor's, its trunk). The policy input is
# the frames (B, C, H, W), or [frames flattened, proprio, desired goal] (lfd.envs.make.policy_input) when
# vectors sit beside them: the heads then read [f(frames), normalised vectors], the goal-conditioned pixel
# agents' way of giving the goal (beside the image features, not drawn into the image).
def build_encoder(agent, model_cfg, obs_shape: tuple | None, device: torch.device, vector_dim: int = 0) -> int | None:
    """``agent.encoder`` (a :class:`lfd.models.cnn.PixelEncoder` for ``obs_shape``, or None for vector
    observations); returns the width the actor and critic heads read (None: keep obs_dim): the encoder's
    features plus ``vector_dim``, the vectors beside the frames (proprio, goal)."""
    agent.encoder = agent.encoder_target = agent.aux_head = agent.state_normalizer = None
    agent.actor_trunk = agent.actor_trunk_target = None
    agent.asymmetric, agent.vector_dim, agent.goal_dim, agent.aux_range = False, int(vector_dim), 0, None
    if obs_shape is None:
        return None
    from lfd.models.cnn import PixelEncoder

    agent.obs_shape = tuple(int(x) for x in obs_shape)
    agent.encoder = PixelEncoder(obs_shape, model_cfg.conv_layers, model_cfg.conv_channels,
                                 model_cfg.encoder_features).to(device)
    return agent.encoder.features + agent.vector_dim


def attach_encoder(agent, cfg, state_dim: int | None = None, model_cfg=None, target: bool = True, goal_dim: int = 0,
                   aux_range: tuple[int, int] | None = None) -> None:
    """Give the encoder to the critic: its parameters join the critic's optimiser (only the critic's
    loss trains it) and a target copy sits beside the target critic. The actor gets its own trunk
    (``agent.actor_trunk``: Linear, LayerNorm, tanh, as the encoder's head) on the encoder's detached
    convolutions, trained by the actor's loss: SAC-AE's and DrQ's actor, whose encoder shares only the
    critic's convolutions. Where a target actor reads s' (TD3) a target trunk sits beside it.

    With ``state_dim`` (algo.asymmetric: the critics read the state, not the encoder) it goes to the
    actor instead: its parameters, and those of algo.aux's head (an MLP of ``model.hidden`` from the
    features to the state's ``aux_range`` entries, all of it by default), join the actor's optimiser, so the
    actor's loss and the aux loss train it; a target copy only where a target actor reads s' (``target``: TD3).
    The critics read the state through a running normaliser of its own (on with env.normalize_obs, as
    the input normaliser; the loop updates it with every state the envs visit), then, on goal envs, the
    last ``goal_dim`` entries of the (normalised) vectors: the desired goal, relabelled or not."""
    if agent.encoder is None:
        return
    if state_dim is not None:
        from lfd.models.normalizer import RunningNormalizer

        agent.asymmetric, agent.goal_dim = True, int(goal_dim)
        device = next(agent.encoder.parameters()).device
        agent.state_normalizer = RunningNormalizer(state_dim, clip=agent.normalizer.clip,
                                                   enabled=agent.normalizer.enabled, device=device)
        if aux_target(cfg) != "none":
            agent.aux_range = tuple(aux_range) if aux_range is not None else (0, state_dim)
            agent.aux_head = mlp(agent.encoder.features, list(model_cfg.hidden),
                                 agent.aux_range[1] - agent.aux_range[0], model_cfg.activation).to(device)
        if target:
            agent.encoder_target = copy.deepcopy(agent.encoder).requires_grad_(False)
        agent.actor_params = (list(agent.actor.parameters()) + list(agent.encoder.parameters())
                              + (list(agent.aux_head.parameters()) if agent.aux_head is not None else []))
        agent.actor_opt = adam(agent.actor_params, cfg.actor_lr)
        return
    from lfd.models.cnn import feature_head

    agent.encoder_target = copy.deepcopy(agent.encoder).requires_grad_(False)
    agent.critic_params = list(agent.critic.parameters()) + list(agent.encoder.parameters())
    agent.critic_opt = adam(agent.critic_params, cfg.critic_lr)
    device = next(agent.encoder.parameters()).device
    agent.actor_trunk = feature_head(agent.encoder.conv_width, agent.encoder.features).to(device)
    if getattr(agent, "actor_target", None) is not None:
        agent.actor_trunk_target = copy.deepcopy(agent.actor_trunk).requires_grad_(False)
    agent.actor_params = list(agent.actor.parameters()) + list(agent.actor_trunk.parameters())
    agent.actor_opt = adam(agent.actor_params, cfg.actor_lr)


def split_input(agent, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
    """A pixel policy input as (frames (B, C, H, W), the normalised vectors beside them or None)."""
    if x.dim() == 4:
        return x, None
    size = math.prod(agent.obs_shape)
    frames = x[:, :size].reshape(x.shape[0], *agent.obs_shape)
    return frames, (agent.normalizer(x[:, size:]) if agent.vector_dim else None)


def join(features: torch.Tensor, vector: torch.Tensor | None) -> torch.Tensor:
    """What the heads read: the image features, with the vectors (proprio, goal) beside them."""
    return features if vector is None else torch.cat([features, vector], dim=-1)


def pixel_input(agent, x: torch.Tensor, encoder=None) -> torch.Tensor:
    """The heads' input for a pixel policy input ``x`` through ``encoder`` (the online one by default)."""
    frames, vector = split_input(agent, x)
    return join((encoder or agent.encoder)(frames), vector)


def actor_input(agent, x: torch.Tensor) -> torch.Tensor:
    """The actor's input for a pixel policy input ``x``: its own trunk on the encoder's convolutions where
    it has one (attach_encoder), else the encoder's features (the asymmetric actor owns the encoder)."""
    if agent.actor_trunk is None:
        return pixel_input(agent, x)
    frames, vector = split_input(agent, x)
    return join(agent.actor_trunk(agent.encoder.conv_features(frames)), vector)


def split_batch(agent, batch):
    """((frames, vectors) of s, (frames, vectors) of s'), the frames randomly shifted with
    ``algo.augment=shift`` (DrQ: a fresh shift of s and of s'), the vectors normalised."""
    (frames, vector), (next_frames, next_vector) = split_input(agent, batch.obs), split_input(agent, batch.next_obs)
    if getattr(agent.cfg, "augment", "none") == "shift":
        from lfd.models.cnn import random_shift

        frames, next_frames = random_shift(frames), random_shift(next_frames)
    return (frames, vector), (next_frames, next_vector)


class PixelFeatures(NamedTuple):
    """What an off-policy pixel update reads (:func:`encode_batch`)."""
    critic: torch.Tensor  # Q's input at s, with the encoder's graph: the critic's loss trains the encoder
    q_input: torch.Tensor  # the same, detached: Q's input in the actor's loss and the Q-filter
    actor: torch.Tensor  # the actor's input at s: its trunk on the detached convolutions (its loss trains the trunk)
    next_actor: torch.Tensor  # the actor's input at s' (no graph): the online actor's, or the target actor's
    next_critic: torch.Tensor  # the target critic's input at s' (the target encoder)


def encode_batch(agent, batch, target_actor: bool = False) -> PixelFeatures:
    """Pixel batches' features for the critic, the actor and their targets at s and s'. With
    ``target_actor`` (TD3) the actor's s' goes through the target convolutions and target trunk, else
    (SAC's a') through the online ones. With ``algo.augment=shift`` s and s' are randomly shifted first
    (DrQ), the same s for critic and actor. The vectors beside the frames (proprio, goal) join each, normalised."""
    (frames, vector), (next_frames, next_vector) = split_batch(agent, batch)
    conv = agent.encoder.conv_features(frames)
    critic = join(agent.encoder.head(conv), vector)
    actor = join(agent.actor_trunk(conv.detach()), vector)
    with torch.no_grad():
        next_target_conv = agent.encoder_target.conv_features(next_frames)
        next_critic = join(agent.encoder_target.head(next_target_conv), next_vector)
        if target_actor:
            next_actor = join(agent.actor_trunk_target(next_target_conv), next_vector)
        else:
            next_actor = join(agent.actor_trunk(agent.encoder.conv_features(next_frames)), next_vector)
    return PixelFeatures(critic, critic.detach(), actor, next_actor, next_critic)


# -- the asymmetric actor-critic (algo.asymmetric, Pinto et al. 2018): the critics read the state,
# the actor the frames through the encoder, which the actor's loss (and algo.aux's) trains
AUX_TARGETS = ("none", "state", "grip_pos", "object_pos")  # algo.aux (null is none)


def aux_target(cfg) -> str:
    """``algo.aux`` checked: none (also null), state, or a Fetch state field (grip_pos, object_pos)."""
    from lfd.errors import one_of

    aux = str(getattr(cfg, "aux", None) or "none").strip().lower()
    if aux not in AUX_TARGETS:
        raise one_of("algo.aux", aux, AUX_TARGETS)
    return aux


def aux_range(cfg, goal: bool, state_dim: int) -> tuple[int, int] | None:
    """The entries of the state algo.aux's head predicts: all of it (state), or a Fetch field of its
    observation at its known offset (grip_pos; object_pos where there is an object); None for none."""
    from lfd.errors import LfdError
    from lfd.rewards.adversarial.inputs import FETCH_OBJECT_FIELDS, FETCH_REACH_FIELDS

    aux = aux_target(cfg)
    if aux == "none":
        return None
    if aux == "state":
        return (0, state_dim)
    fields = {10: FETCH_REACH_FIELDS, 25: FETCH_OBJECT_FIELDS}.get(state_dim, {}) if goal else {}
    if aux not in fields:
        known = ", ".join(k for k in ("grip_pos", "object_pos") if k in fields) or "none"
        raise LfdError(f"algo.aux={aux} predicts a field of Fetch's observation (grip_pos; object_pos on Push, "
                       f"PickAndPlace, Slide); this env's state ({state_dim} numbers) has {known}: use algo.aux=state")
    return fields[aux]


def critic_state(agent, state: torch.Tensor, vector: torch.Tensor | None) -> torch.Tensor:
    """The asymmetric critics' input: the normalised state and, on goal envs, the desired goal beside it
    (the last ``goal_dim`` entries of the normalised vectors)."""
    x = agent.state_normalizer(state)
    return x if not agent.goal_dim else torch.cat([x, vector[:, -agent.goal_dim:]], dim=-1)


def asymmetric_inputs(agent, batch, next_target: bool) -> tuple[torch.Tensor, ...]:
    """(the actor's features of s, with the encoder's graph; its features of s', no graph: the target
    encoder's with ``next_target`` (TD3's target actor), else the online encoder's (SAC's a'); the
    critics' inputs at s and s': :func:`critic_state`)."""
    state, next_state = batch_states(batch)
    (frames, vector), (next_frames, next_vector) = split_batch(agent, batch)
    with torch.no_grad():
        next_features = join((agent.encoder_target if next_target else agent.encoder)(next_frames), next_vector)
    return (join(agent.encoder(frames), vector), next_features, critic_state(agent, state, vector),
            critic_state(agent, next_state, next_vector))


def batch_states(batch) -> tuple[torch.Tensor, torch.Tensor]:
    """The batch's state and next_state, what an asymmetric critic reads (one line if replay kept none)."""
    if batch.state is None or batch.next_state is None:
        from lfd.errors import LfdError

        raise LfdError("algo.asymmetric=true: the batch has no state/next_state (replay was built without them)")
    return batch.state, batch.next_state


def plus_aux_loss(agent, actor_loss: torch.Tensor, features: torch.Tensor, batch, metrics: dict) -> torch.Tensor:
    """The actor's loss plus ``algo.aux_weight`` times the aux head's mean squared error in predicting the
    state's ``aux_range`` entries (raw, as the env gives them) from the actor's image features (those of
    the encoder alone, not the vectors beside them), logged as aux_loss; the loss itself without a head."""
    if agent.aux_head is None:
        return actor_loss
    lo, hi = agent.aux_range
    aux = (agent.aux_head(features[:, :agent.encoder.features]) - batch.state[:, lo:hi]).pow(2).mean()
    metrics["aux_loss"] = aux.detach()
    return actor_loss + agent.cfg.aux_weight * aux


class EncodedNet(nn.Module):
    """A head network behind its own conv encoder, as one module (DQN's Q-network: Mnih et al. 2015's
    convolutions and Q-head train together on the TD loss, and the target network is a copy of both).
    Input: pixel policy inputs whose vectors are already normalised (:func:`prepare_input`): frames
    (B, C, H, W), or [frames flattened, vectors] (B, C*H*W + v); the head reads [f(frames), vectors]."""

    def __init__(self, encoder: nn.Module, obs_shape: tuple, head: nn.Module):
        super().__init__()
        self.encoder, self.head = encoder, head
        self.obs_shape = tuple(int(x) for x in obs_shape)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 4:
            return self.head(self.encoder(x))
        size = math.prod(self.obs_shape)
        frames = x[:, :size].reshape(x.shape[0], *self.obs_shape)
        return self.head(torch.cat([self.encoder(frames), x[:, size:]], dim=-1))


def prepare_input(agent, x: torch.Tensor) -> torch.Tensor:
    """A policy input as an :class:`EncodedNet` (or, without an encoder, an MLP) reads it: the normaliser
    applied to the vectors (all of ``x`` for vector observations; pixels: the part after the frames)."""
    if agent.encoder is None:
        return agent.normalizer(x)
    if x.dim() == 4 or not agent.vector_dim:
        return x
    size = math.prod(agent.obs_shape)
    return torch.cat([x[:, :size], agent.normalizer(x[:, size:])], dim=1)


def encoder_state(agent) -> dict:
    if agent.encoder is None:
        return {}
    state = {"encoder": agent.encoder.state_dict()}
    for name in ("encoder_target", "actor_trunk", "actor_trunk_target"):
        if getattr(agent, name, None) is not None:
            state[name] = getattr(agent, name).state_dict()
    if agent.aux_head is not None:
        state["aux_head"] = agent.aux_head.state_dict()
    if agent.state_normalizer is not None:
        state["state_normalizer"] = agent.state_normalizer.state_dict()
    return state


def load_encoder_state(agent, state: dict) -> None:
    if agent.encoder is not None:
        agent.encoder.load_state_dict(state["encoder"])
        if agent.encoder_target is not None:
            agent.encoder_target.load_state_dict(state["encoder_target"])
        for name in ("actor_trunk", "actor_trunk_target"):
            if getattr(agent, name, None) is not None:
                if name not in state:
                    from lfd.errors import LfdError

                    raise LfdError(f"this checkpoint has no {name}: it was written before the pixel actor "
                                   "had its own trunk (34adb6f); retrain it with this version of lfd")
                getattr(agent, name).load_state_dict(state[name])
        if agent.aux_head is not None:
            agent.aux_head.load_state_dict(state["aux_head"])
        if agent.state_normalizer is not None and "state_normalizer" in state:  # (older runs kept none)
            agent.state_normalizer.load_state_dict(state["state_normalizer"])
