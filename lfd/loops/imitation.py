"""The imitation loops: offline behaviour cloning, and DAgger's interactive rounds.

Both train an agent with ``update(BCBatch)`` (lfd/algos/bc.py, bc_rnn.py) on supervised data; the
offline loop stops early on held-out action error, DAgger grows its data by asking the expert
to label the states its own rollouts visit. Metrics' ``step`` counts gradient updates.
"""

from __future__ import annotations

import copy
import time

import numpy as np

from lfd.config import plain
from lfd.envs.make import policy_input
from lfd.loops.base import EVAL_SEED_OFFSET
from lfd.runs.evaluate import evaluate
from lfd.runs.metrics import MeanAccumulator
from lfd.seeding import rng_state


class ImitationLoop:
    """What both imitation loops share: updates, evaluation, logging, checkpoints."""

    def __init__(self, cfg, *, run, agent, policy, normalizer, train_data, eval_env, rng, logger, display):
        self.cfg, self.run, self.agent, self.policy = cfg, run, agent, policy
        self.normalizer, self.data, self.eval_env, self.rng = normalizer, train_data, eval_env, rng
        self.logger, self.display = logger, display
        self.algo = plain(cfg.algo)
        self.updates = 0
        self.t0 = time.perf_counter()
        self.metrics = MeanAccumulator()
        self.last_eval: dict = {}
        self.extra: dict = {}  # per-loop counters that go in every log line

    def wall(self) -> float:
        return time.perf_counter() - self.t0

    def run_updates(self, n: int) -> None:
        for _ in range(n):
            self.metrics.add(self.agent.update(self.data.sample(self.rng, self.algo.batch_size, self.agent.device)))
            self.updates += 1

    def log_train(self, extra: dict | None = None) -> None:
        metrics = {f"train/{k}": v for k, v in self.metrics.pop().items()}
        self.logger.log(self.updates, self.wall(), {**metrics, **self.extra, **(extra or {})})
        self.display.update(self.updates)

    def evaluate(self) -> dict:
        result = evaluate(self.policy, self.eval_env, self.cfg.trainer.eval_episodes,
                          seed=self.cfg.seed + EVAL_SEED_OFFSET)
        metrics = {"eval/return": result["return_mean"], "eval/return_std": result["return_std"],
                   "eval/length": result["length_mean"], **self.extra}
        if result["success_rate"] is not None:
            metrics["eval/success"] = result["success_rate"]
        self.logger.log(self.updates, self.wall(), metrics)
        self.display.update(self.updates, eval_return=result["return_mean"], eval_success=result["success_rate"])
        self.last_eval = {**result, "step": self.updates}
        return self.last_eval

    def save(self) -> None:
        state = {"agent": self.agent.state_dict(), "normalizer": self.normalizer.state_dict(),
                 "rng": rng_state(self.rng), "counters": {"step": self.updates, "updates": self.updates,
                                                          "wall_time": self.wall(), **self.extra}}
        self.run.save_checkpoint(self.updates, state, None)


class OfflineBC(ImitationLoop):
    """Behaviour cloning on a fixed dataset, early-stopped on held-out action error."""

    def __init__(self, cfg, *, holdout=None, **kwargs):
        super().__init__(cfg, **kwargs)
        self.holdout = holdout

    def train(self) -> dict:
        a = self.algo
        best, best_state, bad_checks = float("inf"), None, 0
        while self.updates < a.max_updates:
            self.run_updates(min(a.check_every, a.max_updates - self.updates))
            extra = {}
            if self.holdout is not None:
                error = self.agent.action_error(self.holdout.all(self.agent.device))
                extra["holdout/action_error"] = error
                if error < best:
                    best, best_state, bad_checks = error, copy.deepcopy(self.agent.state_dict()), 0
                else:
                    bad_checks += 1
            self.log_train(extra)
            if a.eval_every and self.updates % a.eval_every < a.check_every and self.updates < a.max_updates:
                self.evaluate()
            if bad_checks >= a.patience:
                break
        if best_state is not None:
            self.agent.load_state_dict(best_state)  # the weights with the lowest held-out error
        self.extra["holdout/best_action_error"] = best if best_state is not None else None
        result = self.evaluate()
        self.save()
        return result


class DAgger(ImitationLoop):
    """Dataset Aggregation (Ross, Gordon, Bagnell 2011).

    Round i rolls out the mixture pi_i = beta_i * expert + (1 - beta_i) * learner (per step, the
    expert's action with probability beta_i), labels every visited state with the expert's action,
    adds those pairs to the data, and trains the learner further on the aggregate.
    """

    def __init__(self, cfg, *, expert, env, spec, **kwargs):
        super().__init__(cfg, **kwargs)
        self.expert, self.env, self.spec = expert, env, spec
        self.extra = {"expert_labels": len(self.data), "dagger/iteration": 0}

    def rollout_and_label(self, beta: float, seed: int) -> None:
        obs, _ = self.env.reset(seed=seed)
        self.policy.reset()
        inputs, labels, done = [], [], False
        while not done:
            expert_action = self.expert.act(obs)
            learner_action = self.policy.act(obs)
            inputs.append(policy_input(obs))
            labels.append(self.spec.to_stored_action(expert_action))
            action = expert_action if self.rng.random() < beta else learner_action
            obs, _, terminated, truncated, _ = self.env.step(action)
            done = terminated or truncated
        self.data.extend(np.stack(inputs), np.stack(labels))
        self.normalizer.update(np.stack(inputs))

    def train(self) -> dict:
        a = self.algo
        self.run_updates(a.max_updates)
        self.log_train()
        self.evaluate()
        seed = self.cfg.seed + 10_000  # rollout episodes: distinct from demo and evaluation seeds
        for i in range(a.iterations):
            beta = a.beta0 * a.beta_decay ** i
            for _ in range(a.episodes_per_iteration):
                self.rollout_and_label(beta, seed)
                seed += 1
            self.extra = {"expert_labels": len(self.data), "dagger/iteration": i + 1, "dagger/beta": beta}
            self.run_updates(a.updates_per_iteration)
            self.log_train()
            self.evaluate()
        self.save()
        return self.last_eval
