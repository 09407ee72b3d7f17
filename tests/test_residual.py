"""Residual policies (lfd/algos/residual.py): a = clip(base(s) + residual(s)), the residual learnt off-policy."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from cli.main import conf_dir
from conftest import final_eval, read_jsonl
from lfd.algos.residual import ResidualAgent, ScriptedBase
from lfd.build import build_agent
from lfd.config import register_schemas, typed
from lfd.data.samplers import HerSampler
from lfd.data.storage import ReplayStorage
from lfd.envs.experts import ScriptedExpert
from lfd.envs.make import EnvSpec, make_env, policy_input
from lfd.policy import Policy, load_policy
from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint
from lfd.runs.evaluate import evaluate

PICK = "FetchPickAndPlace-v4"


def train_config(*overrides: str):
    """The typed config `lfd train <overrides>` would run with."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_schemas()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            return typed(compose(config_name="train", overrides=list(overrides)))
    finally:
        GlobalHydra.instance().clear()


def as_policy_sees(obs: dict) -> dict:
    """The observation as the networks get it (float32, as replay stores it): what the base reads."""
    return {k: np.asarray(v, dtype=np.float32) for k, v in obs.items()}


class Float32Expert:
    """The scripted expert on the float32 policy input, behind the act seam."""

    def __init__(self, env_id: str):
        self.expert = ScriptedExpert(env_id)

    def act(self, obs, deterministic: bool = True):
        return self.expert.act(as_policy_sees(obs))


def residual_agent(algo: str, env: str = "fetch_pick_and_place", *extra: str):
    cfg = train_config(f"algo={algo}", f"env={env}", "algo.residual=scripted", *extra)
    env = make_env(cfg.env)
    spec = EnvSpec.of(env)
    agent, _ = build_agent(cfg, spec, torch.device("cpu"))
    return agent, spec, env


@pytest.mark.parametrize("algo", ["td3_her", "ddpg_her", "sac_her"])
def test_the_residual_starts_at_zero_so_the_policy_is_its_base(algo):
    agent, spec, env = residual_agent(algo)
    assert isinstance(agent, ResidualAgent) and isinstance(agent.base, ScriptedBase)
    x = torch.randn(64, spec.obs_dim) * 3.0
    assert torch.equal(agent.learner.act(x, deterministic=True), torch.zeros(64, spec.act_dim))
    assert torch.equal(agent.act(x, deterministic=True), agent.base(x))
    env.close()


@pytest.mark.parametrize("algo", ["td3_her", "sac_her"])
def test_a_zero_residual_reproduces_the_scripted_expert_exactly(algo):
    agent, spec, env = residual_agent(algo)
    policy, expert = Policy(agent, spec, torch.device("cpu")), ScriptedExpert(PICK)
    obs, _ = env.reset(seed=7)
    for _ in range(50):  # one whole episode: every phase of the script (approach, descend, grasp, carry)
        scripted = expert.act(as_policy_sees(obs))
        x = torch.as_tensor(policy_input(obs)[None])
        assert np.array_equal(agent.act(x, deterministic=True)[0].numpy(), scripted)  # bit for bit (Fetch's units)
        action = policy.act(obs)  # what the env gets: through lfd's [-1, 1] -> bounds map, as any lfd policy's
        assert np.array_equal(action, spec.to_env_action(scripted).astype(np.float32))
        np.testing.assert_allclose(action, expert.act(obs), atol=1e-6)  # the float64 observation: equal up to rounding
        obs, *_ = env.step(action)
    ours, theirs = evaluate(policy, env, 3, seed=100), evaluate(Float32Expert(PICK), env, 3, seed=100)
    assert ours["returns"] == theirs["returns"] and ours["success_rate"] == theirs["success_rate"] == 1.0
    assert evaluate(expert, env, 3, seed=100)["returns"] == ours["returns"]
    env.close()


