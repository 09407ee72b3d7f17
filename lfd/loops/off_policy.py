"""The off-policy loop, written once for every replay-based algorithm (SAC, TD3, DDPG, +HER).

Each iteration steps all ``num_envs`` envs once, writes the transitions to replay, and runs as many
gradient updates as ``algo.updates_per_step`` asks for. The agent only provides ``act`` and
``update(batch) -> metrics``; the sampler decides what a batch is (uniform, HER, later demo mixes
and priorities). Logging, evaluation and checkpoints happen on env-step thresholds.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from lfd.envs.make import EnvSpec, policy_input
from lfd.errors import LfdError
from lfd.runs.evaluate import evaluate
from lfd.runs.metrics import MeanAccumulator
from lfd.seeding import rng_state, set_rng_state

EVAL_SEED_OFFSET = 1_000_000  # evaluation episodes never share seeds with training episodes


class Interrupted(LfdError):
    """Ctrl-C: the loop stopped at a consistent point and saved a checkpoint."""


@dataclass
class Counters:
    """Everything about the loop's progress that a checkpoint must carry."""

    step: int = 0  # env steps, all envs counted
    updates: int = 0
    episodes: int = 0
    wall_time: float = 0.0  # seconds of training, summed over resumes
    update_debt: float = 0.0  # fractional updates owed (updates_per_step need not be an integer)

    def state_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class EpisodeStats:
    """Returns, lengths and successes of the training episodes finished since the last log line."""

    returns: list = field(default_factory=list)
    lengths: list = field(default_factory=list)
    successes: list = field(default_factory=list)

    def pop(self) -> dict:
        out = {}
        if self.returns:
            out = {"train/episode_return": float(np.mean(self.returns)),
                   "train/episode_length": float(np.mean(self.lengths))}
        if self.successes:
            out["train/success"] = float(np.mean(self.successes))
        self.returns, self.lengths, self.successes = [], [], []
        return out


