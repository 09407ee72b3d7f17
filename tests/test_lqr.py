"""Known-dynamics control: LQR and iLQR on the `dynamics=true` models, the planning loop, and `lfd eval`."""

from __future__ import annotations

import json

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch
import yaml

from lfd.algos.ilqr import ILQR, solve
from lfd.algos.lqr import LQR, lqr_gain
from lfd.algos.planning import build_cost
from lfd.config import ILQRConfig, LQRConfig, TrueDynamicsConfig
from lfd.dynamics import build_dynamics
from lfd.policy import PlanningPolicy
from lfd.runs.evaluate import evaluate

TRUE = TrueDynamicsConfig()


# ----------------------------------------------------------------------------------- LQR's gain
def test_lqr_gain_of_a_scalar_system_matches_the_closed_form():
    # x' = a x + b u, cost q x^2 + r u^2: the DARE p = q + a^2 p - (a b p)^2 / (r + b^2 p) is the
    # quadratic b^2 p^2 + (r (1 - a^2) - q b^2) p - q r = 0, whose positive root is P; K = a b p / (r + b^2 p)
    a, b, q, r = 1.2, 0.5, 2.0, 0.3
    c = r * (1 - a ** 2) - q * b ** 2
    p = (-c + np.sqrt(c ** 2 + 4 * b ** 2 * q * r)) / (2 * b ** 2)
    k, p_solved = lqr_gain(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert p_solved[0, 0] == pytest.approx(p, rel=1e-10)
    assert k[0, 0] == pytest.approx(a * b * p / (r + b ** 2 * p), rel=1e-10)
    assert abs(a - b * k[0, 0]) < 1  # the unstable open loop (a > 1) is stabilised


def test_lqr_gain_of_a_double_integrator_is_the_riccati_recursion_s_fixed_point():
    dt = 0.1
    a = np.array([[1.0, dt], [0.0, 1.0]])
    b = np.array([[0.5 * dt ** 2], [dt]])
    q, r = np.diag([1.0, 0.1]), np.array([[0.01]])
    k, p = lqr_gain(a, b, q, r)
    value = q.copy()  # the finite-horizon recursion, run until it stops changing
    for _ in range(5000):
        gain = np.linalg.solve(r + b.T @ value @ b, b.T @ value @ a)
        value = q + a.T @ value @ (a - b @ gain)
    np.testing.assert_allclose(p, value, rtol=1e-8)
    np.testing.assert_allclose(k, gain, rtol=1e-8)
    assert np.max(np.abs(np.linalg.eigvals(a - b @ k))) < 1


# ---------------------------------------------------------------------- the known models' steps
def real_env_step(env, dynamics, x, u):
    """The env's own step from state x (set through the simulator), read back as a planning state."""
    unwrapped = env.unwrapped
    if hasattr(unwrapped, "set_state"):
        unwrapped.set_state(x[:unwrapped.model.nq], x[unwrapped.model.nq:])
    else:
        unwrapped.state = x.copy()
    unwrapped.step(np.asarray(u, dtype=np.float64))
    return dynamics.read_state(env, None)


def finite_difference_jacobians(env, dynamics, x, u, eps=1e-6):
    n, m = len(x), len(u)
    a = np.stack([(real_env_step(env, dynamics, x + eps * e, u) - real_env_step(env, dynamics, x - eps * e, u))
                  / (2 * eps) for e in np.eye(n)], axis=1)
    b = np.stack([(real_env_step(env, dynamics, x, u + eps * e) - real_env_step(env, dynamics, x, u - eps * e))
                  / (2 * eps) for e in np.eye(m)], axis=1)
    return a, b


@pytest.mark.parametrize("env_id, integrator", [
    ("InvertedPendulum-v5", None),  # RK4: finite differences of the env step
    ("InvertedDoublePendulum-v5", None),
    ("InvertedPendulum-v5", mujoco.mjtIntegrator.mjINT_EULER),  # Euler: mjd_transitionFD, chained over frame_skip
    ("Pendulum-v1", None),  # analytic Jacobians of its equations
])
def test_linearised_env_step_matches_finite_differences_of_the_real_step(env_id, integrator):
    env = gym.make(env_id)
    env.reset(seed=3)
    if integrator is not None:
        env.unwrapped.model.opt.integrator = integrator
    dynamics = build_dynamics(TRUE, env)
    if integrator is not None:
        assert dynamics.uses_transition_fd
    x = dynamics.read_state(env, None) + np.random.default_rng(0).normal(0, 0.05, dynamics.state_size)
    u = 0.3 * dynamics.action_high
    a, b = dynamics.linearise(x, u)
    a_fd, b_fd = finite_difference_jacobians(env, dynamics, x, u)
    np.testing.assert_allclose(a, a_fd, atol=1e-6)
    np.testing.assert_allclose(b, b_fd, atol=1e-6)
    np.testing.assert_allclose(dynamics.step(x, u), real_env_step(env, dynamics, x, u), atol=1e-12)
    assert np.abs(b).max() > 1e-3  # the action moves the state: not a trivially zero comparison


@pytest.mark.parametrize("integrator", [None, mujoco.mjtIntegrator.mjINT_EULER])
def test_a_control_at_its_bound_is_differenced_one_sided_by_both_routes(integrator):
    """At u = high a centred difference would clip u + eps back to u and halve B's column; both routes agree
    with the one-sided derivative inside the bounds, as mjd_transitionFD gives at ctrl limits."""
    env = gym.make("InvertedPendulum-v5")
    env.reset(seed=3)
    if integrator is not None:
        env.unwrapped.model.opt.integrator = integrator
    dynamics = build_dynamics(TRUE, env)
    x = dynamics.read_state(env, None)
    for u in (dynamics.action_high, dynamics.action_low):
        _, b = dynamics.linearise(x, u)
        inside = u - 1e-6 * np.sign(u)  # one step inside the bound: the derivative there
        one_sided = (real_env_step(env, dynamics, x, u) - real_env_step(env, dynamics, x, inside)) / (u - inside)
        np.testing.assert_allclose(b[:, 0], one_sided, rtol=1e-4, atol=1e-7)


def test_unknown_dynamics_and_setpoint_sizes_are_refused_with_one_line():
    from lfd.errors import LfdError

    with pytest.raises(LfdError, match="no known model of MountainCarContinuous-v0"):
        build_dynamics(TRUE, gym.make("MountainCarContinuous-v0"))
    dynamics = build_dynamics(TRUE, gym.make("InvertedPendulum-v5"))
    with pytest.raises(LfdError, match=r"algo.setpoint has 3 values; the planning state \(qpos, qvel\) of "
                                       r"InvertedPendulum-v5 has 4"):
        LQR(LQRConfig(setpoint=[0.0, 0.0, 0.0]), dynamics)


# ------------------------------------------------------------------------------------- control
def test_lqr_holds_inverted_pendulum_upright_for_whole_episodes():
    env = gym.make("InvertedPendulum-v5")
    planner = LQR(LQRConfig(), build_dynamics(TRUE, env))
    np.testing.assert_allclose(planner.x_star, np.zeros(4))  # the env's initial state: upright, at rest
    result = evaluate(PlanningPolicy(planner, env), env, episodes=5, seed=1_000_000)
    assert result["returns"] == [1000.0] * 5  # every step alive, to the time limit


def test_ilqr_cost_falls_monotonically_on_pendulum_swing_up():
    env = gym.make("Pendulum-v1")
    dynamics = build_dynamics(TRUE, env)
    cfg = ILQRConfig()
    cost = build_cost(cfg, dynamics, cfg.terminal_weight)  # Pendulum-v1's -reward
    hanging = np.array([np.pi, 0.0])
    guess = np.random.default_rng(0).uniform(-1, 1, (100, 1))  # as anassinator/ilqr's example starts
    solution = solve(dynamics, cost, hanging, guess, cfg, max_iterations=200)
    costs = solution.costs
    assert solution.iterations >= 5 and len(costs) >= 5
    assert all(after < before for before, after in zip(costs, costs[1:]))  # every accepted step lowers it
    assert costs[-1] < 0.6 * costs[0]
    np.testing.assert_allclose(cost.total(solution.states, solution.actions), costs[-1])
    assert np.all(np.abs(solution.actions) <= 2.0)  # inside Pendulum's torque bounds


def test_ilqr_mpc_swings_pendulum_up_from_hanging_and_holds_it():
    env = gym.make("Pendulum-v1")
    env.reset(seed=0)
    env.unwrapped.state = np.array([np.pi, 0.0])
    planner = ILQR(ILQRConfig(), build_dynamics(TRUE, env))
    policy = PlanningPolicy(planner, env)
    obs, rewards = env.unwrapped._get_obs(), []
    for _ in range(200):
        obs, reward, *_ = env.step(policy.act(obs))
        rewards.append(reward)
    theta, speed = env.unwrapped.state
    assert abs((theta + np.pi) % (2 * np.pi) - np.pi) < 0.05 and abs(speed) < 0.1
    assert sum(rewards[-50:]) > -1.0  # upright and still for the last 2.5 s
    metrics = policy.metrics.pop()
    assert metrics["cost_after"] <= metrics["cost_before"] and metrics["iterations"] >= 1 and metrics["plan_ms"] > 0


# ----------------------------------------------------------------------------- through the CLI
def test_lqr_run_through_the_cli_then_lfd_eval(lfd, tmp_path):
    result = lfd("train", "algo=lqr", "env=inverted_pendulum", "trainer.total_steps=300", "trainer.log_every=100",
                 "trainer.eval_episodes=2")
    assert result.code == 0, result.err
    run = result.run_dir
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["dynamics"]["name"] == "true" and config["algo"]["cost"] == "auto"
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert all(row["train/plan_ms"] > 0 for row in rows if "sps" in row)
    assert rows[-1]["eval/return"] == 1000.0 and "eval/plan_ms" in rows[-1]
    state = torch.load(run / "checkpoints" / "step_300" / "state.pt", weights_only=True)
    assert state["agent"]["K"].shape == (1, 4) and state["agent"]["x_star"].shape == (4,)

    evaluated = lfd("eval", str(run), "episodes=2", f"out={tmp_path / 'evals'}")
    assert evaluated.code == 0, evaluated.err
    (written,) = (tmp_path / "evals").glob("eval_*.json")
    assert json.loads(written.read_text())["returns"] == [1000.0, 1000.0]

    resumed = lfd("train", f"resume={run}", "trainer.total_steps=500")
    assert resumed.code == 0, resumed.err
    assert json.loads((run / "run.json").read_text())["step"] == 500


def test_ilqr_mpc_on_a_mujoco_env_through_the_cli(lfd):
    result = lfd("train", "algo=ilqr", "env=inverted_pendulum", "env.max_episode_steps=40", "env.num_envs=2",
                 "algo.horizon=10", "algo.first_iterations=10", "trainer.total_steps=80", "trainer.log_every=40",
                 "trainer.eval_episodes=1")
    assert result.code == 0, result.err
    rows = [json.loads(line) for line in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    last_train = [row for row in rows if "sps" in row][-1]  # step 80: 40 steps in each of the 2 envs
    assert last_train["train/episode_length"] == 40.0 and last_train["episodes"] == 2  # a planner per env, each held up
    final = rows[-1]
    assert final["eval/return"] == 40.0  # held for the (shortened) episode
    assert final["eval/cost_after"] <= final["eval/cost_before"] and final["eval/iterations"] >= 1


def test_cfg_job_and_help_show_the_dynamics_group(lfd):
    job = lfd("train", "algo=ilqr", "env=pendulum", "--cfg", "job")
    assert job.code == 0, job.err
    cfg = yaml.safe_load(job.out)
    assert cfg["dynamics"]["name"] == "true" and cfg["algo"]["cost"] == "auto" and cfg["algo"]["horizon"] == 25
    explicit = lfd("train", "algo=lqr", "env=pendulum", "dynamics=true", "--cfg", "job")  # Hydra reads true as a bool
    assert explicit.code == 0, explicit.err
    helped = lfd("train", "--help", "algo=ilqr", "env=pendulum")
    assert helped.code == 0, helped.err
    assert "dynamics.fd_eps" in helped.out and "algo.horizon" in helped.out and "Pendulum-v1: angle^2" in helped.out


@pytest.mark.parametrize("args, message", [
    (["algo=lqr", "env=mountain_car_continuous"], "dynamics=true: lfd has no known model of MountainCarContinuous-v0"),
    (["algo=ilqr", "env=mountain_car_continuous", "dynamics=true"], "no known model of MountainCarContinuous-v0"),
    (["algo=lqr", "env=inverted_pendulum", "algo.setpoint=[0,0,0]"], "algo.setpoint has 3 values"),
    (["algo=ilqr", "env=inverted_double_pendulum", "algo.setpoint=[0,0]"], "InvertedDoublePendulum-v5 has 6"),
    (["algo=lqr", "env=cartpole"], "algo lqr needs continuous actions"),
    (["algo=ilqr", "env=acrobot"], "algo ilqr needs continuous actions"),
    (["algo=sac", "env=pendulum", "dynamics=true"], "algo sac learns without a model"),
    (["algo=lqr", "env=pendulum", "dynamics=none"], "algo lqr plans with a model of the dynamics"),
    (["algo=ilqr", "env=inverted_pendulum", "algo.cost=reward"], "cannot compute InvertedPendulum-v5's reward"),
    (["algo=lqr", "env=pendulum", "algo.setpoint=[0,0]"], "add algo.cost=quadratic"),
    (["algo=lqr", "env=pendulum", "env.vector_mode=async"], "use env.vector_mode=sync"),
])
def test_bad_planner_input_is_one_line_and_leaves_no_run_dir(lfd, args, message):
    result = lfd("train", *args)
    assert result.code == 2, result.err
    assert message in result.err and result.err.strip().count("\n") == 0, result.err
    assert not result.runs_root.exists() or not any(result.runs_root.iterdir())  # not even an empty <algo>/<env>
