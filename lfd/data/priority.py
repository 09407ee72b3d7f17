"""Prioritised replay: a sum tree and a proportional sampler with importance weights.

Schaul, Quan, Antonoglou, Silver (2016), "Prioritized Experience Replay":
    P(i) = p_i^alpha / sum_k p_k^alpha,   p_i = |delta_i| + eps,   w_i = (N P(i))^-beta / max_j w_j
with beta annealed from beta0 to 1. New transitions enter with the largest priority seen so far,
so each is replayed at least once soon. DDPGfD (Vecerik et al. 2017) adds a constant bonus to the
priority of demonstration transitions; that needs demos in the same prioritised pool, which is
not built yet (demos here have their own storage and a fixed batch share).
"""

from __future__ import annotations

import numpy as np
import torch

from lfd.data.replay import ReplayStorage, _to_batch, n_step_targets
from lfd.errors import LfdError


class SumTree:
    """Leaves hold priorities; each inner node the sum of its children. Vectorised over batches."""

    def __init__(self, capacity: int):
        self.size = 1
        while self.size < capacity:
            self.size *= 2
        self.tree = np.zeros(2 * self.size, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    def leaves(self, index: np.ndarray) -> np.ndarray:
        return self.tree[self.size + np.asarray(index)]

    def update(self, index: np.ndarray, priority: np.ndarray) -> None:
        node = self.size + np.asarray(index, dtype=np.int64)
        self.tree[node] = priority
        node = np.unique(node // 2)
        while node[0] >= 1:  # recompute parents level by level (duplicates collapse)
            self.tree[node] = self.tree[2 * node] + self.tree[2 * node + 1]
            if node[0] == 1:
                break
            node = np.unique(node // 2)

    def find(self, value: np.ndarray) -> np.ndarray:
        """For each value in [0, total), the leaf whose cumulative-sum interval contains it."""
        node = np.ones(len(value), dtype=np.int64)
        value = np.asarray(value, dtype=np.float64).copy()
        while node[0] < self.size:
            left = 2 * node
            go_right = value >= self.tree[left]
            value -= np.where(go_right, self.tree[left], 0.0)
            node = np.where(go_right, left + 1, left)
        return node - self.size


class PrioritizedSampler:
    """Proportional prioritised sampling over a ReplayStorage (leaf = ring row * num_envs + env)."""

    def __init__(self, storage: ReplayStorage, rng: np.random.Generator, alpha: float = 0.6, beta0: float = 0.4,
                 beta_steps: int = 100_000, eps: float = 1e-6, gamma: float = 0.99, n_step: int = 1, device="cpu",
                 extra_n_step: int = 0):
        if not 0.0 <= alpha <= 1.0 or not 0.0 <= beta0 <= 1.0:
            raise LfdError(f"prioritised replay needs alpha and beta0 in [0, 1], got {alpha}, {beta0}")
        self.storage, self.rng, self.device = storage, rng, torch.device(device)
        self.alpha, self.beta0, self.beta_steps, self.eps = alpha, beta0, beta_steps, eps
        self.gamma, self.n_step, self.extra_n_step = gamma, n_step, extra_n_step
        self.tree = SumTree(storage.rows * storage.num_envs)
        self.max_priority = 1.0
        self.seen_rows = 0  # rows already given a priority
        self.samples = 0

    def _admit_new_rows(self) -> None:
        s = self.storage
        start = max(self.seen_rows, s.rows_written - s.rows)
        if start >= s.rows_written:
            return
        rows = np.arange(start, s.rows_written) % s.rows
        leaves = (rows[:, None] * s.num_envs + np.arange(s.num_envs)[None, :]).ravel()
        self.tree.update(leaves, np.full(len(leaves), self.max_priority ** self.alpha))
        self.seen_rows = s.rows_written

    @property
    def beta(self) -> float:
        return min(1.0, self.beta0 + (1.0 - self.beta0) * self.samples / max(1, self.beta_steps))

    def sample(self, batch_size: int):
        self._admit_new_rows()
        s, total = self.storage, self.tree.total
        if total <= 0:
            raise LfdError("cannot sample from an empty replay buffer")
        # Stratified: one draw from each of batch_size equal slices of the total priority mass.
        values = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        leaves = np.minimum(self.tree.find(np.minimum(values, np.nextafter(total, 0))), s.rows * s.num_envs - 1)
        pos, envs = leaves // s.num_envs, leaves % s.num_envs
        # Back to unwrapped rows (the n-step targets and episode bounds work on those).
        rows = pos + ((s.rows_written - 1 - pos) // s.rows) * s.rows
        probs = self.tree.leaves(leaves) / total
        weights = (len(s) * probs) ** (-self.beta)
        weights = weights / weights.max()
        goal = s.fields["desired_goal"][pos, envs] if s.goal_dim else None
        batch = _to_batch(s, rows, envs, goal, None, self.device)
        if self.n_step > 1:
            n_step_targets(batch, s, rows, envs, self.n_step, self.gamma, self.device)
        if self.extra_n_step > 1:
            n_step_targets(batch, s, rows, envs, self.extra_n_step, self.gamma, self.device, attach=True)
        batch.weight = torch.as_tensor(weights, dtype=torch.float32, device=self.device)
        batch.index = leaves
        self.samples += 1
        return batch

    def update_priorities(self, leaves: np.ndarray, td_abs: torch.Tensor) -> None:
        """p = |delta| + eps, stored as p ** alpha."""
        p = td_abs.detach().cpu().numpy().astype(np.float64) + self.eps
        self.max_priority = max(self.max_priority, float(p.max()))
        self.tree.update(leaves, p ** self.alpha)
