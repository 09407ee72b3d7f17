"""dynamics=gn (lfd/dynamics/graph.py): the graph network over a MuJoCo model's bodies and joints -- its
kinematics against MuJoCo's, learning InvertedPendulum's cart-and-pole chain, invariance to the order of
nodes and edges, batched shapes, checkpoints, and algo=pets dynamics=gn through the CLI."""

from __future__ import annotations

import json

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch

from lfd.config import GNDynamicsConfig
from lfd.dynamics import build_dynamics
from lfd.dynamics.graph import GraphNetwork, MujocoGraph
from lfd.dynamics.mujoco_sim import random_segments
from lfd.errors import LfdError

SMALL = {"hidden": 64, "latent": 32, "layers": 1}


def gn_model(env, **overrides):
    torch.manual_seed(0)
    return build_dynamics(GNDynamicsConfig(**{**SMALL, **overrides}), env)


def rows_of(states, actions):
    n = states.shape[-1]
    return states[:, :-1].reshape(-1, n), actions.reshape(-1, actions.shape[-1]), states[:, 1:].reshape(-1, n)


@pytest.mark.parametrize("env_id, kwargs", [("HalfCheetah-v5", {}), ("Ant-v5", {})])  # hinges and slides; a free joint
def test_the_torch_kinematics_are_mujocos(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    m, d = env.unwrapped.model, env.unwrapped.data
    graph, rng = MujocoGraph(m, env.unwrapped.frame_skip), np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(5):
        env.unwrapped.step(rng.uniform(env.action_space.low, env.action_space.high))
    d.qvel[:] += rng.normal(0, 1, m.nv)
    mujoco.mj_forward(m, d)
    xpos, xquat, lin, ang = (a[0].numpy() for a in graph.kinematics(torch.tensor(d.qpos)[None], torch.tensor(d.qvel)[None]))
    velocity = np.zeros((m.nbody, 6))
    for body in range(m.nbody):
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, body, velocity[body], 0)
    np.testing.assert_allclose(xpos, d.xpos, atol=1e-9)
    np.testing.assert_allclose(xquat, d.xquat, atol=1e-9)
    np.testing.assert_allclose(lin, velocity[:, 3:], atol=1e-9)
    np.testing.assert_allclose(ang, velocity[:, :3], atol=1e-9)
    moved = d.qpos.copy()  # joint-by-joint tangent changes integrate as MuJoCo does (the free joint's quaternion)
    step = rng.normal(0, 0.1, m.nv)
    mujoco.mj_integratePos(m, moved, step, 1.0)
    q, v = torch.tensor(d.qpos)[None], torch.tensor(d.qvel)[None]
    delta = graph.difference(q, v, torch.tensor(moved)[None], v)
    np.testing.assert_allclose(graph.integrate(q, v, delta)[0][0].numpy(), moved, atol=1e-9)


def test_where_the_body_stands_on_the_floor_is_no_node_feature():
    """HalfCheetah moved 5 m along x: every node's features (the world node's too) are the same."""
    env = gym.make("HalfCheetah-v5")
    env.reset(seed=0)
    m, d = env.unwrapped.model, env.unwrapped.data
    graph = MujocoGraph(m, env.unwrapped.frame_skip)
    q, v = torch.tensor(d.qpos)[None], torch.tensor(d.qvel)[None]
    moved = q.clone()
    moved[0, 0] += 5.0  # rootx
    ctrl = torch.zeros(1, m.nu)
    nodes, _, globals_ = graph.features(q, v, ctrl)
    moved_nodes, _, moved_globals = graph.features(moved, v, ctrl)
    torch.testing.assert_close(moved_nodes, nodes, rtol=0, atol=1e-5)
    torch.testing.assert_close(moved_globals, globals_)


