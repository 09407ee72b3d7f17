"""Pixels on goal envs (env.obs=pixels on Fetch) and proprio beside the frames (env.pixels.proprio): the
observation dict, stacking across resets, HER's relabelled rewards, the normaliser's input (never frames),
the asymmetric critic's gradients on Fetch, proprio shapes, a tiny SAC+HER run with resume, and refusals."""

from __future__ import annotations

import types

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from lfd.algos.common import asymmetric_inputs, critic_state, encode_batch, pixel_input, split_input
from lfd.config import ModelConfig, SACConfig, TD3Config
from lfd.data.samplers import HerSampler
from lfd.data.storage import ReplayStorage
from lfd.envs.make import EnvSpec, make_env, make_vec_env, policy_input
from lfd.errors import LfdError
from lfd.loops.base import final_observations, final_states, info_states
from lfd.loops.off_policy import OffPolicyLoop
from lfd.models.normalizer import RunningNormalizer

SHAPE, GOAL, STATE = (9, 32, 32), 3, 10  # FetchReach-v4 at 32x32, 3 frames; its observation: 10 numbers
SMALL = {"width": 32, "height": 32, "camera": None, "frame_stack": 3, "grayscale": False, "proprio": False}
# a small encoder keeps a run of a few hundred steps at a few seconds on a CPU (rendering is ~half of it)
TINY = ["env=fetch_reach", "env.obs=pixels", "model=cnn", "env.pixels.width=32", "env.pixels.height=32",
        "model.hidden=[32,32]", "model.conv_layers=2", "model.conv_channels=8", "algo.batch_size=16",
        "trainer.eval_episodes=1", "algo.learning_starts=80", "env.max_episode_steps=20"]


def env_cfg(env_id="FetchReach-v4", num_envs=1, **pixels):
    return OmegaConf.create({"id": env_id, "kwargs": {}, "max_episode_steps": None, "num_envs": num_envs,
                             "vector_mode": "sync", "obs": "pixels", "pixels": {**SMALL, **pixels}})


def _pixel_wrapper(env):
    from lfd.envs.pixels import PixelObservation

    while not isinstance(env, PixelObservation):
        env = env.env
    return env


def test_fetch_from_pixels_keeps_its_goal_vectors_and_stacks_frames_across_resets():
    env = make_env(env_cfg())
    try:
        space = env.observation_space
        assert space["observation"].shape == SHAPE and space["observation"].dtype == np.uint8
        assert space["desired_goal"].shape == (GOAL,) and space["achieved_goal"].shape == (GOAL,)
        obs, info = env.reset(seed=0)
        assert obs["observation"].shape == SHAPE and obs["observation"].dtype == np.uint8
        assert obs["desired_goal"].shape == (GOAL,) and obs["desired_goal"].dtype == np.float64
        assert info["state"].shape == (STATE,)  # the env's own observation vector
        np.testing.assert_array_equal(obs["achieved_goal"], info["state"][:3])  # FetchReach: the grip position
        np.testing.assert_array_equal(obs["observation"][0:3], obs["observation"][6:9])  # a reset fills the stack
        frames = [obs["observation"]]
        for _ in range(3):
            frames.append(env.step(np.array([1.0, 0.0, 1.0, 0.0]))[0]["observation"])  # the arm moves in view
        np.testing.assert_array_equal(frames[1][0:3], frames[0][6:9])  # oldest first: shifted by one frame
        assert not np.array_equal(frames[3][6:9], frames[0][6:9])
        again, _ = env.reset(seed=1)
        np.testing.assert_array_equal(again["observation"][0:3], again["observation"][6:9])
        spec = EnvSpec.of(env)
        assert spec.goal and spec.pixels and spec.obs_shape == SHAPE and spec.state_dim == STATE
        assert spec.vector_dim == GOAL and spec.normalized_dim == GOAL and spec.image_size == 9 * 32 * 32
        x = policy_input(obs)  # frames flattened, the desired goal last
        assert x.shape == (9 * 32 * 32 + GOAL,) and x.dtype == np.float32
        np.testing.assert_array_equal(x[-GOAL:], obs["desired_goal"].astype(np.float32))
        np.testing.assert_array_equal(spec.normalizer_input(x[None])[0], x[-GOAL:])  # never the frames
        wrapper = _pixel_wrapper(env)  # the default camera frames the table; the goal marker is hidden
        assert wrapper.camera == "external_camera_0"
        import mujoco

        model = env.unwrapped.model
        assert model.site_rgba[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "target0"), 3] == 0.0
    finally:
        env.close()


