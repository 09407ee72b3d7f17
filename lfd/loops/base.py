"""What every loop that steps environments shares: counters, the step-threshold schedule of logs,
evaluations and checkpoints, Ctrl-C handling, and the bookkeeping of finished episodes.

A loop family (:class:`~lfd.loops.off_policy.OffPolicyLoop`, :class:`~lfd.loops.on_policy.OnPolicyLoop`)
subclasses :class:`EnvLoop` and writes ``_begin`` (reset
the envs) and ``_iteration`` (step them, learn, advance ``counters.step``); the schedule here
runs logs, evaluations and checkpoints whenever the step count crosses their thresholds.
"""

from __future__ import annotations

import logging
import signal
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from lfd.envs.noisy_tv import tv_on_this_step
from lfd.errors import LfdError
from lfd.loops.guard import check_metrics, check_state
from lfd.runs.evaluate import evaluate
from lfd.runs.metrics import MeanAccumulator
from lfd.seeding import rng_state, set_rng_state

EVAL_SEED_OFFSET = 1_000_000  # evaluation episodes never share seeds with training episodes
# Training env i of a vector env resets with seed + i * ENV_SEED_SPREAD: with gymnasium's seed + i, run seed=1's
# env 0 would be run seed=0's env 1, so the runs of a sweep would share num_envs - 1 of their reset streams.
# (Env 0 keeps seed itself: one-env runs are unchanged.) The spread also stays clear of the evaluation seeds.
ENV_SEED_SPREAD = 10_000_019
# Ctrl-C; SIGTERM, what Slurm (and most schedulers) send on preemption or at the time limit; and SIGHUP,
# what a closed terminal or a dropped ssh session sends (by default it killed the run without a checkpoint).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, *((signal.SIGHUP,) if hasattr(signal, "SIGHUP") else ()))

log = logging.getLogger("lfd")


@contextmanager
def handling(signals, handler):
    """``handler`` for each of ``signals`` inside the block; the previous handlers restored after it."""
    previous = {sig: signal.signal(sig, handler) for sig in signals}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


class Interrupted(LfdError):
    """Ctrl-C, SIGTERM or SIGHUP: the loop stopped at a consistent point and saved a checkpoint."""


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


