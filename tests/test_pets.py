"""PETS: the learned ensemble (lfd/dynamics/learned.py), the sampling planners (lfd/algos/shooting.py)
and algo=pets through the CLI (learning, checkpoints, resume, lfd eval, bad input)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from lfd.algos.shooting import ICEM, build_shooting, coloured_noise
from lfd.config import EnsembleDynamicsConfig, MLPDynamicsConfig
from lfd.dynamics import build_dynamics

SMALL_MODEL = ["dynamics.hidden=32", "dynamics.layers=2", "dynamics.epochs=30"]
SMALL_PLANNER = ["algo.population=60", "algo.elites=6", "algo.iterations=3", "algo.particles=4", "algo.horizon=12"]


def pendulum_model(**overrides):
    return build_dynamics(EnsembleDynamicsConfig(hidden=32, layers=2, **overrides), gym.make("Pendulum-v1"))


def synthetic_transitions(rows: int, seed: int):
    """Pendulum-shaped data (obs 3, action 1) from a smooth map with a little noise."""
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, (rows, 3)).astype(np.float32)
    action = rng.uniform(-2, 2, (rows, 1)).astype(np.float32)
    next_obs = obs + 0.1 * np.sin(2 * obs) + 0.05 * action + rng.normal(0, 0.01, obs.shape)
    reward = -(obs ** 2).sum(1) - 0.01 * action[:, 0] ** 2
    return obs, action, reward.astype(np.float32), next_obs.astype(np.float32)


# ----------------------------------------------------------------------------- the ensemble
def test_ensemble_nll_falls_with_training_and_beats_a_constant_predictor_held_out():
    torch.manual_seed(0)
    obs, action, reward, next_obs = synthetic_transitions(600, seed=0)
    short, long = pendulum_model(epochs=1), pendulum_model(epochs=60, patience=10)
    torch.manual_seed(1)
    few = short.fit(obs, action, reward, next_obs)
    torch.manual_seed(1)
    many = long.fit(obs, action, reward, next_obs)
    assert many["model_val_nll"] < few["model_val_nll"] - 0.5
    assert many["model_train_nll"] < few["model_train_nll"]
    # a constant predictor (the targets' mean) has a normalised MSE of ~1 on held-out rows
    test = synthetic_transitions(300, seed=1)
    x = long.input_norm(torch.as_tensor(np.concatenate([test[0], test[1]], 1)))
    y = long.target_norm(torch.as_tensor(np.concatenate([test[3] - test[0], test[2][:, None]], 1)))
    mse, nll = long._member_errors(x, y)
    constant_mse = float(((y - 0.0) ** 2).mean())
    assert float(mse[long.elites].mean()) < 0.1 * constant_mse
    assert len(long.elites) == 5 and len(set(long.elites.tolist())) == 5


def per_member_forward(model, x):
    """The members one at a time (the reference the batched forward must equal)."""
    means = []
    for n in range(model.members):
        h = model.input_norm(x)
        for layer in model.net.hidden:
            h = F.silu(h @ layer.weight[n] + layer.bias[n])
        out = h @ model.net.head.weight[n] + model.net.head.bias[n]
        means.append(out[:, :model.net.outputs] * model.target_norm.std + model.target_norm.mean)
    return torch.stack(means)


def test_batched_members_equal_a_loop_over_members_and_each_particle_uses_its_own_elite():
    torch.manual_seed(0)
    model = pendulum_model()
    obs, action, reward, next_obs = synthetic_transitions(200, seed=0)
    model.fit(obs, action, reward, next_obs)
    states, actions = torch.randn(37, 3), torch.randn(37, 1)
    batched, _ = model.forward_members(states, actions)
    looped = per_member_forward(model, torch.cat([states, actions], 1))
    torch.testing.assert_close(batched, looped, rtol=1e-5, atol=1e-5)
    # propagation groups rows by elite (37 rows: not a multiple of 5); with a near-zero variance the
    # sampled next state is each row's own elite's mean
    with torch.no_grad():
        model.net.max_logvar.fill_(-40.0)
        model.net.min_logvar.fill_(-50.0)
    assignment = model.new_assignment(37)
    assert torch.bincount(assignment).tolist() in ([8, 8, 7, 7, 7], [7, 7, 7, 8, 8]) or \
        sorted(torch.bincount(assignment).tolist()) == [7, 7, 7, 8, 8]
    with torch.no_grad():
        next_state, reward_mean = model.propagate(states, actions, assignment)
    member = model.elites[assignment]
    expected = looped[member, torch.arange(37)]
    torch.testing.assert_close(next_state, states + expected[:, :-1], rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(reward_mean, expected[:, -1], rtol=1e-4, atol=1e-4)


def test_ts1_draws_a_new_member_for_every_particle_at_every_step(monkeypatch):
    torch.manual_seed(0)
    model = pendulum_model(propagation="ts1")
    seen = []
    original = model.propagate

    def recording(states, actions, assignment, generator=None):
        seen.append(assignment.clone())
        return original(states, actions, assignment, generator)

    monkeypatch.setattr(model, "propagate", recording)
    plans = torch.rand(6, 8, 1) * 4 - 2
    states, rewards = model.rollout_batch(np.zeros(3), plans, particles=10)
    assert states.shape == (6, 10, 9, 3) and rewards.shape == (6, 10, 8) and len(seen) == 8
    assert not any(torch.equal(seen[0], later) for later in seen[1:])
    torch.testing.assert_close(states[:, :, 0], torch.zeros(6, 10, 3))


def test_tsinf_rolls_each_particle_through_its_one_member_exactly_as_stepwise_propagation_would():
    """TSinf's grouped rollout (grouped by elite once, for all steps) against :meth:`propagate` step by
    step with the rollout's own assignment and the same random draws: the same states and rewards."""
    torch.manual_seed(0)
    model = pendulum_model(propagation="tsinf")
    model.fit(*synthetic_transitions(200, seed=0))
    plans = torch.rand(6, 8, 1) * 4 - 2  # 6 x 7 = 42 rows: not a multiple of the 5 elites (dummy rows)
    states, rewards = model.rollout_batch(np.zeros(3), plans, particles=7, generator=torch.Generator().manual_seed(3))
    assert states.shape == (6, 7, 9, 3) and rewards.shape == (6, 7, 8)
    generator = torch.Generator().manual_seed(3)
    assignment = model.new_assignment(42, generator)
    assert torch.equal(assignment, model.assignment)  # the one assignment of the whole rollout
    state, actions = torch.zeros(42, 3), plans.repeat_interleave(7, 0)
    for t in range(8):
        with torch.no_grad():
            state, reward = model.propagate(state, actions[:, t], assignment, generator)
        torch.testing.assert_close(states[:, :, t + 1].reshape(42, 3), state)
        torch.testing.assert_close(rewards[:, :, t].reshape(42), reward)
    assert states[:, :, 1:].std() > 0  # particles spread: the noise was drawn