def test_a_vector_fetch_env_autoresets_into_the_new_episodes_stack():
    envs = make_vec_env(env_cfg(num_envs=2))
    try:
        obs, info = envs.reset(seed=0)
        assert obs["observation"].shape == (2, *SHAPE) and info_states(info, 2).shape == (2, STATE)
        for _ in range(50):  # FetchReach's TimeLimit: 50 steps
            obs, _, terminated, truncated, info = envs.step(np.tile([1.0, 0.0, 0.0, 0.0], (2, 1)))
        assert truncated.all()
        np.testing.assert_array_equal(obs["observation"][:, 0:3], obs["observation"][:, 6:9])  # the reset's stack
        final = final_observations(obs, info, truncated)
        assert final["observation"].shape == (2, *SHAPE)
        assert not np.array_equal(final["observation"][0, 0:3], final["observation"][0, 6:9])  # the arm moved
    finally:
        envs.close()


def _rollout_storage(steps=60, num_envs=2, proprio=False, state=False):
    """Rows as the off-policy loop writes them (its own _transition), from random actions on FetchReach."""
    envs = make_vec_env(env_cfg(num_envs=num_envs, proprio=proprio))
    spec = EnvSpec.of(envs)
    storage = ReplayStorage(steps * num_envs, num_envs, spec.obs_shape, spec.act_dim, spec.goal_dim,
                            obs_dtype=spec.obs_dtype, state_dim=STATE if state else 0,
                            proprio_dim=spec.proprio_dim)
    loop = types.SimpleNamespace(spec=spec, n=num_envs)
    rng = np.random.default_rng(0)
    try:
        obs, info = envs.reset(seed=0)
        for _ in range(steps):
            action = rng.uniform(-1, 1, (num_envs, 4))
            next_obs, reward, terminated, truncated, next_info = envs.step(action)
            done = np.logical_or(terminated, truncated)
            row = OffPolicyLoop._transition(loop, obs, action, reward, final_observations(next_obs, next_info, done),
                                            terminated)
            if state:
                row.update(state=info_states(info, num_envs), next_state=final_states(next_info, done))
            storage.add(row, done)
            obs, info = next_obs, next_info
        compute_reward = envs.envs[0].unwrapped.compute_reward
    finally:
        envs.close()
    return storage, spec, compute_reward


def test_her_relabelled_rewards_from_pixels_are_those_of_the_stored_goals():
    storage, spec, compute_reward = _rollout_storage()
    assert storage.fields["obs"].dtype == np.uint8 and storage.fields["obs"].shape[2:] == SHAPE
    sampler = HerSampler(storage, np.random.default_rng(1), compute_reward, "future", k=4)
    batch = sampler.sample(256)
    rows, envs = batch.index
    pos = rows % storage.rows
    goal = batch.obs[:, -GOAL:].numpy()
    np.testing.assert_array_equal(batch.next_obs[:, -GOAL:].numpy(), goal)  # s and s' share the goal
    achieved = storage.fields["next_achieved_goal"][pos, envs]
    np.testing.assert_array_equal(batch.reward.numpy(), compute_reward(achieved, goal, {}).astype(np.float32))
    relabelled = ~np.all(np.isclose(goal, storage.fields["desired_goal"][pos, envs]), axis=1)
    assert 0.5 < relabelled.mean() < 0.95  # k=4: about 4/5 relabelled
    assert (batch.reward.numpy()[relabelled] == 0).any()  # some relabelled goals are reached
    frames = batch.obs[:, :-GOAL].reshape(-1, *SHAPE).numpy()  # the stored frames, untouched
    np.testing.assert_array_equal(frames, storage.fields["obs"][pos, envs].astype(np.float32))
    inputs = sampler.relabelled_inputs(rows[:10], envs[:10])  # what the normaliser sees: goals, never frames
    assert inputs.shape == (10, GOAL)