class EnvLoop:
    """The schedule and bookkeeping of a loop that trains by stepping ``envs``."""

    def __init__(self, cfg, run, envs, eval_env, spec, agent, policy, normalizer, rng: np.random.Generator,
                 logger, display, demo_resets=None, reward=None):
        self.cfg, self.run, self.envs, self.eval_env, self.spec = cfg, run, envs, eval_env, spec
        self.agent, self.policy, self.normalizer, self.rng = agent, policy, normalizer, rng
        self.logger, self.display = logger, display
        self.algo, self.trainer = cfg.algo, cfg.trainer  # typed dataclasses: plain attribute reads every step
        self.n = envs.num_envs
        self.counters = Counters()
        self.episode_stats = EpisodeStats()
        self.update_metrics = MeanAccumulator()
        self.stop_requested = False
        self.stop_signal = signal.SIGINT
        self.last_eval: dict = {}
        self.demo_resets = demo_resets
        self.reward = reward  # a RewardMix (lfd.rewards), or None: the env's reward as it is
        self.adr = None  # randomisation=adr's ranges (lfd.envs.randomise.adr), shared with the envs
        self.unstable_episodes = 0  # episodes a randomised sample made numerically unstable
        self.ep_return, self.ep_length = np.zeros(self.n), np.zeros(self.n, dtype=np.int64)
        self.tv_on_steps = self.tv_steps = 0  # env.noisy_tv: steps with the TV on, of all steps, since the last log

    # ------------------------------------------------------------------------ checkpoint state
    def state_dict(self) -> dict:
        state = {"agent": self.agent.state_dict(), "normalizer": self.normalizer.state_dict(),
                 "rng": rng_state(self.rng), "counters": self.counters.state_dict()}
        if self.reward is not None:
            state["reward"] = self.reward.state_dict()
        if self.adr is not None:
            state["adr"] = self.adr.state_dict()
        return state

    def load_state_dict(self, state: dict, replay: dict | None) -> None:
        self.agent.load_state_dict(state["agent"])
        self.normalizer.load_state_dict(state["normalizer"])
        set_rng_state(self.rng, state["rng"])
        self.counters = Counters(**{k: type(getattr(Counters(), k))(v) for k, v in state["counters"].items()})
        if self.reward is not None and "reward" in state:
            self.reward.load_state_dict(state["reward"])
        if self.adr is not None:
            if "adr" not in state:
                raise LfdError("the checkpoint has no ADR ranges (it was not trained with randomisation=adr)")
            self.adr.load_state_dict(state["adr"])

    @property
    def step(self) -> int:
        return self.counters.step

    def save(self) -> None:
        state = self.state_dict()
        check_state(state, self.counters.step)  # never a non-finite checkpoint: the last finite one stays latest
        self.run.save_checkpoint(self.counters.step, state, None)

    # ----------------------------------------------------------------------------------- loop
    def _begin(self) -> None:
        """Reset the envs (a resumed run starts new episodes with seeds it has not used before)."""
        first = self.cfg.seed + self.counters.step
        self.obs, self.reset_info = self.envs.reset(seed=[first + i * ENV_SEED_SPREAD for i in range(self.n)])

    def _iteration(self) -> None:
        raise NotImplementedError

    def train(self) -> dict:
        total = self.trainer.total_steps
        if self.counters.step >= total:  # a resumed run that is already finished
            recorded = self.run.final_eval()
            if recorded is not None:  # evaluating again would only append a duplicate final evaluation
                log.info("the run is already at step %d (trainer.total_steps=%d): nothing to train; raise "
                         "trainer.total_steps to go further", self.counters.step, total)
                return recorded
        next_log = _next_multiple(self.counters.step, self.trainer.log_every)
        next_eval = _next_multiple(self.counters.step, self.trainer.eval_every)
        next_ckpt = _next_multiple(self.counters.step, self.trainer.checkpoint_every)
        t_start, t_log, step_log = time.perf_counter(), time.perf_counter(), self.counters.step
        wall_offset = self.counters.wall_time
        with handling(STOP_SIGNALS, self._request_stop):
            self._begin()
            while self.counters.step < total and not self.stop_requested:
                self._iteration()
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
        if self.stop_requested:
            self.save()
            by = "" if self.stop_signal == signal.SIGINT else f" by {signal.Signals(self.stop_signal).name}"
            raise Interrupted(f"interrupted{by} at step {self.counters.step}; checkpoint saved; continue with "
                              f"`lfd train resume={self.run.path}`")
        result = self._evaluate()
        self.save()
        return result

    def _request_stop(self, signum, frame) -> None:
        if self.stop_requested:  # a second Ctrl-C: stop now, keeping the last complete checkpoint
            raise KeyboardInterrupt
        self.stop_requested, self.stop_signal = True, signum

    def _track_episodes(self, reward: np.ndarray, done: np.ndarray, info: dict) -> None:
        """Add one step of env rewards (the task's, before any reward mix) to the running episodes."""
        self.ep_return += reward
        self.ep_length += 1
        tv_on = tv_on_this_step(info, done)
        if tv_on is not None:
            self.tv_on_steps, self.tv_steps = self.tv_on_steps + int(tv_on.sum()), self.tv_steps + len(tv_on)
        for i in np.flatnonzero(done):
            self.episode_stats.returns.append(float(self.ep_return[i]))
            self.episode_stats.lengths.append(int(self.ep_length[i]))
            final_info = info.get("final_info", {})
            if "is_success" in final_info:
                self.episode_stats.successes.append(float(final_info["is_success"][i]))
            self.ep_return[i], self.ep_length[i] = 0.0, 0
            self.counters.episodes += 1

    # ---------------------------------------------------------------------------- reporting
    def _log_train(self, sps: float) -> None:
        metrics = {f"train/{k}": v for k, v in self.update_metrics.pop().items()}
        check_metrics(metrics, self.counters.step)  # the means are synced here anyway: no cost per update
        check_state(self.agent.state_dict(), self.counters.step)
        metrics.update(self.episode_stats.pop())
        metrics.update({"sps": round(sps, 1), "updates": self.counters.updates,
                        "episodes": self.counters.episodes})
        if self.demo_resets is not None:
            metrics["train/demo_resets"] = self.demo_resets.count
        if self.adr is not None:
            metrics.update(self.adr.metrics())
        if self.unstable_episodes:
            metrics["train/unstable_episodes"] = self.unstable_episodes
        if self.tv_steps:
            metrics["train/tv_on_fraction"] = self.tv_on_steps / self.tv_steps
            self.tv_on_steps = self.tv_steps = 0
        self.logger.log(self.counters.step, self.counters.wall_time, metrics)
        self.display.update(self.counters.step, sps=sps)

    def _evaluate(self) -> dict:
        check_state(self.agent.state_dict(), self.counters.step)  # no NaN actions into the eval env
        self.last_eval = evaluate_and_log(self.policy, self.eval_env, self.cfg, self.counters.step,
                                          self.counters.wall_time, self.logger, self.display, self._eval_extra)
        return self.last_eval

    def _eval_extra(self) -> dict:
        """Metrics of the evaluation just run, beside eval/return (a planner's planning time)."""
        return {}


