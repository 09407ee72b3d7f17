"""Hierarchical behaviour cloning on state observations (robomimic's HBC).

Mandlekar et al. (2020), "IRIS: Implicit Reinforcement without Interaction at Scale" and
"Learning to Generalize Across Long-Horizon Tasks from Human Demonstrations": a high level proposes
a subgoal, a future observation, and a goal-conditioned low level imitates the actions that reach it.

    high level (cVAE)   encoder  q(z | s_t, s_{t+k}) = N(mu, diag sigma^2)
                        decoder  g = s_t + f(s_t, z)            (a residual: the subgoal as a displacement)
                        prior    p(z) = N(0, I)                 (fixed, as in plain HBC; no learned prior)
                        L_high = ||s_{t+k} - g||^2 + beta * KL(q(z | s_t, s_{t+k}) || N(0, I))
    low level           pi(a | s_t, g = s_{t+j}), j ~ U{1..k}   L_low = the loss of algo=bc (lfd/algos/bc.py)

k is ``algo.subgoal_horizon``, beta ``algo.kl_weight``; future observations stop at the episode's
last stored one (lfd/data/supervised.py: SubgoalData). Everything works on normalised observations
(the normaliser of the run), and subgoals are kept in those units. Both levels train together, one
AdamW step on L_high + L_low per batch.

Acting: at each episode start (``reset``) and then every k steps the high level decodes one subgoal
from the current observation, z = 0 (the prior's mean) for deterministic acting (evaluation) or
z ~ N(0, I) when sampling (``algo.subgoal=sample`` samples always); the low level acts towards it
until the next one. IRIS's value-function choice among several samples is not implemented.
"""

from __future__ import annotations

import torch
from torch import nn

from lfd.algos.bc import BC, GaussianHead, bc_loss
from lfd.data.supervised import HBCBatch
from lfd.errors import LfdError, one_of
from lfd.models.mlp import mlp

SUBGOAL_MODES = ("mean", "sample")


def check_config(algo) -> None:
    """hbc's own settings (called from lfd.build.check_compatible, before demos are read, and again
    when the agent is built)."""
    if algo.subgoal not in SUBGOAL_MODES:
        raise one_of("algo.subgoal", algo.subgoal, SUBGOAL_MODES)
    if not algo.vae_hidden or any(int(h) < 1 for h in algo.vae_hidden):
        raise LfdError(f"algo.vae_hidden must be a non-empty list of widths >= 1, got {list(algo.vae_hidden)}")