class OffPolicyTrainer:
    def __init__(self, cfg, run, envs, eval_env, spec: EnvSpec, agent, policy, normalizer, storage,
                 sampler, rng: np.random.Generator, logger, display, demo_resets=None):
        self.cfg, self.run, self.envs, self.eval_env, self.spec = cfg, run, envs, eval_env, spec
        self.agent, self.policy, self.normalizer = agent, policy, normalizer
        self.storage, self.sampler, self.rng = storage, sampler, rng
        self.logger, self.display = logger, display
        self.algo, self.trainer = cfg.algo, cfg.trainer
        self.n = envs.num_envs
        self.overlap = hasattr(envs, "step_async")  # AsyncVectorEnv: simulate while updating
        self.counters = Counters()
        self.episode_stats = EpisodeStats()
        self.update_metrics = MeanAccumulator()
        self.stop_requested = False
        self.last_eval: dict = {}
        self.demo_resets = demo_resets

    # ------------------------------------------------------------------------ checkpoint state
    def state_dict(self) -> dict:
        return {"agent": self.agent.state_dict(), "normalizer": self.normalizer.state_dict(),
                "rng": rng_state(self.rng), "counters": self.counters.state_dict()}

    def load_state_dict(self, state: dict, replay: dict | None) -> None:
        self.agent.load_state_dict(state["agent"])
        self.normalizer.load_state_dict(state["normalizer"])
        set_rng_state(self.rng, state["rng"])
        self.counters = Counters(**{k: type(getattr(Counters(), k))(v) for k, v in state["counters"].items()})
        if replay is not None:
            self.storage.load_state_dict(replay)
            # Episodes running at the checkpoint are not continued (env state is not saved):
            # they end here, without a terminal flag, so their values still bootstrap.
            self.storage.close_episodes()

    def save(self) -> None:
        replay = self.storage.state_dict() if self.trainer.save_replay else None
        self.run.save_checkpoint(self.counters.step, self.state_dict(), replay)

    # ----------------------------------------------------------------------------------- loop
    def train(self) -> dict:
        total = self.trainer.total_steps
        next_log = _next_multiple(self.counters.step, self.trainer.log_every)
        next_eval = _next_multiple(self.counters.step, self.trainer.eval_every)
        next_ckpt = _next_multiple(self.counters.step, self.trainer.checkpoint_every)
        # A resumed run starts new episodes with seeds it has not used before.
        obs, _ = self.envs.reset(seed=self.cfg.seed + self.counters.step)
        ep_return, ep_length = np.zeros(self.n), np.zeros(self.n, dtype=np.int64)
        t_start, t_log, step_log = time.perf_counter(), time.perf_counter(), self.counters.step
        wall_offset = self.counters.wall_time
        previous_handler = signal.signal(signal.SIGINT, self._request_stop)
        if self.counters.updates == 0 and self.algo.pretrain_updates > 0:
            self._pretrain()
        try:
            while self.counters.step < total and not self.stop_requested:
                obs, ep_return, ep_length = self._iteration(obs, ep_return, ep_length)
                self.counters.wall_time = wall_offset + time.perf_counter() - t_start
                step = self.counters.step
                if step >= next_log:
                    sps = (step - step_log) / max(time.perf_counter() - t_log, 1e-9)
                    self._log_train(sps)
                    t_log, step_log = time.perf_counter(), step
                    next_log = _next_multiple(step, self.trainer.log_every)
                if step >= next_eval and step < total:
                    self._evaluate()
                    next_eval = _next_multiple(step, self.trainer.eval_every)
                if step >= next_ckpt and step < total:
                    self.save()
                    next_ckpt = _next_multiple(step, self.trainer.checkpoint_every)
        finally:
            signal.signal(signal.SIGINT, previous_handler)
        if self.stop_requested:
            self.save()
            raise Interrupted(f"interrupted at step {self.counters.step}; checkpoint saved; continue with "
                              f"`lfd train resume={self.run.path}`")
        result = self._evaluate()
        self.save()
        return result

    def _pretrain(self) -> None:
        """Updates on demonstration batches alone, before the first env step (DQfD, DDPGfD)."""
        if not hasattr(self.sampler, "sample_demos"):
            raise LfdError("algo.pretrain_updates > 0 needs demos in the batches: demos=<id> with algo.demo_share > 0 "
                           "or algo.replay.sampler=per_demos")
        for _ in range(self.algo.pretrain_updates):
            self._learn(self.sampler.sample_demos(self.algo.batch_size))
        metrics = {f"pretrain/{k}": v for k, v in self.update_metrics.pop().items()}
        self.logger.log(0, 0.0, {**metrics, "pretrain/updates": self.algo.pretrain_updates})

    def _learn(self, batch) -> None:
        """One update, its metrics (plus the batch's demo share and importance weights), and new
        priorities from its TD errors where the sampler keeps them (DDPGfD adds a gradient term)."""
        metrics = self.agent.update(batch)
        if batch.demo is not None:
            metrics["demo_share"] = batch.demo.mean()
        if batch.weight is not None:
            metrics["is_weight_mean"] = batch.weight.mean()
        self.update_metrics.add(metrics)
        if batch.index is not None and hasattr(self.sampler, "update_priorities"):
            self.sampler.update_priorities(batch.index, self.agent.td_error, getattr(self.agent, "priority_extra", None))

    def _request_stop(self, signum, frame) -> None:
        if self.stop_requested:  # a second Ctrl-C: stop now, keeping the last complete checkpoint
            raise KeyboardInterrupt
        self.stop_requested = True

    def _iteration(self, obs, ep_return, ep_length):
        """Act, step every env, run this step's updates, store the transitions.

        The updates run before the new transitions are stored. With async envs that lets them run
        while the env processes simulate (one core each); sync envs keep the same order, so both
        modes give the same numbers for the same seed.
        """
        if self.counters.step < self.algo.learning_starts:
            if self.spec.discrete:
                unit_action = self.rng.integers(0, self.spec.act_dim, size=(self.n, 1)).astype(np.float32)
            else:
                unit_action = self.rng.uniform(-1.0, 1.0, size=(self.n, self.spec.act_dim))
        else:
            unit_action = self.agent.act(torch.as_tensor(policy_input(obs), device=self.agent.device)).cpu().numpy()
        env_action = self.spec.to_env_action(unit_action)
        if self.overlap:
            self.envs.step_async(env_action)
            self._update()
            next_obs, reward, terminated, truncated, info = self.envs.step_wait()
        else:
            next_obs, reward, terminated, truncated, info = self.envs.step(env_action)
            self._update()
        done = np.logical_or(terminated, truncated)
        final_obs = _final_observations(next_obs, info, done)
        self.storage.add(self._transition(obs, unit_action, reward, final_obs, terminated), done)
        if self.demo_resets is not None:
            next_obs = self.demo_resets.apply(self.envs, next_obs, done)
        self.normalizer.update(policy_input(obs))

        ep_return += reward
        ep_length += 1
        for i in np.flatnonzero(done):
            self.episode_stats.returns.append(float(ep_return[i]))
            self.episode_stats.lengths.append(int(ep_length[i]))
            final_info = info.get("final_info", {})
            if "is_success" in final_info:
                self.episode_stats.successes.append(float(final_info["is_success"][i]))
            ep_return[i], ep_length[i] = 0.0, 0
            self.counters.episodes += 1
        self.counters.step += self.n
        return next_obs, ep_return, ep_length

    def _transition(self, obs, action, reward, next_obs, terminated) -> dict:
        row = {"action": action, "reward": reward, "terminated": terminated}
        if self.spec.goal:
            row.update(obs=obs["observation"], next_obs=next_obs["observation"],
                       desired_goal=obs["desired_goal"], next_achieved_goal=next_obs["achieved_goal"])
        else:
            row.update(obs=np.reshape(obs, (self.n, -1)), next_obs=np.reshape(next_obs, (self.n, -1)))
        return row

    def _update(self) -> None:
        if self.counters.step < self.algo.learning_starts or len(self.storage) == 0:
            return
        self.counters.update_debt += self.algo.updates_per_step * self.n
        if (self.counters.step // self.n) % self.algo.train_every:
            return
        for _ in range(int(self.counters.update_debt)):
            self._learn(self.sampler.sample(self.algo.batch_size))
            self.counters.updates += 1
        self.counters.update_debt -= int(self.counters.update_debt)

    # ---------------------------------------------------------------------------- reporting
    def _log_train(self, sps: float) -> None:
        metrics = {f"train/{k}": v for k, v in self.update_metrics.pop().items()}
        metrics.update(self.episode_stats.pop())
        metrics.update({"sps": round(sps, 1), "updates": self.counters.updates,
                        "episodes": self.counters.episodes})
        if self.demo_resets is not None:
            metrics["train/demo_resets"] = self.demo_resets.count
        self.logger.log(self.counters.step, self.counters.wall_time, metrics)
        self.display.update(self.counters.step, sps=sps)

    def _evaluate(self) -> dict:
        result = evaluate(self.policy, self.eval_env, self.trainer.eval_episodes,
                          seed=self.cfg.seed + EVAL_SEED_OFFSET)
        metrics = {"eval/return": result["return_mean"], "eval/return_std": result["return_std"],
                   "eval/length": result["length_mean"]}
        if result["success_rate"] is not None:
            metrics["eval/success"] = result["success_rate"]
        self.logger.log(self.counters.step, self.counters.wall_time, metrics)
        self.display.update(self.counters.step, eval_return=result["return_mean"],
                            eval_success=result["success_rate"])
        self.last_eval = {**result, "step": self.counters.step}
        return self.last_eval


class DemoResets:
    """Start a fraction of training episodes from a state of a demonstration (Nair et al. 2018).

    The state is drawn uniformly over the demo's steps; the goal becomes that demo's final
    achieved goal; the episode then runs its full length. Needs sync envs (the simulator of the
    sub-env is written directly) and demos that recorded simulator states.
    """

    def __init__(self, demos, prob: float, rng: np.random.Generator):
        from lfd.errors import LfdError

        if demos.states is None or "qpos" not in demos.states:
            raise LfdError(f"dataset {demos.dataset_id} has no recorded simulator states: demo resets are impossible")
        self.demos, self.prob, self.rng = demos, prob, rng
        self.count = 0
        # Rows of states: each episode has one more observation (its final one) than actions.
        self.slices = demos.episode_slices()
        self.state_starts = np.asarray([sl.start + i for i, sl in enumerate(self.slices)])

    def apply(self, envs, next_obs, done: np.ndarray):
        from lfd.data.demos import restore_sim_state

        for i in np.flatnonzero(done):
            if self.rng.random() >= self.prob:
                continue
            e = int(self.rng.integers(len(self.slices)))
            length = self.slices[e].stop - self.slices[e].start
            t = int(self.rng.integers(length))
            row = self.state_starts[e] + t
            state = {k: v[row] for k, v in self.demos.states.items()}
            if self.demos.raw_obs is not None:  # the goal: where this demonstration ended up
                state["goal"] = self.demos.raw_obs["achieved_goal"][self.state_starts[e] + length]
            obs = restore_sim_state(envs.envs[i], state, elapsed_steps=0)
            if isinstance(next_obs, dict):
                for k in next_obs:
                    next_obs[k][i] = obs[k]
            else:
                next_obs[i] = obs
            self.count += 1
        return next_obs


def _next_multiple(step: int, every: int) -> float:
    """The first multiple of ``every`` above ``step`` (never, for every <= 0)."""
    return float("inf") if every <= 0 else (step // every + 1) * every


def _final_observations(next_obs, info: dict, done: np.ndarray):
    """``next_obs`` with the true last observation where an episode ended (same-step autoreset
    puts the reset observation in ``next_obs`` and the final one in ``info['final_obs']``)."""
    if not done.any():
        return next_obs
    if isinstance(next_obs, dict):
        out = {k: v.copy() for k, v in next_obs.items()}
        for i in np.flatnonzero(done):
            for k in out:
                out[k][i] = info["final_obs"][i][k]
        return out
    out = next_obs.copy()
    for i in np.flatnonzero(done):
        out[i] = info["final_obs"][i]
    return out