def test_her_relabelled_rows_get_the_base_action_of_their_relabelled_goal():
    agent, spec, env = residual_agent("td3_her")
    storage = ReplayStorage(1000, 1, spec.obs_shape, spec.act_dim, spec.goal_dim)
    expert, rng = ScriptedExpert(PICK), np.random.default_rng(0)
    obs, _ = env.reset(seed=1)
    for t in range(50):  # a noisy expert episode: the object moves, so achieved goals differ along it
        action = np.clip(expert.act(obs) + 0.3 * rng.standard_normal(4), -1, 1).astype(np.float32)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        storage.add({"obs": obs["observation"][None], "next_obs": next_obs["observation"][None],
                     "action": action[None], "reward": np.array([reward]), "terminated": np.array([terminated]),
                     "desired_goal": obs["desired_goal"][None],
                     "next_achieved_goal": next_obs["achieved_goal"][None]}, np.array([truncated or terminated]))
        obs = next_obs
    batch = HerSampler(storage, rng, env.unwrapped.compute_reward, "future", 4).sample(256)
    seen = {}

    def learner_update(received):  # the batch as the learner receives it
        seen["batch"] = received
        return {}

    agent.learner.update = learner_update
    agent.update(batch)
    rows, n_obs = seen["batch"].index[0], spec.obs_dim - spec.goal_dim
    goal = batch.obs[:, n_obs:].numpy()
    relabelled = ~np.all(goal == storage.fields["desired_goal"][rows, 0], axis=1)
    assert relabelled.sum() > 150  # k = 4: about 4/5 of the rows

    def base_for(policy_input_rows):  # the expert, independently, on each row's own goal
        return np.stack([expert.act({"observation": r[:n_obs], "desired_goal": r[n_obs:]}) for r in policy_input_rows])

    assert np.array_equal(batch.base_action.numpy(), base_for(batch.obs.numpy()))
    assert np.array_equal(batch.next_base_action.numpy(), base_for(batch.next_obs.numpy()))
    stored_goal = np.concatenate([batch.obs[:, :n_obs].numpy(), storage.fields["desired_goal"][rows, 0]], axis=1)
    # ... which is not the base action for the goal the episode had: the goal matters to the base
    assert (~np.all(batch.base_action.numpy() == base_for(stored_goal), axis=1))[relabelled].any()
    env.close()


def test_replay_holds_the_total_action_and_evaluation_the_base_alone(lfd):
    """Before any update (and without noise) the total action is the base's: replay must hold it,
    not the residual's zeros, and the run's evaluation is the scripted expert's."""
    result = lfd("train", "algo=td3_her", "env=fetch_pick_and_place", "algo.residual=scripted", "preset=smoke",
                 "trainer.total_steps=100", "algo.learning_starts=1000", "algo.exploration_noise=0",
                 "trainer.eval_episodes=3")
    assert result.code == 0, result.err
    _, _, replay = load_checkpoint(resolve_checkpoint(result.run_dir), with_replay=True)
    inputs = np.concatenate([replay["obs"][:, 0].numpy(), replay["desired_goal"][:, 0].numpy()], axis=1)
    spec = EnvSpec.of(make_env(train_config("env=fetch_pick_and_place").env))
    base = ScriptedBase(PICK, spec)(torch.as_tensor(inputs)).numpy()
    assert np.array_equal(replay["action"][:, 0].numpy(), base) and np.abs(base).sum() > 0
    env = make_env(train_config("env=fetch_pick_and_place").env)
    expert = evaluate(Float32Expert(PICK), env, 3, seed=1_000_000)  # the run's evaluation seeds
    assert final_eval(result.run_dir)["return_mean"] == expert["return_mean"]


