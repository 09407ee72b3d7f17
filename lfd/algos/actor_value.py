"""The policy and value networks the on-policy updates (PPO, TRPO) share, and the seam the
on-policy loop drives: ``explore(obs) -> (action, log_prob, value)``, ``value(obs)``,
``log_prob(obs, action)`` and ``act(obs, deterministic)``.

Continuous actions are a diagonal Gaussian with a state-independent log std (Schulman et al.'s
TRPO/PPO parameterisation), sampled unbounded in the networks' [-1, 1] action units; the env
clips them (lfd.policy) and so do the discriminators. Discrete actions are a categorical over
logits, stored as the index in a (.., 1) float column like every other lfd replay.

Pixel observations (model=cnn, ``obs_shape`` given): the conv encoder f of lfd/models/cnn.py (DrQ's, as
for SAC and TD3) in front of the heads, which read [f(frames), the normalised vectors beside them (proprio,
desired goal)]. PPO shares one f between the policy and value heads, trained by PPO's whole loss (as the
usual pixel PPO: Mnih et al. 2016's A3C and CleanRL's Atari PPO share the Nature CNN the same way). TRPO
gives each its own f (``shared_encoder = False``): its natural-gradient step constrains the policy's KL,
which the value regression would move if it trained the same encoder.

With an exploration bonus and ``intrinsic_value`` (reward.intrinsic.value_head=separate), a second value
head V_I learns the bonus's return apart from V_E's of the task (Burda et al. 2018, "Exploration by Random
Network Distillation", section 2.3): each head reads the same input, and the advantage is A_E + A_I.
"""

from __future__ import annotations

import copy
import math

import torch
from torch import nn

from lfd.algos.common import adam, build_encoder, pixel_input
from lfd.models.mlp import mlp

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
VALUE_CHUNK = 1024  # pixels: frames per encoder pass when valuing a whole rollout


