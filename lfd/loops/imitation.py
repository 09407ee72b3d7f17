"""The imitation loops: offline behaviour cloning, and DAgger's interactive rounds.

Both train an agent with ``update(BCBatch)`` (lfd/algos/bc.py, bc_rnn.py) on supervised data; the
offline loop stops early on held-out action error, DAgger grows its data by asking the expert
to label the states its own rollouts visit. Their budget is ``trainer.total_steps`` and their
evaluation schedule ``trainer.eval_every``, both counted in gradient updates: the metrics'
``step`` counts updates here.
"""

from __future__ import annotations

import copy
import signal
import time

import numpy as np

from lfd.envs.episode import run_episode
from lfd.envs.make import policy_input
from lfd.loops.base import STOP_SIGNALS, evaluate_and_log, handling
from lfd.loops.guard import check_metrics, check_state
from lfd.runs.metrics import MeanAccumulator
from lfd.seeding import rng_state


class ImitationLoop:
    """What both imitation loops share: updates, the evaluation schedule, logging, checkpoints."""

    def __init__(self, cfg, *, run, agent, policy, normalizer, train_data, eval_env, rng, logger, display):
        self.cfg, self.run, self.agent, self.policy = cfg, run, agent, policy
        self.normalizer, self.data, self.eval_env, self.rng = normalizer, train_data, eval_env, rng
        self.logger, self.display = logger, display
        self.algo, self.total = cfg.algo, cfg.trainer.total_steps
        self.updates = 0
        self.next_eval = _next_eval(0, cfg.trainer.eval_every)
        self.t0 = time.perf_counter()
        self.metrics = MeanAccumulator()
        self.last_eval: dict = {}
        self.extra: dict = {}  # per-loop counters that go in every log line

    def wall(self) -> float:
        return time.perf_counter() - self.t0

    @property
    def step(self) -> int:
        return self.updates

    def train(self) -> dict:
        """``_train``, with SIGTERM (a scheduler's preemption) and SIGHUP (a closed terminal) ending it like
        Ctrl-C does: these runs are short and not resumable, so they stop at once and the run is recorded
        as interrupted."""
        with handling([s for s in STOP_SIGNALS if s != signal.SIGINT], _raise_interrupt):
            return self._train()

    def _train(self) -> dict:
        raise NotImplementedError

    def run_updates(self, n: int) -> None:
        """Up to ``n`` updates (never past the budget), evaluating whenever the schedule says so."""
        for _ in range(min(n, self.total - self.updates)):
            self.metrics.add(self.agent.update(self.data.sample(self.rng, self.algo.batch_size, self.agent.device)))
            self.updates += 1
            if self.updates >= self.next_eval and self.updates < self.total:
                self.evaluate()
                self.next_eval = _next_eval(self.updates, self.cfg.trainer.eval_every)

    def log_train(self, extra: dict | None = None) -> None:
        metrics = {f"train/{k}": v for k, v in self.metrics.pop().items()}
        check_metrics(metrics, self.updates)
        check_state(self.agent.state_dict(), self.updates)
        self.logger.log(self.updates, self.wall(), {**metrics, **self.extra, **(extra or {})})
        self.display.update(self.updates)

    def evaluate(self, force: bool = False) -> dict:
        if not force and self.last_eval.get("step") == self.updates:  # the schedule already evaluated these weights
            return self.last_eval
        check_state(self.agent.state_dict(), self.updates)  # no NaN actions into the eval env
        self.last_eval = evaluate_and_log(self.policy, self.eval_env, self.cfg, self.updates, self.wall(),
                                          self.logger, self.display, self.extra)
        return self.last_eval

    def save(self) -> None:
        state = {"agent": self.agent.state_dict(), "normalizer": self.normalizer.state_dict(),
                 "rng": rng_state(self.rng), "counters": {"step": self.updates, "updates": self.updates,
                                                          "wall_time": self.wall(), **self.extra}}
        check_state(state, self.updates)  # never a non-finite checkpoint
        self.run.save_checkpoint(self.updates, state, None)


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _next_eval(updates: int, every: int) -> float:
    return float("inf") if every <= 0 else (updates // every + 1) * every


class OfflineBCLoop(ImitationLoop):
    """Behaviour cloning on a fixed dataset, early-stopped on held-out action error."""

    def __init__(self, cfg, *, holdout=None, **kwargs):
        super().__init__(cfg, **kwargs)
        self.holdout = holdout

    def _train(self) -> dict:
        a = self.algo
        best, best_state, bad_checks = float("inf"), None, 0
        while self.updates < self.total:
            self.run_updates(a.check_every)
            extra = {}
            if self.holdout is not None:
                error = self.agent.action_error(self.holdout.all(self.agent.device))
                extra["holdout/action_error"] = error
                if error < best:
                    best, best_state, bad_checks = error, copy.deepcopy(self.agent.state_dict()), 0
                else:
                    bad_checks += 1
            self.log_train(extra)
            if bad_checks >= a.patience:
                break
        if best_state is not None:
            self.agent.load_state_dict(best_state)  # the weights with the lowest held-out error
        self.extra["holdout/best_action_error"] = best if best_state is not None else None
        result = self.evaluate(force=True)  # the kept weights may not be the ones last evaluated
        self.save()
        return result


class DAggerLoop(ImitationLoop):
    """Dataset Aggregation (Ross, Gordon, Bagnell 2011).

    Round i rolls out the mixture pi_i = beta_i * expert + (1 - beta_i) * learner (per step, the
    expert's action with probability beta_i), labels every visited state with the expert's action,
    adds those pairs to the data, and trains the learner further on the aggregate. Rounds go on
    until ``trainer.total_steps`` updates are spent.
    """

    def __init__(self, cfg, *, expert, env, spec, **kwargs):
        super().__init__(cfg, **kwargs)
        self.expert, self.env, self.spec = expert, env, spec
        self.extra = {"expert_labels": len(self.data), "dagger/iteration": 0}

    def rollout_and_label(self, beta: float, seed: int) -> None:
        labels = []

        def mixture(obs):
            expert_action = self.expert.act(obs)
            learner_action = self.policy.act(obs)
            labels.append(self.spec.to_stored_action(expert_action))
            return expert_action if self.rng.random() < beta else learner_action

        episode = run_episode(self.env, mixture, seed, reset=self.policy.reset)
        inputs = np.stack([policy_input(obs) for obs in episode.observations[:-1]])
        self.data.extend(inputs, np.stack(labels))
        self.normalizer.update(inputs)

    def _train(self) -> dict:
        a = self.algo
        self.run_updates(a.initial_updates)
        self.log_train()
        self.evaluate()
        seed = self.cfg.seed + 10_000  # rollout episodes: distinct from demo and evaluation seeds
        i = 0
        while self.updates < self.total:
            beta = a.beta0 * a.beta_decay ** i
            for _ in range(a.episodes_per_iteration):
                self.rollout_and_label(beta, seed)
                seed += 1
            i += 1
            self.extra = {"expert_labels": len(self.data), "dagger/iteration": i, "dagger/beta": beta}
            self.run_updates(a.updates_per_iteration)
            self.log_train()
            self.evaluate()
        self.save()
        return self.last_eval
