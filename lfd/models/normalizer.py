"""Running mean/std normalisation of policy inputs (as in the HER baselines), saved in checkpoints."""

from __future__ import annotations

import numpy as np
import torch


class RunningNormalizer:
    """Tracks mean and variance of inputs with Chan's parallel update; normalises and clips.

    Replay stores raw observations and batches are normalised when sampled, with the current
    statistics, so early transitions are not frozen under early statistics. ``enabled=False``
    makes it the identity (and it still round-trips through checkpoints).
    """

    def __init__(self, dim: int, clip: float = 5.0, eps: float = 1e-2, enabled: bool = True,
                 device: str | torch.device = "cpu"):
        self.enabled = enabled
        self.device = torch.device(device)
        self.clip = clip
        self.eps = eps
        self.count = 0.0
        self.mean = np.zeros(dim, dtype=np.float64)
        self.var = np.ones(dim, dtype=np.float64)
        self._refresh()

    def update(self, x: np.ndarray) -> None:
        if not self.enabled or self.mean.shape[0] == 0:  # width 0: pixels with nothing beside the frames
            return
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.mean.shape[0])
        n = x.shape[0]
        batch_mean, batch_var = x.mean(0), x.var(0)
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total
        self.count = total
        self._refresh()

    def _refresh(self) -> None:
        # Cached as torch tensors: normalising a batch is then two ops with no conversion.
        std = np.sqrt(np.maximum(self.var, self.eps**2))
        self._mean_t = torch.as_tensor(self.mean, dtype=torch.float32, device=self.device)
        self._inv_std_t = torch.as_tensor(1.0 / std, dtype=torch.float32, device=self.device)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return x
        return torch.clamp((x - self._mean_t) * self._inv_std_t, -self.clip, self.clip)

    def state_dict(self) -> dict:
        return {"count": torch.tensor(self.count, dtype=torch.float64),
                "mean": torch.from_numpy(self.mean.copy()), "var": torch.from_numpy(self.var.copy())}

    def load_state_dict(self, state: dict) -> None:
        self.count = float(state["count"])
        self.mean = state["mean"].numpy().astype(np.float64)
        self.var = state["var"].numpy().astype(np.float64)
        self._refresh()