def evaluate_and_log(policy, env, cfg, step: int, wall_time: float, logger, display, extra=None) -> dict:
    """The evaluation every loop runs: ``trainer.eval_episodes`` episodes on the run's evaluation
    seeds, logged as ``eval/*`` (plus ``extra``: a dict, or a function called after the episodes
    that returns one) and shown on the display. Returns the result and step."""
    result = evaluate(policy, env, cfg.trainer.eval_episodes, seed=cfg.seed + EVAL_SEED_OFFSET)
    extra = extra() if callable(extra) else extra
    metrics = {"eval/return": result["return_mean"], "eval/return_std": result["return_std"],
               "eval/length": result["length_mean"], **(extra or {})}
    if result["success_rate"] is not None:
        metrics["eval/success"] = result["success_rate"]
    logger.log(step, wall_time, metrics)
    display.update(step, eval_return=result["return_mean"], eval_success=result["success_rate"])
    return {**result, "step": step}


def _next_multiple(step: int, every: int) -> float:
    """The first multiple of ``every`` above ``step`` (never, for every <= 0)."""
    return float("inf") if every <= 0 else (step // every + 1) * every


def unstable_envs(info: dict, n: int) -> np.ndarray:
    """Which envs ended this step because a randomised sample made the simulator unstable."""
    from lfd.envs.randomise import UNSTABLE

    final = info.get("final_info", {})
    if UNSTABLE not in final:
        return np.zeros(n, dtype=bool)
    return np.asarray(final[UNSTABLE], dtype=bool) & np.asarray(final.get(f"_{UNSTABLE}", np.ones(n, bool)), dtype=bool)


def final_observations(next_obs, info: dict, done: np.ndarray):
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


def info_states(info: dict, n: int) -> np.ndarray:
    """The state vectors a pixel env puts in ``info["state"]`` (env.obs=pixels), (n, state_dim) float32;
    after a same-step autoreset, a finished env's entry is its new episode's first state."""
    if "state" not in info:
        raise LfdError("algo.asymmetric=true: the env's info has no 'state' (the state vector env.obs=pixels "
                       "puts there), so the asymmetric critic has nothing to read: use algo.asymmetric=false")
    return np.array(info["state"], dtype=np.float32).reshape(n, -1)


def final_states(info: dict, done: np.ndarray) -> np.ndarray:
    """:func:`info_states` with the final state where an episode ended: same-step autoreset merges the
    reset's info (its state) into ``info`` and keeps the last step's info in ``info['final_info']``,
    as :func:`final_observations` does for ``final_obs``."""
    states = info_states(info, len(done))
    for i in np.flatnonzero(done):
        states[i] = info["final_info"]["state"][i]
    return states
