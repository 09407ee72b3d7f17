"""Counts of hashed states (SimHash).

Tang, Houthooft, Foote, Stooke, Chen, Duan, Schulman, De Turck, Abbeel (2017), "#Exploration: A
Study of Count-Based Exploration for Deep Reinforcement Learning".

States are hashed to k bits by a fixed Gaussian projection A (k x D, entries N(0, 1)) and counted:

    phi(s) = sgn(A [g(s), 1]) in {-1, 1}^k,    n(phi) += 1 for every new next state,
    r_int(s') = 1 / sqrt(n(phi(s')))      (n at least 1: a state never seen scores 1)

g(s) (``encoder``):

- ``raw``: the whitened state x = clip((s - mu) / sigma, -c, c). mu and sigma are fitted on the
  first ``warmup`` observed states and then frozen, so that a state keeps its hash; the counts
  made under the moving statistics are dropped at the freeze. ``warmup=0``: g(s) = s unwhitened.
- ``autoencoder`` (the paper's learned hash): a small autoencoder on x, trained in ``update`` on
  replay or rollout rows, whose latent passes through a sigmoid, b(s) = sigmoid(z(x)), and is
  rounded, g(s) = round(b(s)) in {0, 1}^latent. Its loss is the reconstruction error of x plus
  ``BINARY_WEIGHT`` * mean_i min(b_i^2, (1 - b_i)^2), and uniform noise U(-NOISE, NOISE) is added to
  z while training, both of which push b towards 0 or 1, as in the paper, so rounding loses
  little. The code changes while the autoencoder trains, and so do the hashes: counts follow the
  current code (the paper accepts the same drift).

k (``bits``) sets the granularity: more bits, finer cells. The constant 1 appended to g(s) gives
each hyperplane a random offset: with sgn(A g(s)) alone (the paper's form, meant for high-dimensional
inputs) a cell is a cone from the origin, so x and 2x share a hash, and a 2-D state has only 2k cells. Counts are a dict
keyed by the packed bits; checkpoints hold them as a (cells, ceil(k / 8)) uint8 tensor of keys and
an int64 tensor of counts, so resuming counts exactly.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from lfd.models.mlp import mlp
from lfd.models.normalizer import RunningNormalizer

ENCODERS = ("raw", "autoencoder")
NOISE = 0.3  # a: the uniform noise added to the autoencoder's pre-sigmoid latent while it trains
BINARY_WEIGHT = 1.0  # lambda: the weight of the pull of b(s) towards {0, 1}


class SimHashCount:
    def __init__(self, cfg, icfg, state_dim: int, action_dim: int, discrete: bool, device, seed: int):
        self.cfg, self.device = cfg, device
        self.autoencoder = cfg.encoder == "autoencoder"
        self.whiten = RunningNormalizer(state_dim, clip=cfg.obs_clip, eps=1e-4, enabled=cfg.warmup > 0, device=device)
        code_dim = cfg.latent if self.autoencoder else state_dim
        with torch.random.fork_rng(devices=[]):  # the bonus's own initialisation; the run's RNG is untouched
            torch.manual_seed(seed + 29)
            # A^T: [codes, 1] (B, D + 1) @ A^T -> (B, k). The column for the constant 1 offsets each
            # hyperplane from the origin: without it a cell is a cone (x and 2x share a hash), which on
            # a 2-D state such as MountainCar's leaves only 2k angular sectors and no notion of distance.
            self.projection = torch.randn(code_dim + 1, cfg.bits).to(device)
            if self.autoencoder:
                hidden = list(cfg.hidden)
                self.encoder = mlp(state_dim, hidden, cfg.latent, "relu").to(device)
                self.decoder = mlp(cfg.latent, hidden[::-1], state_dim, "relu").to(device)
        if self.autoencoder:
            params = [*self.encoder.parameters(), *self.decoder.parameters()]
            self.optimizer = torch.optim.Adam(params, lr=icfg.lr)
            self.generator = torch.Generator().manual_seed(seed + 31)  # the training noise
        self.counts: dict[bytes, int] = {}

    @property
    def frozen(self) -> bool:
        return self.cfg.warmup == 0 or self.whiten.count >= self.cfg.warmup

    @torch.no_grad()
    def hashes(self, states: torch.Tensor) -> list[bytes]:
        """phi(s) of each row, as the bytes of its packed sign bits."""
        code = self.whiten(states.float())
        if self.autoencoder:
            code = torch.round(torch.sigmoid(self.encoder(code)))
        code = torch.cat([code, torch.ones_like(code[:, :1])], 1)
        bits = (code @ self.projection > 0).cpu().numpy()
        return [row.tobytes() for row in np.packbits(bits, axis=1)]

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        n = np.array([self.counts.get(h, 0) for h in self.hashes(rows["next_obs"])], dtype=np.float32)
        return torch.as_tensor(1.0 / np.sqrt(np.maximum(n, 1.0)), device=rows["next_obs"].device)

    def observe(self, rows: dict, done) -> torch.Tensor:
        """Count the step's reached states; return their bonuses from the updated counts (what
        :meth:`reward` would give now, without hashing them a second time)."""
        if not self.frozen:
            self.whiten.update(rows["next_obs"].cpu().numpy())
            if self.frozen:  # the statistics are final from here on: so are the hashes
                self.counts.clear()
        hashes = self.hashes(rows["next_obs"])
        for h in hashes:
            self.counts[h] = self.counts.get(h, 0) + 1
        # read after all increments: two envs reaching one cell in a step both see its count of 2, as reward() would
        n = np.array([self.counts[h] for h in hashes], dtype=np.float32)
        return torch.as_tensor(1.0 / np.sqrt(np.maximum(n, 1.0)), device=rows["next_obs"].device)

    def update(self, rows: dict) -> dict:
        metrics = {"count_cells": float(len(self.counts))}
        if not self.autoencoder:
            return metrics  # a fixed hash: nothing to train
        x = self.whiten(rows["next_obs"].float())
        z = self.encoder(x)
        noise = (torch.rand(z.shape, generator=self.generator) * 2 - 1).to(z.device) * NOISE
        b = torch.sigmoid(z + noise)
        reconstruction = F.mse_loss(self.decoder(b), x)
        binary = torch.minimum(b.pow(2), (1 - b).pow(2)).mean()
        loss = reconstruction + BINARY_WEIGHT * binary
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return {**metrics, "count_ae_loss": reconstruction.item(), "count_ae_binary": binary.item()}

    def state_dict(self) -> dict:
        width = -(-self.cfg.bits // 8)
        keys = np.frombuffer(b"".join(self.counts), dtype=np.uint8).reshape(len(self.counts), width)
        state = {"projection": self.projection.cpu(), "whiten": self.whiten.state_dict(),
                 "keys": torch.from_numpy(keys.copy()),
                 "counts": torch.tensor(list(self.counts.values()), dtype=torch.int64)}
        if self.autoencoder:
            state.update(encoder=self.encoder.state_dict(), decoder=self.decoder.state_dict(),
                         optimizer=self.optimizer.state_dict(), generator=self.generator.get_state())
        return state

    def load_state_dict(self, state: dict) -> None:
        self.projection = state["projection"].to(self.device)
        self.whiten.load_state_dict(state["whiten"])
        self.counts = {row.tobytes(): int(n) for row, n in zip(state["keys"].numpy(), state["counts"].tolist())}
        if self.autoencoder:
            self.encoder.load_state_dict(state["encoder"])
            self.decoder.load_state_dict(state["decoder"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.generator.set_state(state["generator"])