def random_inverted_pendulum_transitions(env, rows: int, seed: int):
    rng, out = np.random.default_rng(seed), []
    obs, _ = env.reset(seed=seed)
    while len(out) < rows:
        action = rng.uniform(-3, 3, 1).astype(np.float32)
        nxt, reward, term, trunc, _ = env.step(action)
        out.append((obs, action, reward, nxt))
        obs = env.reset()[0] if term or trunc else nxt
    return [np.asarray(x, dtype=np.float32) for x in zip(*out)]


def test_a_fit_judged_on_the_state_alone_predicts_the_state_better_when_the_reward_is_unpredictable():
    """InvertedPendulum's reward is 1, and 0 at the terminal step the model can't foresee: judged with the
    reward, the kept weights and elites follow the reward's error; judged on the state (what PETS does when
    it knows the reward), the next state is predicted several times better."""
    env = gym.make("InvertedPendulum-v5")
    train, (obs, action, _, next_obs) = random_inverted_pendulum_transitions(env, 1000, 0), \
        random_inverted_pendulum_transitions(env, 300, 1)
    errors = {}
    for scored in (True, False):
        torch.manual_seed(0)
        model = build_dynamics(EnsembleDynamicsConfig(hidden=32, layers=2), env)
        model.reward_scored = scored
        model.fit(*train)
        with torch.no_grad():
            predicted = model.predict_mean(torch.as_tensor(obs), torch.as_tensor(action))[:, :-1].numpy()
        errors[scored] = float(((predicted - next_obs) ** 2).mean())
    assert errors[False] < 0.5 * errors[True], errors