def test_a_pixel_agent_reads_the_goal_beside_the_features_and_normalises_only_the_goal():
    from lfd.algos.sac import SAC

    storage, spec, compute_reward = _rollout_storage(steps=20)
    normalizer = RunningNormalizer(spec.normalized_dim)
    normalizer.update(storage.fields["desired_goal"].reshape(-1, GOAL))
    assert normalizer.mean.shape == (GOAL,) and np.all(normalizer.mean < 2.0)  # goals (~1.3, 0.75, 0.5), no pixels
    torch.manual_seed(0)
    agent = SAC(SACConfig(batch_size=8), ModelConfig(name="cnn", hidden=[32, 32]), spec.obs_dim, 4, normalizer,
                torch.device("cpu"), obs_shape=SHAPE, vector_dim=spec.vector_dim)
    first = next(p for p in agent.critic.parameters() if p.dim() == 3)  # QEnsemble: features + goal + action
    assert agent.encoder.features + GOAL + 4 in first.shape[-2:]
    batch = HerSampler(storage, np.random.default_rng(0), compute_reward).sample(8)
    frames, vector = split_input(agent, batch.obs)
    assert frames.shape == (8, *SHAPE)
    torch.testing.assert_close(vector, normalizer(batch.obs[:, -GOAL:]))
    features = encode_batch(agent, batch)
    assert features.critic.shape == features.actor.shape == (8, agent.encoder.features + GOAL)
    torch.testing.assert_close(features.actor[:, -GOAL:], vector)  # the actor's trunk reads the goal beside it too
    assert agent.act(batch.obs[:2]).shape == (2, 4)
    metrics = agent.update(batch)
    assert all(torch.isfinite(v) for v in metrics.values())


def _asymmetric_agent(name, aux=None, **overrides):
    from lfd.algos.sac import SAC
    from lfd.algos.td3 import TD3

    cls, cfg = {"sac": (SAC, SACConfig), "td3": (TD3, TD3Config)}[name]
    if name == "td3":
        overrides.setdefault("policy_delay", 1)
    cfg = cfg(batch_size=8, asymmetric=True, aux=aux, **overrides)
    return cls(cfg, ModelConfig(name="cnn", hidden=[32, 32]), int(np.prod(SHAPE)) + GOAL, 4, RunningNormalizer(GOAL),
               torch.device("cpu"), obs_shape=SHAPE, state_dim=STATE, vector_dim=GOAL, goal_dim=GOAL,
               aux_range=(0, 3) if aux == "grip_pos" else None)


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_the_asymmetric_critic_on_fetch_reads_state_and_goal_and_the_actor_the_image(name):
    torch.manual_seed(0)
    storage, _, compute_reward = _rollout_storage(steps=20, state=True)
    batch = HerSampler(storage, np.random.default_rng(0), compute_reward).sample(8)
    agent = _asymmetric_agent(name)
    first = next(p for p in agent.critic.parameters() if p.dim() == 3)  # the critics: state + goal + action
    assert STATE + GOAL + 4 in first.shape[-2:]
    obs = batch.obs.clone().requires_grad_(True)
    state = batch.state.clone().requires_grad_(True)
    batch.obs, batch.state = obs, state
    actor_obs, _, critic_obs, _ = asymmetric_inputs(agent, batch, next_target=False)
    assert critic_obs.shape == (8, STATE + GOAL)
    action = agent.actor(actor_obs)[0] if name == "sac" else agent.actor(actor_obs)
    # the actor's output: a path to the frames and the goal, none to the state
    g_obs, g_state = torch.autograd.grad(action.sum(), [obs, state], allow_unused=True, retain_graph=True)
    assert g_state is None and g_obs[:, :-GOAL].abs().sum() > 0 and g_obs[:, -GOAL:].abs().sum() > 0
    # the critic's loss: a path to the state and the goal, none to the frames
    critic_loss = (agent.critic(critic_obs, batch.action) - batch.reward).pow(2).mean()
    g_obs, g_state = torch.autograd.grad(critic_loss, [obs, state], retain_graph=True)
    assert g_state.abs().sum() > 0 and g_obs[:, -GOAL:].abs().sum() > 0
    assert torch.count_nonzero(g_obs[:, :-GOAL]) == 0
    encoder = list(agent.encoder.parameters())
    assert all(g is None for g in torch.autograd.grad(critic_loss, encoder, allow_unused=True))
    batch.obs, batch.state = obs.detach(), state.detach()
    metrics = agent.update(batch)
    assert all(torch.isfinite(v) for v in metrics.values())


