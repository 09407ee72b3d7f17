"""Intrinsic curiosity module.

Pathak, Agrawal, Efros, Darrell (2017), "Curiosity-driven Exploration by Self-supervised Prediction".

A feature net phi, an inverse model g and a forward model f, on whitened states
x = clip((s - mu) / sigma, -c, c) (running statistics of visited states, updated on every env step):

    a_hat        = g(phi(x), phi(x'))         L_I = CE(a_hat, a)  (discrete)  or  ||a_hat - a||^2 / n  (continuous)
    phi_hat(x')  = f(phi(x), a)               L_F = || phi_hat(x') - phi(x') ||^2 / 2
    loss         = (1 - beta) L_I + beta L_F,  beta = ``forward_weight`` (the paper's 0.2)

    r_int(s, a, s') = || f(phi(x), a) - phi(x') ||^2 / 2      (no gradient)

Discrete actions enter f one-hot. The features are shaped mainly by the inverse model (what the
agent's action changes), so noise the agent cannot affect should not look novel. The forward loss's
target phi(x') is detached (stop-gradient), so the forward loss cannot shrink itself by collapsing
the features; phi(x) as f's input does receive the forward loss's gradient (weight beta), as in the
paper's loss, so the features are not trained by the inverse loss alone. Normalising the bonus by its return's std is done by :class:`IntrinsicTerm`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lfd.models.mlp import mlp
from lfd.models.normalizer import RunningNormalizer


def action_input(action: torch.Tensor, act_dim: int, discrete: bool) -> torch.Tensor:
    """Actions as a network input: one-hot for discrete (rows hold the index), as they are otherwise."""
    if discrete:
        return F.one_hot(action.reshape(-1).long(), act_dim).float()
    return action.reshape(action.shape[0], -1).float()


class ICM:
    def __init__(self, cfg, icfg, state_dim: int, action_dim: int, discrete: bool, device, seed: int):
        self.cfg, self.device, self.action_dim, self.discrete = cfg, device, action_dim, discrete
        hidden = list(cfg.hidden)
        with torch.random.fork_rng(devices=[]):  # the bonus's own initialisation; the run's RNG is untouched
            torch.manual_seed(seed + 17)
            self.features = mlp(state_dim, hidden, cfg.features, "relu").to(device)
            self.inverse = mlp(2 * cfg.features, hidden, action_dim, "relu").to(device)
            self.forward_model = mlp(cfg.features + action_dim, hidden, cfg.features, "relu").to(device)
        params = [*self.features.parameters(), *self.inverse.parameters(), *self.forward_model.parameters()]
        self.optimizer = torch.optim.Adam(params, lr=icfg.lr)
        self.whiten = RunningNormalizer(state_dim, clip=cfg.obs_clip, eps=1e-4, device=device)

    def _predict(self, rows: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(phi(x), phi(x'), f(phi(x), a))."""
        phi, phi_next = self.features(self.whiten(rows["obs"])), self.features(self.whiten(rows["next_obs"]))
        a = action_input(rows["action"], self.action_dim, self.discrete)
        return phi, phi_next, self.forward_model(torch.cat([phi, a], -1))

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        _, phi_next, predicted = self._predict(rows)
        return 0.5 * (predicted - phi_next).pow(2).sum(-1)

    def observe(self, rows: dict, done) -> None:
        self.whiten.update(rows["next_obs"].cpu().numpy())

    def update(self, rows: dict) -> dict:
        phi, phi_next, predicted = self._predict(rows)
        forward_loss = 0.5 * (predicted - phi_next.detach()).pow(2).sum(-1).mean()
        logits = self.inverse(torch.cat([phi, phi_next], -1))
        if self.discrete:
            inverse_loss = F.cross_entropy(logits, rows["action"].reshape(-1).long())
        else:
            inverse_loss = F.mse_loss(logits, rows["action"].reshape(logits.shape).float())
        beta = self.cfg.forward_weight
        loss = (1.0 - beta) * inverse_loss + beta * forward_loss
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return {"icm_forward_loss": forward_loss.item(), "icm_inverse_loss": inverse_loss.item()}

    def state_dict(self) -> dict:
        return {"features": self.features.state_dict(), "inverse": self.inverse.state_dict(),
                "forward": self.forward_model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "whiten": self.whiten.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.features.load_state_dict(state["features"])
        self.inverse.load_state_dict(state["inverse"])
        self.forward_model.load_state_dict(state["forward"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.whiten.load_state_dict(state["whiten"])
