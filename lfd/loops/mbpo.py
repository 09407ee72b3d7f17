"""The MBPO loop: the off-policy loop with a model beside the replay (docs/ARCHITECTURE.md, the
model-based seam: "model rollouts into the replay beside the real transitions, the agent unchanged").

:class:`MBPOLoop` is :class:`~lfd.loops.off_policy.OffPolicyLoop` (act, step, store in D_env, SAC's
updates) with one step added before each update phase: fit the model on D_env when it is due, and
branch rollouts into D_model when they are due (lfd/algos/mbpo.py). The sampler it receives is a
:class:`~lfd.algos.mbpo.MixedSampler`, so SAC's ``update(batch)`` is the same call as in algo=sac.

Checkpoints hold the model's weights and the fit/rollout schedule beside SAC's state; D_model is not
saved: a resumed run regenerates it with a round of rollouts from the restored model before its first
update.
"""

from __future__ import annotations

import logging
import math

import torch

from lfd.algos.mbpo import ModelBuffer, model_rollouts, reward_for, rollout_length, termination_for
from lfd.loops.off_policy import OffPolicyLoop

log = logging.getLogger("lfd")


def draws_per_model_row(algo, k: int) -> float:
    """How often SAC draws each model row, on average, while D_model holds it (rollouts of length k): the
    model rows drawn per round over the rows one round writes (with a full buffer a row lives capacity /
    rows-per-round rounds and is drawn with probability 1 / capacity per draw: the capacity cancels). The
    paper's settings give about 6 on InvertedPendulum (10 updates per step, 256 rows, real_ratio 0.05, 100k
    rollouts every 250 steps, k = 1) and 12 on Hopper at k = 1 (20 updates); far more and SAC fits the same
    few model states over and over."""
    drawn_per_round = algo.updates_per_step * algo.batch_size * (1.0 - algo.real_ratio) * algo.rollout_every
    return drawn_per_round / max(algo.rollout_batch * k, 1)


def model_buffer_rows(algo, k: int) -> int:
    """The paper's D_model size at rollout length k: rows of one round (rollout_batch x k) x rounds per epoch x
    epochs kept. MBPO's code resizes D_model whenever k changes, so it always keeps model_retain_epochs epochs."""
    rounds_per_epoch = math.ceil(algo.epoch_length / algo.rollout_every)
    return algo.rollout_batch * k * rounds_per_epoch * algo.model_retain_epochs


def model_buffer_capacity(algo) -> int:
    """The rows D_model allocates: its size at the longest rollouts of the schedule."""
    return model_buffer_rows(algo, max(int(algo.rollout_length[2]), int(algo.rollout_length[3])))


