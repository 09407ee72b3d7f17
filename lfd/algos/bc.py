"""Behaviour cloning: supervised learning of the expert's actions.

Pomerleau (1989), "ALVINN"; as maximum likelihood (Bain & Sammut 1995; the source notes):
theta* = argmax sum_i log pi_theta(a_i | s_i). Two policies:

    gaussian       pi(a|s) = N(tanh(mu(s)), sigma(s)^2):  L = mean sum_j [ (a_j - mu_j)^2 / 2 sigma_j^2 + log sigma_j ]
    deterministic  a = tanh(mu(s)):                        L = mean ||a - mu(s)||^2   (unit-covariance Gaussian)

    categorical    pi(a|s) = softmax(logits(s)):          L = mean -log pi(a_i | s_i)   (discrete actions)

Continuous actions are in the networks' [-1, 1] units, discrete ones (batch, 1) float indices.
Acting uses the mean (or the most likely action); ``act(deterministic=False)`` samples.
``action_error`` is the held-out criterion: squared error of the mean, or the error rate.

From pixels (env.obs=pixels model=cnn, ``obs_shape`` given): the conv encoder of lfd/models/cnn.py (DrQ's,
as for the RL algorithms) in front of the head, which reads [f(frames), the normalised vectors beside them],
trained end to end on the same loss (the usual visuomotor BC, e.g. robomimic's image BC). The demos are
datasets whose observations are the env's own pixel observations (``lfd demos collect env.obs=pixels``:
lfd.data.demos says how they are checked against the env).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from lfd.algos.common import EncodedNet, adam_w, build_encoder, prepare_input
from lfd.data.supervised import BCBatch
from lfd.errors import one_of
from lfd.models.mlp import mlp

POLICIES = ("gaussian", "deterministic")  # for continuous actions; discrete ones are always categorical


class GaussianHead(nn.Module):
    """Maps features to (mean, log std) of a Gaussian over actions; the mean is squashed to [-1, 1]."""

    def __init__(self, in_dim: int, act_dim: int, hidden: list[int], act: str, gaussian: bool):
        super().__init__()
        self.gaussian = gaussian
        self.net = mlp(in_dim, hidden, 2 * act_dim if gaussian else act_dim, act)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        out = self.net(x)
        if not self.gaussian:
            return torch.tanh(out), None
        mean, log_std = out.chunk(2, dim=-1)
        return torch.tanh(mean), log_std.clamp(-5.0, 2.0)


def bc_loss(mean: torch.Tensor, log_std: torch.Tensor | None, action: torch.Tensor) -> torch.Tensor:
    if log_std is None:
        return (mean - action).pow(2).sum(-1).mean()
    return (0.5 * ((action - mean) * torch.exp(-log_std)).pow(2) + log_std).sum(-1).mean()


class CategoricalHead(nn.Module):
    def __init__(self, in_dim: int, n_actions: int, hidden: list[int], act: str):
        super().__init__()
        self.net = mlp(in_dim, hidden, n_actions, act)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, None]:
        return self.net(x), None  # logits


class BC:
    recurrent = False

    def __init__(self, cfg, model_cfg, obs_dim: int, act_dim: int, normalizer, device: torch.device,
                 discrete: bool = False, obs_shape: tuple | None = None, vector_dim: int = 0):
        if cfg.policy not in POLICIES:
            raise one_of("algo.policy", cfg.policy, POLICIES)
        self.cfg, self.normalizer, self.device, self.discrete = cfg, normalizer, device, discrete
        width = build_encoder(self, model_cfg, obs_shape, device, vector_dim) or obs_dim  # pixels: features + vectors
        self.policy = self.make_policy(width, act_dim, model_cfg).to(device)
        if self.encoder is not None:  # one module: the encoder trains with the head, and saves with it
            self.policy = EncodedNet(self.encoder, obs_shape, self.policy)
        self.optimizer = adam_w(self.policy.parameters(), cfg.lr, cfg.weight_decay)

    def make_policy(self, obs_dim: int, act_dim: int, model_cfg) -> nn.Module:
        hidden, act = list(model_cfg.hidden), model_cfg.activation
        if self.discrete:
            return CategoricalHead(obs_dim, act_dim, hidden, act)
        return GaussianHead(obs_dim, act_dim, hidden, act, self.cfg.policy == "gaussian")

    def _forward(self, obs: torch.Tensor):
        return self.policy(prepare_input(self, obs))

    def reset(self) -> None:
        """Called at the start of each episode (recurrent policies clear their history)."""

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        mean, log_std = self._forward(obs)
        if self.discrete:
            choice = mean.argmax(-1) if deterministic else torch.distributions.Categorical(logits=mean).sample()
            return choice.float().unsqueeze(-1)
        if deterministic or log_std is None:
            return mean
        return (mean + log_std.exp() * torch.randn_like(mean)).clamp(-1.0, 1.0)

    def _error(self, out: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        if self.discrete:
            return (out.argmax(-1) != action.long().squeeze(-1)).float().mean()
        return (out - action).pow(2).sum(-1).mean()

    def update(self, batch: BCBatch) -> dict[str, torch.Tensor]:
        out, log_std = self._forward(batch.obs)
        if self.discrete:
            loss = F.cross_entropy(out, batch.action.long().squeeze(-1))
        else:
            loss = bc_loss(out, log_std, batch.action)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return {"bc_loss": loss.detach(), "action_error": self._error(out.detach(), batch.action)}

    @torch.no_grad()
    def action_error(self, batch: BCBatch) -> float:
        """Held-out squared error of the mean action, or error rate (early stopping's criterion)."""
        return float(self._error(self._forward(batch.obs)[0], batch.action))

    def state_dict(self) -> dict:
        return {"policy": self.policy.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
