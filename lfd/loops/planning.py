"""The planning loop: controllers that act by planning on a model (algo=lqr|ilqr|pets, `dynamics` group).

Every env step, each training env's planner plans from that env's state and acts; there are no
gradient updates. Counters, the log/evaluation/checkpoint schedule, Ctrl-C and resume are
:class:`~lfd.loops.base.EnvLoop`'s, so a planner's run directory, metrics, checkpoints and
`lfd eval` are those of any other run. Logged: ``train/plan_ms`` (wall ms per env step of planning),
and the planner's own metrics (iLQR: ``train/iterations``, ``train/cost_before``, ``train/cost_after``
of each step's solve); evaluations add the same under ``eval/``.

A planner that learns its model (``agent.learns``: algo=pets on dynamics=ensemble|mlp) also gets,
here: uniformly random actions for its first ``algo.random_steps``; every step's transitions (the
true final observation where an episode ended, and for dynamics=gn the masses of the env it came from),
recorded in the agent; and a refit of the model
whenever ``agent.fit_due(step)``, logged as ``train/model_*`` (train and held-out NLL and MSE,
epochs). The model and its data are in the agent's ``state_dict``: checkpoints, resume and
``lfd eval`` carry them.
"""

from __future__ import annotations

import numpy as np

from lfd.loops.base import EnvLoop, final_observations
from lfd.loops.guard import check_actions


class PlanningLoop(EnvLoop):
    def __init__(self, cfg, run, envs, eval_env, spec, agent, policy, normalizer, rng, logger, display,
                 make_actor):
        """``make_actor(env)``: the agent's planner acting in one training env (a PlanningPolicy
        bound to it); called once the agent's checkpointed state is in place (resume loads it first)."""
        super().__init__(cfg, run, envs, eval_env, spec, agent, policy, normalizer, rng, logger, display)
        self.make_actor = make_actor
        self.actors: list = []

    def _begin(self) -> None:
        super()._begin()
        self.actors = [self.make_actor(env) for env in self.envs.envs]  # SyncVectorEnv: the envs themselves

    @property
    def learns(self) -> bool:
        return getattr(self.agent, "learns", False)

    def _actions(self) -> np.ndarray:
        if self.learns and self.counters.step < self.algo.random_steps:  # the model's first data
            space = self.envs.single_action_space
            return self.rng.uniform(space.low, space.high, (self.n,) + space.shape).astype(np.float32)
        return np.stack([actor.act(_row(self.obs, i)) for i, actor in enumerate(self.actors)])

    def _parameters(self) -> np.ndarray | None:
        """Each training env's physical parameters now, for a model told them (dynamics=gn's masses),
        read before the step: an episode that ends in it resets, and a randomiser resamples them."""
        if not self.learns:
            return None
        params = [self.agent.dynamics.physical_parameters(env) for env in self.envs.envs]
        return None if params[0] is None else np.stack(params)

    def _iteration(self) -> None:
        actions = self._actions()
        check_actions(actions, self.counters.step, self.state_dict)  # a model that blew up: one line
        params = self._parameters()
        next_obs, reward, terminated, truncated, info = self.envs.step(actions)
        done = np.logical_or(terminated, truncated)
        if self.learns:
            self.agent.record(self.obs, actions, reward, final_observations(next_obs, info, done), params)
        for i in np.flatnonzero(done):  # a new episode: no warm start from the last one's plan
            self.actors[i].reset()
        self._track_episodes(reward, done, info)
        self.counters.step += self.n
        self.obs = next_obs
        if self.learns and self.agent.fit_due(self.counters.step):
            self.update_metrics.add(self.agent.fit(self.counters.step))
            self.counters.updates += 1

    def _log_train(self, sps: float) -> None:
        for actor in self.actors:
            self.update_metrics.add(actor.metrics.pop())
        super()._log_train(sps)

    def _eval_extra(self) -> dict:
        return {f"eval/{k}": v for k, v in self.policy.metrics.pop().items()}


def _row(obs, i: int):
    """Env i's observation of a vector env's batch (a dict of batches for goal envs)."""
    return {k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i]
