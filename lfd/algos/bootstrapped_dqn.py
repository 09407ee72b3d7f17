"""Bootstrapped DQN: K Q-heads on a shared torso, deep exploration by sampling a head per episode.

Osband, Blundell, Pritzel, Van Roy (2016), "Deep Exploration via Bootstrapped DQN" (NeurIPS).
The network is a torso phi(s) (the MLP of ``model.hidden``) and K linear heads Q_k(s, a) on it;
the target network is a copy of the whole thing. Each head is a double-DQN learner on its own
bootstrap sample of the replay:

    m_i ~ Bernoulli(p)^K                 fixed per transition i (p = ``algo.mask_prob``)
    a*_k = argmax_a Q_k(s', a)            (double: the online head picks, its target head evaluates)
    y_ik = r_i + discount (1 - terminated_i) Q'_k(s'_i, a*_k)
    L_k  = sum_i m_ik w_i Huber(Q_k(s_i, a_i) - y_ik) / max(1, sum_i m_ik)
    L    = sum_k L_k                       with the torso's gradient scaled by 1/K

A head whose mask is 0 on every row of a batch gets exactly no gradient from it. Each head gets the
gradient of its own loss; the torso gets the mean of the heads' gradients (the paper "normalises
the gradients of the shared network by 1/K", so a torso shared by 10 heads does not take 10x
steps), done by a gradient hook on the torso's output.

Masks. A transition's mask is not stored: it is a hash of its replay position (the unwrapped row
and the env index the sampler reports in ``batch.index``), the head and a mask seed drawn once
when the agent is built and kept in its state_dict. So a transition has the same mask every time
it is sampled, masks are independent across rows, envs and heads, and a resumed run (whose replay
keeps its row counter) sees the same masks. Only the uniform sampler (with n-step returns or not)
reports such positions: ``check_config`` refuses prioritised replay and demos.

Acting (Thompson-style posterior sampling). Each training env acts greedily with one head drawn
uniformly at the start of its episode and kept until that episode ends; the off-policy loop tells
the agent where episodes end through :meth:`episodes_ended`. Epsilon-greedy (DQN's schedule) is
still there but off by default (eps 0): the sampled head is the exploration. Evaluation
(``deterministic``) is the heads' majority vote of their argmax actions, as in the paper's
evaluation; ties go to the tied action with the highest mean Q over heads. The active heads and
the generator that draws them are in the state_dict, so a resumed run acts exactly as it would have.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from lfd.algos.dqn import DQN
from lfd.data.storage import Batch
from lfd.errors import LfdError
from lfd.models.mlp import activation, mlp


class MultiHeadQNetwork(nn.Module):
    """phi(s) -> K heads of Q-values: (B, obs_dim) -> (B, K, n_actions). The K linear heads are one
    Linear(width, K n) (each head owns its rows of the weight); ``dueling`` gives each head its own
    value and advantage streams."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: list[int], act: str, heads: int, dueling: bool):
        super().__init__()
        self.heads, self.n_actions, self.dueling = heads, n_actions, dueling
        if hidden:
            self.torso = nn.Sequential(mlp(obs_dim, hidden[:-1], hidden[-1], act), activation(act)())
            width = hidden[-1]
        else:
            self.torso, width = nn.Identity(), obs_dim
        self.q_heads = nn.Linear(width, heads * n_actions)  # the advantages when dueling
        self.value = nn.Linear(width, heads) if dueling else None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = self.torso(obs)
        if h.requires_grad and self.heads > 1:
            h.register_hook(lambda grad: grad / self.heads)  # the torso's gradient: the mean over heads
        q = self.q_heads(h).view(*h.shape[:-1], self.heads, self.n_actions)
        if self.dueling:
            q = self.value(h).unsqueeze(-1) + q - q.mean(-1, keepdim=True)
        return q


_MASK_TAG = 0x5EED_B007  # keeps mask hashes apart from any other use of the same seed


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """A bijective 64-bit mixer (Steele et al.'s SplitMix64 finaliser), elementwise on uint64."""
    with np.errstate(over="ignore"):
        x = x + np.uint64(0x9E3779B97F4A7C15)
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return x ^ (x >> np.uint64(31))


def bootstrap_masks(seed: int, rows: np.ndarray, envs: np.ndarray, heads: int, prob: float) -> np.ndarray:
    """m[i, k] = 1 with probability ``prob``, a fixed function of (seed, rows[i], envs[i], k): (B, K) float32."""
    if prob >= 1.0:
        return np.ones((len(rows), heads), np.float32)
    key = _splitmix64(np.full(len(rows), (seed ^ _MASK_TAG) & 0xFFFF_FFFF_FFFF_FFFF, np.uint64))
    key = _splitmix64(key ^ np.asarray(rows, np.int64).astype(np.uint64))
    key = _splitmix64(key ^ np.asarray(envs, np.int64).astype(np.uint64))
    h = _splitmix64(key[:, None] ^ np.arange(heads, dtype=np.uint64)[None, :])
    uniform = (h >> np.uint64(11)).astype(np.float64) * 2.0 ** -53
    return (uniform < prob).astype(np.float32)


def check_config(cfg) -> None:
    """What bootstrapped_dqn cannot do yet (called from lfd.build.check_compatible)."""
    algo = cfg.algo
    if algo.replay.sampler != "uniform":
        raise LfdError(f"algo bootstrapped_dqn derives each transition's bootstrap mask from its replay position, "
                       f"which only algo.replay.sampler=uniform reports (got {algo.replay.sampler})")
    if cfg.demos.dataset or algo.demo_share > 0 or algo.pretrain_updates > 0:
        raise LfdError("algo bootstrapped_dqn does not use demonstrations yet: drop demos=, algo.demo_share and "
                       "algo.pretrain_updates")