def test_smoke_training_and_lfd_eval_apply_the_base(lfd):
    result = lfd("train", "algo=td3_her", "env=fetch_pick_and_place", "algo.residual=scripted", "preset=smoke",
                 "algo.residual_burn_in=50", "algo.residual_scale=0.5")
    assert result.code == 0, result.err
    lines = [e for e in read_jsonl(result.run_dir / "metrics.jsonl") if "train/residual_abs" in e]
    assert lines and 0 < lines[-1]["train/residual_abs"] <= 0.5  # the actor learnt, within its scale
    assert lines[-1]["train/residual_l2_loss"] > 0  # and paid for moving away from the base
    state, meta, _ = load_checkpoint(resolve_checkpoint(result.run_dir))
    assert state["agent"]["base"] == {"kind": "scripted", "env_id": PICK}
    assert meta["config"]["algo"]["residual"] == "scripted"
    evaluated = lfd("eval", str(result.run_dir), "episodes=2")
    assert evaluated.code == 0, evaluated.err
    # lfd eval's policy is base + residual: its actions are clip(expert + residual), not the residual alone
    policy = load_policy(result.run_dir)
    env = make_env(policy.cfg.env)
    obs, _ = env.reset(seed=3)
    x = torch.as_tensor(policy_input(obs)[None])
    residual = policy.agent.learner.act(x, deterministic=True)[0].numpy()
    expected = np.clip(ScriptedExpert(PICK).act(as_policy_sees(obs)) + residual, -1, 1)
    np.testing.assert_allclose(policy.act(obs), expected, atol=1e-6)
    assert np.abs(residual).max() > 0
    eval_json = json.loads(next(result.run_dir.glob("eval_step_300_2episodes*.json")).read_text())
    assert eval_json["returns"] == evaluate(policy, env, 2, seed=1_000_000)["returns"]


def test_a_checkpoint_base_travels_with_the_run(lfd, tmp_path):
    """A trained run as the base: its policy is copied into the residual run's checkpoints, so
    `lfd eval` and resume work after the base run is gone; a zero residual acts exactly as it."""
    quick = ["preset=smoke", "trainer.eval_every=0", "trainer.eval_episodes=1", "env.max_episode_steps=50"]
    base = lfd("train", "algo=td3", "env=pendulum", *quick, runs_root=tmp_path / "base")
    assert base.code == 0, base.err
    base_policy = load_policy(base.run_dir)
    refused = lfd("train", "algo=td3_her", "env=fetch_reach", "algo.residual=checkpoint",
                  f"algo.residual_path={base.run_dir}", "preset=smoke")
    assert refused.code == 2 and "was trained on Pendulum-v1" in refused.err and refused.err.strip().count("\n") == 0
    result = lfd("train", "algo=sac", "env=pendulum", "algo.residual=checkpoint", f"algo.residual_path={base.run_dir}",
                 *quick, "trainer.total_steps=200", "algo.residual_burn_in=1000")
    assert result.code == 0, result.err
    shutil.rmtree(base.run_dir)
    policy = load_policy(result.run_dir)  # what lfd eval loads: the base from the checkpoint, not the path
    env = make_env(policy.cfg.env)
    obs, _ = env.reset(seed=5)
    for _ in range(20):  # the residual never stepped (burn-in): the policy is the base, exactly
        assert np.array_equal(policy.act(obs), base_policy.act(obs))
        obs, *_ = env.step(policy.act(obs))
    assert lfd("eval", str(result.run_dir), "episodes=1").code == 0
    resumed = lfd("train", f"resume={result.run_dir}", "trainer.total_steps=300")
    assert resumed.code == 0, resumed.err
    assert json.loads((result.run_dir / "run.json").read_text())["step"] == 300


def test_burn_in_trains_the_critic_alone_first():
    agent, spec, env = residual_agent("td3", "pendulum", "algo.residual_burn_in=4", "algo.policy_delay=1")
    env.close()
    from lfd.data.storage import Batch

    def batch():
        return Batch(obs=torch.randn(32, spec.obs_dim), action=torch.rand(32, 1) * 2 - 1, reward=torch.randn(32),
                     next_obs=torch.randn(32, spec.obs_dim), terminated=torch.zeros(32))

    actor = [p.clone() for p in agent.learner.actor.parameters()]
    critic = [p.clone() for p in agent.learner.critic.parameters()]
    for _ in range(4):
        agent.update(batch())
    assert all(torch.equal(a, b) for a, b in zip(actor, agent.learner.actor.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic, agent.learner.critic.parameters()))
    agent.update(batch())
    assert not all(torch.equal(a, b) for a, b in zip(actor, agent.learner.actor.parameters()))
    assert agent.state_dict()["residual_updates"] == 5


