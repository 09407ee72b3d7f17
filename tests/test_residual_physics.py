"""dynamics=residual (lfd/dynamics/residual.py): the nominal simulator plus a learned correction, against
a "real" InvertedPendulum-v5 whose bodies are 1.5x heavier; and algo=pets dynamics=residual via the CLI."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from lfd.config import ResidualDynamicsConfig
from lfd.dynamics import build_dynamics
from lfd.dynamics.mujoco_sim import MujocoDynamics, random_segments

ENV_ID = "InvertedPendulum-v5"
SEGMENT = 5  # steps per collected segment: held-out k-step errors run along them


def real_env(mass_scale: float):
    """The "real system": InvertedPendulum-v5 with every body's mass scaled (the nominal one at 1.0)."""
    env = gym.make(ENV_ID)
    env.unwrapped.model.body_mass[:] *= mass_scale
    return env


def residual_model(env, **overrides):
    torch.manual_seed(0)
    return build_dynamics(ResidualDynamicsConfig(**overrides), env)


def collect_segments(env, segments: int, seed: int):
    """Random-action segments of SEGMENT steps from reset states (lfd.dynamics.mujoco_sim.random_segments):
    states (S, SEGMENT + 1, 4), actions (S, SEGMENT, 1)."""
    return random_segments(env, segments, SEGMENT, seed, first_reset_seed=seed * 10_000)


def transitions(states, actions):
    """(x, u, r, x') rows of the segments (the reward is unused here: zeros)."""
    x, x_next = states[:, :-1].reshape(-1, 4), states[:, 1:].reshape(-1, 4)
    return x, actions.reshape(-1, 1), np.zeros(len(x)), x_next


def k_step_mse(predict, states, actions, k: int) -> float:
    """Open-loop error after k steps from each segment's start, ``predict(x (B, n), u (B, m)) -> x'``."""
    x = states[:, 0]
    for t in range(k):
        x = predict(x, actions[:, t])
    return float(((x - states[:, k]) ** 2).mean())


# ------------------------------------------------------------------------------------ the model
def test_an_unfitted_residual_model_is_exactly_the_nominal_simulator():
    env = real_env(1.5)
    model = residual_model(env)
    nominal = MujocoDynamics(gym.make(ENV_ID))
    assert model.sim.model is not env.unwrapped.model  # a model of its own, as shipped
    np.testing.assert_allclose(model.sim.model.body_mass, nominal.model.body_mass)
    assert not np.allclose(model.sim.model.body_mass[1:], env.unwrapped.model.body_mass[1:])
    rng = np.random.default_rng(0)
    x, u = rng.normal(0, 0.1, 4), np.array([0.7])
    np.testing.assert_array_equal(model.step(x, u), nominal.step(x, u))
    plans = torch.as_tensor(rng.uniform(-3, 3, (3, 6, 1)), dtype=torch.float32)
    states, _ = model.rollout_batch(x, plans, particles=2)
    for c in range(3):
        expected = nominal.rollout(x, plans[c].double().numpy())
        torch.testing.assert_close(states[c, 1], torch.as_tensor(expected, dtype=torch.float32))
    a, b = model.linearise(x, u)
    a_sim, b_sim = nominal.linearise(x, u)
    np.testing.assert_allclose(a, a_sim)
    np.testing.assert_allclose(b, b_sim)


def test_under_heavier_bodies_the_residual_model_predicts_held_out_transitions_far_better_than_the_simulator():
    env = real_env(1.5)
    model = residual_model(env)
    model.fit(*transitions(*collect_segments(env, 80, seed=0)))  # 400 real transitions
    test_states, test_actions = collect_segments(env, 40, seed=1)

    def simulator(x, u):
        return model.simulate(x, u)

    def corrected(x, u):
        return model.predict(x, u)[0]

    for k, factor in ((1, 0.05), (SEGMENT, 0.2)):
        sim_error = k_step_mse(simulator, test_states, test_actions, k)
        residual_error = k_step_mse(corrected, test_states, test_actions, k)
        assert residual_error < factor * sim_error, (k, residual_error, sim_error)


