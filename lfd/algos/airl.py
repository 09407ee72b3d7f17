"""Adversarial Inverse Reinforcement Learning: a discriminator whose logit is a shaped reward.

Fu, Luo, Levine (2018), "Learning Robust Rewards with Adversarial Inverse Reinforcement Learning".

    f(s, a, s') = g(x) + gamma (1 - terminated) h(s') - h(s)       x = s (default) or (s, a)
    D(s, a, s') = exp f / (exp f + pi(a|s)),   i.e.  logit D = f - log pi(a|s)

D is trained with the same cross-entropy as GAIL (expert 1, policy 0; log pi under the current
policy for both). The policy's reward is log D - log(1 - D) = f - log pi: the MaxEnt RL objective
on f. The learned, exportable reward is g (state-only by default, so it transfers to new
dynamics, as the paper argues); ``reward=learned`` retrains a fresh policy on it.
"""

from __future__ import annotations

import torch

from lfd.algos.gail import DiscriminatorInput, bce_metrics, classifier
from lfd.models.normalizer import RunningNormalizer


class AIRLDiscriminator:
    needs_log_prob = True

    def __init__(self, dcfg, spec, device, gamma: float):
        self.cfg, self.device, self.gamma = dcfg, device, gamma
        self.g_inputs = DiscriminatorInput(dcfg.input if dcfg.input != "ss" else "s", dcfg.features, spec, device)
        self.h_inputs = DiscriminatorInput("s", dcfg.features, spec, device)
        self.g = classifier(self.g_inputs.dim, dcfg).to(device)
        self.h = classifier(self.h_inputs.dim, dcfg).to(device)
        self.g_norm = RunningNormalizer(self.g_inputs.dim, enabled=dcfg.normalize, device=device)
        self.h_norm = RunningNormalizer(self.h_inputs.dim, enabled=dcfg.normalize, device=device)
        self.opt = torch.optim.Adam(list(self.g.parameters()) + list(self.h.parameters()), lr=dcfg.lr)

    def _g(self, rows: dict, raw: torch.Tensor | None = None) -> torch.Tensor:
        raw = self.g_inputs.of(rows) if raw is None else raw
        return self.g(self.g_norm(raw)).squeeze(-1)

    def _h(self, obs: torch.Tensor, raw: torch.Tensor | None = None) -> torch.Tensor:
        raw = self.h_inputs(obs, None, None) if raw is None else raw
        return self.h(self.h_norm(raw)).squeeze(-1)

    def f(self, rows: dict, g_raw: torch.Tensor | None = None, h_raw: torch.Tensor | None = None) -> torch.Tensor:
        """f(s, a, s'); ``g_raw`` and ``h_raw`` (the inputs of g and of h(s)) when already computed."""
        return (self._g(rows, g_raw) + self.gamma * (1.0 - rows["terminated"]) * self._h(rows["next_obs"])
                - self._h(rows["obs"], h_raw))

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        return self.f(rows) - rows["log_pi"]

    @torch.no_grad()
    def learned_reward(self, rows: dict) -> torch.Tensor:
        return self._g(rows)

    def update(self, policy: dict, expert: dict) -> dict:
        raws = {}
        for name, rows in (("policy", policy), ("expert", expert)):
            raws[name] = self.g_inputs.of(rows), self.h_inputs(rows["obs"], None, None)
            self.g_norm.update(raws[name][0].cpu().numpy())
            self.h_norm.update(raws[name][1].cpu().numpy())
        logit_e = self.f(expert, *raws["expert"]) - expert["log_pi"]
        logit_p = self.f(policy, *raws["policy"]) - policy["log_pi"]
        loss, metrics = bce_metrics(logit_e, logit_p)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return metrics

    def state_dict(self) -> dict:
        return {"g": self.g.state_dict(), "h": self.h.state_dict(), "g_norm": self.g_norm.state_dict(),
                "h_norm": self.h_norm.state_dict(), "opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.g.load_state_dict(state["g"])
        self.h.load_state_dict(state["h"])
        self.g_norm.load_state_dict(state["g_norm"])
        self.h_norm.load_state_dict(state["h_norm"])
        self.opt.load_state_dict(state["opt"])
