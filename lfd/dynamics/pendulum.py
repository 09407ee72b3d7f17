"""Pendulum-v1's own equations as a known model (``dynamics=true`` on gymnasium's classic Pendulum).

gymnasium's ``PendulumEnv.step`` with x = (theta, theta_dot), u = torque clipped to +-max_torque:

    theta_dot' = clip(theta_dot + (3 g / (2 l) sin(theta) + 3 / (m l^2) u) dt, -max_speed, max_speed)
    theta'     = theta + theta_dot' dt

and its reward -(angle_normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2), taken at the state before
the step: a quadratic cost in (wrapped angle, theta_dot, u), so ``reward_weights`` gives it exactly.
The Jacobians are analytic. g, m, l, dt, max_speed and max_torque are read from the env at every
call, so a randomised pendulum (randomisation=dynamics samples m and l) is planned with its true values.
"""

from __future__ import annotations

import math

import numpy as np

from lfd.dynamics.base import Dynamics, env_identity

TWO_PI = 2.0 * math.pi


def wrap_angle(theta):
    """theta in [-pi, pi): gymnasium's angle_normalize."""
    return (theta + math.pi) % TWO_PI - math.pi


class PendulumDynamics(Dynamics):
    state_size = 2
    tangent_size = 2
    position_size = 1
    action_size = 1
    state_names = "(theta, theta_dot)"

    def __init__(self, env):
        self.env = env.unwrapped  # its parameters, read live
        self.action_low = np.asarray(env.action_space.low, dtype=np.float64)
        self.action_high = np.asarray(env.action_space.high, dtype=np.float64)
        self.env_id, self.env_kwargs = env_identity(env, "Pendulum")

    @property
    def dt(self) -> float:
        return float(self.env.dt)

    def read_state(self, env, obs) -> np.ndarray:
        return np.array(env.unwrapped.state, dtype=np.float64)

    def default_setpoint(self) -> np.ndarray:
        return np.zeros(2)  # upright, at rest

    def reward_weights(self):
        return np.array([1.0, 0.1]), np.array([0.001]), np.zeros(2), np.zeros(1)

    def difference(self, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        out = np.array(x - ref, dtype=np.float64)
        out[..., 0] = wrap_angle(out[..., 0])  # one turn round is no deviation
        return out

    def _constants(self):
        e = self.env
        return 3.0 * e.g / (2.0 * e.l), 3.0 / (e.m * e.l ** 2), float(e.dt), float(e.max_speed), float(e.max_torque)

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        gravity, gain, dt, max_speed, max_torque = self._constants()
        torque = min(max(float(u[0]), -max_torque), max_torque)
        speed = float(x[1]) + (gravity * math.sin(float(x[0])) + gain * torque) * dt
        speed = min(max(speed, -max_speed), max_speed)
        return np.array([float(x[0]) + speed * dt, speed])

    def rollout(self, x0: np.ndarray, actions: np.ndarray) -> np.ndarray:
        # the same step on Python floats: a horizon of 50 costs ~50 us instead of ~500 us of numpy scalars
        gravity, gain, dt, max_speed, max_torque = self._constants()
        theta, speed = float(x0[0]), float(x0[1])
        out = [(theta, speed)]
        for u in np.asarray(actions, dtype=np.float64)[:, 0].tolist():
            torque = min(max(u, -max_torque), max_torque)
            speed = min(max(speed + (gravity * math.sin(theta) + gain * torque) * dt, -max_speed), max_speed)
            theta = theta + speed * dt
            out.append((theta, speed))
        return np.array(out)

    def linearise_trajectory(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        gravity, gain, dt, max_speed, max_torque = self._constants()
        theta, speed, u = states[:-1, 0], states[:-1, 1], actions[:, 0]
        raw_speed = speed + (gravity * np.sin(theta) + gain * np.clip(u, -max_torque, max_torque)) * dt
        free = (np.abs(raw_speed) <= max_speed).astype(np.float64)  # a clipped speed does not move
        d_speed = np.stack([free * gravity * np.cos(theta) * dt, free], axis=-1)  # d theta_dot' / d x
        d_speed_u = free * gain * dt * (np.abs(u) <= max_torque)  # (a bound reached from inside still moves it)
        a = np.zeros((len(u), 2, 2))
        a[:, 1, :] = d_speed
        a[:, 0, :] = np.array([1.0, 0.0]) + dt * d_speed
        b = np.zeros((len(u), 2, 1))
        b[:, 1, 0] = d_speed_u
        b[:, 0, 0] = dt * d_speed_u
        return a, b

    def linearise(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.linearise_trajectory(np.stack([x, x]), np.asarray(u, dtype=np.float64)[None])
        return a[0], b[0]