def test_on_held_out_data_the_gn_predicts_the_cart_and_pole_far_better_than_no_motion():
    env = gym.make("InvertedPendulum-v5")  # world, cart (slide), pole (hinge): a 2-body chain
    model = gn_model(env, epochs=25, patience=25)
    assert (model.graph.nbody, model.graph.njnt) == (3, 2) and model.state_size == 4
    x, u, x_next = rows_of(*random_segments(env, 40, 5, seed=0, first_reset_seed=0))
    metrics = model.fit(x, u, np.zeros(len(x)), x_next)
    assert metrics["model_val_mse"] < 0.5 and metrics["model_rows"] == 200
    test_x, test_u, test_next = rows_of(*random_segments(env, 30, 5, seed=1, first_reset_seed=10_000))
    predicted, _ = model.predict(test_x, test_u)
    gn_error = ((predicted - test_next) ** 2).mean(0)
    still_error = ((test_x - test_next) ** 2).mean(0)  # no motion: x' = x
    assert np.all(gn_error < 0.2 * still_error), (gn_error, still_error)


def test_the_network_is_invariant_to_the_order_of_nodes_and_edges():
    torch.manual_seed(0)
    net = GraphNetwork(5, 4, 3, 2, 1, latent=16, hidden=32, layers=2, steps=2)
    nodes, edges, glob = torch.randn(6, 4, 5), torch.randn(6, 3, 4), torch.randn(6, 3)
    senders, receivers = torch.tensor([0, 1, 1]), torch.tensor([1, 2, 3])  # a small tree
    out, reward = net(nodes, edges, glob, senders, receivers)
    perm_nodes, perm_edges = torch.tensor([2, 0, 3, 1]), torch.tensor([2, 0, 1])
    new_index = torch.argsort(perm_nodes)  # old node i is now at new_index[i]
    out_p, reward_p = net(nodes[:, perm_nodes], edges[:, perm_edges], glob, new_index[senders[perm_edges]],
                          new_index[receivers[perm_edges]])
    torch.testing.assert_close(out_p, out[:, perm_edges], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(reward_p, reward, rtol=1e-5, atol=1e-5)
    wrong, _ = net(nodes[:, perm_nodes], edges[:, perm_edges], glob, senders[perm_edges], receivers[perm_edges])
    assert not torch.allclose(wrong, out[:, perm_edges], atol=1e-3)  # the graph's wiring matters


def test_trained_across_masses_the_gn_predicts_better_when_given_the_true_masses():
    """Sanchez-Gonzalez et al.'s generalisation: fitted on rows from light and heavy copies of the system
    (each row with its masses), the same weights predict the heavy copy far better from its own masses
    than from the light ones, and a body_mass of the wrong shape is one line."""
    def copy_with_masses(scale):
        env = gym.make("InvertedPendulum-v5")
        env.unwrapped.model.body_mass[:] *= scale
        return env

    light, heavy = copy_with_masses(0.5), copy_with_masses(2.0)
    parts = [rows_of(*random_segments(env, 20, 5, seed=i, first_reset_seed=100 * i)) for i, env in enumerate((light, heavy))]
    x, u, x_next = (np.concatenate(p) for p in zip(*parts))
    masses = np.concatenate([np.repeat(env.unwrapped.model.body_mass[None], len(p[0]), 0)
                             for env, p in zip((light, heavy), parts)])
    model = gn_model(light, epochs=25, patience=25)
    with pytest.raises(LfdError, match="body masses must be"):
        model.fit(x, u, np.zeros(len(x)), x_next, params=masses[:, :2])
    model.fit(x, u, np.zeros(len(x)), x_next, params=masses)
    told = gn_model(heavy, epochs=25)
    told.load_state_dict(model.state_dict())
    test_x, test_u, test_next = rows_of(*random_segments(heavy, 20, 5, seed=7, first_reset_seed=10_000))
    error_told = ((told.predict(test_x, test_u)[0] - test_next) ** 2).mean()
    error_light = ((model.predict(test_x, test_u)[0] - test_next) ** 2).mean()  # the light copy's masses
    assert error_told < 0.5 * error_light, (error_told, error_light)


def test_batched_shapes_checkpoint_round_trip_and_the_masses_it_sees():
    env = gym.make("HalfCheetah-v5")  # its default observation: qpos without rootx, then qvel
    model = gn_model(env, epochs=2)
    assert model.skip == 1 and model.state_size == 17 and model.graph.njnt == 9
    states, actions = random_segments(env, 4, 5, seed=0, first_reset_seed=0)
    x, u, x_next = rows_of(states[:, :, 1:], actions)  # as the observation: rootx left out
    model.fit(x, u, np.arange(len(x), dtype=float), x_next)
    plans = torch.rand(5, 7, 6) * 2 - 1
    rolled, rewards = model.rollout_batch(x[0], plans, particles=3)
    assert rolled.shape == (5, 3, 8, 17) and rewards.shape == (5, 3, 7)
    assert torch.equal(rolled[:, 0], rolled[:, 2]) and torch.isfinite(rolled).all()
    torch.testing.assert_close(rolled[1, 0, 1].double(), torch.as_tensor(model.step(x[0], plans[1, 0].numpy())),
                               rtol=1e-5, atol=1e-5)
    assert model.predict_mean(torch.as_tensor(x), torch.as_tensor(u)).shape == (len(x), 18)
    other = gn_model(gym.make("HalfCheetah-v5"), epochs=2)
    assert not np.allclose(other.predict(x, u)[0], model.predict(x, u)[0])
    other.load_state_dict(model.state_dict())
    np.testing.assert_array_equal(other.predict(x, u)[0], model.predict(x, u)[0])
    heavy = gym.make("HalfCheetah-v5")
    heavy.unwrapped.model.body_mass[:] *= 1.5  # the graph reads its masses from the env's model
    on_heavy = gn_model(heavy, epochs=2)
    on_heavy.load_state_dict(model.state_dict())
    assert not np.allclose(on_heavy.predict(x, u)[0], model.predict(x, u)[0])


def test_pets_on_the_gn_trains_checkpoints_resumes_and_evaluates(lfd, tmp_path):
    args = ["algo=pets", "dynamics=gn", "env=inverted_pendulum", "env.max_episode_steps=20", "trainer.total_steps=40",
            "algo.random_steps=20", "algo.train_every=20", "trainer.eval_episodes=1", "trainer.log_every=20",
            "algo.particles=1", "algo.population=20", "algo.elites=4", "algo.iterations=1", "algo.horizon=5",
            "dynamics.epochs=3", "dynamics.hidden=32", "dynamics.latent=16", "dynamics.layers=1"]
    result = lfd("train", *args)
    assert result.code == 0, result.err
    run = result.run_dir
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert any("train/model_val_mse" in row for row in rows)
    assert "graph network (3 bodies, 2 joints" in (run / "train.log").read_text()
    state = torch.load(run / "checkpoints" / "step_40" / "state.pt", weights_only=True)["agent"]
    assert state["data"]["obs"].shape == (40, 4) and bool(state["model"]["fitted"])
    from lfd.policy import load_policy

    policy = load_policy(run)
    for key, value in state["model"]["net"].items():
        torch.testing.assert_close(policy.agent.dynamics.net.state_dict()[key], value)
    resumed = lfd("train", f"resume={run}", "trainer.total_steps=60")
    assert resumed.code == 0, resumed.err
    after = torch.load(run / "checkpoints" / "step_60" / "state.pt", weights_only=True)["agent"]
    torch.testing.assert_close(after["data"]["obs"][:40], state["data"]["obs"])
    evaluated = lfd("eval", str(run), "episodes=1", f"out={tmp_path / 'evals'}")
    assert evaluated.code == 0, evaluated.err


def test_under_randomisation_the_gn_learns_from_each_episodes_masses_and_plans_with_its_envs(lfd, tmp_path):
    """lfd train randomisation=dynamics dynamics=gn: every transition is kept with the masses of the episode it
    came from (the randomiser's sample), the fit is told them, and a plan uses the masses of its env."""
    args = ["algo=pets", "dynamics=gn", "env=inverted_pendulum", "env.max_episode_steps=10", "trainer.total_steps=40",
            "algo.random_steps=20", "algo.train_every=20", "trainer.eval_episodes=1", "trainer.log_every=20",
            "algo.particles=1", "algo.population=20", "algo.elites=4", "algo.iterations=1", "algo.horizon=5",
            "dynamics.epochs=2", "dynamics.hidden=16", "dynamics.latent=8", "dynamics.layers=1",
            "randomisation=dynamics"]  # masses and damping sampled per episode
    result = lfd("train", *args)
    assert result.code == 0, result.err
    data = torch.load(result.run_dir / "checkpoints" / "step_40" / "state.pt", weights_only=True)["agent"]["data"]
    nominal = gym.make("InvertedPendulum-v5").unwrapped.model.body_mass
    assert data["params"].shape == (40, 3)
    factors = data["params"].numpy()[:, 1:] / nominal[1:]  # the world body (index 0) has no mass
    np.testing.assert_allclose(factors[:, 0], factors[:, 1], rtol=1e-6)  # one factor, shared by the bodies
    changes = np.flatnonzero(np.abs(np.diff(factors[:, 0])) > 1e-6) + 1
    per_episode = factors[np.r_[0, changes], 0]  # the rows' factor, episode by episode
    logged = [json.loads(line)["params"]["mass"] for line in
              (result.run_dir / "randomisation.jsonl").read_text().splitlines()]  # the randomiser's samples
    assert len(per_episode) >= 3
    np.testing.assert_allclose(per_episode, logged[:len(per_episode)], rtol=1e-6)
    told_not = lfd("train", *args, "dynamics.masses=nominal", runs_root=tmp_path / "nominal")
    assert told_not.code == 0, told_not.err
    state = torch.load(told_not.run_dir / "checkpoints" / "step_40" / "state.pt", weights_only=True)["agent"]
    assert "params" not in state["data"]
    # the same seed, so the same actions and sampled masses: only what the fit was told differs (the mean
    # mass the nodes' normaliser saw)
    told = torch.load(result.run_dir / "checkpoints" / "step_40" / "state.pt", weights_only=True)["agent"]["model"]
    assert abs(float(told["node_norm"]["mean"][0] - state["model"]["node_norm"]["mean"][0])) > 1e-3


def test_a_plan_on_the_gn_uses_the_masses_of_the_env_it_acts_in():
    from omegaconf import OmegaConf

    from lfd.algos.pets import PETS
    from lfd.config import PETSConfig
    from lfd.policy import PlanningPolicy

    env, heavy = gym.make("InvertedPendulum-v5"), gym.make("InvertedPendulum-v5")
    heavy.unwrapped.model.body_mass[:] *= 2.0
    model = gn_model(env, epochs=2)
    states, actions = random_segments(env, 4, 5, seed=0, first_reset_seed=0)
    x, u, x_next = rows_of(states, actions)
    model.fit(x, u, np.zeros(len(x)), x_next)
    built_on_heavy = gn_model(heavy, epochs=2)
    built_on_heavy.load_state_dict(model.state_dict())
    cfg = OmegaConf.structured(PETSConfig(population=8, elites=2, iterations=1, horizon=3, particles=1))
    obs, _ = heavy.reset(seed=0)
    PlanningPolicy(PETS(cfg, model), heavy).act(obs)
    torch.testing.assert_close(model.assumed_mass[0], torch.as_tensor(heavy.unwrapped.model.body_mass).float())
    np.testing.assert_allclose(model.predict(x, u)[0], built_on_heavy.predict(x, u)[0], rtol=1e-5, atol=1e-6)
    PlanningPolicy(PETS(cfg, model), env).act(env.reset(seed=0)[0])  # back in the nominal env
    assert not np.allclose(model.predict(x, u)[0], built_on_heavy.predict(x, u)[0], atol=1e-6)
    nominal = gn_model(env, epochs=2, masses="nominal")
    assert nominal.physical_parameters(heavy) is None
    with pytest.raises(LfdError, match="unknown dynamics.masses 'true'; valid: env, nominal"):
        gn_model(env, masses="true")


@pytest.mark.parametrize("args, message", [
    (["env=pendulum"], "dynamics=gn builds its graph from a MuJoCo model: Pendulum-v1 is not"),
    (["env=mountain_car_continuous"], "MountainCarContinuous-v0 is not a gymnasium MuJoCo env"),
    (["env=ant"], "Ant-v5's observation is not that state"),
])
def test_the_gn_without_a_mujoco_state_to_model_is_one_line_and_leaves_no_run_dir(lfd, args, message):
    result = lfd("train", "algo=pets", "dynamics=gn", *args)
    assert result.code == 2, result.err
    assert message in result.err and result.err.strip().count("\n") == 0, result.err
    assert not result.runs_root.exists() or not any(result.runs_root.iterdir())
