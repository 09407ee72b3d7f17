"""Adversarial Inverse Reinforcement Learning: a discriminator whose logit is a shaped reward.

Fu, Luo, Levine (2018), "Learning Robust Rewards with Adversarial Inverse Reinforcement Learning".

    f(s, a, s') = g(x) + gamma h(s') - h(s)       x = s (default) or (s, a)
    D(s, a, s') = exp f / (exp f + pi(a|s)),   i.e.  logit D = f - log pi(a|s)

D is trained with the same cross-entropy as GAIL (expert 1, policy 0; log pi under the current
policy for both). The policy's reward is log D - log(1 - D) = f - log pi: the MaxEnt RL objective
on f. The learned, exportable reward is g (state-only by default, so it transfers to new
dynamics, as the paper argues); ``reward=learned`` retrains a fresh policy on it.

Absorbing states (``absorbing: true``, as for GAIL, after Kostrikov et al. 2019): a terminated
transition leads to a learned absorbing state s_abs (a zero input with an indicator 1), so its
s' term is gamma h(s_abs), and the episode then stays there forever with the one action it has
(log pi = 0), each step worth f_abs = g(s_abs) + (gamma - 1) h(s_abs). The discriminator sees one
absorbing row per terminated row on the side it came from, and the reward function adds the
value of staying, gamma f_abs / (1 - gamma), to terminated rows. Without this, termination is
worth an implicit 0, and f - log pi, which is mostly negative early on, teaches the policy to
end episodes (on CartPole it learned to fall at once).
"""

from __future__ import annotations

import torch

from lfd.rewards.adversarial.inputs import DiscriminatorInput, absorbing_input, bce_metrics, classifier, not_absorbing
from lfd.models.normalizer import RunningNormalizer


class AIRLDiscriminator:
    needs_log_prob = True

    def __init__(self, dcfg, spec, device, gamma: float):
        self.cfg, self.device, self.gamma = dcfg, device, gamma
        self.g_inputs = DiscriminatorInput(dcfg.input if dcfg.input != "ss" else "s", dcfg.features, spec, device)
        self.h_inputs = DiscriminatorInput("s", dcfg.features, spec, device)
        self.absorbing = dcfg.absorbing
        # Each net takes its inputs plus an absorbing-state indicator (always 0 without ``absorbing``).
        self.g = classifier(self.g_inputs.dim + 1, dcfg).to(device)
        self.h = classifier(self.h_inputs.dim + 1, dcfg).to(device)
        self.g_abs, self.h_abs = (absorbing_input(inputs.dim, device) for inputs in (self.g_inputs, self.h_inputs))
        self.g_norm = RunningNormalizer(self.g_inputs.dim, enabled=dcfg.normalize, device=device)
        self.h_norm = RunningNormalizer(self.h_inputs.dim, enabled=dcfg.normalize, device=device)
        self.opt = torch.optim.Adam(list(self.g.parameters()) + list(self.h.parameters()), lr=dcfg.lr)

    def _g(self, rows: dict, raw: torch.Tensor | None = None) -> torch.Tensor:
        raw = self.g_inputs.of(rows) if raw is None else raw
        return self.g(not_absorbing(self.g_norm(raw))).squeeze(-1)

    def _h(self, obs: torch.Tensor, raw: torch.Tensor | None = None) -> torch.Tensor:
        raw = self.h_inputs(obs, None, None) if raw is None else raw
        return self.h(not_absorbing(self.h_norm(raw))).squeeze(-1)

    def f(self, rows: dict, g_raw: torch.Tensor | None = None, h_raw: torch.Tensor | None = None) -> torch.Tensor:
        """f(s, a, s'); ``g_raw`` and ``h_raw`` (the inputs of g and of h(s)) when already computed."""
        h_next = self._h(rows["next_obs"])
        terminated = rows["terminated"] > 0
        if self.absorbing:  # a terminated transition's successor is the absorbing state
            h_next = torch.where(terminated, self.h(self.h_abs).squeeze(-1), h_next)
        else:  # ... or nothing, worth 0
            h_next = torch.where(terminated, torch.zeros_like(h_next), h_next)
        return self._g(rows, g_raw) + self.gamma * h_next - self._h(rows["obs"], h_raw)

    def _f_absorbing(self) -> torch.Tensor:
        """f(s_abs, a_abs, s_abs), shape (1,)."""
        return (self.g(self.g_abs) + (self.gamma - 1.0) * self.h(self.h_abs)).squeeze(-1)

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        return self.f(rows) - rows["log_pi"]

    @torch.no_grad()
    def learned_reward(self, rows: dict) -> torch.Tensor:
        return self._g(rows)

    @torch.no_grad()
    def absorbing_reward(self, learned: bool = False) -> float:
        """One step in the absorbing state: f_abs for the policy (log pi = 0 there), g(s_abs) exported."""
        return float(self.g(self.g_abs).squeeze() if learned else self._f_absorbing().squeeze())

    def update(self, policy: dict, expert: dict) -> dict:
        raws = {}
        for name, rows in (("policy", policy), ("expert", expert)):
            raws[name] = self.g_inputs.of(rows), self.h_inputs(rows["obs"], None, None)
            self.g_norm.update(raws[name][0].cpu().numpy())
            self.h_norm.update(raws[name][1].cpu().numpy())
        f_abs = self._f_absorbing()  # the absorbing rows' logit (log pi = 0 there), shared by both sides
        logit_e = self._with_absorbing(self.f(expert, *raws["expert"]) - expert["log_pi"], expert["terminated"], f_abs)
        logit_p = self._with_absorbing(self.f(policy, *raws["policy"]) - policy["log_pi"], policy["terminated"], f_abs)
        loss, metrics = bce_metrics(logit_e, logit_p)
        if self.absorbing:
            metrics["disc_absorbing_d"] = float(torch.sigmoid(f_abs).detach().squeeze())
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return metrics

    def _with_absorbing(self, logits: torch.Tensor, terminated: torch.Tensor, f_abs: torch.Tensor) -> torch.Tensor:
        """``logits`` plus one absorbing row's logit (f_abs - 0) per terminated transition."""
        n_abs = int((terminated > 0).sum()) if self.absorbing else 0
        return torch.cat([logits, f_abs.expand(n_abs)]) if n_abs else logits

    def state_dict(self) -> dict:
        return {"g": self.g.state_dict(), "h": self.h.state_dict(), "g_norm": self.g_norm.state_dict(),
                "h_norm": self.h_norm.state_dict(), "opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.g.load_state_dict(state["g"])
        self.h.load_state_dict(state["h"])
        self.g_norm.load_state_dict(state["g_norm"])
        self.h_norm.load_state_dict(state["h_norm"])
        self.opt.load_state_dict(state["opt"])
