"""Deep Q-learning from Demonstrations.

Hester et al. (2018), "Deep Q-learning from Demonstrations":

    J = J_DQ + lambda1 J_n + lambda2 J_E + lambda3 ||theta||^2
    J_n = the same TD loss towards the n-step target (n = 10)
    J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E),  l = 0 for a = a_E and `margin` (0.8) otherwise,
          on demonstration rows only (batch.demo)

The L2 term is Adam's weight decay (1e-5). By default demonstrations stay in their own storage
for the whole run and supply a fixed share of each batch; the paper's form, demos in the
prioritised buffer with a priority bonus, is ``algo.replay.sampler=per_demos algo.demo_share=0``.
The demo-only pre-training phase is the loop's ``pretrain_updates``.
"""

from __future__ import annotations

import torch

from lfd.algos.common import n_step_td_target
from lfd.algos.dqn import DQN
from lfd.data.storage import Batch


def margin_loss(q_all: torch.Tensor, expert_action: torch.Tensor, margin: float, demo: torch.Tensor) -> torch.Tensor:
    """Mean over demo rows of max_a [Q(s,a) + l(a_E,a)] - Q(s,a_E); zero exactly when a_E leads by the margin."""
    index = expert_action.long()
    penalty = torch.full_like(q_all, margin).scatter(-1, index, 0.0)
    per_row = (q_all + penalty).max(-1).values - q_all.gather(-1, index).squeeze(-1)
    return (per_row * demo).sum() / demo.sum().clamp(min=1.0)


class DQfD(DQN):
    def losses(self, batch: Batch, q_all: torch.Tensor) -> tuple[torch.Tensor, dict]:
        loss, metrics = super().losses(batch, q_all)
        if batch.n_reward is not None and self.cfg.n_step_weight > 0:
            q_taken = q_all.gather(-1, batch.action.long()).squeeze(-1)
            n_target = n_step_td_target(batch, self.bootstrap(self.prepare(batch.n_next_obs)))
            n_loss = self.td_loss(q_taken, n_target, batch.weight)
            loss = loss + self.cfg.n_step_weight * n_loss
            metrics["n_step_loss"] = n_loss.detach()
        if batch.demo is not None and self.cfg.margin_weight > 0:
            j_e = margin_loss(q_all, batch.action, self.cfg.margin, batch.demo)
            loss = loss + self.cfg.margin_weight * j_e
            metrics["margin_loss"] = j_e.detach()
        return loss, metrics
