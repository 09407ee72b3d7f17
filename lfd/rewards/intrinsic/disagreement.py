"""Exploration by disagreement.

Pathak, Gandhi, Gupta (2019), "Self-Supervised Exploration via Disagreement".

An ensemble of N forward models f_1..f_N, each predicting the change of the whitened state,
x = clip((s - mu) / sigma, -c, c) (running statistics of visited states, updated on every env step):

    f_n(x, a) ~ x' - x,    L = sum_n mean_{rows in bootstrap_n} || f_n(x, a) - (x' - x) ||^2

Each member trains on its own bootstrap resample of every minibatch (rows drawn with replacement),
so the members agree where data is plentiful and disagree where it is not. The bonus is their
variance, averaged over the D state dimensions (not summed: the scale then does not grow with D),

    r_int(s, a) = (1 / D) sum_d Var_n[ f_n(x, a)_d ]      (no gradient)

Unlike a prediction error, the variance goes to zero on stochastic transitions once every member
has learned their mean, so noise is not novelty. Discrete actions enter one-hot. The members are
one batched computation (:class:`lfd.models.mlp.EnsembleMLP`: an (N, in, out) weight per layer,
``torch.baddbmm``). Normalising the bonus by its return's std is done by :class:`IntrinsicTerm`.
"""

from __future__ import annotations

import torch

from lfd.models.mlp import EnsembleMLP
from lfd.models.normalizer import RunningNormalizer
from lfd.rewards.intrinsic.icm import action_input


class Disagreement:
    def __init__(self, cfg, icfg, state_dim: int, action_dim: int, discrete: bool, device, seed: int):
        self.cfg, self.device, self.action_dim, self.discrete = cfg, device, action_dim, discrete
        with torch.random.fork_rng(devices=[]):  # the bonus's own initialisation; the run's RNG is untouched
            torch.manual_seed(seed + 19)
            self.ensemble = EnsembleMLP(cfg.members, state_dim + action_dim, list(cfg.hidden), state_dim,
                                        "relu").to(device)
        self.optimizer = torch.optim.Adam(self.ensemble.parameters(), lr=icfg.lr)
        self.whiten = RunningNormalizer(state_dim, clip=cfg.obs_clip, eps=1e-4, device=device)
        self.generator = torch.Generator().manual_seed(seed + 23)  # the bootstrap resamples

    def _inputs(self, rows: dict) -> torch.Tensor:
        return torch.cat([self.whiten(rows["obs"]), action_input(rows["action"], self.action_dim, self.discrete)], -1)

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        predictions = self.ensemble(self._inputs(rows))  # (N, B, D)
        return predictions.var(0, unbiased=False).mean(-1)

    def observe(self, rows: dict, done) -> None:
        self.whiten.update(rows["next_obs"].cpu().numpy())

    def update(self, rows: dict) -> dict:
        inputs = self._inputs(rows)
        target = self.whiten(rows["next_obs"]) - self.whiten(rows["obs"])
        n, members = inputs.shape[0], self.cfg.members
        idx = torch.randint(0, n, (members, n), generator=self.generator).to(inputs.device)  # one bootstrap each
        predictions = self.ensemble(inputs[idx])  # (N, B, D)
        loss = (predictions - target[idx]).pow(2).sum(-1).mean(-1).sum()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return {"disagreement_loss": loss.item() / members}

    def state_dict(self) -> dict:
        return {"ensemble": self.ensemble.state_dict(), "optimizer": self.optimizer.state_dict(),
                "whiten": self.whiten.state_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.ensemble.load_state_dict(state["ensemble"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.whiten.load_state_dict(state["whiten"])
        self.generator.set_state(state["generator"])