def test_pets_judges_its_model_on_the_state_alone_only_where_it_knows_the_reward():
    from omegaconf import OmegaConf

    from lfd.algos.pets import PETS
    from lfd.config import PETSConfig

    known = build_dynamics(EnsembleDynamicsConfig(hidden=8, layers=1), gym.make("InvertedPendulum-v5"))
    PETS(OmegaConf.structured(PETSConfig), known)
    learned = build_dynamics(EnsembleDynamicsConfig(hidden=8, layers=1), gym.make("Swimmer-v5"))
    PETS(OmegaConf.structured(PETSConfig), learned)
    assert known.reward_scored is False and learned.reward_scored is True


@pytest.mark.parametrize("kwargs", [{}, {"reward_dist_weight": 2.0, "reward_control_weight": 0.3}])
def test_pets_scores_reacher_plans_with_the_reward_the_env_pays_for_the_weights_it_was_made_with(kwargs):
    from omegaconf import OmegaConf

    from lfd.algos.pets import PETS
    from lfd.config import PETSConfig

    env = gym.make("Reacher-v5", **kwargs)
    agent = PETS(OmegaConf.structured(PETSConfig), build_dynamics(EnsembleDynamicsConfig(hidden=8, layers=1), env))
    assert "Reacher-v5's reward" in agent.reward_source
    obs, _ = env.reset(seed=0)
    rng, states, actions, paid = np.random.default_rng(0), [obs], [], []
    for _ in range(6):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        obs, reward, *_ = env.step(action)
        states.append(obs), actions.append(action), paid.append(reward)
    scored = agent.reward_fn(torch.as_tensor(np.array(states))[None, None], torch.as_tensor(np.array(actions))[None])
    np.testing.assert_allclose(scored[0, 0].numpy(), paid, rtol=1e-5)


def test_the_deterministic_mlp_has_the_same_interface():
    torch.manual_seed(0)
    model = build_dynamics(MLPDynamicsConfig(hidden=32, layers=2, epochs=150, patience=20), gym.make("Pendulum-v1"))
    metrics = model.fit(*synthetic_transitions(300, seed=0))
    assert metrics["model_val_mse"] < 0.2 and model.members == 1
    states, rewards = model.rollout_batch(np.zeros(3), torch.zeros(4, 5, 1), particles=2)
    assert states.shape == (4, 2, 6, 3)
    torch.testing.assert_close(states[:, 0], states[:, 1])  # no sampling: particles coincide
    a, b = model.linearise(np.zeros(3), np.zeros(1))
    assert a.shape == (3, 3) and b.shape == (3, 1)


# ------------------------------------------------------------------------------ the planners
def planner_cfg(planner, **overrides):
    values = dict(planner=planner, population=200, elites=20, iterations=6, alpha=0.1, beta=2.0,
                  keep_fraction=0.3, population_decay=1.25)
    return SimpleNamespace(**{**values, **overrides})


@pytest.mark.parametrize("planner", ["cem", "icem", "random"])
def test_planners_find_the_minimum_of_a_quadratic_cost_on_toy_dynamics(planner):
    # x' = x + u in 2-D, cost sum_t |x_t' - goal|^2 from x0 = 0: the best plan moves straight to the
    # goal (inside the bounds +-1) and stays
    torch.manual_seed(0)
    goal = torch.tensor([0.6, -0.4])

    def objective(plans):
        states = torch.cumsum(plans, 1)
        return -((states - goal) ** 2).sum(-1).sum(-1)

    low, high = -torch.ones(2), torch.ones(2)
    population = 3000 if planner == "random" else 200
    shooting = build_shooting(planner_cfg(planner, population=population, iterations=8), low, high)
    plan, metrics = shooting.optimise(objective, torch.zeros(3, 2))
    tolerance = 0.25 if planner == "random" else 0.05
    assert torch.allclose(plan[0], goal, atol=tolerance), plan[0]
    assert metrics["plan_return"] > (-0.5 if planner == "random" else -0.02)


