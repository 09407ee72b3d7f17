"""DDPG from Demonstrations.

Vecerik et al. (2017), "Leveraging Demonstrations for Deep Reinforcement Learning on Robotics
Problems with Sparse Rewards". DDPG plus:

    L_Q = L_1 + lambda1 L_n          L_n: the same TD loss towards the n-step target (batch.n_*)
    p_i = delta_i^2 + lambda3 |grad_a Q(s_i, mu(s_i))|^2 + eps (+ eps_D for demos)

The replay (demos and agent data in one prioritised pool, demos never evicted, with a priority
bonus) is the sampler's (``algo.replay.sampler=per_demos``); demo-only pre-training is the loop's
``pretrain_updates``. Not in the paper's form: no L2 term, no HER.
"""

from __future__ import annotations

import torch

from lfd.algos.common import n_step_td_target, plus_base, weighted_td_loss
from lfd.algos.ddpg import DDPG
from lfd.data.storage import Batch


class DDPGfD(DDPG):
    def extra_critic_loss(self, batch: Batch, q: torch.Tensor) -> torch.Tensor | float:
        if batch.n_reward is None or self.cfg.n_step_weight <= 0:
            return 0.0
        with torch.no_grad():
            n_next = self.normalizer(batch.n_next_obs)
            n_action = plus_base(self.actor_target(n_next), batch.n_next_base_action)
            n_target = n_step_td_target(batch, self.critic_target(n_next, n_action)[0])
        n_loss, _ = weighted_td_loss(q[None], n_target, batch)
        return self.cfg.n_step_weight * n_loss

    def after_actor_forward(self, q_policy: torch.Tensor, policy_action: torch.Tensor) -> None:
        if self.cfg.priority_grad_weight > 0:  # |grad_a Q(s, mu(s))|^2 per sample, for the priorities
            (grad_a,) = torch.autograd.grad(q_policy.sum(), policy_action, retain_graph=True)
            self.priority_extra = (self.cfg.priority_grad_weight * grad_a.pow(2).sum(-1)).detach().cpu().numpy()