@pytest.mark.parametrize("args, message", [
    (["algo=ppo", "env=pendulum", "algo.residual=scripted"], "unknown config key algo.residual: PPOConfig"),
    (["algo=bc", "env=fetch_reach", "algo.residual=scripted"], "unknown config key algo.residual: BCConfig"),
    (["algo=dagger", "env=fetch_reach", "algo.residual=scripted"], "unknown config key algo.residual: DAggerConfig"),
    (["algo=dqn", "env=cartpole", "algo.residual=scripted"], "unknown config key algo.residual: DQNConfig"),
    (["algo=td3", "env=cartpole", "algo.residual=scripted"], "needs continuous actions"),
    (["algo=td3", "env=hopper", "algo.residual=scripted"], "no scripted expert with continuous actions for Hopper-v5"),
    (["algo=td3", "env=pendulum", "algo.residual=expert"], "algo.residual"),
    (["algo=td3", "env=pendulum", "algo.residual=checkpoint"], "needs algo.residual_path="),
    (["algo=td3", "env=pendulum", "algo.residual=checkpoint", "algo.residual_path=/no/such/run"],
     "algo.residual_path: no such run directory or checkpoint: /no/such/run"),
    (["algo=td3", "env=pendulum", "algo.residual=scripted", "algo.residual_path=/x"], "only algo.residual=checkpoint"),
    (["algo=td3", "env=pendulum", "algo.residual_path=/x"], "only algo.residual=checkpoint"),
    (["algo=td3", "env=pendulum", "algo.residual=scripted", "algo.residual_scale=0"], "residual_scale must be > 0"),
    (["algo=td3", "env=pendulum", "algo.residual=scripted", "algo.residual_scale=3"], "<= 2, got 3"),
    (["algo=td3", "env=pendulum", "algo.residual=scripted", "algo.residual_burn_in=-1"],
     "residual_burn_in must be >= 0"),
    (["algo=td3", "env=pendulum", "algo.residual=scripted", "algo.residual_l2=-1"], "residual_l2 must be >= 0"),
])
def test_bad_residual_input_is_one_line(lfd, args, message):
    result = lfd("train", "preset=smoke", *args)
    assert result.code == 2, result.err
    assert message in result.err and "Traceback" not in result.err + result.out
    assert result.err.strip().count("\n") == 0 and result.err.startswith("error: ")


def test_cfg_job_shows_the_residual_keys(lfd):
    import yaml

    result = lfd("train", "algo=td3_her", "env=fetch_pick_and_place", "algo.residual=scripted", "--cfg", "job")
    algo = yaml.safe_load(result.out)["algo"]
    keys = ("residual", "residual_path", "residual_scale", "residual_burn_in", "residual_l2")
    assert tuple(algo[k] for k in keys) == ("scripted", None, 1.0, 2000, 1.0)


@pytest.mark.parametrize("env_id", ["FetchReach-v4", "FetchPush-v4", PICK, "Pendulum-v1"])
def test_the_batched_scripted_experts_give_every_row_its_own_action(env_id):
    """A replay batch's base actions come from one call: each row must get what it would alone."""
    from lfd.envs.make import register_robotics
    import gymnasium as gym

    register_robotics()
    env, expert, rng = gym.make(env_id), ScriptedExpert(env_id), np.random.default_rng(0)
    rows = []
    for seed in range(4):  # states of noisy expert episodes: every phase of the script
        obs, _ = env.reset(seed=seed)
        for _ in range(50):
            rows.append(obs)
            noisy = expert.act(obs) + 0.3 * env.action_space.high * rng.standard_normal(env.action_space.shape)
            obs, *_ = env.step(np.clip(noisy, env.action_space.low, env.action_space.high).astype(np.float32))
    batch = ({k: np.stack([r[k] for r in rows]) for k in rows[0]} if isinstance(rows[0], dict) else np.stack(rows))
    assert np.array_equal(expert.act(batch), np.stack([expert.act(r) for r in rows]))
    env.close()