def test_icem_noise_is_coloured_and_its_elites_are_kept_into_the_next_step():
    torch.manual_seed(0)
    noise = coloured_noise(2.0, (4000, 2, 20))
    assert noise.shape == (4000, 2, 20)
    assert abs(float(noise.std()) - 1.0) < 0.05
    lag_one = float(torch.corrcoef(torch.stack([noise[:, 0, 5], noise[:, 0, 6]]))[0, 1])
    white = coloured_noise(0.0, (4000, 2, 20))
    assert lag_one > 0.6 and abs(float(torch.corrcoef(torch.stack([white[:, 0, 5], white[:, 0, 6]]))[0, 1])) < 0.1

    cfg = planner_cfg("icem", population=50, elites=10, iterations=3, keep_fraction=0.3)
    shooting = ICEM(cfg, -torch.ones(1), torch.ones(1))
    assert [shooting.population_at(i) for i in range(3)] == [50, 40, 32]
    batches = []

    def objective(plans):
        batches.append(plans.clone())
        return -((plans - 0.5) ** 2).sum((1, 2))

    shooting.optimise(objective, torch.zeros(6, 1))
    assert len(shooting.kept) == 3  # 0.3 of 10 elites
    kept = shooting.kept.clone()
    assert all(any(torch.equal(row, seen) for seen in batches[-1]) for row in kept)  # they were samples
    assert len(batches[1]) == 40 + 3 and len(batches[2]) == 32 + 3 + 1  # + kept elites (+ the mean, last)
    batches.clear()
    shooting.optimise(objective, torch.zeros(6, 1))
    carried = batches[0][-3:]  # the next env step's first iteration: the kept elites shifted by one
    torch.testing.assert_close(carried[:, :-1], kept[:, 1:])


def test_icem_acts_with_its_best_sample_and_pets_warm_starts_from_the_shifted_mean():
    """Pinneri et al. (2020), Algorithm 1: the best elite is executed, the distribution's mean is shifted on."""
    from lfd.algos.pets import PETS

    torch.manual_seed(0)
    shooting = ICEM(planner_cfg("icem", population=40, elites=5, iterations=2), -torch.ones(1), torch.ones(1))
    agent = SimpleNamespace(shooting=shooting, cfg=SimpleNamespace(horizon=4), last_plan=None,
                            returns=lambda x, plans: -((plans - 0.3) ** 2).sum((1, 2)))
    agent.warm_start = lambda: PETS.warm_start(agent)
    action = PETS.plan(agent, np.zeros(1))
    assert not torch.allclose(shooting.search_mean[0].double(), torch.as_tensor(action))  # acted: the best sample
    torch.testing.assert_close(agent.last_plan, shooting.search_mean)  # kept for the warm start: the mean
    torch.testing.assert_close(PETS.warm_start(agent), torch.cat([shooting.search_mean[1:], shooting.search_mean[-1:]]))


