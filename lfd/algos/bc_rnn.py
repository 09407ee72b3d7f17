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
from lfd.algos.common import adam_w
from lfd.errors import one_of
from lfd.algos.bc import POLICIES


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

    def __init__(self, cfg, model_cfg, obs_dim: int, act_dim: int, normalizer, device: torch.device):
        if cfg.policy not in POLICIES:
            raise one_of("algo.policy", cfg.policy, POLICIES)
        self.cfg, self.normalizer, self.device = cfg, normalizer, device
        self.policy = RecurrentPolicy(obs_dim, act_dim, cfg.rnn_hidden, cfg.rnn_layers, list(model_cfg.hidden),
                                      model_cfg.activation, cfg.policy == "gaussian").to(device)
        self.optimizer = adam_w(self.policy.parameters(), cfg.lr, cfg.weight_decay)
        self.history: deque | None = None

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
