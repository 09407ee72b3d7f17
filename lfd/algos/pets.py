"""PETS: probabilistic ensembles with trajectory sampling, as model-predictive control.

Chua, Calandra, McAllister & Levine (2018), "Deep Reinforcement Learning in a Handful of Trials using
Probabilistic Dynamics Models". The loop (lfd/loops/planning.py) acts at random for
``algo.random_steps``, records every transition here, and calls :meth:`PETS.fit` every
``algo.train_every`` env steps, which refits the model (``dynamics=ensemble``: lfd/dynamics/learned.py)
on all of them. Every env step, the planner (``algo.planner``, lfd/algos/shooting.py) searches action
sequences from the observation: each candidate is rolled out as ``algo.particles`` particles through
the model's elites (TS1 or TSinf), its return is the particles' mean sum of rewards, and the first
action of the plan is taken; the next step starts from this plan shifted by one (its last action
repeated).

The reward a plan is scored with (``algo.reward``): the env's own where lfd computes it from
(s, a, s') (lfd/envs/known.py), else the model's learned reward head.

``dynamics=true`` plans on the simulator itself (lfd/dynamics/mujoco_sim.py's batched rollouts) with the
env's own reward, and learns nothing: the same planner with a perfect model, which says how much of a
shortfall is the planner's and the reward's rather than the learned model's (where the observation is
the simulator state: InvertedPendulum).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch

from lfd.algos.planning import LearnsModel, Planner
from lfd.algos.shooting import build_shooting
from lfd.envs.known import KNOWN_REWARDS, known_reward
from lfd.errors import LfdError, one_of

REWARDS = ("auto", "known", "learned")


class PETS(LearnsModel, Planner):
    def __init__(self, cfg, dynamics):
        if not dynamics.learned and not getattr(dynamics, "observes_state", False):
            raise LfdError(f"algo=pets dynamics=true scores plans with the env's own reward, which lfd computes "
                           f"from the observation: {dynamics.env_id}'s observation is not its simulator state; "
                           "plan on a learned model: dynamics=ensemble|mlp|residual|gn")
        super().__init__(cfg, dynamics)
        self.learns = dynamics.learned  # on the simulator itself (dynamics=true) there is no model to fit
        low = torch.as_tensor(dynamics.action_low, dtype=torch.float32)
        high = torch.as_tensor(dynamics.action_high, dtype=torch.float32)
        self.shooting = build_shooting(cfg, low, high)
        self.reward_fn, self.reward_source = self._reward(cfg, dynamics)
        if hasattr(dynamics, "reward_scored"):  # a known reward: the model's fits are judged on the state alone
            dynamics.reward_scored = self.reward_fn is None
        self.start_learning(cfg)
        self.last_plan: torch.Tensor | None = None

    @staticmethod
    def _reward(cfg, dynamics):
        if cfg.reward not in REWARDS:
            raise one_of("algo.reward", cfg.reward, REWARDS)
        known = known_reward(dynamics.env_id, dynamics.env_kwargs)
        if not dynamics.learned and (cfg.reward == "learned" or known is None):
            raise LfdError(f"algo=pets dynamics=true plans with the env's own reward; lfd computes it for "
                           f"{', '.join(KNOWN_REWARDS)}, not {dynamics.env_id} (the simulator has no reward head)")
        if cfg.reward == "known" and known is None:
            raise LfdError(f"algo.reward=known: lfd cannot compute {dynamics.env_id}'s reward from (s, a, s'); "
                           f"it knows {', '.join(KNOWN_REWARDS)}: use algo.reward=learned")
        if cfg.reward == "learned" or known is None:
            return None, "the model's learned reward head"
        return known

    # ------------------------------------------------------------------------------- acting
    def reset(self) -> None:
        self.last_plan = None
        self.shooting.reset()

    def warm_start(self) -> torch.Tensor:
        """The last plan shifted one step (its last action repeated); an episode's first: the bounds' middle."""
        if self.last_plan is None:
            middle = (self.shooting.low + self.shooting.high) / 2.0
            return middle.expand(self.cfg.horizon, -1).clone()
        return torch.cat([self.last_plan[1:], self.last_plan[-1:]])

    def returns(self, x: np.ndarray, plans: torch.Tensor) -> torch.Tensor:
        """Each candidate's return: the mean over its particles of the summed rewards."""
        states, learned = self.dynamics.rollout_batch(x, plans, self.cfg.particles)
        rewards = learned if self.reward_fn is None else self.reward_fn(states, plans)
        total = rewards.sum(-1).mean(-1)
        return torch.nan_to_num(total, nan=-math.inf)  # a diverged particle makes its candidate the worst

    def plan(self, x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            plan, metrics = self.shooting.optimise(lambda plans: self.returns(x, plans), self.warm_start())
        searched = self.shooting.search_mean
        self.last_plan = plan if searched is None else searched
        self.metrics = dict(metrics)
        return plan[0].double().numpy()

    # ------------------------------------------------------------------------ the Planner seam
    def spawn(self, dynamics) -> "PETS":
        """The same planner acting in another env, on ``dynamics``: a learned model is this one's, shared
        with its data (one model is learned from every env's transitions); dynamics=true is that env's
        own simulator. It keeps its own warm start."""
        other = copy.copy(self)
        other.dynamics = dynamics  # a learned model: this one's, shared; dynamics=true: the simulator of that env
        other.shooting = copy.copy(self.shooting)
        other.reset()
        return other

    def describe(self) -> str:
        cfg = self.cfg
        return (f"pets on {self.dynamics.env_id}: {self.dynamics.describe()}; {cfg.planner} planner, horizon "
                f"{cfg.horizon}, population {cfg.population}, {cfg.particles} particles; planning reward: "
                f"{self.reward_source}")

    def state_dict(self) -> dict:
        return self.learning_state() if self.learns else {}

    def load_state_dict(self, state: dict) -> None:
        if self.learns:
            self.load_learning_state(state)
