"""The planning loop: controllers that act by planning on a model (algo=lqr|ilqr, `dynamics` group).

Every env step, each training env's planner plans from that env's state and acts; there are no
gradient updates. Counters, the log/evaluation/checkpoint schedule, Ctrl-C and resume are
:class:`~lfd.loops.base.EnvLoop`'s, so a planner's run directory, metrics, checkpoints and
`lfd eval` are those of any other run. Logged: ``train/plan_ms`` (wall ms per env step of planning),
and the planner's own metrics (iLQR: ``train/iterations``, ``train/cost_before``, ``train/cost_after``
of each step's solve); evaluations add the same under ``eval/``.

Learned models (dynamics=ensemble|mlp|gn, for PETS or MBPO-style methods) extend this loop: store
each step's transitions (lfd/data/storage.py), fit the model every so many steps in
``_iteration``, and checkpoint it beside the planner's state (``state_dict``).
"""

from __future__ import annotations

import numpy as np

from lfd.loops.base import EnvLoop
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

    def _iteration(self) -> None:
        actions = np.stack([actor.act(_row(self.obs, i)) for i, actor in enumerate(self.actors)])
        check_actions(actions, self.counters.step, self.state_dict)  # a model that blew up: one line
        next_obs, reward, terminated, truncated, info = self.envs.step(actions)
        done = np.logical_or(terminated, truncated)
        for i in np.flatnonzero(done):  # a new episode: no warm start from the last one's plan
            self.actors[i].reset()
        self._track_episodes(reward, done, info)
        self.counters.step += self.n
        self.obs = next_obs

    def _log_train(self, sps: float) -> None:
        for actor in self.actors:
            self.update_metrics.add(actor.metrics.pop())
        super()._log_train(sps)

    def _eval_extra(self) -> dict:
        return {f"eval/{k}": v for k, v in self.policy.metrics.pop().items()}


def _row(obs, i: int):
    """Env i's observation of a vector env's batch (a dict of batches for goal envs)."""
    return {k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i]
