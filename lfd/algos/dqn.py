"""Deep Q-networks, with the double-DQN target and the dueling head.

Mnih et al. (2015), "Human-level control through deep reinforcement learning"; van Hasselt, Guez,
Silver (2016), "Deep RL with Double Q-learning"; Wang et al. (2016), "Dueling Network Architectures".
n-step targets and prioritised replay come from the sampler (batch.discount, batch.weight).

    a*  = argmax_a Q(s', a)            (double: the online net picks, the target net evaluates)
    y   = r + discount (1 - terminated) Q'(s', a*)
    L   = mean w_i Huber(Q(s, a_i) - y_i)

Exploration is epsilon-greedy, epsilon falling linearly over ``exploration_steps`` acting steps.
Actions go in and out as (batch, 1) float tensors holding the index (replay's convention).

Pixel observations (model=cnn, ``obs_shape`` given): the Q-network is the conv encoder of
lfd/models/cnn.py (DrQ's, as for SAC and TD3) with the Q-head (dueling or not) on its features and the
normalised vectors beside the frames, one module (lfd.algos.common.EncodedNet) trained by the TD loss, as
in Mnih et al. (2015); the target network copies encoder and head together. Replay keeps the frames uint8.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import nn

from lfd.algos.common import EncodedNet, build_encoder, prepare_input, td_target
from lfd.data.storage import Batch
from lfd.models.mlp import mlp


class QNetwork(nn.Module):
    def __init__(self, obs_dim: int, n_actions: int, hidden: list[int], act: str, dueling: bool):
        super().__init__()
        self.dueling = dueling
        if dueling:
            self.body = mlp(obs_dim, hidden[:-1], hidden[-1], act) if len(hidden) > 1 else nn.Identity()
            width = hidden[-1] if len(hidden) > 1 else obs_dim
            self.value = nn.Sequential(nn.ReLU(), nn.Linear(width, 1)) if len(hidden) > 1 else nn.Linear(width, 1)
            self.advantage = nn.Sequential(nn.ReLU(), nn.Linear(width, n_actions)) if len(hidden) > 1 \
                else nn.Linear(width, n_actions)
        else:
            self.net = mlp(obs_dim, hidden, n_actions, act)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if not self.dueling:
            return self.net(obs)
        h = self.body(obs)
        advantage = self.advantage(h)
        return self.value(h) + advantage - advantage.mean(-1, keepdim=True)


class DQN:
    def __init__(self, cfg, model_cfg, obs_dim: int, n_actions: int, normalizer, device: torch.device,
                 obs_shape: tuple | None = None, vector_dim: int = 0):
        self.cfg, self.normalizer, self.device, self.n_actions = cfg, normalizer, device, n_actions
        self.q = self.q_network(model_cfg, obs_dim, n_actions, obs_shape, vector_dim)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=cfg.lr, weight_decay=cfg.l2,
                                          fused=True)
        self.acting_steps = 0
        self.updates = 0
        self.td_error = None

    def q_network(self, model_cfg, obs_dim: int, n_actions: int, obs_shape, vector_dim: int) -> nn.Module:
        """The Q-network; pixels: behind a conv encoder (EncodedNet), which it owns."""
        width = build_encoder(self, model_cfg, obs_shape, self.device, vector_dim) or obs_dim
        head = self.q_head(model_cfg, width, n_actions).to(self.device)
        return head if self.encoder is None else EncodedNet(self.encoder, obs_shape, head)

    def q_head(self, model_cfg, width: int, n_actions: int) -> nn.Module:
        return QNetwork(width, n_actions, list(model_cfg.hidden), model_cfg.activation, self.cfg.dueling)

    def prepare(self, obs: torch.Tensor) -> torch.Tensor:
        """What the Q-networks read: the normalised input (pixels: the frames as they are, vectors normalised)."""
        return prepare_input(self, obs)

    @property
    def epsilon(self) -> float:
        fraction = min(1.0, self.acting_steps / max(1, self.cfg.exploration_steps))
        return self.cfg.eps_start + fraction * (self.cfg.eps_end - self.cfg.eps_start)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        greedy = self.q(self.prepare(obs)).argmax(-1)
        if not deterministic:
            explore = torch.rand(greedy.shape, device=greedy.device) < self.epsilon
            greedy = torch.where(explore, torch.randint_like(greedy, self.n_actions), greedy)
            self.acting_steps += len(greedy)
        return greedy.float().unsqueeze(-1)

    def bootstrap(self, next_obs: torch.Tensor) -> torch.Tensor:
        """max_a Q'(s', a), or Q'(s', argmax_a Q(s', a)) for double DQN."""
        with torch.no_grad():
            target_q = self.q_target(next_obs)
            if self.cfg.double:
                return target_q.gather(-1, self.q(next_obs).argmax(-1, keepdim=True)).squeeze(-1)
            return target_q.max(-1).values

    def td_loss(self, q_taken: torch.Tensor, target: torch.Tensor, weight) -> torch.Tensor:
        loss = F.smooth_l1_loss(q_taken, target, reduction="none") if self.cfg.huber else (q_taken - target).pow(2)
        return (loss if weight is None else loss * weight).mean()

    def losses(self, batch: Batch, q_all: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """The 1-step TD loss; DQfD adds its terms to this."""
        q_taken = q_all.gather(-1, batch.action.long()).squeeze(-1)
        target = td_target(batch, self.cfg.gamma, self.bootstrap(self.prepare(batch.next_obs)))
        self.td_error = (q_taken - target).detach().abs()
        loss = self.td_loss(q_taken, target, batch.weight)
        return loss, {"td_loss": loss.detach(), "q": q_taken.detach().mean()}

    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        q_all = self.q(self.prepare(batch.obs))
        loss, metrics = self.losses(batch, q_all)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.q.parameters(), self.cfg.grad_clip)
        self.optimizer.step()
        self.updates += 1
        if self.updates % self.cfg.target_update_every == 0:
            self.q_target.load_state_dict(self.q.state_dict())
        metrics.update(loss=loss.detach(), epsilon=torch.tensor(self.epsilon))
        return metrics

    def state_dict(self) -> dict:
        return {"q": self.q.state_dict(), "q_target": self.q_target.state_dict(),
                "optimizer": self.optimizer.state_dict(), "acting_steps": torch.tensor(self.acting_steps),
                "updates": torch.tensor(self.updates)}

    def load_state_dict(self, state: dict) -> None:
        self.q.load_state_dict(state["q"])
        self.q_target.load_state_dict(state["q_target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.acting_steps, self.updates = int(state["acting_steps"]), int(state["updates"])