class MBPOLoop(OffPolicyLoop):
    def __init__(self, *args, model, model_buffer: ModelBuffer, **kwargs):
        super().__init__(*args, **kwargs)
        self.model, self.model_buffer = model, model_buffer
        self.terminated_fn, termination = termination_for(self.algo.termination, model.env_id, model.env_kwargs)
        self.reward_fn, model_reward = reward_for(self.algo.reward, model.env_id, model.env_kwargs,
                                                  model.action_low, model.action_high)
        # a known reward: the fits are judged on the state alone (InvertedPendulum's 0 at a termination, which
        # (s, a) cannot predict, would otherwise be most of the held-out error), as PETS does
        model.reward_scored = self.reward_fn is None
        self.next_fit = self.next_rollout = self.algo.learning_starts
        self.generator = torch.Generator().manual_seed(int(cfg_seed(self.cfg)))
        self.rollout_k = rollout_length(self.algo.rollout_length, 0)
        # (dynamics.propagation is PETS' setting: MBPO's rollouts draw an elite per row per step, TS1)
        k_min, k_max = int(self.algo.rollout_length[2]), int(self.algo.rollout_length[3])
        reward = (f"model rows: {model_reward}" if self.reward is None else
                  f"reward={self.cfg.reward.name}'s terms on every batch, the task's for model rows: {model_reward}")
        log.info("mbpo: %s, rolled out TS1; rollouts terminate by %s; reward: %s; "
                 "D_model holds up to %d rows; SAC draws each model row about %.3g times (k=%d%s; the paper: 6-12 at k=1)",
                 model.describe().split(",")[0] + f", {model.elite_count} elites", termination, reward,
                 model_buffer.capacity, draws_per_model_row(self.algo, k_min), k_min,
                 "" if k_max == k_min else f", %.3g at k=%d" % (draws_per_model_row(self.algo, k_max), k_max))

    # ------------------------------------------------------------------------ checkpoint state
    def state_dict(self) -> dict:
        state = super().state_dict()
        state["model"] = self.model.state_dict()
        state["mbpo"] = {"next_fit": torch.tensor(self.next_fit), "next_rollout": torch.tensor(self.next_rollout)}
        return state

    def load_state_dict(self, state: dict, replay: dict | None) -> None:
        super().load_state_dict(state, replay)
        self.model.load_state_dict(state["model"])
        self.next_fit = int(state["mbpo"]["next_fit"])
        # D_model is not in the checkpoint: the next update phase refills it from the restored model
        self.next_rollout = self.counters.step if self.model.fitted else int(state["mbpo"]["next_rollout"])

    # ----------------------------------------------------------------------------------- loop
    def _update(self) -> None:
        if self.counters.step >= self.algo.learning_starts and len(self.storage) > 0:
            self._train_model_if_due()
            self._rollout_if_due()
        super()._update()

    def _real_transitions(self) -> dict:
        """Every transition in D_env, flat (filled rows x envs)."""
        filled = min(self.storage.rows_written, self.storage.rows)
        f = self.storage.fields
        return {k: f[k][:filled].reshape(filled * self.n, *f[k].shape[2:]) for k in ("obs", "action", "reward",
                                                                                        "next_obs")}

    def _train_model_if_due(self) -> None:
        if self.counters.step < self.next_fit:
            return
        data = self._real_transitions()
        metrics = self.model.fit(data["obs"], data["action"], data["reward"], data["next_obs"], self.generator)
        self.update_metrics.add(metrics)
        self.next_fit = self.counters.step + self.algo.model_train_every
        self.next_rollout = min(self.next_rollout, self.counters.step)  # fresh model: fresh rollouts

    def _rollout_if_due(self) -> None:
        if self.counters.step < self.next_rollout or not self.model.fitted:
            return
        self.rollout_k = rollout_length(self.algo.rollout_length, self.counters.step)
        # D_model keeps model_retain_epochs epochs of rollouts of the current length: at k = 1 of a 1-to-15
        # schedule, the k_max-sized ring would hold 15 epochs of rows from older models and policies
        self.model_buffer.set_keep(model_buffer_rows(self.algo, self.rollout_k))
        rows, envs = self.storage.sample_rows(self.rng, self.algo.rollout_batch)
        start = torch.from_numpy(self.storage.fields["obs"][rows % self.storage.rows, envs].reshape(len(rows), -1))

        def act(obs: torch.Tensor) -> torch.Tensor:  # SAC's stochastic policy, as it acts in the env
            return self.agent.act(obs.to(self.agent.device)).cpu()

        out = model_rollouts(self.model, act, start, self.rollout_k, self.terminated_fn, self.generator,
                             self.reward_fn)
        self.model_buffer.add(out)
        self.next_rollout = self.counters.step + self.algo.rollout_every
        self.update_metrics.add({"rollout_length": self.rollout_k, "rollout_mean_length": out["mean_length"],
                                 "model_rollout_rows": len(out["obs"])})

    def policy_rows(self, n: int):
        """Real transitions only: a discriminator (reward=imitation|mix) learns what the policy does in the env,
        not what the model predicts it would."""
        return self.sampler.real.sample(n)

    def _learn(self, batch) -> None:
        super()._learn(batch)
        self.update_metrics.add({"model_share": self.sampler.model_share,
                                 "model_buffer_size": len(self.model_buffer)})


def cfg_seed(cfg) -> int:
    return cfg.seed + 10_007  # the model's own stream: its splits and samples do not shift the env's rng
