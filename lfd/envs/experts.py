"""Experts behind the same ``act(obs) -> action`` seam as learned policies.

Scripted Fetch experts are stateless: the phase of the task is read off the observation, so the
expert can label any state a learner visits (DAgger) and not only states of its own rollouts.
Fetch actions are end-effector displacements (x 0.05 m per step) plus a gripper command
(+1 opens, -1 closes); the observation starts with the gripper position, then (for the object
tasks) the object position, its position relative to the gripper, and the two finger positions.

The continuous experts (``*_actions``) take a batch of observations (rows), so that a residual
policy (lfd/algos/residual.py) gets the base action of a whole replay batch in one call; the
per-observation ``*_expert`` functions are a batch of one, so both give the same actions bit for bit.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from lfd.errors import LfdError


def _clip(v: np.ndarray) -> np.ndarray:
    return np.clip(v, -1.0, 1.0)


def _gripper(command: float, n: int) -> np.ndarray:
    return np.full((n, 1), command)


def reach_actions(obs: dict) -> np.ndarray:
    """Proportional control of the gripper towards the goal (solves FetchReach). Rows: observations."""
    grip = obs["observation"][:, :3]
    return np.concatenate([_clip((obs["desired_goal"] - grip) * 10.0), _gripper(0.0, len(grip))], axis=1)


def pick_and_place_actions(obs: dict) -> np.ndarray:
    """Approach above the object, descend with the gripper open, close, carry it to the goal."""
    o, goal = obs["observation"], obs["desired_goal"]
    n = len(o)
    grip, obj = o[:, :3], o[:, 3:6]
    fingers = o[:, 9] + o[:, 10]
    rel = obj - grip
    above = obj + np.array([0.0, 0.0, 0.03])
    grasped = (np.linalg.norm(rel, axis=1) < 0.02) & (fingers < 0.055)
    carry = np.concatenate([_clip((goal - obj) * 6.0), _gripper(-1.0, n)], axis=1)
    not_over = np.linalg.norm(rel[:, :2], axis=1) > 0.01  # not over the object yet: go above it, gripper open
    approach = np.concatenate([_clip((above - grip) * 10.0), _gripper(1.0, n)], axis=1)
    over_it = rel[:, 2] < -0.005  # over it: descend, open
    descend = np.concatenate([_clip((obj - grip) * 10.0), _gripper(1.0, n)], axis=1)
    close = np.tile([0.0, 0.0, 0.0, -1.0], (n, 1))  # at the object: close
    return np.select([grasped[:, None], not_over[:, None], over_it[:, None]], [carry, approach, descend], close)


def push_actions(obs: dict) -> np.ndarray:
    """Get behind the block on the side opposite the goal, descend, push it to the goal and stop.

    Succeeds in about 90% of episodes (blocks that slide off the line are not recovered): collect
    with successful-episodes-only filtering.
    """
    o, goal = obs["observation"], obs["desired_goal"]
    n = len(o)
    grip, obj = o[:, :3], o[:, 3:6]
    to_goal = goal[:, :2] - obj[:, :2]
    distance = np.linalg.norm(to_goal, axis=1)
    there = distance < 0.02  # there: stand still, the block has momentum enough
    with np.errstate(divide="ignore", invalid="ignore"):  # rows at the goal divide by 0; they stand still
        direction = to_goal / distance[:, None]
    behind = obj.copy()
    behind[:, :2] -= direction * 0.05
    offset = behind - grip
    away = np.linalg.norm(offset[:, :2], axis=1)
    travel = away > 0.02  # travel to the spot behind the block, above the table
    climb = travel & (grip[:, 2] < obj[:, 2] + 0.03) & (away > 0.04)
    lift = np.zeros((n, 3))
    lift[:, 2] = obj[:, 2] + 0.06 - grip[:, 2]
    climb_action = np.concatenate([_clip(lift * 10.0), _gripper(-1.0, n)], axis=1)
    target = behind + np.array([0.0, 0.0, 0.05])
    travel_action = np.concatenate([_clip((target - grip) * 10.0), _gripper(-1.0, n)], axis=1)
    above_it = grip[:, 2] > obj[:, 2] + 0.01  # behind it: descend to the block's height
    descend_action = np.concatenate([_clip(offset * 10.0), _gripper(-1.0, n)], axis=1)
    # Push along the line to the goal, slowing down near it, correcting sideways drift.
    speed = np.clip(distance * 3.0, 0.15, 0.6)
    along = np.sum(offset[:, :2] * direction, axis=1)
    lateral = offset[:, :2] - along[:, None] * direction
    move = direction * speed[:, None] + lateral * 10.0
    push = np.concatenate([_clip(move), _clip(offset[:, 2:3] * 10.0), _gripper(-1.0, n)], axis=1)
    conditions = [c[:, None] for c in (there, climb, travel, above_it)]
    with np.errstate(invalid="ignore"):
        return np.select(conditions, [np.zeros((n, 4)), climb_action, travel_action, descend_action], push)


def pendulum_actions(obs: np.ndarray) -> np.ndarray:
    """Energy pumping (torque along the swing while below the upright energy), then a PD hold
    once near the top: about -140 mean return over 30 seeds (random: about -1,180).

    The dynamics are theta'' = 15 sin(theta) + 3 u (theta = 0 upright), whose swing energy
    0.5 theta'^2 + 15 cos(theta) equals 15 at the top; torques are in the env's units (|u| <= 2).
    """
    cos, sin, theta_dot = obs[:, 0], obs[:, 1], obs[:, 2]
    theta = np.arctan2(sin, cos)
    hold = -(12.0 * theta + 2.5 * theta_dot)
    energy = 0.5 * theta_dot**2 + 15.0 * cos
    pump = np.where(np.abs(theta_dot) > 1e-3, 2.0 * np.sign(theta_dot * (15.0 - energy)), 2.0)
    return np.clip(np.where(cos > 0.85, hold, pump), -2.0, 2.0).astype(np.float32)[:, None]


def as_rows(obs):
    """A single observation (dict or array) as a batch of one."""
    return {k: np.asarray(v)[None] for k, v in obs.items()} if isinstance(obs, dict) else np.asarray(obs)[None]


def reach_expert(obs: dict) -> np.ndarray:
    return reach_actions(as_rows(obs))[0]


def pick_and_place_expert(obs: dict) -> np.ndarray:
    return pick_and_place_actions(as_rows(obs))[0]


def push_expert(obs: dict) -> np.ndarray:
    return push_actions(as_rows(obs))[0]


def pendulum_expert(obs: np.ndarray) -> np.ndarray:
    return pendulum_actions(as_rows(obs))[0]


def mountain_car_expert(obs: np.ndarray) -> int:
    """Push in the direction of the velocity: pumps energy until the car crests the hill (about -120)."""
    return 2 if obs[1] >= 0 else 0


def cartpole_expert(obs: np.ndarray) -> int:
    """Push towards where the pole is falling (angle plus a share of its angular velocity): 500/500."""
    return 1 if obs[2] + 0.5 * obs[3] + 0.01 * obs[1] > 0 else 0


def acrobot_expert(obs: np.ndarray) -> int:
    """Torque in the direction the second link swings: pumps energy, reaches the line in ~80 steps."""
    return 2 if obs[5] > 0 else 0


SCRIPTED: dict[str, Callable] = {
    "Pendulum": pendulum_expert,
    "FetchReach": reach_expert,
    "FetchPickAndPlace": pick_and_place_expert,
    "FetchPush": push_expert,
    "MountainCar": mountain_car_expert,
    "CartPole": cartpole_expert,
    "Acrobot": acrobot_expert,
}
# The same continuous experts, a batch of observations at a time (what ScriptedExpert calls).
BATCHED: dict[str, Callable] = {"Pendulum": pendulum_actions, "FetchReach": reach_actions,
                                "FetchPickAndPlace": pick_and_place_actions, "FetchPush": push_actions}
DISCRETE = ("MountainCar", "CartPole", "Acrobot")
ACTION_BOUND = {"Pendulum": 2.0}  # scripted actions are in env units; the rest have bounds of 1


def _task(env_id: str) -> str:
    return env_id.split("-")[0].removesuffix("Dense")


def has_scripted_expert(env_id: str) -> bool:
    return _task(env_id) in SCRIPTED


def has_continuous_scripted_expert(env_id: str) -> bool:
    return _task(env_id) in BATCHED


def scripted_expert_for(env_id: str) -> Callable[[dict], np.ndarray]:
    base = _task(env_id)
    if base not in SCRIPTED:
        raise LfdError(f"no scripted expert for {env_id}; envs with one: Fetch{{Reach,Push,PickAndPlace}}-v4 "
                       "(and Dense), MountainCar-v0, CartPole-v1, Acrobot-v1, Pendulum-v1")
    return SCRIPTED[base]


class ScriptedExpert:
    """A scripted controller behind the act(obs) seam: one observation, or a batch (rows). Discrete
    experts are called row by row; continuous ones take the whole batch at once (``BATCHED``)."""

    def __init__(self, env_id: str):
        self.fn = scripted_expert_for(env_id)
        self.batched = BATCHED.get(_task(env_id))
        self.discrete = env_id.split("-")[0] in DISCRETE
        self.bound = ACTION_BOUND.get(env_id.split("-")[0], 1.0)

    def act(self, obs, deterministic: bool = True):
        if self.discrete:
            obs = np.asarray(obs)
            return np.array([self.fn(o) for o in obs]) if obs.ndim == 2 else np.int64(self.fn(obs))
        single = np.ndim(obs["observation"] if isinstance(obs, dict) else obs) == 1
        action = self.batched(as_rows(obs) if single else obs)
        action = np.clip(action, -self.bound, self.bound).astype(np.float32)
        return action[0] if single else action


class NoisyActions:
    """Any expert with action noise, for more diverse demonstrations: Gaussian noise of std ``noise``
    on [-1, 1]-scaled Box actions (clipped to the bounds), or a uniformly random action with
    probability ``noise`` for discrete ones."""

    def __init__(self, expert, action_space, noise: float, rng: np.random.Generator):
        if noise < 0:
            raise LfdError(f"expert.noise must be >= 0, got {noise}")
        self.expert, self.space, self.noise, self.rng = expert, action_space, noise, rng

    def act(self, obs, deterministic: bool = True):
        action = self.expert.act(obs, deterministic)
        if hasattr(self.space, "n"):
            flip = self.rng.random(np.shape(action)) < self.noise
            return np.where(flip, self.rng.integers(0, self.space.n, np.shape(action)), action)
        half_range = (self.space.high - self.space.low) / 2.0
        noisy = action + self.noise * half_range * self.rng.standard_normal(np.shape(action))
        return np.clip(noisy, self.space.low, self.space.high).astype(np.float32)


class RandomExpert:
    """Uniform random actions: the 0 of normalised scores."""

    def __init__(self, action_space, seed: int = 0):
        self.space = action_space
        self.space.seed(seed)

    def act(self, obs, deterministic: bool = True):
        return self.space.sample()
