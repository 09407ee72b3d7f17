"""Experts behind the same ``act(obs) -> action`` seam as learned policies.

Scripted Fetch experts are stateless: the phase of the task is read off the observation, so the
expert can label any state a learner visits (DAgger) and not only states of its own rollouts.
Fetch actions are end-effector displacements (x 0.05 m per step) plus a gripper command
(+1 opens, -1 closes); the observation starts with the gripper position, then (for the object
tasks) the object position, its position relative to the gripper, and the two finger positions.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from lfd.errors import LfdError


def _clip(v: np.ndarray) -> np.ndarray:
    return np.clip(v, -1.0, 1.0)


def reach_expert(obs: dict) -> np.ndarray:
    """Proportional control of the gripper towards the goal (solves FetchReach)."""
    grip = obs["observation"][:3]
    return np.concatenate([_clip((obs["desired_goal"] - grip) * 10.0), [0.0]])


def pick_and_place_expert(obs: dict) -> np.ndarray:
    """Approach above the object, descend with the gripper open, close, carry it to the goal."""
    o, goal = obs["observation"], obs["desired_goal"]
    grip, obj = o[:3], o[3:6]
    fingers = o[9] + o[10]
    rel = obj - grip
    above = obj + np.array([0.0, 0.0, 0.03])
    grasped = np.linalg.norm(rel) < 0.02 and fingers < 0.055
    if grasped:
        return np.concatenate([_clip((goal - obj) * 6.0), [-1.0]])
    if np.linalg.norm(rel[:2]) > 0.01:  # not over the object yet: go above it, gripper open
        return np.concatenate([_clip((above - grip) * 10.0), [1.0]])
    if rel[2] < -0.005:  # over it: descend, open
        return np.concatenate([_clip((obj - grip) * 10.0), [1.0]])
    return np.array([0.0, 0.0, 0.0, -1.0])  # at the object: close


def push_expert(obs: dict) -> np.ndarray:
    """Get behind the block on the side opposite the goal, descend, push it to the goal and stop.

    Succeeds in about 90% of episodes (blocks that slide off the line are not recovered): collect
    with successful-episodes-only filtering.
    """
    o, goal = obs["observation"], obs["desired_goal"]
    grip, obj = o[:3], o[3:6]
    to_goal = goal[:2] - obj[:2]
    distance = np.linalg.norm(to_goal)
    if distance < 0.02:  # there: stand still, the block has momentum enough
        return np.zeros(4)
    direction = to_goal / distance
    behind = obj.copy()
    behind[:2] -= direction * 0.05
    offset = behind - grip
    if np.linalg.norm(offset[:2]) > 0.02:  # travel to the spot behind the block, above the table
        if grip[2] < obj[2] + 0.03 and np.linalg.norm(offset[:2]) > 0.04:
            return np.concatenate([_clip(np.array([0.0, 0.0, obj[2] + 0.06 - grip[2]]) * 10.0), [-1.0]])
        target = behind + np.array([0.0, 0.0, 0.05])
        return np.concatenate([_clip((target - grip) * 10.0), [-1.0]])
    if grip[2] > obj[2] + 0.01:  # behind it: descend to the block's height
        return np.concatenate([_clip(offset * 10.0), [-1.0]])
    # Push along the line to the goal, slowing down near it, correcting sideways drift.
    speed = np.clip(distance * 3.0, 0.15, 0.6)
    lateral = offset[:2] - np.dot(offset[:2], direction) * direction
    move = direction * speed + lateral * 10.0
    return np.concatenate([_clip(move), [_clip(np.array([offset[2] * 10.0]))[0]], [-1.0]])


def mountain_car_expert(obs: np.ndarray) -> int:
    """Push in the direction of the velocity: pumps energy until the car crests the hill (about -120)."""
    return 2 if obs[1] >= 0 else 0


def cartpole_expert(obs: np.ndarray) -> int:
    """Push towards where the pole is falling (angle plus a share of its angular velocity): 500/500."""
    return 1 if obs[2] + 0.5 * obs[3] + 0.01 * obs[1] > 0 else 0


def acrobot_expert(obs: np.ndarray) -> int:
    """Torque in the direction the second link swings: pumps energy, reaches the line in ~80 steps."""
    return 2 if obs[5] > 0 else 0


def pendulum_expert(obs: np.ndarray) -> np.ndarray:
    """Energy pumping (torque along the swing while below the upright energy), then a PD hold
    once near the top: about -140 mean return over 30 seeds (random: about -1,180).

    The dynamics are theta'' = 15 sin(theta) + 3 u (theta = 0 upright), whose swing energy
    0.5 theta'^2 + 15 cos(theta) equals 15 at the top; torques are in the env's units (|u| <= 2).
    """
    cos, sin, theta_dot = obs
    theta = np.arctan2(sin, cos)
    if cos > 0.85:
        u = -(12.0 * theta + 2.5 * theta_dot)
    else:
        energy = 0.5 * theta_dot**2 + 15.0 * cos
        u = 2.0 * np.sign(theta_dot * (15.0 - energy)) if abs(theta_dot) > 1e-3 else 2.0
    return np.array([np.clip(u, -2.0, 2.0)], dtype=np.float32)


SCRIPTED: dict[str, Callable] = {
    "Pendulum": pendulum_expert,
    "FetchReach": reach_expert,
    "FetchPickAndPlace": pick_and_place_expert,
    "FetchPush": push_expert,
    "MountainCar": mountain_car_expert,
    "CartPole": cartpole_expert,
    "Acrobot": acrobot_expert,
}
DISCRETE = ("MountainCar", "CartPole", "Acrobot")
ACTION_BOUND = {"Pendulum": 2.0}  # scripted actions are in env units; the rest have bounds of 1


def has_scripted_expert(env_id: str) -> bool:
    return env_id.split("-")[0].removesuffix("Dense") in SCRIPTED


def scripted_expert_for(env_id: str) -> Callable[[dict], np.ndarray]:
    base = env_id.split("-")[0].removesuffix("Dense")
    if base not in SCRIPTED:
        raise LfdError(f"no scripted expert for {env_id}; envs with one: Fetch{{Reach,Push,PickAndPlace}}-v4 "
                       "(and Dense), MountainCar-v0, CartPole-v1, Acrobot-v1, Pendulum-v1")
    return SCRIPTED[base]


class ScriptedExpert:
    """A scripted controller behind the act(obs) seam (batched observations are handled row by row)."""

    def __init__(self, env_id: str):
        self.fn = scripted_expert_for(env_id)
        self.discrete = env_id.split("-")[0] in DISCRETE
        self.bound = ACTION_BOUND.get(env_id.split("-")[0], 1.0)

    def act(self, obs, deterministic: bool = True):
        if self.discrete:
            obs = np.asarray(obs)
            return np.array([self.fn(o) for o in obs]) if obs.ndim == 2 else np.int64(self.fn(obs))
        if isinstance(obs, dict) and np.ndim(obs["observation"]) == 2:
            action = np.stack([self.fn({k: v[i] for k, v in obs.items()}) for i in range(len(obs["observation"]))])
        else:
            action = self.fn(obs)
        return np.clip(action, -self.bound, self.bound).astype(np.float32)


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