class BootstrappedDQN(DQN):
    def __init__(self, cfg, model_cfg, obs_dim: int, n_actions: int, normalizer, device: torch.device,
                 obs_shape: tuple | None = None, vector_dim: int = 0):
        self.cfg, self.normalizer, self.device, self.n_actions = cfg, normalizer, device, n_actions
        self.heads = int(cfg.heads)
        # pixels: the K heads share the conv encoder as they share the torso (both are the network's body)
        self.q = self.q_network(model_cfg, obs_dim, n_actions, obs_shape, vector_dim)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=cfg.lr, weight_decay=cfg.l2, fused=True)
        self.acting_steps = 0
        self.updates = 0
        self.td_error = None
        # Drawn from torch's global RNG (seeded by the run's seed): the masks' seed and the head sampler's.
        self.mask_seed = int(torch.randint(0, 2**62, (1,)).item())
        self.generator = torch.Generator().manual_seed(int(torch.randint(0, 2**62, (1,)).item()))
        self.active = torch.zeros(0, dtype=torch.long)  # the head each training env acts with (its episode's)

    def q_head(self, model_cfg, width: int, n_actions: int) -> nn.Module:
        return MultiHeadQNetwork(width, n_actions, list(model_cfg.hidden), model_cfg.activation, self.heads,
                                 self.cfg.dueling)

    # ------------------------------------------------------------------------------- acting
    def episodes_ended(self, done) -> None:
        """Draw a new head, uniformly, for each env whose episode just ended (all of them, or a new
        number of envs, at the first reset). Called by the off-policy loop after every env step."""
        done = torch.as_tensor(np.asarray(done, dtype=bool))
        if len(self.active) != len(done):
            self.active = torch.zeros(len(done), dtype=torch.long)
            done = torch.ones(len(done), dtype=torch.bool)
        fresh = torch.randint(0, self.heads, (len(done),), generator=self.generator)
        self.active = torch.where(done, fresh, self.active)

    @torch.no_grad()
    def vote(self, q: torch.Tensor) -> torch.Tensor:
        """The heads' majority vote of argmax actions, (B, K, n) -> (B,); ties: the highest mean Q."""
        votes = F.one_hot(q.argmax(-1), self.n_actions).sum(-2)  # (B, n)
        tied = votes == votes.max(-1, keepdim=True).values
        return torch.where(tied, q.mean(-2), torch.full_like(q[..., 0, :], -torch.inf)).argmax(-1)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        q = self.q(self.prepare(obs))
        if deterministic:
            return self.vote(q).float().unsqueeze(-1)
        if len(self.active) != len(obs):  # no episodes_ended yet (a caller outside the loop): draw heads now
            self.episodes_ended(np.ones(len(obs), dtype=bool))
        head = self.active.to(q.device)
        greedy = q[torch.arange(len(q), device=q.device), head].argmax(-1)
        if self.epsilon > 0:
            explore = torch.rand(greedy.shape, device=greedy.device) < self.epsilon
            greedy = torch.where(explore, torch.randint_like(greedy, self.n_actions), greedy)
        self.acting_steps += len(greedy)
        return greedy.float().unsqueeze(-1)

    # ------------------------------------------------------------------------------ learning
    def masks(self, batch: Batch) -> torch.Tensor:
        """(B, K) bootstrap masks of the batch's transitions, from their replay positions."""
        index = batch.index
        if index is None or np.ndim(index) != 2:
            raise LfdError("bootstrapped_dqn needs batches with their replay positions (algo.replay.sampler=uniform)")
        masks = bootstrap_masks(self.mask_seed, index[0], index[1], self.heads, self.cfg.mask_prob)
        return torch.as_tensor(masks, device=batch.obs.device)

    # bootstrap(next_obs) is DQN's: on (B, K, n) Q-values it gives each head's target, (B, K).

    def masked_loss(self, batch: Batch, q_all: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """sum_k L_k for (B, K, n) Q-values and (B, K) masks (see the module's docstring)."""
        action = batch.action.long().unsqueeze(-2).expand(-1, self.heads, -1)  # (B, K, 1)
        q_taken = q_all.gather(-1, action).squeeze(-1)  # (B, K)
        discount = self.cfg.gamma if batch.discount is None else batch.discount.unsqueeze(-1)
        next_q = self.bootstrap(self.prepare(batch.next_obs))
        target = batch.reward.unsqueeze(-1) + discount * (1.0 - batch.terminated.unsqueeze(-1)) * next_q
        error = q_taken - target
        per_row = F.smooth_l1_loss(q_taken, target, reduction="none") if self.cfg.huber else error.pow(2)
        if batch.weight is not None:
            per_row = per_row * batch.weight.unsqueeze(-1)
        seen = mask.sum(0)  # rows per head
        loss = ((per_row * mask).sum(0) / seen.clamp(min=1.0)).sum()
        self.td_error = ((error.detach().abs() * mask).sum(-1) / mask.sum(-1).clamp(min=1.0))
        return loss, {"td_loss": loss.detach() / self.heads, "q": q_taken.detach().mean(),
                      "mask_mean": mask.mean()}

    def losses(self, batch: Batch, q_all: torch.Tensor) -> tuple[torch.Tensor, dict]:
        return self.masked_loss(batch, q_all, self.masks(batch))

    # ---------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        return {**super().state_dict(), "mask_seed": torch.tensor(self.mask_seed),
                "generator": self.generator.get_state(), "active": self.active.clone()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.mask_seed = int(state["mask_seed"])
        self.generator.set_state(state["generator"])
        self.active = state["active"].clone().long()