# ------------------------------------------------------------------------------- through the CLI
def test_pets_learns_pendulum_in_a_few_hundred_steps(lfd):
    result = lfd("train", "algo=pets", "env=pendulum", "trainer.total_steps=600", "algo.random_steps=200",
                 "algo.train_every=200", "trainer.eval_episodes=1", "trainer.log_every=200", "dynamics.hidden=64",
                 "dynamics.layers=2", "algo.population=100", "algo.elites=10", "algo.iterations=3",
                 "algo.particles=5", "algo.horizon=20")
    assert result.code == 0, result.err
    rows = [json.loads(line) for line in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    random_return = rows[0]["train/episode_return"]  # the first episode acted at random
    assert random_return < -700
    assert rows[-1]["eval/return"] > -400, rows[-1]  # random actions score about -1200 on Pendulum-v1
    fitted = [row for row in rows if "train/model_val_nll" in row]
    assert fitted and all(row["train/model_val_mse"] < 0.2 for row in fitted)
    assert rows[-1]["eval/plan_ms"] > 0 and "reward -(theta^2" in (result.run_dir / "train.log").read_text()


def test_pets_checkpoint_resume_and_eval_round_trip(lfd, tmp_path):
    args = ["algo=pets", "env=inverted_pendulum", "env.max_episode_steps=30", "trainer.total_steps=60",
            "algo.random_steps=30", "algo.train_every=30", "trainer.eval_episodes=1", "trainer.log_every=30",
            "dynamics.members=3", "dynamics.elites=2", "dynamics.propagation=ts1", "algo.planner=icem",
            *SMALL_MODEL, *SMALL_PLANNER]
    result = lfd("train", *args)
    assert result.code == 0, result.err
    run = result.run_dir
    state = torch.load(run / "checkpoints" / "step_60" / "state.pt", weights_only=True)["agent"]
    assert state["data"]["obs"].shape == (60, 4) and state["model"]["net"]["head.weight"].shape[0] == 3
    assert int(state["next_fit"]) == 90

    from lfd.policy import load_policy

    policy = load_policy(run)
    for key, value in state["model"]["net"].items():
        torch.testing.assert_close(policy.agent.dynamics.net.state_dict()[key], value)
    evaluated = lfd("eval", str(run), "episodes=1", f"out={tmp_path / 'evals'}")
    assert evaluated.code == 0, evaluated.err

    resumed = lfd("train", f"resume={run}", "trainer.total_steps=90")
    assert resumed.code == 0, resumed.err
    assert json.loads((run / "run.json").read_text())["step"] == 90
    after = torch.load(run / "checkpoints" / "step_90" / "state.pt", weights_only=True)["agent"]
    assert after["data"]["obs"].shape == (90, 4)  # the resumed run kept the data and added to it
    torch.testing.assert_close(after["data"]["obs"][:60], state["data"]["obs"])


def test_ilqr_learns_a_model_of_reacher_plans_on_it_and_resumes_with_its_data(lfd):
    """algo=ilqr on a learned model (the issue's `algo=ilqr env=reacher dynamics=ensemble`): 300 random
    steps, a fit every 50, then iLQR on the model's mean with Reacher's reward, distance squared."""
    args = ["algo=ilqr", "env=reacher", "dynamics=mlp", "dynamics.hidden=32", "dynamics.layers=2",
            "algo.random_steps=300", "algo.train_every=50", "algo.horizon=6", "algo.iterations=2",
            "algo.first_iterations=5", "trainer.total_steps=350", "trainer.eval_every=350",
            "trainer.eval_episodes=2", "trainer.log_every=50"]
    result = lfd("train", *args)
    assert result.code == 0, result.err
    run = result.run_dir
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [row["step"] for row in rows if "train/model_val_mse" in row] == [300, 350]
    # random actions score about -43 over Reacher's 50 steps, zero actions -6 to -10 on these starts
    assert rows[-1]["eval/return"] > -20, rows[-1]
    assert rows[-1]["eval/cost_after"] <= rows[-1]["eval/cost_before"]
    assert "distance squared" in (run / "train.log").read_text()
    state = torch.load(run / "checkpoints" / "step_350" / "state.pt", weights_only=True)["agent"]
    assert state["data"]["obs"].shape == (350, 10) and int(state["next_fit"]) == 400
    resumed = lfd("train", f"resume={run}", "trainer.total_steps=400", "trainer.eval_every=1000")
    assert resumed.code == 0, resumed.err
    after = torch.load(run / "checkpoints" / "step_400" / "state.pt", weights_only=True)["agent"]
    torch.testing.assert_close(after["data"]["obs"][:350], state["data"]["obs"])
    assert after["data"]["obs"].shape == (400, 10)


# ------------------------------------------------------------ PETS on the simulator (dynamics=true)
def test_the_simulators_batched_rollouts_are_the_env_stepping_and_leave_it_as_it_was():
    from lfd.dynamics.mujoco_sim import MujocoDynamics

    env = gym.make("InvertedPendulum-v5")
    obs, _ = env.reset(seed=3)
    before = env.unwrapped.data.qpos.copy(), env.unwrapped.data.qvel.copy()
    model = MujocoDynamics(env)
    assert model.observes_state and not MujocoDynamics(gym.make("HalfCheetah-v5")).observes_state
    np.testing.assert_array_equal(env.unwrapped.data.qpos, before[0])  # the check put the state back
    np.testing.assert_array_equal(env.unwrapped.data.qvel, before[1])
    plans = torch.rand(5, 8, 1, generator=torch.Generator().manual_seed(0)) * 8 - 4  # beyond the bounds: clipped
    states, rewards = model.rollout_batch(model.read_state(env, obs), plans, particles=3)
    assert states.shape == (5, 3, 9, 4) and rewards is None and torch.equal(states[:, 0], states[:, 2])
    np.testing.assert_array_equal(env.unwrapped.data.qpos, before[0])  # planning does not move the env
    for c in (0, 4):  # each candidate's states are those the env itself passes through
        env.reset(seed=3)
        path = [obs] + [env.unwrapped.step(np.clip(u, -3, 3))[0] for u in plans[c].numpy()]
        np.testing.assert_allclose(states[c, 0].numpy(), np.array(path), atol=1e-5)


def test_pets_on_the_simulator_plans_learns_nothing_checkpoints_and_evaluates(lfd, tmp_path):
    args = ["algo=pets", "dynamics=true", "env=inverted_pendulum", "env.max_episode_steps=60", "trainer.total_steps=60",
            "trainer.eval_episodes=1", "trainer.log_every=60", "algo.population=30", "algo.elites=5",
            "algo.iterations=2", "algo.horizon=8", "algo.particles=1"]
    result = lfd("train", *args)
    assert result.code == 0, result.err
    run = result.run_dir
    assert "the MuJoCo simulator itself" in (run / "train.log").read_text()
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert not any("train/model_val_mse" in row for row in rows)  # nothing is fitted
    assert "train/plan_ms" in next(r for r in rows if "train/plan_ms" in r)
    # a perfect model with the env's reward holds the pole for all 60 steps; doing nothing lets it fall
    # within 20-36 steps (20 evaluation seeds), random actions within 3-12
    assert rows[-1]["eval/return"] == 60.0, rows[-1]
    state = torch.load(run / "checkpoints" / "step_60" / "state.pt", weights_only=True)["agent"]
    assert state == {}
    evaluated = lfd("eval", str(run), "episodes=1", f"out={tmp_path / 'evals'}")
    assert evaluated.code == 0, evaluated.err


@pytest.mark.parametrize("args, message", [
    (["algo=pets", "env=cartpole"], "algo pets needs continuous actions"),
    (["algo=sac", "env=pendulum", "dynamics=ensemble"], "algo sac learns without a model"),
    (["algo=pets", "env=pendulum", "dynamics.members=3", "dynamics.elites=5"], "dynamics.elites (5) must be <="),
    (["algo=pets", "env=pendulum", "algo.population=10", "algo.elites=20"], "algo.population (10) must be >="),
    (["algo=pets", "env=pendulum", "dynamics=true"], "Pendulum-v1's observation is not its simulator state"),
    (["algo=pets", "env=reacher", "dynamics=true"], "Reacher-v5's observation is not its simulator state"),
    (["algo=pets", "env=inverted_pendulum", "dynamics=true", "algo.reward=learned"],
     "algo=pets dynamics=true plans with the env's own reward"),
    (["algo=pets", "env=inverted_pendulum", "dynamics=true", "demos=ip-demos"], "learns nothing from data: drop demos="),
    (["algo=lqr", "env=pendulum", "dynamics=ensemble"], "algo lqr plans on known dynamics"),
    (["algo=ilqr", "env=pendulum", "dynamics=ensemble"], "it has no setpoint; give algo.setpoint="),
    (["algo=pets", "env=pendulum", "algo.planner=mpc"], "algo.planner"),
    (["algo=pets", "env=mountain_car_continuous", "algo.reward=known"], "algo.reward=known: lfd cannot compute"),
])
def test_bad_pets_input_is_one_line_and_leaves_no_run_dir(lfd, args, message):
    result = lfd("train", *args)
    assert result.code == 2, result.err
    assert message in result.err and result.err.strip().count("\n") == 0, result.err
    assert not result.runs_root.exists() or not any(result.runs_root.iterdir())
