"""The reward a policy learns from, summed in one place: r = sum_i w_i * term_i.

The terms are ``task`` (the env's reward), ``imitation`` (an adversary's reward,
:class:`lfd.rewards.adversarial.term.AdversarialTerm`), weighted ``1 - lam`` and ``lam``
(Zhu et al. 2018: r = lam r_imitation + (1 - lam) r_task), and ``intrinsic`` (an exploration
bonus, :class:`lfd.rewards.intrinsic.term.IntrinsicTerm`), weighted ``reward.bonus_weight``. A term
provides ``score(rows)``, ``train_on_rollout(rows, agent)``, ``maybe_update(step, sample, agent)``,
``state_dict``, and optionally ``observe(rows, done)`` (every env step's new transitions) and
``collect(next_obs, info, done) -> {field: values}`` with ``collects = (field, ...)``: a reward fixed
when the transition is collected (reward=video's, which depends on the episode's progress); the
loops keep it with the transition and hand it back in the rows ``score`` reads.
A term with weight 0 is not added at all, so lam = 0 and lam = 1 give the pure rewards exactly.
With ``normalize``, each term is divided by its running standard deviation before the sum (an
exploration bonus normalises itself, by its discounted return's std).
"""

from __future__ import annotations

import numpy as np
import torch

from lfd.rewards.adversarial.term import batch_rows


class RunningScale:
    """Running mean and variance of a scalar stream (Chan's parallel update); ``scale(x) = x / std``.

    With ``window`` > 0 the count stops growing at ``window`` samples, so older samples fade
    geometrically: an exploration bonus's first, untrained errors must not set its scale for good
    (lfd.rewards.intrinsic.term). 0 keeps the whole stream (the reward mix's per-term scales)."""

    def __init__(self, window: int = 0):
        self.count, self.mean, self.var = 0.0, 0.0, 1.0
        self.window = window

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x).ravel()
        n = x.size
        if n == 0:
            return
        total = self.count + n
        delta = float(x.mean()) - self.mean
        self.mean += delta * n / total
        self.var = (self.var * self.count + float(x.var()) * n + delta**2 * self.count * n / total) / total
        self.count = min(total, self.window) if self.window else total

    def scale(self, x):
        return x / max(np.sqrt(self.var), 1e-8)

    @property
    def std(self) -> float:
        return float(np.sqrt(max(self.var, 1e-8)))

    def state_dict(self) -> dict:
        return {"stats": torch.tensor([self.count, self.mean, self.var], dtype=torch.float64)}

    def load_state_dict(self, state: dict) -> None:
        self.count, self.mean, self.var = (float(v) for v in state["stats"])