class SubgoalVAE(nn.Module):
    """q(z | s, s_k) and p(s_k | s, z); s, s_k normalised observations."""

    def __init__(self, obs_dim: int, latent: int, hidden: list[int], act: str):
        super().__init__()
        self.latent = latent
        self.encoder = mlp(2 * obs_dim, hidden, 2 * latent, act)
        self.decoder = mlp(obs_dim + latent, hidden, obs_dim, act)

    def encode(self, s: torch.Tensor, s_k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu, log_var = self.encoder(torch.cat([s, s_k], -1)).chunk(2, dim=-1)
        return mu, log_var.clamp(-10.0, 5.0)

    def decode(self, s: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return s + self.decoder(torch.cat([s, z], -1))

    def loss(self, s: torch.Tensor, s_k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(reconstruction squared error, KL to N(0, I)), both summed over dimensions, batch means."""
        mu, log_var = self.encode(s, s_k)
        z = mu + torch.randn_like(mu) * (0.5 * log_var).exp()
        recon = (self.decode(s, z) - s_k).pow(2).sum(-1).mean()
        kl = 0.5 * (mu.pow(2) + log_var.exp() - 1.0 - log_var).sum(-1).mean()
        return recon, kl

    def propose(self, s: torch.Tensor, sample: bool) -> torch.Tensor:
        z = torch.randn(s.shape[0], self.latent, device=s.device) if sample else s.new_zeros(s.shape[0], self.latent)
        return self.decode(s, z)


class HBCNets(nn.Module):
    def __init__(self, planner: SubgoalVAE, actor: GaussianHead):
        super().__init__()
        self.planner, self.actor = planner, actor


class HBC(BC):
    recurrent = False  # one observation in; the subgoal is state kept here between steps

    def __init__(self, cfg, model_cfg, obs_dim: int, act_dim: int, normalizer, device: torch.device,
                 discrete: bool = False):
        if discrete:
            raise LfdError("hbc supports continuous actions only; use algo=bc for discrete ones")
        check_config(cfg)
        super().__init__(cfg, model_cfg, obs_dim, act_dim, normalizer, device)
        self.subgoal: torch.Tensor | None = None  # the current subgoal (normalised units)
        self.steps_left = 0  # steps until the next subgoal

    def make_policy(self, obs_dim: int, act_dim: int, model_cfg) -> nn.Module:
        planner = SubgoalVAE(obs_dim, self.cfg.latent, [int(h) for h in self.cfg.vae_hidden], model_cfg.activation)
        actor = GaussianHead(2 * obs_dim, act_dim, list(model_cfg.hidden), model_cfg.activation,
                             self.cfg.policy == "gaussian")
        return HBCNets(planner, actor)

    def _low(self, s: torch.Tensor, g: torch.Tensor):
        """pi(a | s, g) on normalised s and g."""
        return self.policy.actor(torch.cat([s, g], -1))

    def reset(self) -> None:
        self.subgoal, self.steps_left = None, 0

    @torch.no_grad()
    def propose(self, obs: torch.Tensor, sample: bool = False) -> torch.Tensor:
        """A subgoal for raw observations ``obs``, in normalised units."""
        return self.policy.planner.propose(self.normalizer(obs), sample)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        s = self.normalizer(obs)
        if self.subgoal is None or self.steps_left <= 0 or self.subgoal.shape != s.shape:
            sample = self.cfg.subgoal == "sample" or not deterministic
            self.subgoal, self.steps_left = self.policy.planner.propose(s, sample), self.cfg.subgoal_horizon
        self.steps_left -= 1
        mean, log_std = self._low(s, self.subgoal)
        if deterministic or log_std is None:
            return mean
        return (mean + log_std.exp() * torch.randn_like(mean)).clamp(-1.0, 1.0)

    def update(self, batch: HBCBatch) -> dict[str, torch.Tensor]:
        s, s_k, s_j = self.normalizer(batch.obs), self.normalizer(batch.subgoal), self.normalizer(batch.goal)
        recon, kl = self.policy.planner.loss(s, s_k)
        mean, log_std = self._low(s, s_j)
        low = bc_loss(mean, log_std, batch.action)
        loss = low + recon + self.cfg.kl_weight * kl
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return {"bc_loss": low.detach(), "action_error": self._error(mean.detach(), batch.action),
                "subgoal_error": recon.detach(), "kl": kl.detach()}

    @torch.no_grad()
    def action_error(self, batch: HBCBatch) -> float:
        """Held-out squared error of the low level's mean action given the true future observation."""
        mean, _ = self._low(self.normalizer(batch.obs), self.normalizer(batch.goal))
        return float(self._error(mean, batch.action))

    @torch.no_grad()
    def subgoal_errors(self, batch: HBCBatch) -> dict[str, float]:
        """Squared errors (normalised units, summed over dimensions) of subgoal predictions for s_{t+k}:
        the posterior mean's decode, the prior mean's (z = 0), and no motion (s_t itself)."""
        s, s_k = self.normalizer(batch.obs), self.normalizer(batch.subgoal)
        mu, _ = self.policy.planner.encode(s, s_k)
        planner = self.policy.planner

        def err(x):
            return float((x - s_k).pow(2).sum(-1).mean())

        return {"posterior": err(planner.decode(s, mu)), "prior_mean": err(planner.propose(s, False)),
                "no_motion": err(s)}
