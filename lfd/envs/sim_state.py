"""Simulator state: capture it at an observation, and restore it exactly (demo-state resets, validation).

MuJoCo envs: ``qpos``, ``qvel``, mocap pose, goal, time, plus ``qacc_warmstart`` and the bodies'
``xpos``/``xquat``. The last two matter: Fetch's action moves the mocap target relative to the
gripper body's ``xpos`` as the previous ``mj_step`` left it (one substep stale), so a restore that
only recomputes kinematics from ``qpos`` drifts by about 5e-3 after one step; restoring them
reproduces the recorded next observation to ~1e-14. Classic-control envs (CartPole, Acrobot,
MountainCar, Pendulum) keep their whole state in ``env.unwrapped.state``, recorded as ``classic_state``.
"""

from __future__ import annotations

from typing import Optional

import gymnasium as gym
import numpy as np

from lfd.errors import LfdError

STATE_KEYS = ("qpos", "classic_state")  # a dataset with either key can restore its states


def has_states(infos) -> bool:
    return bool(infos) and any(k in infos for k in STATE_KEYS)


def randomiser(env: gym.Env, sampling_params: bool = True):
    """The env's RandomisedEnv wrapper (lfd.envs.randomise) when it samples parameters, else None;
    ``sampling_params=False``: the wrapper whatever it randomises (observations and actions too)."""
    from lfd.envs.randomise import RandomisedEnv

    while isinstance(env, gym.Wrapper):
        if isinstance(env, RandomisedEnv) and (env.params or not sampling_params):
            return env
        env = env.env
    return None


def sim_state(env: gym.Env) -> Optional[dict]:
    """The simulator state of the env's current observation: MuJoCo's, or a classic-control env's
    ``state`` vector; None for other envs. Under dynamics randomisation it includes the episode's
    parameter values (``randomisation``), which the model needs to reproduce the next step."""
    state = _sim_state(env)
    wrapper = randomiser(env)
    if state is not None and wrapper is not None:
        state["randomisation"] = wrapper.values.copy()
    return state


def _sim_state(env: gym.Env) -> Optional[dict]:
    u = env.unwrapped
    data = getattr(u, "data", None)
    if data is None or not hasattr(data, "qpos"):
        vector = getattr(u, "state", None)
        if isinstance(u, _classic_control_envs()) and vector is not None:
            return {"classic_state": np.array(vector, dtype=np.float64)}
        return None
    state = {"qpos": data.qpos.copy(), "qvel": data.qvel.copy(), "time": np.array([data.time]),
             "qacc_warmstart": data.qacc_warmstart.copy(), "xpos": data.xpos.copy(), "xquat": data.xquat.copy()}
    if u.model.nmocap:
        state["mocap_pos"] = data.mocap_pos.copy()
        state["mocap_quat"] = data.mocap_quat.copy()
    if hasattr(u, "goal"):
        state["goal"] = np.asarray(u.goal, dtype=np.float64).copy()
    return state


def restore_sim_state(env: gym.Env, state: dict, elapsed_steps: int = 0):
    """Put the simulator into a recorded state and return the observation there.

    ``elapsed_steps`` sets the TimeLimit's counter, so an episode started mid-demonstration ends
    where the demonstration would have. Call ``env.reset()`` first (it also clears wrappers' state).
    """
    import mujoco

    if "randomisation" in state:  # the model's parameters first: the state was recorded under them
        wrapper = randomiser(env)
        if wrapper is None:
            raise LfdError("the recorded states were collected under dynamics randomisation; restoring them needs "
                           "an env that randomises the same parameters (randomisation=dynamics)")
        wrapper.set_values(np.asarray(state["randomisation"], dtype=np.float64))
    u = env.unwrapped
    if "classic_state" in state:
        return _restore_classic_state(env, state, elapsed_steps)
    if getattr(u, "data", None) is None:
        raise LfdError(f"{env.spec.id if env.spec else env}: recorded states cannot be restored (not a MuJoCo env)")
    u.data.qpos[:] = state["qpos"]
    u.data.qvel[:] = state["qvel"]
    if "mocap_pos" in state:
        u.data.mocap_pos[:] = state["mocap_pos"]
        u.data.mocap_quat[:] = state["mocap_quat"]
    u.data.time = float(np.asarray(state["time"]).reshape(-1)[0])
    if "qacc_warmstart" in state:
        u.data.qacc_warmstart[:] = state["qacc_warmstart"]
    mujoco.mj_forward(u.model, u.data)
    if "xpos" in state:  # as mj_step left them, one substep behind qpos: the next action uses them
        u.data.xpos[:] = state["xpos"]
        u.data.xquat[:] = state["xquat"]
    if "goal" in state:
        u.goal = np.asarray(state["goal"]).copy()
    _set_elapsed_steps(env, elapsed_steps)
    return u._get_obs()


def _set_elapsed_steps(env: gym.Env, elapsed_steps: int) -> None:
    wrapper = env
    while isinstance(wrapper, gym.Wrapper):
        if isinstance(wrapper, gym.wrappers.TimeLimit):
            wrapper._elapsed_steps = elapsed_steps
        wrapper = wrapper.env


def _classic_control_envs() -> tuple:
    from gymnasium.envs.classic_control import AcrobotEnv, CartPoleEnv, MountainCarEnv, PendulumEnv
    from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv

    return AcrobotEnv, CartPoleEnv, MountainCarEnv, PendulumEnv, Continuous_MountainCarEnv


def _restore_classic_state(env: gym.Env, state: dict, elapsed_steps: int):
    u = env.unwrapped
    if not isinstance(u, _classic_control_envs()):
        raise LfdError(f"{env.spec.id if env.spec else env}: a classic-control state cannot be restored here")
    u.state = np.array(state["classic_state"], dtype=np.float64)
    _set_elapsed_steps(env, elapsed_steps)
    for observe in ("_get_obs", "_get_ob"):  # Pendulum, Acrobot: the observation is a function of the state
        if hasattr(u, observe):
            return getattr(u, observe)()
    return np.array(u.state, dtype=np.float32)  # CartPole, MountainCar: the observation is the state