class RewardMix:
    def __init__(self, terms: dict, weights: dict[str, float], normalize: bool, device):
        self.terms, self.weights, self.normalize, self.device = terms, weights, normalize, device
        self.scales = {name: RunningScale() for name in weights}
        self.self_normalised: set[str] = set()  # terms that scale themselves (exploration bonuses)

    def add_term(self, name: str, term, weight: float, self_normalised: bool = False) -> None:
        """One more term, e.g. an exploration bonus beside the task and imitation terms."""
        self.terms[name], self.weights[name] = term, weight
        self.scales[name] = RunningScale()
        if self_normalised:
            self.self_normalised.add(name)

    def total(self, task: np.ndarray, scored: dict[str, np.ndarray]) -> tuple[np.ndarray, dict]:
        """sum_i w_i term_i, and each term's mean (``reward/<term>``) and the total's."""
        values = {"task": np.asarray(task, dtype=np.float64), **scored}
        metrics = {f"reward/{name}": float(x.mean()) for name, x in values.items()}
        total = np.zeros_like(values["task"])
        for name, weight in self.weights.items():
            if weight == 0.0:
                continue
            x = values[name]
            if self.normalize and name not in self.self_normalised:
                self.scales[name].update(x)
                x = self.scales[name].scale(x)
            total = total + (x if weight == 1.0 else weight * x)
        metrics["reward/total"] = float(total.mean())
        return total.astype(np.float32), metrics

    def _score(self, rows: dict, agent) -> tuple[dict, dict]:
        scored, metrics = {}, {}
        for name, term in self.terms.items():
            scored[name], term_metrics = term.score(term.with_log_pi(rows, agent))
            metrics.update(term_metrics)
        return scored, metrics

    def observe(self, obs, action, next_obs, terminated, done) -> None:
        """Every env step's new transitions (policy inputs, arrays over envs), for terms that count or
        remember what was visited (exploration bonuses); the others ignore them."""
        watching = [t for t in self.terms.values() if hasattr(t, "observe")]
        if not watching:
            return
        rows = {k: torch.as_tensor(np.asarray(v, dtype=np.float32), device=self.device)
                for k, v in (("obs", obs), ("action", action), ("next_obs", next_obs), ("terminated", terminated))}
        rows["action"] = rows["action"].reshape(rows["obs"].shape[0], -1)
        for term in watching:
            term.observe(rows, np.asarray(done))

    @property
    def collected_fields(self) -> tuple:
        """The per-transition fields the terms' ``collect`` fill (replay and rollouts keep them)."""
        return tuple(f for t in self.terms.values() for f in getattr(t, "collects", ()))

    def collect(self, next_obs, info: dict, done) -> dict:
        """Every env step, before the transitions are stored: the values the terms fix now, per env
        (``next_obs`` raw, the final observation where an episode ended; ``info`` the vector env's)."""
        out = {}
        for term in self.terms.values():
            if hasattr(term, "collect"):
                out.update(term.collect(next_obs, info, np.asarray(done)))
        return out

    # --------------------------------------------------------------------- on-policy seam
    def on_rollout(self, rollout, agent) -> tuple[np.ndarray, dict]:
        """Score this rollout and train each learning term on it. A discriminator is trained first and then
        scores (Ho & Ermon 2016, Algorithm 1); a novelty bonus scores first (``scores_before_training``), as the
        rollout's states were when visited (Burda et al. 2018): trained on them first, it would have learnt the
        novelty away (a novel-to-familiar bonus ratio of 3.2 fell to 0.9 after one rollout's updates)."""
        rows = {k: torch.as_tensor(rollout.flat(k), device=self.device)
                for k in ("obs", "action", "next_obs", "terminated")}
        for name, values in rollout.collected.items():  # fixed at collection (reward=video)
            rows[name] = torch.as_tensor(values.reshape(-1), device=self.device)
        if any(t.needs_log_prob for t in self.terms.values()):  # sampled by this policy: no need to recompute it
            rows["log_pi"] = torch.as_tensor(rollout.flat("log_prob"), device=self.device)
        metrics, scored, score_metrics = {}, {}, {}
        for name, term in self.terms.items():
            first = getattr(term, "scores_before_training", False)
            if not first:
                metrics.update(term.train_on_rollout(rows, agent))
            scored[name], term_metrics = term.score(term.with_log_pi(rows, agent))
            score_metrics.update(term_metrics)
            if first:
                metrics.update(term.train_on_rollout(rows, agent))
        shape = rollout.task_reward.shape
        total, reward_metrics = self.total(rollout.task_reward, {k: v.reshape(shape) for k, v in scored.items()})
        if "intrinsic" in scored and self.weights["intrinsic"] != 0.0:  # for a separate intrinsic value head:
            # the bonus's part of the total as summed there (it normalises itself, so it is only weighted)
            rollout.intrinsic_reward = (self.weights["intrinsic"] * scored["intrinsic"].reshape(shape)).astype(np.float32)
        return total, {**metrics, **score_metrics, **reward_metrics}

    # -------------------------------------------------------------------- off-policy seam
    def rescore(self, batch, agent):
        """The batch with its reward replaced by the mixed reward of its transitions."""
        scored, score_metrics = self._score(batch_rows(batch), agent)
        total, metrics = self.total(batch.reward.cpu().numpy(), scored)
        batch.reward = torch.as_tensor(total, device=batch.reward.device)
        return batch, {**score_metrics, **metrics}

    def maybe_update(self, step: int, sample, agent) -> dict:
        metrics = {}
        for term in self.terms.values():
            metrics.update(term.maybe_update(step, sample, agent))
        return metrics

    def state_dict(self) -> dict:
        return {"terms": {k: t.state_dict() for k, t in self.terms.items()},
                "scales": {k: s.state_dict() for k, s in self.scales.items()}}

    def load_state_dict(self, state: dict) -> None:
        for name, term in self.terms.items():
            term.load_state_dict(state["terms"][name])
        for name, scale in self.scales.items():
            if name in state["scales"]:
                scale.load_state_dict(state["scales"][name])