class GaussianPolicy(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden: list[int], act: str, log_std_init: float):
        super().__init__()
        self.mean = mlp(obs_dim, hidden, act_dim, act)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))

    def params(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.mean(obs), self.log_std.expand(obs.shape[0], -1)

    def sample(self, obs: torch.Tensor, deterministic: bool) -> torch.Tensor:
        mean, log_std = self.params(obs)
        return mean if deterministic else mean + log_std.exp() * torch.randn_like(mean)

    @staticmethod
    def log_prob_of(dist: tuple, action: torch.Tensor) -> torch.Tensor:
        mean, log_std = dist
        z = (action - mean) * torch.exp(-log_std)
        return (-0.5 * z.pow(2) - log_std - _HALF_LOG_2PI).sum(-1)

    @staticmethod
    def entropy_of(dist: tuple) -> torch.Tensor:
        return (dist[1] + 0.5 + _HALF_LOG_2PI).sum(-1)

    @staticmethod
    def kl(old: tuple, new: tuple) -> torch.Tensor:
        """KL(old || new) per state, in closed form."""
        (m0, s0), (m1, s1) = old, new
        return (s1 - s0 + (torch.exp(2 * s0) + (m0 - m1).pow(2)) / (2 * torch.exp(2 * s1)) - 0.5).sum(-1)


class CategoricalPolicy(nn.Module):
    def __init__(self, obs_dim: int, n_actions: int, hidden: list[int], act: str):
        super().__init__()
        self.logits = mlp(obs_dim, hidden, n_actions, act)

    def params(self, obs: torch.Tensor) -> tuple[torch.Tensor]:
        return (torch.log_softmax(self.logits(obs), -1),)

    def sample(self, obs: torch.Tensor, deterministic: bool) -> torch.Tensor:
        (log_p,) = self.params(obs)
        index = log_p.argmax(-1) if deterministic else torch.multinomial(log_p.exp(), 1).squeeze(-1)
        return index.unsqueeze(-1).float()

    @staticmethod
    def log_prob_of(dist: tuple, action: torch.Tensor) -> torch.Tensor:
        return dist[0].gather(-1, action.long()).squeeze(-1)

    @staticmethod
    def entropy_of(dist: tuple) -> torch.Tensor:
        return -(dist[0].exp() * dist[0]).sum(-1)

    @staticmethod
    def kl(old: tuple, new: tuple) -> torch.Tensor:
        return (old[0].exp() * (old[0] - new[0])).sum(-1)


class ActorValue:
    """A stochastic policy and a state-value network over normalised inputs (pixels: over encoder features)."""

    shared_encoder = True  # pixels: one encoder for policy and value (PPO); TRPO gives each its own

    def __init__(self, cfg, model_cfg, obs_dim: int, act_dim: int, normalizer, device: torch.device,
                 discrete: bool = False, obs_shape: tuple | None = None, vector_dim: int = 0,
                 intrinsic_value: bool = False):
        self.cfg, self.normalizer, self.device, self.discrete = cfg, normalizer, device, discrete
        hidden, act = list(model_cfg.hidden), model_cfg.activation
        # pixels: the heads read the encoder's features and the vectors beside the frames
        obs_dim = build_encoder(self, model_cfg, obs_shape, device, vector_dim) or obs_dim
        self.vf_encoder = None
        if self.encoder is not None and not self.shared_encoder:
            self.vf_encoder = copy.deepcopy(self.encoder)
            for layer in self.vf_encoder.modules():  # its own initial weights, not a copy of the policy's
                if hasattr(layer, "reset_parameters"):
                    layer.reset_parameters()
        if discrete:
            self.pi = CategoricalPolicy(obs_dim, act_dim, hidden, act).to(device)
        else:
            self.pi = GaussianPolicy(obs_dim, act_dim, hidden, act, cfg.log_std_init).to(device)
        self.vf = mlp(obs_dim, hidden, 1, act).to(device)
        self.vf_int = mlp(obs_dim, hidden, 1, act).to(device) if intrinsic_value else None  # V_I, or none
        self.bc_opt = adam(self.policy_parameters(), cfg.lr)

    def policy_parameters(self) -> list:
        """The policy's parameters, its encoder's included (pixels)."""
        return list(self.pi.parameters()) + (list(self.encoder.parameters()) if self.encoder is not None else [])

    def value_parameters(self) -> list:
        """The value network's parameters, with its own encoder where it has one (TRPO on pixels)."""
        own = self.vf_encoder if self.vf_encoder is not None else None
        return (list(self.vf.parameters()) + (list(self.vf_int.parameters()) if self.vf_int is not None else [])
                + (list(own.parameters()) if own is not None else []))

    def pi_input(self, obs: torch.Tensor) -> torch.Tensor:
        """What the policy head reads: the normalised input, or [f(frames), normalised vectors]."""
        return self.normalizer(obs) if self.encoder is None else pixel_input(self, obs)

    def vf_input(self, obs: torch.Tensor, pi_input: torch.Tensor | None = None) -> torch.Tensor:
        """What the value head reads; ``pi_input`` is reused where policy and value share it."""
        if self.vf_encoder is not None:
            return pixel_input(self, obs, self.vf_encoder)
        return self.pi_input(obs) if pi_input is None else pi_input

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        return self.pi.sample(self.pi_input(obs), deterministic)

    @torch.no_grad()
    def explore(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = self.pi_input(obs)
        action = self.pi.sample(x, deterministic=False)
        return action, self.pi.log_prob_of(self.pi.params(x), action), self.vf(self.vf_input(obs, x)).squeeze(-1)

    @torch.no_grad()
    def value(self, obs: torch.Tensor, intrinsic: bool = False) -> torch.Tensor:
        """V_E(obs), or with ``intrinsic`` V_I(obs), the bonus's value head."""
        head = self.vf_int if intrinsic else self.vf
        if self.encoder is None:
            return head(self.normalizer(obs)).squeeze(-1)
        # pixels: a whole rollout's frames through the encoder at once would hold every activation
        return torch.cat([head(self.vf_input(part)).squeeze(-1) for part in obs.split(VALUE_CHUNK)])

    def value_loss(self, x: torch.Tensor, ret: torch.Tensor, ret_int: torch.Tensor | None) -> tuple[torch.Tensor, dict]:
        """The value regression of rows whose value-head input is ``x``: V_E's squared error against ``ret``,
        plus V_I's against ``ret_int`` where there is that head (its own term in the metrics)."""
        loss = (self.vf(x).squeeze(-1) - ret).pow(2).mean()
        if self.vf_int is None:
            return loss, {"value_loss": loss}
        loss_int = (self.vf_int(x).squeeze(-1) - ret_int).pow(2).mean()
        return loss + loss_int, {"value_loss": loss, "value_loss_intrinsic": loss_int}

    def log_prob(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.pi.log_prob_of(self.pi.params(self.pi_input(obs)), action)

    def bc_warmstart(self, obs: torch.Tensor, actions: torch.Tensor, updates: int, batch_size: int,
                     generator: torch.Generator) -> dict:
        """Maximum likelihood of the demonstrated actions before any RL (GAIL's optional BC start)."""
        loss = torch.zeros(())
        for _ in range(updates):
            idx = torch.randint(0, obs.shape[0], (batch_size,), generator=generator)
            loss = -self.log_prob(obs[idx], actions[idx]).mean()
            self.bc_opt.zero_grad(set_to_none=True)
            loss.backward()
            self.bc_opt.step()
        return {"bc_warmstart_nll": float(loss)}

    def _base_state(self) -> dict:
        state = {"pi": self.pi.state_dict(), "vf": self.vf.state_dict()}
        if self.vf_int is not None:
            state["vf_int"] = self.vf_int.state_dict()
        if self.encoder is not None:
            state["encoder"] = self.encoder.state_dict()
        if self.vf_encoder is not None:
            state["vf_encoder"] = self.vf_encoder.state_dict()
        return state

    def _load_base(self, state: dict) -> None:
        self.pi.load_state_dict(state["pi"])
        self.vf.load_state_dict(state["vf"])
        if (self.vf_int is None) != ("vf_int" not in state):
            raise RuntimeError("the checkpoint's value heads (intrinsic or not) differ from the config's "
                               "reward.intrinsic.value_head")
        if self.vf_int is not None:
            self.vf_int.load_state_dict(state["vf_int"])
        if self.encoder is not None:
            self.encoder.load_state_dict(state["encoder"])
        if self.vf_encoder is not None:
            self.vf_encoder.load_state_dict(state["vf_encoder"])


def minibatches(n: int, batch_size: int, generator: torch.Generator):
    """Index tensors covering a random permutation of range(n) in chunks of batch_size."""
    perm = torch.randperm(n, generator=generator)
    for start in range(0, n, batch_size):
        yield perm[start:start + batch_size]
