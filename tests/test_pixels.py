"""Pixel observations (env.obs=pixels, model=cnn): frames, stacking, uint8 replay, the encoder's gradients,
a tiny SAC run, and the one-line refusals."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from lfd.algos.common import encode_batch
from lfd.config import ModelConfig, SACConfig, TD3Config
from lfd.data.storage import ReplayStorage, to_batch
from lfd.envs.make import EnvSpec, make_env, make_vec_env
from lfd.envs.pixels import PixelObservation
from lfd.errors import LfdError
from lfd.models.normalizer import RunningNormalizer

SMALL = {"width": 32, "height": 32, "camera": None, "frame_stack": 3, "grayscale": False, "proprio": False}
TINY_RUN = ["algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "env.pixels.width=32",
            "env.pixels.height=32", "trainer.total_steps=300", "algo.learning_starts=100"]
FAST = ["model.hidden=[64,64]", "algo.batch_size=32", "trainer.eval_episodes=1"]  # keeps the run ~5 s on a CPU


def env_cfg(env_id="InvertedPendulum-v5", num_envs=1, **pixels):
    return OmegaConf.create({"id": env_id, "kwargs": {}, "max_episode_steps": None, "num_envs": num_envs,
                             "vector_mode": "sync", "obs": "pixels", "pixels": {**SMALL, **pixels}})


@pytest.fixture
def pixel_env():
    env = make_env(env_cfg())
    yield env
    env.close()


def test_observations_are_stacked_uint8_frames_channels_first_with_the_state_in_info(pixel_env):
    assert pixel_env.observation_space.shape == (9, 32, 32) and pixel_env.observation_space.dtype == np.uint8
    obs, info = pixel_env.reset(seed=0)
    assert obs.shape == (9, 32, 32) and obs.dtype == np.uint8 and obs.max() > 0
    assert info["state"].shape == (4,)  # InvertedPendulum's qpos, qvel
    spec = EnvSpec.of(pixel_env)
    assert spec.pixels and spec.obs_shape == (9, 32, 32) and spec.obs_dtype == np.uint8
    gray = make_env(env_cfg(grayscale=True, frame_stack=4))
    try:
        assert gray.reset(seed=0)[0].shape == (4, 32, 32)
    finally:
        gray.close()


def test_reset_fills_the_stack_with_the_first_frame_and_steps_shift_it(pixel_env):
    obs, _ = pixel_env.reset(seed=0)
    np.testing.assert_array_equal(obs[0:3], obs[3:6])
    np.testing.assert_array_equal(obs[3:6], obs[6:9])
    frames = [obs]
    for _ in range(3):
        frames.append(pixel_env.step(np.array([3.0]))[0])  # push hard: the pole moves in the frame
    np.testing.assert_array_equal(frames[1][0:3], frames[0][6:9])  # oldest first: the stack shifts by one frame
    np.testing.assert_array_equal(frames[2][3:6], frames[1][6:9])
    assert not np.array_equal(frames[3][6:9], frames[0][6:9])
    again, _ = pixel_env.reset(seed=1)  # a new episode: every slot holds its first frame again
    np.testing.assert_array_equal(again[0:3], again[6:9])


def test_a_vector_env_autoresets_into_a_stack_of_the_reset_frame():
    envs = make_vec_env(env_cfg(num_envs=2))
    try:
        obs, info = envs.reset(seed=0)
        assert obs.shape == (2, 9, 32, 32) and obs.dtype == np.uint8 and info["state"].shape == (2, 4)
        for _ in range(200):  # full pushes topple the pole within a few dozen steps
            obs, _, terminated, truncated, info = envs.step(np.full((2, 1), 3.0))
            if terminated.any():
                break
        i = int(np.flatnonzero(terminated)[0])
        np.testing.assert_array_equal(obs[i, 0:3], obs[i, 6:9])  # same-step autoreset: the new episode's stack
        assert info["final_obs"][i].shape == (9, 32, 32)
    finally:
        envs.close()


def test_replay_stores_uint8_and_batches_are_float32():
    storage = ReplayStorage(100, 2, (9, 32, 32), 1, obs_dtype=np.uint8)
    frame_bytes = 9 * 32 * 32
    assert storage.fields["obs"].dtype == np.uint8 and storage.fields["obs"].nbytes == 50 * 2 * frame_bytes
    assert storage.fields["next_obs"].nbytes == 50 * 2 * frame_bytes
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(5):
        row = {"obs": rng.integers(0, 256, (2, 9, 32, 32), dtype=np.uint8),
               "next_obs": rng.integers(0, 256, (2, 9, 32, 32), dtype=np.uint8),
               "action": rng.uniform(-1, 1, (2, 1)), "reward": np.ones(2), "terminated": np.zeros(2)}
        storage.add(row, np.zeros(2, bool))
        rows.append(row)
    batch = to_batch(storage, np.array([0, 3, 4]), np.array([1, 0, 1]), None, None, torch.device("cpu"))
    assert batch.obs.dtype == torch.float32 and batch.obs.shape == (3, 9, 32, 32)
    np.testing.assert_array_equal(batch.obs[1].numpy(), rows[3]["obs"][0].astype(np.float32))
    np.testing.assert_array_equal(batch.next_obs[2].numpy(), rows[4]["next_obs"][1].astype(np.float32))

    state = storage.state_dict()  # a checkpoint round trip keeps uint8
    assert state["obs"].dtype == torch.uint8 and state["next_obs"].dtype == torch.uint8
    restored = ReplayStorage(100, 2, (9, 32, 32), 1, obs_dtype=np.uint8)
    restored.load_state_dict(state)
    assert restored.fields["obs"].dtype == np.uint8 and restored.rows_written == 5
    np.testing.assert_array_equal(restored.fields["obs"][:5], storage.fields["obs"][:5])
    np.testing.assert_array_equal(restored.fields["next_obs"][:5], storage.fields["next_obs"][:5])
    with pytest.raises(LfdError, match="uint8"):
        ReplayStorage(100, 2, (9, 32, 32), 1).load_state_dict(state)  # a float32 replay refuses it


def _agent(cls, cfg, shape=(9, 32, 32)):
    model = ModelConfig(name="cnn", hidden=[32, 32])
    return cls(cfg, model, int(np.prod(shape)), 1, RunningNormalizer(1, enabled=False), torch.device("cpu"),
               obs_shape=shape)


def _pixel_batch(n=8, shape=(9, 32, 32)):
    storage = ReplayStorage(n, 1, shape, 1, obs_dtype=np.uint8)
    rng = np.random.default_rng(0)
    for _ in range(n):
        storage.add({"obs": rng.integers(0, 256, (1, *shape), dtype=np.uint8),
                     "next_obs": rng.integers(0, 256, (1, *shape), dtype=np.uint8),
                     "action": rng.uniform(-1, 1, (1, 1)), "reward": rng.normal(size=1), "terminated": np.zeros(1)},
                    np.zeros(1, bool))
    return to_batch(storage, np.arange(n), np.zeros(n, np.int64), None, None, torch.device("cpu"))


@pytest.mark.parametrize("cls, cfg", [("sac", SACConfig), ("td3", TD3Config)])
def test_the_convolutions_learn_from_the_critic_loss_and_the_actors_trunk_from_the_actor_loss(cls, cfg):
    from lfd.algos.sac import SAC
    from lfd.algos.td3 import TD3

    cls = {"sac": SAC, "td3": TD3}[cls]
    torch.manual_seed(0)
    batch = _pixel_batch()
    agent = _agent(cls, cfg(batch_size=8, policy_delay=1) if cfg is TD3Config else cfg(batch_size=8))
    encoder_ids = {id(p) for p in agent.encoder.parameters()}
    trunk_ids = {id(p) for p in agent.actor_trunk.parameters()}
    assert encoder_ids <= {id(p) for p in agent.critic_params}  # the critic's optimiser steps the encoder
    assert not encoder_ids & {id(p) for p in agent.actor_params}  # the actor's never does
    assert trunk_ids <= {id(p) for p in agent.actor_params} and not trunk_ids & {id(p) for p in agent.critic_params}
    assert (agent.actor_trunk_target is not None) == (cls is TD3)  # a target trunk only beside a target actor

    # The actor's loss reaches its trunk and never the encoder (convolutions or the critic's head).
    features = encode_batch(agent, batch)
    action = agent.actor(features.actor)[0] if cls is SAC else agent.actor(features.actor)
    actor_loss = -agent.critic(features.q_input, action).min(0).values.mean()
    grads = torch.autograd.grad(actor_loss, list(agent.encoder.parameters()), allow_unused=True)
    assert all(g is None for g in grads)
    grads = torch.autograd.grad(actor_loss, list(agent.actor_trunk.parameters()))
    assert sum(g.abs().sum() for g in grads) > 0
    critic_loss = (agent.critic(features.critic, batch.action) - batch.reward).pow(2).mean()
    grads = torch.autograd.grad(critic_loss, list(agent.encoder.parameters()))
    assert all(g is not None for g in grads) and sum(g.abs().sum() for g in grads) > 0
    # act() reads the actor's trunk, as the update does
    obs = batch.obs[:3]
    x = agent.actor_trunk(agent.encoder.conv_features(obs))
    expected = agent.actor(x, True)[0] if cls is SAC else agent.actor(x)
    torch.testing.assert_close(agent.act(obs, deterministic=True), expected)

    # Whole updates: with the critic's step size 0 the encoder does not move and the trunk does; with
    # the actor's 0, the other way round.
    def moved(actor_lr, critic_lr):
        a = _agent(cls, cfg(batch_size=8, actor_lr=actor_lr, critic_lr=critic_lr,
                            **({"policy_delay": 1} if cfg is TD3Config else {})))
        encoder = [p.detach().clone() for p in a.encoder.parameters()]
        trunk = [p.detach().clone() for p in a.actor_trunk.parameters()]
        a.update(batch)
        return (any(not torch.equal(b, p) for b, p in zip(encoder, a.encoder.parameters())),
                any(not torch.equal(b, p) for b, p in zip(trunk, a.actor_trunk.parameters())))

    assert moved(actor_lr=1e-2, critic_lr=0.0) == (False, True)
    assert moved(actor_lr=0.0, critic_lr=1e-2) == (True, False)


def test_the_target_encoder_follows_slowly_and_the_agent_state_round_trips():
    from lfd.algos.sac import SAC

    torch.manual_seed(0)
    agent = _agent(SAC, SACConfig(batch_size=8, tau=0.5))
    agent.update(_pixel_batch())
    online = torch.cat([p.flatten() for p in agent.encoder.parameters()])
    target = torch.cat([p.flatten() for p in agent.encoder_target.parameters()])
    assert not torch.equal(online, target)
    state = agent.state_dict()
    assert "encoder" in state and "encoder_target" in state and "actor_trunk" in state
    other = _agent(SAC, SACConfig(batch_size=8))
    older = {k: v for k, v in state.items() if k != "actor_trunk"}  # written before the actor had its trunk
    with pytest.raises(LfdError, match="no actor_trunk"):
        other.load_state_dict(older)
    other.load_state_dict(state)
    obs = _pixel_batch().obs[:2]
    torch.testing.assert_close(other.act(obs, deterministic=True), agent.act(obs, deterministic=True))


def test_a_tiny_sac_run_from_pixels_trains_evaluates_and_checkpoints_a_uint8_replay(lfd):
    result = lfd("train", *TINY_RUN, *FAST)
    assert result.code == 0, result.err
    replay = torch.load(result.run_dir / "checkpoints" / "step_300" / "replay.pt")
    # frames shared between the stacks (lfd.data.storage): one (3, 32, 32) frame per row
    assert replay["frames"].dtype == torch.uint8 and tuple(replay["frames"].shape[2:]) == (3, 32, 32)
    assert "obs" not in replay and int(replay["frame_stack"]) == 3


@pytest.mark.parametrize("overrides, message", [
    (["algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "env.pixels.camera=nope"],
     "env.pixels.camera=nope: InvertedPendulum-v5's model has no such camera; its cameras: none"),
    (["algo=dqn", "env=cartpole", "model=cnn"], "model=cnn reads images; env cartpole"),
    (["algo=sac", "env=inverted_pendulum", "env.obs=pixels"], "model=mlp is a fully connected network for "
                                                               "vectors: use model=cnn"),
    (["algo=sac_her", "env=gym", "env.id=PointMaze_UMaze-v3", "env.obs=pixels", "model=cnn"],
     "robot envs (Fetch); PointMaze_UMaze-v3 (PointMazeEnv) is not one, which is not supported yet"),
    (["algo=ddpg_her", "env=fetch_reach", "env.obs=pixels", "model=cnn"],
     "for now, not algo=ddpg_her"),
    (["algo=dqn", "env=cartpole", "env.obs=pixels", "model=cnn"], "CartPole-v1 (CartPoleEnv) is not one"),
    (["algo=gail", "env=inverted_pendulum", "env.obs=pixels", "model=cnn"], "for now, not algo=gail"),
    (["algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "env.pixels.width=8"],
     "must be >= 15"),
    (["algo=sac", "env=inverted_pendulum", "env.obs=video"], "unknown env.obs 'video'; valid: pixels, state"),
])
def test_bad_pixel_settings_are_one_line_errors(lfd, overrides, message):
    result = lfd("train", *overrides)
    assert result.code != 0
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.err
    assert not result.run_dirs


def test_a_camera_the_model_has_renders_and_one_it_lacks_lists_them():
    env = make_env(env_cfg("Hopper-v5", camera="track"))
    try:
        assert env.reset(seed=0)[0].shape == (9, 32, 32)
    finally:
        env.close()
    with pytest.raises(LfdError, match="its cameras: track"):
        make_env(env_cfg("Hopper-v5", camera="side"))


def test_a_renderer_that_cannot_start_names_egl_and_osmesa(monkeypatch, pixel_env):
    wrapper = pixel_env
    while not isinstance(wrapper, PixelObservation):
        wrapper = wrapper.env

    def broken():
        raise RuntimeError("Cannot initialize a EGL device display")

    monkeypatch.setattr(wrapper.env, "render", broken)
    with pytest.raises(LfdError) as info:
        pixel_env.reset(seed=0)
    text = str(info.value)
    assert "MUJOCO_GL=egl" in text and "MUJOCO_GL=osmesa" in text and "\n" not in text


def test_random_shift_pads_with_the_border_and_crops_back_at_a_random_offset():
    from lfd.models.cnn import random_shift

    torch.manual_seed(0)
    x = torch.arange(2 * 6 * 16 * 16, dtype=torch.float32).reshape(2, 6, 16, 16)
    out = random_shift(x, pad=4)
    assert out.shape == x.shape
    padded = torch.nn.functional.pad(x, (4, 4, 4, 4), mode="replicate")
    for i in range(2):  # each row is one crop of its padded frames, the same offset for every channel
        offsets = [(dy, dx) for dy in range(9) for dx in range(9)
                   if torch.equal(out[i], padded[i, :, dy:dy + 16, dx:dx + 16])]
        assert len(offsets) == 1
    shifts = {tuple(random_shift(x[:1], 4)[0, 0, 8, 8:10].tolist()) for _ in range(30)}
    assert len(shifts) > 1  # offsets vary from draw to draw


def test_augment_shift_updates_a_pixel_agent_and_is_refused_on_vector_observations(lfd):
    from lfd.algos.sac import SAC

    torch.manual_seed(0)
    agent = _agent(SAC, SACConfig(batch_size=8, augment="shift"))
    metrics = agent.update(_pixel_batch())
    assert torch.isfinite(metrics["critic_loss"])
    result = lfd("train", "algo=sac", "env=pendulum", "algo.augment=shift")
    assert result.code != 0 and "algo.augment=shift shifts image observations" in result.err
    result = lfd("train", *TINY_RUN, *FAST, "algo.augment=crop")
    assert result.code != 0 and "unknown algo.augment 'crop'; valid: none, shift" in result.err
