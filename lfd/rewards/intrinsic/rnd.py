"""Random network distillation.

Burda, Edwards, Storkey, Klimov (2018), "Exploration by Random Network Distillation".

A target network f with fixed random weights and a predictor f_hat trained to match it on the
states the agent visits. The bonus of a transition is the predictor's error on the state reached,

    r_int(s') = || f_hat(x') - f(x') ||^2 / 2,    x' = clip((s' - mu) / sigma, -c, c)

where mu and sigma are running statistics of visited states (updated on every env step). The
predictor trains on a random ``predictor_fraction`` of each minibatch (CleanRL: 0.25), which slows
its learning as more envs feed the same batch. States seen often are predicted well; novel ones
are not. Normalising the bonus by its return's std is done by :class:`IntrinsicTerm`.
"""

from __future__ import annotations

import torch

from lfd.models.mlp import mlp
from lfd.models.normalizer import RunningNormalizer


class RND:
    def __init__(self, cfg, icfg, state_dim: int, action_dim: int, discrete: bool, device, seed: int):
        self.cfg, self.device = cfg, device
        with torch.random.fork_rng(devices=[]):  # the random target is the run seed's; the run's RNG is untouched
            torch.manual_seed(seed + 11)
            self.target = mlp(state_dim, list(cfg.hidden), cfg.embedding, "relu").to(device).requires_grad_(False)
            self.predictor = mlp(state_dim, list(cfg.hidden), cfg.embedding, "relu").to(device)
        self.optimizer = torch.optim.Adam(self.predictor.parameters(), lr=icfg.lr)
        self.whiten = RunningNormalizer(state_dim, clip=cfg.obs_clip, eps=1e-4, device=device)
        self.generator = torch.Generator().manual_seed(seed + 13)

    def _error(self, next_obs: torch.Tensor) -> torch.Tensor:
        x = self.whiten(next_obs)
        return 0.5 * (self.predictor(x) - self.target(x)).pow(2).sum(-1)

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        return self._error(rows["next_obs"])

    def observe(self, rows: dict, done) -> None:
        self.whiten.update(rows["next_obs"].cpu().numpy())

    def update(self, rows: dict) -> dict:
        error = self._error(rows["next_obs"])
        keep = (torch.rand(error.shape[0], generator=self.generator) < self.cfg.predictor_fraction).to(error.device)
        loss = (error * keep).sum() / keep.sum().clamp(min=1)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return {"rnd_loss": loss.item()}

    def state_dict(self) -> dict:
        return {"target": self.target.state_dict(), "predictor": self.predictor.state_dict(),
                "optimizer": self.optimizer.state_dict(), "whiten": self.whiten.state_dict(),
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.target.load_state_dict(state["target"])
        self.predictor.load_state_dict(state["predictor"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.whiten.load_state_dict(state["whiten"])
        self.generator.set_state(state["generator"])
