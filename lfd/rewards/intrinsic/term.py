"""The exploration-bonus reward term: one bonus (RND, ICM, ...), its normalisation and its training schedule.

A bonus is a small object with

- ``reward(rows) -> Tensor``: its raw novelty per row (no gradient), read from ``rows["obs"]``,
  ``rows["action"]`` and ``rows["next_obs"]`` (the state part only: goals are not novelty);
- ``update(rows) -> metrics``: one training step on a minibatch of rows;
- optionally ``observe(rows, done)``: called on every env step's new transitions (counts, memories,
  running statistics); it may return those rows' raw bonuses as it scored them (a count bonus has
  just hashed them), which saves scoring them again for the normaliser;
- ``state_dict`` / ``load_state_dict`` for checkpoints.

:class:`IntrinsicTerm` plugs it into :class:`lfd.rewards.mix.RewardMix` like the adversarial term:
on-policy it trains on each rollout and scores it; off-policy it trains on replay every
``update_every`` env steps and rescores every sampled batch, so old transitions carry today's
novelty. Normalisation (Burda et al. 2018): on every env step the new transitions' raw bonuses
extend a per-env discounted intrinsic return that runs across episode ends (non-episodic), and the
bonus is divided by that return's running standard deviation (over the last ``normalize_window``
returns), so ``reward.bonus_weight`` means about the same for every bonus and every env.
"""

from __future__ import annotations

import numpy as np
import torch

from lfd.rewards.adversarial.term import batch_rows
from lfd.rewards.mix import RunningScale


class IntrinsicTerm:
    needs_log_prob = False
    # on-policy: a rollout is scored by the bonus as it was while the rollout was collected, then trained on
    # (RewardMix.on_rollout); the normaliser's returns were extended with those same values in observe()
    scores_before_training = True

    def __init__(self, bonus, icfg, num_envs: int, state_dim: int, device, seed: int):
        self.bonus, self.icfg, self.device, self.state_dim = bonus, icfg, device, state_dim
        self.generator = torch.Generator().manual_seed(seed + 7)  # minibatch draws, apart from the agent's
        self.discounted = np.zeros(num_envs, np.float64)  # per-env running intrinsic return
        self.return_moments = RunningScale(icfg.normalize_window)
        self.last_update_step = 0

    def states(self, rows: dict) -> dict:
        """The rows a bonus reads: observations without the desired goal that goal envs append."""
        d = self.state_dim
        return {"obs": rows["obs"][:, :d], "next_obs": rows["next_obs"][:, :d], "action": rows["action"],
                "terminated": rows["terminated"]}

    def with_log_pi(self, rows: dict, agent) -> dict:
        return rows

    # ------------------------------------------------------------------------------ scoring
    def score(self, rows: dict) -> tuple[np.ndarray, dict]:
        raw = self.bonus.reward(self.states(rows)).cpu().numpy().astype(np.float64)
        scale = self.return_moments.std if self.icfg.normalize and self.return_moments.count > 0 else 1.0
        return raw / scale, {"reward/intrinsic_raw": float(raw.mean()), "reward/intrinsic_scale": scale}

    def observe(self, rows: dict, done: np.ndarray) -> None:
        """Every env step: let the bonus see its new transitions, and extend the discounted return."""
        rows = self.states(rows)
        scored = self.bonus.observe(rows, done) if hasattr(self.bonus, "observe") else None
        if self.icfg.normalize:
            raw = (self.bonus.reward(rows) if scored is None else scored).cpu().numpy().astype(np.float64)
            self.discounted = self.discounted * self.icfg.gamma + raw
            self.return_moments.update(self.discounted)

    # ----------------------------------------------------------------------------- training
    def train_on_rollout(self, rows: dict, agent) -> dict:
        n = rows["obs"].shape[0]
        steps = max(self.icfg.updates, round(self.icfg.updates * n / self.icfg.update_every))
        return self._train(self.states(rows), steps)

    def maybe_update(self, step: int, sample, agent) -> dict:
        if step - self.last_update_step < self.icfg.update_every:
            return {}
        self.last_update_step = step
        batch = sample(self.icfg.batch_size * self.icfg.updates)
        rows = batch_rows(batch)
        if batch.demo is not None:  # demo rows were not visited by this agent: they are not its experience
            keep = batch.demo == 0
            rows = {k: v[keep] for k, v in rows.items()}
        return self._train(self.states(rows), self.icfg.updates)

    def _train(self, rows: dict, steps: int) -> dict:
        n = rows["obs"].shape[0]
        if n == 0:
            return {}
        size = min(self.icfg.batch_size, n)
        sums: dict[str, float] = {}
        for _ in range(steps):
            idx = torch.randint(0, n, (size,), generator=self.generator).to(rows["obs"].device)
            for k, v in self.bonus.update({k: v[idx] for k, v in rows.items()}).items():
                sums[f"intrinsic/{k}"] = sums.get(f"intrinsic/{k}", 0.0) + v
        return {k: v / steps for k, v in sums.items()}

    # --------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        return {"bonus": self.bonus.state_dict(), "generator": self.generator.get_state(),
                "discounted": torch.from_numpy(self.discounted.copy()), "moments": self.return_moments.state_dict(),
                "last_update_step": torch.tensor(self.last_update_step)}

    def load_state_dict(self, state: dict) -> None:
        self.bonus.load_state_dict(state["bonus"])
        self.generator.set_state(state["generator"])
        self.discounted = state["discounted"].numpy().astype(np.float64).copy()
        self.return_moments.load_state_dict(state["moments"])
        self.last_update_step = int(state["last_update_step"])
