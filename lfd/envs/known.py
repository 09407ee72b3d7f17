"""What lfd knows of built-in envs' rewards and terminations from their observations, for the
model-based algorithms, which must score and stop imagined transitions the env never ran: PETS plans
with :data:`KNOWN_REWARDS` (lfd/algos/pets.py) and MBPO pays and stops its model rows with them and
:data:`TERMINATIONS` (lfd/algos/mbpo.py). Each function restates gymnasium's own code for that env
(its ``step``); an env not listed here needs a learned reward head, and rows that never terminate.
"""

from __future__ import annotations

import torch

POLE_LIMIT = 0.2  # InvertedPendulum's terminal |angle| (rad): gymnasium's healthy range is [-0.2, 0.2]


def inverted_pendulum_healthy(obs: torch.Tensor) -> torch.Tensor:
    """InvertedPendulum-v4/v5's health check on observations (..., 4): every entry finite and
    |pole angle| = |obs[1]| <= 0.2; the env terminates at the first step that fails it."""
    return torch.isfinite(obs).all(-1) & (obs[..., 1].abs() <= POLE_LIMIT)


def pendulum_reward(states: torch.Tensor, plans: torch.Tensor) -> torch.Tensor:
    """Pendulum-v1's reward at the state before each step: obs = (cos theta, sin theta, theta_dot),
    r = -(theta^2 + 0.1 theta_dot^2 + 0.001 u^2), u clipped to +-2, theta in [-pi, pi)."""
    theta = torch.atan2(states[..., :-1, 1], states[..., :-1, 0])
    speed = states[..., :-1, 2]
    torque = plans[:, None, :, 0].clamp(-2.0, 2.0)
    return -(theta ** 2 + 0.1 * speed ** 2 + 0.001 * torque ** 2)


def inverted_pendulum_reward(states: torch.Tensor, plans: torch.Tensor) -> torch.Tensor:
    """InvertedPendulum-v5's reward: 1 for a step whose s' is healthy (all finite, |pole angle| =
    |obs[1]| <= 0.2), 0 for the one that is not, where the env terminates; so a particle earns 1 per
    step up to its first unhealthy state and nothing after it (the episode would have ended)."""
    return torch.cumprod(inverted_pendulum_healthy(states[..., 1:, :]).float(), dim=-1)


def reacher_reward(env_kwargs: dict):
    """Reacher-v5's reward for the weights the env was made with (gymnasium's defaults 1 and 1), and its
    description: r = -w_dist ||fingertip - target|| - w_ctrl ||a||^2, the distance read from s' (its
    last two entries; the env computes it after the step, and the two bodies share a height)."""
    dist = float(env_kwargs.get("reward_dist_weight", 1.0))
    ctrl = float(env_kwargs.get("reward_control_weight", 1.0))

    def reward(states: torch.Tensor, plans: torch.Tensor) -> torch.Tensor:
        gap = states[..., 1:, 8:10].norm(dim=-1)
        return -dist * gap - ctrl * plans.pow(2).sum(-1)[:, None]

    return reward, f"Reacher-v5's reward -{dist:g} ||fingertip - target|| - {ctrl:g} ||a||^2"


HEALTHY = ("InvertedPendulum's healthy reward (+1 per step while |angle| <= 0.2 and finite, 0 from the first "
           "step that is not)")
# env id -> (env kwargs -> (reward of (states (C, P, T + 1, n), plans (C, T, m)) -> (C, P, T), what it is))
KNOWN_REWARDS = {
    "Pendulum-v1": lambda kwargs: (pendulum_reward, "Pendulum-v1's reward -(theta^2 + 0.1 theta_dot^2 + 0.001 u^2)"),
    "InvertedPendulum-v5": lambda kwargs: (inverted_pendulum_reward, HEALTHY),
    # (not InvertedPendulum-v4: it pays 1 on its terminating step too; its reward is learned)
    "Reacher-v5": reacher_reward,
}


def known_reward(env_id: str, env_kwargs: dict | None = None):
    """(reward function, description) where lfd knows ``env_id``'s reward from (s, a, s') for an env made
    with ``env_kwargs``; else None."""
    make = KNOWN_REWARDS.get(env_id)
    return None if make is None else make(env_kwargs or {})


# ------------------------------------------------------------------ terminations
def inverted_pendulum_done(next_obs: torch.Tensor) -> torch.Tensor:
    """InvertedPendulum-v4/v5: terminated unless every entry is finite and |angle| <= 0.2."""
    return ~inverted_pendulum_healthy(next_obs)


def hopper_termination(env_kwargs: dict | None = None):
    """Hopper-v4/v5's termination for an env made with ``env_kwargs`` (gymnasium's defaults: healthy while
    z > 0.7, the torso angle in (-0.2, 0.2) and the rest of qpos and qvel inside (-100, 100)), read from the
    observation, whose positions start after x unless exclude_current_positions_from_observation=False; None
    with terminate_when_unhealthy=False (the env never terminates)."""
    kw = env_kwargs or {}
    if not kw.get("terminate_when_unhealthy", True):
        return None
    z_low, z_high = kw.get("healthy_z_range", (0.7, float("inf")))
    a_low, a_high = kw.get("healthy_angle_range", (-0.2, 0.2))
    s_low, s_high = kw.get("healthy_state_range", (-100.0, 100.0))
    skip = 0 if kw.get("exclude_current_positions_from_observation", True) else 1  # x leads the observation

    def hopper_done(next_obs: torch.Tensor) -> torch.Tensor:
        obs = next_obs[:, skip:]
        z, angle, rest = obs[:, 0], obs[:, 1], obs[:, 1:]
        healthy = (torch.isfinite(next_obs).all(-1) & (z > z_low) & (z < z_high) & (angle > a_low) & (angle < a_high)
                   & ((rest > s_low) & (rest < s_high)).all(-1))
        return ~healthy

    return hopper_done


# env id -> (env kwargs -> terminated(s' (R, n)) -> (R,) bool, or None), where lfd knows it from the observation
TERMINATIONS = {
    "InvertedPendulum-v5": lambda kwargs: inverted_pendulum_done, "InvertedPendulum-v4": lambda kwargs: inverted_pendulum_done,
    "Hopper-v5": hopper_termination, "Hopper-v4": hopper_termination,
}
