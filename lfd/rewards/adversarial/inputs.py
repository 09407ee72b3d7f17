"""What every adversary shares: the discriminator's input vector (features of s, a, s'), its
classifier network, the absorbing-state input (DAC, Kostrikov et al. 2019), the gradient penalty
and the cross-entropy with its metrics.

Feature selection: ``features`` names indices or fields of the policy input (on Fetch the
observation's named slices: Zhu et al. 2018 hid the arm's proprioception from the discriminator).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from lfd.errors import LfdError
from lfd.models.mlp import mlp

INPUTS = ("sa", "s", "ss")
# gymnasium-robotics Fetch observations (FetchEnv._get_obs), field -> slice of `observation`.
FETCH_OBJECT_FIELDS = {"grip_pos": (0, 3), "object_pos": (3, 6), "object_rel_pos": (6, 9), "gripper_state": (9, 11),
                       "object_rot": (11, 14), "object_velp": (14, 17), "object_velr": (17, 20),
                       "grip_velp": (20, 23), "gripper_vel": (23, 25)}
FETCH_REACH_FIELDS = {"grip_pos": (0, 3), "gripper_state": (3, 5), "grip_velp": (5, 8), "gripper_vel": (8, 10)}


def named_fields(spec) -> dict[str, tuple[int, int]]:
    """Names usable in reward.discriminator.features for this env's policy input."""
    fields = {}
    obs_dim = spec.obs_dim - spec.goal_dim
    if spec.goal and obs_dim == 25:
        fields.update(FETCH_OBJECT_FIELDS)
    elif spec.goal and obs_dim == 10:
        fields.update(FETCH_REACH_FIELDS)
    fields["observation"] = (0, obs_dim)
    if spec.goal:
        fields["desired_goal"] = (obs_dim, spec.obs_dim)
    return fields


def feature_indices(features, spec) -> np.ndarray:
    """Indices into the policy input for ``features`` (null: all of it)."""
    if features is None:
        return np.arange(spec.obs_dim)
    fields = named_fields(spec)
    out: list[int] = []
    for item in features:
        if isinstance(item, int) and not isinstance(item, bool):
            if not 0 <= item < spec.obs_dim:
                raise LfdError(f"reward.discriminator.features: index {item} is outside the policy input "
                               f"(0..{spec.obs_dim - 1})")
            out.append(item)
        elif isinstance(item, str) and item in fields:
            out.extend(range(*fields[item]))
        else:
            raise LfdError(f"reward.discriminator.features: unknown key '{item}'; valid: indices "
                           f"0..{spec.obs_dim - 1} or {', '.join(sorted(fields))}")
    if not out:
        raise LfdError("reward.discriminator.features selects nothing")
    return np.asarray(out)


class DiscriminatorInput:
    """Turns (obs, action, next_obs) rows into the discriminator's input vector."""

    def __init__(self, kind: str, features, spec, device):
        if kind not in INPUTS:
            raise LfdError(f"unknown reward.discriminator.input '{kind}'; valid: {', '.join(INPUTS)}")
        self.kind, self.spec = kind, spec
        self.index = torch.as_tensor(feature_indices(features, spec), device=device)
        width = len(self.index)
        self.dim = {"s": width, "ss": 2 * width, "sa": width + spec.act_dim}[kind]

    def of(self, rows: dict) -> torch.Tensor:
        """The input vector of each row of a rows dict (obs, action, next_obs)."""
        return self(rows["obs"], rows["action"], rows["next_obs"])

    def __call__(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        s = obs[:, self.index]
        if self.kind == "s":
            return s
        if self.kind == "ss":
            return torch.cat([s, next_obs[:, self.index]], -1)
        if self.spec.discrete:
            a = F.one_hot(action[:, 0].long(), self.spec.act_dim).float()
        else:  # the env clips actions: an out-of-range sample must not give the policy away
            a = action.clamp(-1.0, 1.0)
        return torch.cat([s, a], -1)


def classifier(in_dim: int, dcfg, out_dim: int = 1) -> torch.nn.Module:
    net = mlp(in_dim, list(dcfg.hidden), out_dim, dcfg.activation)
    if dcfg.spectral_norm:
        for i, layer in enumerate(net):
            if isinstance(layer, torch.nn.Linear):
                net[i] = torch.nn.utils.parametrizations.spectral_norm(layer)
    return net


def absorbing_input(dim: int, device) -> torch.Tensor:
    """The absorbing state's input: zero features, indicator 1."""
    x = torch.zeros(1, dim + 1, device=device)
    x[0, -1] = 1.0
    return x


def not_absorbing(x: torch.Tensor) -> torch.Tensor:
    """Normalised inputs with the absorbing indicator 0."""
    return torch.cat([x, torch.zeros_like(x[:, :1])], -1)


def gradient_penalty(logit_fn, x_expert: torch.Tensor, x_policy: torch.Tensor, generator,
                     dims: int | None = None) -> torch.Tensor:
    """mean (|grad_x logit(x_hat)| - 1)^2 on random interpolates of expert and policy inputs,
    the gradient taken over the first ``dims`` input columns (all of them by default)."""
    eps = torch.rand(x_expert.shape[0], 1, generator=generator).to(x_expert.device)
    x_hat = (eps * x_expert + (1 - eps) * x_policy).requires_grad_(True)
    grad = torch.autograd.grad(logit_fn(x_hat).sum(), x_hat, create_graph=True)[0]
    return (grad[:, :dims].norm(dim=-1) - 1.0).pow(2).mean()


def bce_metrics(logit_e: torch.Tensor, logit_p: torch.Tensor) -> tuple[torch.Tensor, dict]:
    loss = F.binary_cross_entropy_with_logits(logit_e, torch.ones_like(logit_e)) + \
        F.binary_cross_entropy_with_logits(logit_p, torch.zeros_like(logit_p))
    with torch.no_grad():
        metrics = {"disc_loss": float(loss), "disc_expert_acc": float((logit_e > 0).float().mean()),
                   "disc_policy_acc": float((logit_p < 0).float().mean()),
                   "disc_expert_d": float(torch.sigmoid(logit_e).mean()),
                   "disc_policy_d": float(torch.sigmoid(logit_p).mean())}
    return loss, metrics


