"""The reward a policy learns from: ``lam * r_imitation + (1 - lam) * r_task`` (Zhu et al. 2018).

``reward=task`` is the env's reward untouched (no RewardFunction at all). ``imitation`` (lam = 1)
and ``mix`` (lam in [0, 1]) add a discriminator trained against the demos while the policy
learns: GAIL's or AIRL's, as ``algo.adversary`` says. ``learned`` freezes the reward a finished
GAIL or AIRL run learned and retrains a fresh policy on it. With ``reward.normalize``, each term
is divided by its running standard deviation before mixing, so lam weighs terms of equal scale.

Works for both loop families: the on-policy loop scores each rollout after updating the
discriminator on it; the off-policy loop rescores every sampled batch (old transitions get the
current discriminator's reward) and updates the discriminator every ``update_every`` env steps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from lfd.config import plain
from lfd.errors import LfdError, one_of

REWARDS = ("task", "imitation", "mix", "learned")
ADVERSARIES = ("gail", "airl", "gcl")


class RunningScale:
    """Running variance of a scalar stream (Chan's update); ``scale(x) = x / std``."""

    def __init__(self):
        self.count, self.mean, self.var = 0.0, 0.0, 1.0

    def update(self, x: np.ndarray) -> None:
        n = x.size
        if n == 0:
            return
        total = self.count + n
        delta = float(x.mean()) - self.mean
        self.mean += delta * n / total
        self.var = (self.var * self.count + float(x.var()) * n + delta**2 * self.count * n / total) / total
        self.count = total

    def scale(self, x):
        return x / max(np.sqrt(self.var), 1e-8)

    def state_dict(self) -> dict:
        return {"stats": torch.tensor([self.count, self.mean, self.var], dtype=torch.float64)}

    def load_state_dict(self, state: dict) -> None:
        self.count, self.mean, self.var = (float(v) for v in state["stats"])


def make_adversary(kind: str, dcfg, spec, device, gamma: float):
    from lfd.algos.airl import AIRLDiscriminator
    from lfd.algos.gail import GAILDiscriminator
    from lfd.algos.gcl import GCLCost

    if kind not in ADVERSARIES:
        raise one_of("algo.adversary", kind, ADVERSARIES)
    dcfg = plain(dcfg)
    return {"gail": GAILDiscriminator, "airl": AIRLDiscriminator, "gcl": GCLCost}[kind](dcfg, spec, device, gamma)


class RewardFunction:
    def __init__(self, cfg, term, lam: float, learn: bool, expert: dict | None, device, seed: int, gamma: float):
        cfg = plain(cfg)
        self.cfg, self.term, self.lam, self.learn, self.expert = cfg, term, lam, learn, expert
        self.gamma = gamma
        self.device = device
        self.dcfg = cfg.discriminator
        self.scales = {"task": RunningScale(), "imitation": RunningScale()}
        self.generator = torch.Generator().manual_seed(seed)
        self.last_update_step = 0

    # ----------------------------------------------------------------------------- scoring
    def combine(self, task: np.ndarray, imitation: np.ndarray) -> tuple[np.ndarray, dict]:
        metrics = {"reward/task": float(task.mean()), "reward/imitation": float(imitation.mean())}
        terms = {"task": task, "imitation": imitation}
        if self.cfg.normalize:
            for name, x in terms.items():
                self.scales[name].update(x)
                terms[name] = self.scales[name].scale(x)
        if self.lam == 1.0:  # exactly the imitation term (no 0 * task rounding)
            total = terms["imitation"]
        elif self.lam == 0.0:
            total = terms["task"]
        else:
            total = self.lam * terms["imitation"] + (1.0 - self.lam) * terms["task"]
        metrics["reward/total"] = float(total.mean())
        return total.astype(np.float32), metrics

    def _score(self, rows: dict) -> tuple[np.ndarray, dict]:
        """The imitation term per row; a terminated row also gets the absorbing state's value,
        gamma r_abs / (1 - gamma), in place of the 0 that follows an episode's end."""
        fn = self.term.reward if self.learn else self.term.learned_reward
        reward = fn(rows).cpu().numpy()
        if not self.term.absorbing:
            return reward, {}
        r_abs = self.term.absorbing_reward(learned=not self.learn)
        reward = reward + self.gamma * rows["terminated"].cpu().numpy() * r_abs / (1.0 - self.gamma)
        return reward, {"reward/absorbing": r_abs}

    def _with_log_pi(self, rows: dict, agent) -> dict:
        if self.term.needs_log_prob:
            with torch.no_grad():
                rows["log_pi"] = agent.log_prob(rows["obs"], rows["action"])
        return rows

    # --------------------------------------------------------------------- on-policy seam
    def on_rollout(self, rollout, agent) -> tuple[np.ndarray, dict]:
        """Update the discriminator on this rollout against the demos, then score the rollout."""
        rows = {k: torch.as_tensor(rollout.flat(k), device=self.device)
                for k in ("obs", "action", "next_obs", "terminated")}
        if self.term.needs_log_prob:  # sampled by this policy and normaliser: no need to recompute it
            rows["log_pi"] = torch.as_tensor(rollout.flat("log_prob"), device=self.device)
        # The same discriminator steps per env step as off-policy: updates per update_every steps.
        steps = max(self.dcfg.updates, round(self.dcfg.updates * rows["obs"].shape[0] / self.dcfg.update_every))
        metrics = self._train(rows, agent, steps) if self.learn else {}
        imitation, score_metrics = self._score(rows)
        total, reward_metrics = self.combine(rollout.task_reward, imitation.reshape(rollout.task_reward.shape))
        return total, {**metrics, **score_metrics, **reward_metrics}

    # -------------------------------------------------------------------- off-policy seam
    @staticmethod
    def _batch_rows(batch) -> dict:
        return {"obs": batch.obs, "action": batch.action, "next_obs": batch.next_obs, "terminated": batch.terminated}

    def relabel(self, batch, agent):
        """The batch with its reward replaced by the mixed reward of its transitions."""
        rows = self._with_log_pi(self._batch_rows(batch), agent)
        imitation, score_metrics = self._score(rows)
        total, metrics = self.combine(batch.reward.cpu().numpy(), imitation)
        batch.reward = torch.as_tensor(total, device=batch.reward.device)
        return batch, {**score_metrics, **metrics}

    def maybe_update(self, step: int, sample, agent) -> dict:
        """Every ``update_every`` env steps: ``updates`` discriminator steps on replay against the demos."""
        if not self.learn or step - self.last_update_step < self.dcfg.update_every:
            return {}
        self.last_update_step = step
        batch = sample(self.dcfg.batch_size * self.dcfg.updates)
        rows = self._batch_rows(batch)
        if batch.demo is not None:  # demo rows mixed into replay batches are not the policy's
            keep = batch.demo == 0
            rows = {k: v[keep] for k, v in rows.items()}
        return self._train(self._with_log_pi(rows, agent), agent)

    # ----------------------------------------------------------------------------- training
    def _train(self, policy_rows: dict, agent, steps: int | None = None) -> dict:
        """``steps`` (default ``updates``) discriminator steps, each on a minibatch of policy rows
        and one of demo rows."""
        steps = steps or self.dcfg.updates
        n_policy, n_expert = policy_rows["obs"].shape[0], self.expert["obs"].shape[0]
        size = min(self.dcfg.batch_size, n_policy)  # as many policy rows as demo rows (the gradient penalty pairs them)
        sums: dict[str, float] = {}
        for _ in range(steps):
            ip = torch.randint(0, n_policy, (size,), generator=self.generator)
            ie = torch.randint(0, n_expert, (size,), generator=self.generator)
            expert = {k: v[ie] for k, v in self.expert.items()}
            expert = self._with_log_pi(expert, agent)
            for k, v in self.term.update({k: v[ip] for k, v in policy_rows.items()}, expert).items():
                sums[k] = sums.get(k, 0.0) + v
        return {k: v / steps for k, v in sums.items()}

    def state_dict(self) -> dict:
        return {"term": self.term.state_dict(), "scales": {k: s.state_dict() for k, s in self.scales.items()},
                "generator": self.generator.get_state(), "last_update_step": torch.tensor(self.last_update_step)}

    def load_state_dict(self, state: dict) -> None:
        self.term.load_state_dict(state["term"])
        for k, s in self.scales.items():
            s.load_state_dict(state["scales"][k])
        self.generator.set_state(state["generator"])
        self.last_update_step = int(state["last_update_step"])


def check_reward_config(cfg) -> None:
    """One-line errors for reward settings that cannot work (before any env step)."""
    rcfg = cfg.reward
    if rcfg.name not in REWARDS:
        raise one_of("reward", rcfg.name, REWARDS)
    if not 0.0 <= rcfg.lam <= 1.0:
        raise LfdError(f"reward.lam must be in [0, 1], got {rcfg.lam}")
    if rcfg.name in ("imitation", "mix") and not cfg.demos.dataset:
        raise LfdError(f"reward={rcfg.name} trains a discriminator against demonstrations: give demos=<dataset id> "
                       "(make one with `lfd demos collect`)")
    if rcfg.name == "learned" and not rcfg.path:
        raise LfdError("reward=learned needs reward.path=<a finished gail or airl run directory>")
    if rcfg.discriminator.reward_form not in ("gail", "log_d"):
        raise one_of("reward.discriminator.reward_form", rcfg.discriminator.reward_form, ("gail", "log_d"))


def build_reward(cfg, spec, demos, device) -> RewardFunction | None:
    """The run's RewardFunction, or None for the env's own reward."""
    rcfg = cfg.reward
    gamma = cfg.algo.gamma
    if rcfg.name == "task":
        return None
    if rcfg.name == "learned":
        return load_learned_reward(Path(rcfg.path), cfg, spec, device)
    kind = getattr(cfg.algo, "adversary", "gail")
    term = make_adversary(kind, rcfg.discriminator, spec, device, gamma)
    lam = 1.0 if rcfg.name == "imitation" else float(rcfg.lam)
    return RewardFunction(rcfg, term, lam, True, demos.tensors(spec, device), device, cfg.seed, gamma)


def load_learned_reward(path: Path, cfg, spec, device) -> RewardFunction:
    """The frozen reward of a finished (or checkpointed) GAIL/AIRL run, for reward=learned."""
    from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

    from omegaconf import OmegaConf

    ckpt = resolve_checkpoint(path)
    state, meta, _ = load_checkpoint(ckpt)
    if "reward" not in state or "config" not in meta:
        raise LfdError(f"reward.path={path}: {ckpt} holds no learned reward (train one with algo=gail or algo=airl)")
    source = OmegaConf.create(meta["config"])
    if (meta.get("obs_dim"), meta.get("act_dim")) != (spec.obs_dim, spec.act_dim):
        raise LfdError(f"reward.path={path} was learned on {source.env.id} (obs {meta.get('obs_dim')}, actions "
                       f"{meta.get('act_dim')}); this env has obs {spec.obs_dim}, actions {spec.act_dim}")
    kind = getattr(source.algo, "adversary", "gail")
    term = make_adversary(kind, source.reward.discriminator, spec, device, source.algo.gamma)
    try:
        term.load_state_dict(state["reward"]["term"])
    except (RuntimeError, KeyError) as exc:  # e.g. an AIRL reward saved before its nets took the absorbing indicator
        raise LfdError(f"reward.path={path}: the learned reward in {ckpt} does not fit this lfd's {kind} networks "
                       f"({str(exc).splitlines()[0][:120]}); retrain it") from None
    return RewardFunction(cfg.reward, term, 1.0, False, None, device, cfg.seed, cfg.algo.gamma)