def test_the_critic_state_is_normalised_and_round_trips_and_aux_grip_pos_predicts_the_gripper():
    torch.manual_seed(0)
    agent = _asymmetric_agent("sac", aux="grip_pos", actor_lr=1e-3)
    storage, _, compute_reward = _rollout_storage(steps=20, state=True)
    agent.state_normalizer.update(storage.fields["state"].reshape(-1, STATE))
    batch = HerSampler(storage, np.random.default_rng(0), compute_reward).sample(8)
    x = critic_state(agent, batch.state, agent.normalizer(batch.obs[:, -GOAL:]))
    torch.testing.assert_close(x[:, :STATE], agent.state_normalizer(batch.state))
    assert x[:, :STATE].abs().max() < 6.0  # normalised, not the raw positions
    metrics = agent.update(batch)
    assert "aux_loss" in metrics and agent.aux_head[-1].out_features == 3  # grip_pos: 3 numbers
    state = agent.state_dict()
    assert "state_normalizer" in state
    other = _asymmetric_agent("sac", aux="grip_pos")
    other.load_state_dict(state)
    np.testing.assert_array_equal(other.state_normalizer.mean, agent.state_normalizer.mean)
    torch.testing.assert_close(other.act(batch.obs[:2], True), agent.act(batch.obs[:2], True))


@pytest.mark.parametrize("env_id, size", [("FetchReach-v4", 10), ("FetchPush-v4", 10), ("Hopper-v5", 6)])
def test_proprio_sits_beside_the_frames(env_id, size):
    env = make_env(env_cfg(env_id, proprio=True))
    try:
        obs, info = env.reset(seed=0)
        assert obs["observation"].shape == SHAPE and obs["proprio"].shape == (size,)
        spec = EnvSpec.of(env)
        assert spec.proprio_dim == size and spec.vector_dim == size + spec.goal_dim
        x = policy_input(obs)
        assert x.shape == (9 * 32 * 32 + size + spec.goal_dim,)
        np.testing.assert_array_equal(x[9 * 32 * 32:9 * 32 * 32 + size], obs["proprio"].astype(np.float32))
        if env_id == "Hopper-v5":  # MuJoCo envs: the generalised velocities
            np.testing.assert_array_equal(obs["proprio"], env.unwrapped.data.qvel)
        elif env_id == "FetchPush-v4":  # the gripper's entries of the 25: no object among them
            state = info["state"]
            np.testing.assert_array_equal(obs["proprio"], np.concatenate([state[0:3], state[9:11], state[20:25]]))
        else:
            np.testing.assert_array_equal(obs["proprio"], info["state"])
    finally:
        env.close()


def test_replay_puts_proprio_between_the_frames_and_the_goal():
    storage, spec, compute_reward = _rollout_storage(steps=10, proprio=True)
    assert spec.proprio_dim == 10 and storage.fields["proprio"].shape[2:] == (10,)
    batch = HerSampler(storage, np.random.default_rng(0), compute_reward).sample(6)
    rows, envs = batch.index
    img = 9 * 32 * 32
    np.testing.assert_array_equal(batch.obs[:, img:img + 10].numpy(), storage.fields["proprio"][rows % storage.rows, envs])
    np.testing.assert_array_equal(batch.next_obs[:, img:img + 10].numpy(),
                                  storage.fields["next_proprio"][rows % storage.rows, envs])
    assert batch.obs.shape == (6, img + 10 + GOAL)
    inputs = HerSampler(storage, np.random.default_rng(0), compute_reward).relabelled_inputs(rows, envs)
    assert inputs.shape == (6, 10 + GOAL)  # the normaliser: proprio and goal


def test_a_tiny_sac_her_run_from_fetch_pixels_trains_checkpoints_and_resumes(lfd):
    result = lfd("train", "algo=sac_her", *TINY, "env.pixels.proprio=true", "trainer.total_steps=120",
                 "trainer.checkpoint_every=100")
    assert result.code == 0, result.err
    ckpt = result.run_dir / "checkpoints" / "step_120"
    replay = torch.load(ckpt / "replay.pt")
    assert replay["frames"].dtype == torch.uint8 and tuple(replay["frames"].shape[2:]) == (3, *SHAPE[1:])
    assert tuple(replay["proprio"].shape[2:]) == (10,) and tuple(replay["desired_goal"].shape[2:]) == (GOAL,)
    state = torch.load(ckpt / "state.pt", weights_only=False)
    normalizer = state["normalizer"]  # proprio + goal: the frames never reach it
    assert tuple(normalizer["mean"].shape) == (10 + GOAL,) and float(normalizer["count"]) > 0
    resumed = lfd("train", f"resume={result.run_dir}", "trainer.total_steps=150")
    assert resumed.code == 0, resumed.err
    replay = torch.load(result.run_dir / "checkpoints" / "step_150" / "replay.pt")
    assert int(replay["rows_written"]) == 150  # the resumed run went on from the checkpoint's replay


