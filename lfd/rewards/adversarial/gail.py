"""GAIL's discriminator.

Ho & Ermon (2016), "Generative Adversarial Imitation Learning"; the gradient penalty on
interpolates follows Kostrikov et al. (2019), "Discriminator-Actor-Critic" (after Gulrajani et
al. 2017); the logit-entropy bonus follows the GAIL reference code.

Convention (documented in the README): D(x) = sigmoid(logit(x)) is the probability that x came
from the EXPERT. The discriminator minimises binary cross-entropy with expert label 1, policy 0:

    L_D = -mean_E log D(x) - mean_pi log(1 - D(x)) + lambda_gp mean (|grad logit(x_hat)| - 1)^2
          - c_H mean H(D(x))

and the policy's reward is r = -log(1 - D(x)) = softplus(logit) >= 0 (``reward_form: gail``), or
r = log D(x) = -softplus(-logit) <= 0 (``reward_form: log_d``). The first rewards staying alive
(a survival bonus), the second penalises it; pick by whether episodes should end early.

x is built from (s, a), s, or (s, s') (``input``), over all of the policy input or the features
named in ``features`` (:mod:`lfd.rewards.adversarial.inputs`).

Absorbing states (DAC, ``absorbing: true``): every terminated transition also leads to an
absorbing state, a zero input with an extra indicator 1, which the discriminator classifies like
any other (a policy episode that ends early gives it policy-labelled absorbing rows, an expert
episode that ends gives expert-labelled ones). The reward function then values termination as
staying in that state forever, r_abs / (1 - gamma), instead of an implicit 0, which removes the
survival bonus of -log(1 - D) and the survival penalty of log D (Kostrikov et al. 2019).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lfd.models.normalizer import RunningNormalizer
from lfd.rewards.adversarial.inputs import (DiscriminatorInput, absorbing_input, bce_metrics, classifier,
                                            gradient_penalty, not_absorbing)


class GAILDiscriminator:
    needs_log_prob = False

    def __init__(self, dcfg, spec, device, gamma: float):
        self.cfg, self.device = dcfg, device
        self.absorbing = dcfg.absorbing
        self.inputs = DiscriminatorInput(dcfg.input, dcfg.features, spec, device)
        self.net = classifier(self.inputs.dim + 1, dcfg).to(device)  # + the absorbing indicator
        self.normalizer = RunningNormalizer(self.inputs.dim, enabled=dcfg.normalize, device=device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=dcfg.lr)
        self.generator = torch.Generator().manual_seed(0)
        self.absorbing_x = absorbing_input(self.inputs.dim, device)

    def _x(self, raw: torch.Tensor) -> torch.Tensor:
        return not_absorbing(self.normalizer(raw))

    def _form(self, logit: torch.Tensor) -> torch.Tensor:
        return F.softplus(logit) if self.cfg.reward_form == "gail" else -F.softplus(-logit)

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        return self._form(self.net(self._x(self.inputs.of(rows))).squeeze(-1))

    learned_reward = reward  # what reward=learned retrains on

    @torch.no_grad()
    def absorbing_reward(self, learned: bool = False) -> float:
        """r of the absorbing state (used only with ``absorbing``; the exported reward is the same)."""
        return float(self._form(self.net(self.absorbing_x).squeeze(-1)))

    def _with_absorbing(self, x: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """``x`` plus one absorbing row per terminated transition."""
        n_abs = int(terminated.sum()) if self.absorbing else 0
        return torch.cat([x, self.absorbing_x.expand(n_abs, -1)]) if n_abs else x

    def update(self, policy: dict, expert: dict) -> dict:
        raw_p, raw_e = self.inputs.of(policy), self.inputs.of(expert)
        self.normalizer.update(torch.cat([raw_p, raw_e]).cpu().numpy())
        x_p, x_e = self._x(raw_p), self._x(raw_e)

        def logit_fn(x):
            return self.net(x).squeeze(-1)

        logit_e = logit_fn(self._with_absorbing(x_e, expert["terminated"]))
        logit_p = logit_fn(self._with_absorbing(x_p, policy["terminated"]))
        loss, metrics = bce_metrics(logit_e, logit_p)
        if self.absorbing:
            metrics["disc_absorbing_d"] = float(torch.sigmoid(logit_fn(self.absorbing_x)).detach().squeeze())
        if self.cfg.grad_penalty > 0:
            # Over the features only: a penalty on the absorbing indicator's direction would cap how far
            # D(absorbing) can move from D(a mean state), and with it the value of ending an episode.
            gp = gradient_penalty(logit_fn, x_e, x_p, self.generator, dims=self.inputs.dim)
            loss = loss + self.cfg.grad_penalty * gp
            metrics["disc_grad_penalty"] = float(gp.detach())
        if self.cfg.entropy_bonus > 0:
            logits = torch.cat([logit_e, logit_p])
            entropy = (F.softplus(logits) - logits * torch.sigmoid(logits)).mean()  # Bernoulli entropy
            loss = loss - self.cfg.entropy_bonus * entropy
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return metrics

    def state_dict(self) -> dict:
        return {"net": self.net.state_dict(), "normalizer": self.normalizer.state_dict(), "opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.normalizer.load_state_dict(state["normalizer"])
        self.opt.load_state_dict(state["opt"])
