"""The `dynamics` group: the model a planner (algo=lqr|ilqr) predicts the next state with.

``dynamics=true`` is the environment's own dynamics, known exactly: the MuJoCo simulator for
gymnasium's MuJoCo envs (:mod:`lfd.dynamics.mujoco_sim`) and the equations of Pendulum-v1
(:mod:`lfd.dynamics.pendulum`). Learned models (``ensemble``, ``mlp``: :mod:`lfd.dynamics.learned`;
``gn``: :mod:`lfd.dynamics.graph`, a graph network over a MuJoCo model's bodies and joints) are :class:`~lfd.dynamics.base.Dynamics` whose ``read_state`` takes the
observation, built here by name, and trained by algo=pets on the transitions the planning loop
collects (lfd/loops/planning.py). ``residual`` (:mod:`lfd.dynamics.residual`) is both: the nominal
simulator plus a correction learned the same way.
"""

from __future__ import annotations

from lfd.dynamics.base import Dynamics
from lfd.errors import LfdError, one_of

DYNAMICS = ("none", "true", "ensemble", "mlp", "residual", "gn")  # the options of conf/dynamics/
LEARNED = ("ensemble", "mlp")


def build_dynamics(dynamics_cfg, env) -> Dynamics:
    """The model ``dynamics_cfg`` names, for the env it will plan in (one per env: it reads that env)."""
    if dynamics_cfg.name == "true":
        return true_dynamics(env, dynamics_cfg)
    if dynamics_cfg.name in LEARNED:
        from lfd.dynamics.learned import LearnedDynamics

        return LearnedDynamics(dynamics_cfg, env)
    if dynamics_cfg.name == "residual":
        from lfd.dynamics.residual import ResidualPhysicsDynamics

        return ResidualPhysicsDynamics(dynamics_cfg, env)
    if dynamics_cfg.name == "gn":
        from lfd.dynamics.graph import GraphNetworkDynamics

        return GraphNetworkDynamics(dynamics_cfg, env)
    if dynamics_cfg.name == "none":
        raise LfdError("a planner needs a model of the dynamics: dynamics=true (the env's own)")
    raise one_of("dynamics", dynamics_cfg.name, DYNAMICS)


def true_dynamics(env, dynamics_cfg) -> Dynamics:
    """The env's own dynamics, where lfd knows them; a one-line error where it does not."""
    from gymnasium.envs.classic_control import PendulumEnv

    unwrapped = env.unwrapped
    if isinstance(unwrapped, PendulumEnv):
        from lfd.dynamics.pendulum import PendulumDynamics

        return PendulumDynamics(env)
    if _is_mujoco_env(unwrapped):
        from lfd.dynamics.mujoco_sim import MujocoDynamics

        return MujocoDynamics(env, dynamics_cfg.fd_eps, dynamics_cfg.fd_centered)
    env_id = env.spec.id if env.spec is not None else type(unwrapped).__name__
    raise LfdError(f"dynamics=true: lfd has no known model of {env_id}; it knows gymnasium's MuJoCo envs "
                   "(MujocoEnv: InvertedPendulum, Hopper, ...: the simulator itself) and Pendulum-v1 (its equations)")


def _is_mujoco_env(unwrapped) -> bool:
    """A gymnasium MujocoEnv: its action is the actuators' ctrl, held for frame_skip mj_steps. (Fetch and
    other gymnasium-robotics envs move mocap bodies from the action: the simulator alone is not their step.)"""
    try:
        from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
    except ImportError:  # mujoco missing: then no env is a MuJoCo env
        return False
    return isinstance(unwrapped, MujocoEnv)
