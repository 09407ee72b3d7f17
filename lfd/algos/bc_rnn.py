"""Behaviour cloning with a recurrent policy over a window of past observations.

Mandlekar et al. (2021), "What Matters in Learning from Offline Human Demonstrations for Robot
Manipulation" (robomimic's BC-RNN): a GRU/LSTM reads the last ``window`` observations, the action
head reads its final state. Training windows that would reach before an episode's start repeat the
first observation (robomimic pads the same way); acting keeps the same window of the current
episode, cleared by ``reset()`` at each episode start. Loss as in :mod:`lfd.algos.bc`.
"""

from __future__ import annotations

from collections import deque

import torch
from torch import nn

from lfd.algos.bc import BC, GaussianHead
from lfd.errors import LfdError


class RecurrentPolicy(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, rnn_hidden: int, rnn_layers: int, head_hidden: list[int],
                 act: str, gaussian: bool):
        super().__init__()
        self.rnn = nn.GRU(obs_dim, rnn_hidden, num_layers=rnn_layers, batch_first=True)
        self.head = GaussianHead(rnn_hidden, act_dim, head_hidden, act, gaussian)

    def forward(self, obs_window: torch.Tensor):
        features, _ = self.rnn(obs_window)  # (B, W, hidden)
        return self.head(features[:, -1])


class BCRNN(BC):
    recurrent = True

    def __init__(self, cfg, model_cfg, obs_dim: int, act_dim: int, normalizer, device: torch.device,
                 discrete: bool = False):
        if discrete:
            raise LfdError("bc_rnn supports continuous actions only; use algo=bc for discrete ones")
        super().__init__(cfg, model_cfg, obs_dim, act_dim, normalizer, device)
        self.history: deque | None = None

    def make_policy(self, obs_dim: int, act_dim: int, model_cfg) -> nn.Module:
        return RecurrentPolicy(obs_dim, act_dim, self.cfg.rnn_hidden, self.cfg.rnn_layers, list(model_cfg.hidden),
                               model_cfg.activation, self.cfg.policy == "gaussian")

    def reset(self) -> None:
        self.history = None

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        """``obs`` is the current (B, obs_dim) observation; the window is kept here."""
        if self.history is None or self.history[0].shape != obs.shape:
            self.history = deque([obs] * self.cfg.window, maxlen=self.cfg.window)
        else:
            self.history.append(obs)
        return super().act(torch.stack(list(self.history), dim=1), deterministic)
