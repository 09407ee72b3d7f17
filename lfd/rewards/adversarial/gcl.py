"""Guided cost learning: MaxEnt IRL with the policy as the importance sampler of the partition function.

Finn, Levine, Abbeel (2016), "Guided Cost Learning: Deep Inverse Optimal Control via Policy
Optimization"; the sampler-as-discriminator view is Finn, Christiano, Abbeel, Levine (2016), "A
Connection between GANs, Inverse RL, and Energy-Based Models".

MaxEnt IRL models demonstrations as p(x) = exp(-c(x)) / Z. The cost c minimises the negative
log-likelihood of the demos, with Z estimated by importance sampling from the current policy
(and the demos, mixed into the background as Finn et al. do):

    L_c = mean_demo c(x) + log( sum_j w_j exp(-c(x_j)) / sum_j w_j ),    w_j = 1 / q(x_j)

Here x is a state-action pair and q(x_j) = pi(a_j | s_j): the state distribution is shared by
numerator and samples, so the estimate is the per-step form of the paper's trajectory sums
(whose unknown dynamics factors cancel the same way). The weights are self-normalised in log
space. The policy's reward is r = -c(s, a), which ``reward=learned`` reuses once training ends.
"""

from __future__ import annotations


import torch

from lfd.rewards.adversarial.inputs import DiscriminatorInput, classifier
from lfd.models.normalizer import RunningNormalizer


class GCLCost:
    needs_log_prob = True
    # No absorbing state: tried (an x_abs with its own cost, one row per termination on each side,
    # q = 1), GCL on CartPole from 4 demos fell from 499 to 98 at 30k steps. The per-step likelihood
    # pins c(x_abs) only through its small importance weight, so it stayed near the policy's cost
    # and ending an episode paid about as well as a typical step.
    absorbing = False

    def __init__(self, dcfg, spec, device, gamma: float):
        self.cfg, self.device = dcfg, device
        self.inputs = DiscriminatorInput("sa" if dcfg.input == "ss" else dcfg.input, dcfg.features, spec, device)
        self.cost = classifier(self.inputs.dim, dcfg).to(device)
        self.normalizer = RunningNormalizer(self.inputs.dim, enabled=dcfg.normalize, device=device)
        self.opt = torch.optim.Adam(self.cost.parameters(), lr=dcfg.lr)

    def _c(self, raw: torch.Tensor) -> torch.Tensor:
        return self.cost(self.normalizer(raw)).squeeze(-1)

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        return -self._c(self.inputs.of(rows))

    learned_reward = reward

    def update(self, policy: dict, expert: dict) -> dict:
        raw_p, raw_e = self.inputs.of(policy), self.inputs.of(expert)
        for raw in (raw_p, raw_e):
            self.normalizer.update(raw.cpu().numpy())
        c_expert, c_policy = self._c(raw_e), self._c(raw_p)
        # Background samples: the policy's and the demos', each weighted by 1 / pi(a|s).
        c_all = torch.cat([c_policy, c_expert])
        log_w = -torch.cat([policy["log_pi"], expert["log_pi"]])
        log_z = torch.logsumexp(log_w - c_all, 0) - torch.logsumexp(log_w, 0)
        loss = c_expert.mean() + log_z
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        with torch.no_grad():
            ess = torch.exp(2 * torch.logsumexp(log_w, 0) - torch.logsumexp(2 * log_w, 0)) / log_w.numel()
        return {"gcl_loss": float(loss.detach()), "gcl_cost_expert": float(c_expert.mean().detach()),
                "gcl_cost_policy": float(c_policy.mean().detach()), "gcl_log_z": float(log_z.detach()),
                "gcl_weight_ess": float(ess)}

    def state_dict(self) -> dict:
        return {"cost": self.cost.state_dict(), "normalizer": self.normalizer.state_dict(), "opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.cost.load_state_dict(state["cost"])
        self.normalizer.load_state_dict(state["normalizer"])
        self.opt.load_state_dict(state["opt"])