def test_a_tiny_asymmetric_td3_her_run_on_fetch_pixels_with_aux_grip_pos_evaluates(lfd):
    result = lfd("train", "algo=td3_her", *TINY, "algo.asymmetric=true", "algo.aux=grip_pos", "algo.augment=shift",
                 "trainer.total_steps=100", "trainer.log_every=50")
    assert result.code == 0, result.err
    state = torch.load(result.run_dir / "checkpoints" / "step_100" / "state.pt", weights_only=False)
    assert tuple(state["agent"]["state_normalizer"]["mean"].shape) == (STATE,)
    assert float(state["agent"]["state_normalizer"]["count"]) == 100  # every visited state, once
    evaluated = lfd("eval", str(result.run_dir), "episodes=1")  # rebuilt from the run directory alone
    assert evaluated.code == 0, evaluated.err  # every visited state


@pytest.mark.parametrize("overrides, message", [
    (["algo=sac_her", *TINY, "algo.asymmetric=true", "algo.aux=object_pos"],
     "algo.aux=object_pos predicts a field of Fetch's observation"),
    (["algo=sac_her", *TINY, "algo.replay.n_step=3"], "n-step returns"),
    (["algo=sac", "env=inverted_pendulum", "algo.aux=grip_pos"], "use it with algo.asymmetric=true env.obs=pixels"),
])
def test_remaining_unsupported_fetch_pixel_settings_are_one_line_errors(lfd, overrides, message):
    result = lfd("train", *overrides)
    assert result.code != 0
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.err
    assert not result.run_dirs


def test_proprio_on_a_robot_env_other_than_fetch_is_one_line():
    with pytest.raises(LfdError, match="knows the gripper's entries of Fetch observations") as info:
        make_env(env_cfg("HandReach-v3", proprio=True))
    assert "\n" not in str(info.value)


def test_proprio_without_goals_joins_the_frames_in_batches_and_the_agent_reads_it():
    from lfd.algos.td3 import TD3
    from lfd.data.samplers import UniformSampler

    shape, proprio = (3, 16, 16), 6
    storage = ReplayStorage(8, 1, shape, 1, obs_dtype=np.uint8, proprio_dim=proprio)
    rng = np.random.default_rng(0)
    for _ in range(8):
        storage.add({"obs": rng.integers(0, 256, (1, *shape), dtype=np.uint8),
                     "next_obs": rng.integers(0, 256, (1, *shape), dtype=np.uint8),
                     "proprio": rng.normal(size=(1, proprio)), "next_proprio": rng.normal(size=(1, proprio)),
                     "action": rng.uniform(-1, 1, (1, 1)), "reward": rng.normal(size=1), "terminated": np.zeros(1)},
                    np.zeros(1, bool))
    batch = UniformSampler(storage, np.random.default_rng(0)).sample(5)
    rows, _ = batch.index
    assert batch.obs.shape == (5, 3 * 16 * 16 + proprio)
    np.testing.assert_array_equal(batch.obs[:, -proprio:].numpy(), storage.fields["proprio"][rows % 8, 0])
    torch.manual_seed(0)
    normalizer = RunningNormalizer(proprio)
    normalizer.update(storage.fields["proprio"].reshape(-1, proprio))
    agent = TD3(TD3Config(batch_size=5, policy_delay=1), ModelConfig(name="cnn", hidden=[16, 16], conv_layers=2,
                                                                      conv_channels=8),
                3 * 16 * 16 + proprio, 1, normalizer, torch.device("cpu"), obs_shape=shape, vector_dim=proprio)
    frames, vector = split_input(agent, batch.obs)
    np.testing.assert_array_equal(frames.numpy(), storage.fields["obs"][rows % 8, 0].astype(np.float32))
    torch.testing.assert_close(vector, normalizer(batch.obs[:, -proprio:]))
    assert pixel_input(agent, batch.obs).shape == (5, agent.encoder.features + proprio)
    obs = {"observation": storage.fields["obs"][0], "proprio": storage.fields["proprio"][0]}  # (1, ...) each
    assert agent.act(torch.as_tensor(policy_input(obs))).shape == (1, 1)
    assert all(torch.isfinite(v) for v in agent.update(batch).values())
