"""Prioritised replay: a sum tree and a proportional sampler with importance weights.

Schaul, Quan, Antonoglou, Silver (2016), "Prioritized Experience Replay":
    P(i) = p_i^alpha / sum_k p_k^alpha,   p_i = |delta_i| + eps,   w_i = (N P(i))^-beta / max_j w_j
with beta annealed linearly from beta0 to 1 over the run's env steps (``set_env_step``). New transitions enter with the largest priority seen so far,
so each is replayed at least once soon. DQfD (Hester et al. 2018) and DDPGfD (Vecerik et al. 2017)
keep demonstrations in the same prioritised pool with a constant priority bonus, each with its own
priority: :class:`PrioritizedDemoMixSampler`.
"""

from __future__ import annotations

import numpy as np
import torch

from lfd.data.nstep import add_n_step_views
from lfd.data.storage import ReplayStorage, concat_batches, to_batch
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
        self.env_step = 0  # env steps so far, all envs counted: the clock beta anneals on

    def _admit_new_rows(self) -> None:
        s = self.storage
        start = max(self.seen_rows, s.rows_written - s.rows)
        if start >= s.rows_written:
            return
        rows = np.arange(start, s.rows_written) % s.rows
        leaves = (rows[:, None] * s.num_envs + np.arange(s.num_envs)[None, :]).ravel()
        self.tree.update(leaves, np.full(len(leaves), self.max_priority ** self.alpha))
        self.seen_rows = s.rows_written

    def state_dict(self) -> dict:
        """The priorities (every leaf of the sum tree), the largest seen and the rows admitted: saved with the
        replay, so a resumed run samples as the stopped one would have (not every row back at priority 1)."""
        return {"tree": torch.from_numpy(self.tree.tree.copy()), "max_priority": torch.tensor(self.max_priority, dtype=torch.float64),
                "seen_rows": torch.tensor(self.seen_rows)}

    def load_state_dict(self, state: dict) -> None:
        if tuple(state["tree"].shape) != self.tree.tree.shape:
            raise LfdError("the checkpoint's replay priorities are for another buffer size (algo.replay.capacity, "
                           "env.num_envs or the demos changed)")
        self.tree.tree[:] = state["tree"].numpy()
        self.max_priority, self.seen_rows = float(state["max_priority"]), int(state["seen_rows"])

    def set_env_step(self, step: int) -> None:
        """The loop's env step count (all envs), before it samples.

        beta_steps is a number of env steps (the run's total), so beta anneals on env steps, not on
        sample() calls: those are updates, updates_per_step * num_envs per step (and the
        discriminator's batches too), and agree with env steps only for one env and one update per
        step. Schaul et al. (2016) anneal beta to 1 by the end of learning. The step is also what a
        resumed run restores, so beta carries on (the priorities come back with the replay: state_dict).
        """
        self.env_step = int(step)

    @property
    def beta(self) -> float:
        return min(1.0, self.beta0 + (1.0 - self.beta0) * self.env_step / max(1, self.beta_steps))

    def _draw(self, batch_size: int, n_leaves: int) -> np.ndarray:
        """Stratified: one leaf from each of batch_size equal slices of the total priority mass."""
        total = self.tree.total
        if total <= 0:
            raise LfdError("cannot sample from an empty replay buffer")
        values = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        return np.minimum(self.tree.find(np.minimum(values, np.nextafter(total, 0))), n_leaves - 1)

    def _weights(self, leaves: np.ndarray, n: int) -> torch.Tensor:
        """w_i = (n P(i))^-beta / max_j w_j."""
        weights = (n * self.tree.leaves(leaves) / self.tree.total) ** (-self.beta)
        return torch.as_tensor(weights / weights.max(), dtype=torch.float32, device=self.device)

    def _batch_from(self, storage: ReplayStorage, leaves: np.ndarray):
        """The transitions at these leaves of ``storage`` (leaf = ring row * num_envs + env)."""
        pos, envs = leaves // storage.num_envs, leaves % storage.num_envs
        # Back to unwrapped rows (the n-step targets and episode bounds work on those).
        rows = pos + ((storage.rows_written - 1 - pos) // storage.rows) * storage.rows
        goal = storage.fields["desired_goal"][pos, envs] if storage.goal_dim else None
        batch = to_batch(storage, rows, envs, goal, None, self.device)
        return add_n_step_views(batch, storage, rows, envs, self.n_step, self.extra_n_step, self.gamma, self.device)

    def _store(self, leaves: np.ndarray, priority: np.ndarray) -> None:
        self.max_priority = max(self.max_priority, float(priority.max()))
        self.tree.update(leaves, priority ** self.alpha)

    def sample(self, batch_size: int):
        self._admit_new_rows()
        s = self.storage
        leaves = self._draw(batch_size, s.rows * s.num_envs)
        batch = self._batch_from(s, leaves)
        batch.weight = self._weights(leaves, len(s))
        batch.index = leaves
        return batch

    def update_priorities(self, leaves: np.ndarray, td_abs: torch.Tensor, extra: np.ndarray | None = None) -> None:
        """p = |delta| + eps (+ extra), stored as p ** alpha."""
        p = td_abs.detach().cpu().numpy().astype(np.float64) + self.eps
        self._store(leaves, p if extra is None else p + extra)


PRIORITY_FORMS = ("ddpgfd", "dqfd")


class PrioritizedDemoMixSampler(PrioritizedSampler):
    """Demonstrations and the agent's transitions in one prioritised pool, demos never evicted and
    their priorities raised by ``demo_bonus``, so the share of demos in each batch is decided by
    priorities rather than fixed. The two papers that do this define the priority differently
    (``priority``):

    - ``"dqfd"``, Hester et al. (2018): p = |delta| + eps_a for the agent's transitions and
      p = |delta| + eps_d for demonstrations (eps_a = ``eps``, eps_d = ``demo_bonus``);
    - ``"ddpgfd"``, Vecerik et al. (2017): p = delta^2 + lambda3 |grad_a Q|^2 + eps, plus eps_D
      (``demo_bonus``) for demonstrations; the gradient term is the ``extra`` the agent reports.

    Leaves [0, N) index the agent's storage, leaves [N, N + D) the demo storage.
    """

    def __init__(self, storage: ReplayStorage, demo_storage: ReplayStorage, rng, demo_bonus: float = 1.0,
                 priority: str = "ddpgfd", **kwargs):
        if priority not in PRIORITY_FORMS:
            raise LfdError(f"unknown per_demos priority form '{priority}'; valid: {', '.join(PRIORITY_FORMS)}")
        super().__init__(storage, rng, **kwargs)
        self.demos, self.demo_bonus, self.priority = demo_storage, demo_bonus, priority
        self.offset = storage.rows * storage.num_envs
        self.tree = SumTree(self.offset + len(demo_storage))
        demo_leaves = self.offset + np.arange(len(demo_storage))
        self.tree.update(demo_leaves, np.full(len(demo_leaves), (self.max_priority + demo_bonus) ** self.alpha))

    def sample(self, batch_size: int):
        self._admit_new_rows()
        leaves = np.sort(self._draw(batch_size, self.offset + len(self.demos)))  # agent rows first
        is_demo = leaves >= self.offset
        batch = concat_batches([self._batch_from(self.storage, leaves[~is_demo]),
                                self._batch_from(self.demos, leaves[is_demo] - self.offset)])
        batch.weight = self._weights(leaves, len(self.storage) + len(self.demos))
        batch.demo = torch.as_tensor(is_demo, dtype=torch.float32, device=self.device)
        batch.index = leaves  # in the batch's order
        return batch

    def sample_demos(self, batch_size: int):
        """Demo rows only (pre-training), uniformly."""
        batch = self._batch_from(self.demos, self.rng.integers(0, len(self.demos), size=batch_size))
        batch.demo = torch.ones(batch_size, device=self.device)
        batch.index = None  # rows of the demo storage, not leaves: no priority updates from these
        return batch

    def update_priorities(self, leaves: np.ndarray, td_abs: torch.Tensor, extra: np.ndarray | None = None) -> None:
        """DQfD: p = |delta| + (eps_d for demo rows, eps_a otherwise) (+ extra, which DQN-type agents do
        not report). DDPGfD: p = delta^2 + extra (lambda3 |grad_a Q|^2) + eps, plus eps_D for demo rows."""
        td = td_abs.detach().cpu().numpy().astype(np.float64)
        is_demo = leaves >= self.offset
        if self.priority == "dqfd":
            p = td + np.where(is_demo, self.demo_bonus, self.eps)
            self._store(leaves, p if extra is None else p + extra)
            return
        p = td ** 2 + self.eps
        if extra is not None:
            p = p + extra
        self._store(leaves, p + np.where(is_demo, self.demo_bonus, 0.0))
