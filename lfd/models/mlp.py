"""Networks: a plain MLP and a batched ensemble of MLPs (twin critics in one matmul per layer)."""

from __future__ import annotations

import math

import torch
from torch import nn

from lfd.errors import one_of

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "gelu": nn.GELU}


def activation(name: str) -> type[nn.Module]:
    if name not in ACTIVATIONS:
        raise one_of("model.activation", name, ACTIVATIONS)
    return ACTIVATIONS[name]


def mlp(in_dim: int, hidden: list[int], out_dim: int, act: str = "relu") -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), activation(act)()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class EnsembleLinear(nn.Module):
    """``n`` independent linear layers applied as one batched matmul: input (n, B, in) -> (n, B, out).

    Twin critics evaluated this way cost one kernel per layer instead of two, which matters on a
    CPU where small-network updates are overhead-bound.
    """

    def __init__(self, n: int, in_dim: int, out_dim: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(n, in_dim, out_dim))
        self.bias = nn.Parameter(torch.empty(n, 1, out_dim))
        # The same initialisation as nn.Linear, member by member.
        bound = 1.0 / math.sqrt(in_dim)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleMLP(nn.Module):
    """``n`` MLPs with the same shape and separate weights; forward returns (n, B, out)."""

    def __init__(self, n: int, in_dim: int, hidden: list[int], out_dim: int, act: str = "relu"):
        super().__init__()
        self.n = n
        layers: list[nn.Module] = []
        for width in hidden:
            layers += [EnsembleLinear(n, in_dim, width), activation(act)()]
            in_dim = width
        layers.append(EnsembleLinear(n, in_dim, out_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:  # the same input for every member
            x = x.unsqueeze(0).expand(self.n, -1, -1)
        return self.net(x)


class QEnsemble(nn.Module):
    """``n`` state-action critics Q_i(s, a); returns (n, B)."""

    def __init__(self, n: int, obs_dim: int, act_dim: int, hidden: list[int], act: str = "relu"):
        super().__init__()
        self.members = EnsembleMLP(n, obs_dim + act_dim, hidden, 1, act)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.members(torch.cat([obs, action], dim=-1)).squeeze(-1)