def test_without_a_mismatch_the_residual_model_is_no_worse_than_the_simulator():
    env = real_env(1.0)
    model = residual_model(env)
    metrics = model.fit(*transitions(*collect_segments(env, 40, seed=0)))
    assert metrics["model_sim_mse"] < 1e-12  # the simulator is the real system: nothing to correct
    test_states, test_actions = collect_segments(env, 20, seed=1)
    sim_error = k_step_mse(model.simulate, test_states, test_actions, SEGMENT)
    residual_error = k_step_mse(lambda x, u: model.predict(x, u)[0], test_states, test_actions, SEGMENT)
    assert residual_error <= sim_error + 1e-9, (residual_error, sim_error)


def test_a_fitted_model_linearises_as_the_simulator_plus_the_correction_and_round_trips_its_state():
    env = real_env(1.5)
    model = residual_model(env, epochs=30)
    model.fit(*transitions(*collect_segments(env, 30, seed=0)))
    x, u = np.array([0.01, 0.05, -0.1, 0.2]), np.array([0.5])
    a, b = model.linearise(x, u)
    eps = 1e-3  # centred differences of the whole step (the correction runs in float32)
    columns = [(model.step(x + eps * e, u) - model.step(x - eps * e, u)) / (2 * eps) for e in np.eye(4)]
    np.testing.assert_allclose(a, np.stack(columns, 1), atol=2e-2)
    np.testing.assert_allclose(b[:, 0], (model.step(x, u + eps) - model.step(x, u - eps)) / (2 * eps), atol=2e-2)
    assert np.abs(a - model.sim.linearise(x, u)[0]).max() > 1e-4  # the correction is in it
    other = residual_model(real_env(1.5))
    other.load_state_dict(model.state_dict())
    np.testing.assert_array_equal(other.step(x, u), model.step(x, u))


# ------------------------------------------------------------------------------- through the CLI
def test_pets_on_residual_physics_trains_checkpoints_and_evaluates(lfd, tmp_path):
    result = lfd("train", "algo=pets", "dynamics=residual", "env=inverted_pendulum", "env.max_episode_steps=30",
                 "trainer.total_steps=60", "algo.random_steps=30", "algo.train_every=30", "trainer.eval_episodes=1",
                 "trainer.log_every=30", "algo.particles=1", "algo.population=40", "algo.elites=5",
                 "algo.iterations=2", "algo.horizon=10", "dynamics.epochs=30", "randomisation=dynamics",
                 "randomisation.params.body_mass=[1.5,1.5]")
    assert result.code == 0, result.err
    run = result.run_dir
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    fitted = [row for row in rows if "train/model_val_mse" in row]
    assert fitted and all(row["train/model_sim_mse"] > 0 for row in fitted)  # the real env is heavier
    state = torch.load(run / "checkpoints" / "step_60" / "state.pt", weights_only=True)["agent"]
    assert state["data"]["obs"].shape == (60, 4) and bool(state["model"]["fitted"])
    assert "residual physics" in (run / "train.log").read_text()
    evaluated = lfd("eval", str(run), "episodes=1", f"out={tmp_path / 'evals'}")
    assert evaluated.code == 0, evaluated.err


@pytest.mark.parametrize("args, message", [
    (["env=pendulum"], "dynamics=residual corrects a known simulator: lfd has none of Pendulum-v1"),
    (["env=mountain_car_continuous"], "lfd has none of MountainCarContinuous-v0"),
    (["env=halfcheetah"], "HalfCheetah-v5's observation is not that state"),
])
def test_residual_physics_without_a_simulator_to_correct_is_one_line_and_leaves_no_run_dir(lfd, args, message):
    result = lfd("train", "algo=pets", "dynamics=residual", *args)
    assert result.code == 2, result.err
    assert message in result.err and result.err.strip().count("\n") == 0, result.err
    assert not result.runs_root.exists() or not any(result.runs_root.iterdir())
