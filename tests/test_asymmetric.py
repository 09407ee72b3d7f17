"""The asymmetric actor-critic (algo.asymmetric, Pinto et al. 2018) on pixels: critics on the state vector,
the actor on frames through the encoder (trained by the actor's loss), algo.aux=state, replay's state fields
across autoresets, checkpoints, a tiny CLI run and the one-line refusals."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from lfd.config import ModelConfig, SACConfig, TD3Config
from lfd.data.samplers import UniformSampler
from lfd.data.storage import ReplayStorage, concat_batches, to_batch
from lfd.envs.make import EnvSpec, make_env, make_vec_env
from lfd.errors import LfdError
from lfd.loops.base import final_observations, final_states, info_states
from lfd.models.normalizer import RunningNormalizer

SHAPE, STATE = (9, 32, 32), 4  # InvertedPendulum-v5 at 32x32, 3 frames; its state: qpos, qvel
SMALL = {"width": 32, "height": 32, "camera": None, "frame_stack": 3, "grayscale": False, "proprio": False}
TINY_RUN = ["algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "env.pixels.width=32",
            "env.pixels.height=32", "algo.asymmetric=true", "algo.aux=state", "trainer.total_steps=300",
            "algo.learning_starts=100", "model.hidden=[64,64]", "algo.batch_size=32", "trainer.eval_episodes=1"]


def env_cfg(num_envs=1, max_episode_steps=None):
    return OmegaConf.create({"id": "InvertedPendulum-v5", "kwargs": {}, "max_episode_steps": max_episode_steps,
                             "num_envs": num_envs, "vector_mode": "sync", "obs": "pixels", "pixels": SMALL})


def _agent(name, aux="state", **overrides):
    from lfd.algos.sac import SAC
    from lfd.algos.td3 import TD3

    cls, cfg = {"sac": (SAC, SACConfig), "td3": (TD3, TD3Config)}[name]
    if name == "td3":
        overrides.setdefault("policy_delay", 1)
    cfg = cfg(batch_size=8, asymmetric=True, aux=aux, **overrides)
    return cls(cfg, ModelConfig(name="cnn", hidden=[32, 32]), int(np.prod(SHAPE)), 1,
               RunningNormalizer(1, enabled=False), torch.device("cpu"), obs_shape=SHAPE, state_dim=STATE)


def _storage(n=8, num_envs=1, seed=0):
    storage = ReplayStorage(n * num_envs, num_envs, SHAPE, 1, obs_dtype=np.uint8, state_dim=STATE)
    rng = np.random.default_rng(seed)
    for _ in range(n):
        storage.add({"obs": rng.integers(0, 256, (num_envs, *SHAPE), dtype=np.uint8),
                     "next_obs": rng.integers(0, 256, (num_envs, *SHAPE), dtype=np.uint8),
                     "state": rng.normal(size=(num_envs, STATE)), "next_state": rng.normal(size=(num_envs, STATE)),
                     "action": rng.uniform(-1, 1, (num_envs, 1)), "reward": rng.normal(size=num_envs),
                     "terminated": np.zeros(num_envs)}, np.zeros(num_envs, bool))
    return storage


def _batch(n=8):
    return to_batch(_storage(n), np.arange(n), np.zeros(n, np.int64), None, None, torch.device("cpu"))


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_the_critics_read_the_state_and_the_actor_reads_frames(name):
    torch.manual_seed(0)
    agent = _agent(name)
    assert agent.asymmetric
    for critic in (agent.critic, agent.critic_target):  # QEnsemble's first layer: state + action
        first = next(p for p in critic.parameters() if p.dim() == 3)
        assert first.shape[-2:] in {(STATE + 1, 32), (32, STATE + 1)}
    batch = _batch()
    q = agent.critic(batch.state, batch.action)
    assert q.shape == (2, 8)
    with pytest.raises(RuntimeError):  # the encoder's features are not the critic's input any more
        agent.critic(agent.encoder(batch.obs), batch.action)
    assert agent.act(batch.obs[:2]).shape == (2, 1)  # the actor acts on (C, H, W) frames
    features = agent.encoder(batch.obs[:2])
    assert features.shape == (2, agent.encoder.features)
    assert agent.aux_head(features).shape == (2, STATE)
    encoder = {id(p) for p in agent.encoder.parameters()}
    assert encoder <= {id(p) for p in agent.actor_params}  # the actor's optimiser steps the encoder
    assert not encoder & {id(p) for p in agent.critic_params}
    assert {id(p) for p in agent.aux_head.parameters()} <= {id(p) for p in agent.actor_params}
    assert (agent.encoder_target is not None) == (name == "td3")  # TD3's target actor reads f'(s')
    metrics = agent.update(batch)
    assert {"critic_loss", "actor_loss", "aux_loss"} <= set(metrics)
    assert all(torch.isfinite(v) for v in metrics.values())


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_the_critic_loss_gives_the_encoder_no_gradient_and_the_actor_loss_does(name):
    torch.manual_seed(0)
    agent, batch = _agent(name, aux=None), _batch()
    assert agent.aux_head is None
    params = list(agent.encoder.parameters())
    q = agent.critic(batch.state, batch.action)
    critic_loss = (q - batch.reward).pow(2).mean()
    assert all(g is None for g in torch.autograd.grad(critic_loss, params, allow_unused=True))
    features = agent.encoder(batch.obs)
    action = agent.actor(features)[0] if name == "sac" else agent.actor(features)
    actor_loss = -agent.critic(batch.state, action).min(0).values.mean()
    grads = torch.autograd.grad(actor_loss, params)
    assert all(g is not None for g in grads) and sum(g.abs().sum() for g in grads) > 0

    def moved(actor_lr, critic_lr):  # whole updates
        a = _agent(name, aux=None, actor_lr=actor_lr, critic_lr=critic_lr)
        before = [p.detach().clone() for p in a.encoder.parameters()]
        a.update(batch)
        return any(not torch.equal(b, p) for b, p in zip(before, a.encoder.parameters()))

    assert not moved(actor_lr=0.0, critic_lr=1e-2)
    assert moved(actor_lr=1e-2, critic_lr=0.0)


def test_the_aux_loss_falls_on_a_fixed_batch():
    torch.manual_seed(0)
    agent, batch = _agent("sac", aux_weight=1.0, actor_lr=1e-3), _batch()
    losses = [float(agent.update(batch)["aux_loss"]) for _ in range(80)]
    assert losses[-1] < 0.5 * losses[0], losses


def test_replay_keeps_the_state_and_the_final_state_across_an_autoreset():
    envs = make_vec_env(env_cfg(num_envs=2, max_episode_steps=5))
    try:
        obs, info = envs.reset(seed=0)
        state = info_states(info, 2)
        assert state.shape == (2, STATE) and state.dtype == np.float32
        storage = ReplayStorage(40, 2, SHAPE, 1, obs_dtype=np.uint8, state_dim=STATE)
        for step in range(7):
            next_obs, reward, terminated, truncated, info = envs.step(np.zeros((2, 1)))
            done = np.logical_or(terminated, truncated)
            next_state = final_states(info, done)
            if step == 4:  # the 5th step ends both episodes (max_episode_steps=5; a zero push stays up)
                assert truncated.all() and not terminated.any()
                assert "final_info" in info and info["final_info"]["state"].shape == (2, STATE)
                np.testing.assert_array_equal(next_state, info["final_info"]["state"].astype(np.float32))
                assert not np.allclose(next_state, info["state"])  # info["state"] is the reset's
                reset_state = info["state"].astype(np.float32)
            storage.add({"obs": obs, "next_obs": final_observations(next_obs, info, done), "state": state,
                         "next_state": next_state, "action": np.zeros((2, 1)), "reward": reward,
                         "terminated": terminated}, done)
            obs, state = next_obs, info_states(info, 2)
        f = storage.fields
        for row in range(6):  # within an episode, each state is the previous next_state
            if row != 4:
                np.testing.assert_array_equal(f["state"][row + 1], f["next_state"][row])
        np.testing.assert_array_equal(f["state"][5], reset_state)  # the new episode starts at the reset's state
        assert not np.allclose(f["next_state"][4], f["state"][5])
        # the final state is the state of the final frame: qpos[1] (the pole's angle) is continuous in it
        assert np.abs(f["next_state"][4] - f["state"][4]).max() < 0.5
        batch = to_batch(storage, np.array([4, 5]), np.array([0, 1]), None, None, torch.device("cpu"))
        torch.testing.assert_close(batch.next_state[0], torch.from_numpy(f["next_state"][4, 0]))
        torch.testing.assert_close(batch.state[1], torch.from_numpy(f["state"][5, 1]))
        joined = concat_batches([batch, batch])  # concat_batches keeps the state fields
        assert joined.state.shape == (4, STATE) and joined.next_state.shape == (4, STATE)
    finally:
        envs.close()


def test_a_state_missing_from_info_is_one_line():
    with pytest.raises(LfdError, match="the env's info has no 'state'") as info:
        info_states({}, 2)
    assert "\n" not in str(info.value)
    from lfd.algos.common import batch_states

    plain = to_batch(ReplayStorage(4, 1, SHAPE, 1, obs_dtype=np.uint8), np.zeros(1, np.int64), np.zeros(1, np.int64),
                     None, None, torch.device("cpu"))
    with pytest.raises(LfdError, match="no state/next_state"):
        batch_states(plain)


def test_the_spec_reads_the_state_size_of_a_pixel_env():
    env = make_env(env_cfg())
    try:
        spec = EnvSpec.of(env)
        assert spec.pixels and spec.state_dim == STATE
    finally:
        env.close()


def test_a_replay_with_states_round_trips_through_a_checkpoint():
    storage = _storage(n=6, num_envs=2)
    state = storage.state_dict()
    assert state["state"].dtype == torch.float32 and tuple(state["next_state"].shape) == (6, 2, STATE)
    restored = ReplayStorage(12, 2, SHAPE, 1, obs_dtype=np.uint8, state_dim=STATE)
    restored.load_state_dict(state)
    for key in ("state", "next_state", "obs"):
        np.testing.assert_array_equal(restored.fields[key][:6], storage.fields[key][:6])
    batch = UniformSampler(restored, np.random.default_rng(0)).sample(5)
    assert batch.state.shape == (5, STATE) and batch.obs.shape == (5, *SHAPE)
    del state["next_state"]
    with pytest.raises(LfdError, match="has no next_state"):
        ReplayStorage(12, 2, SHAPE, 1, obs_dtype=np.uint8, state_dim=STATE).load_state_dict(state)


def test_the_agent_state_round_trips_with_the_aux_head():
    torch.manual_seed(0)
    agent = _agent("td3")
    agent.update(_batch())
    state = agent.state_dict()
    assert {"encoder", "encoder_target", "aux_head"} <= set(state)
    other = _agent("td3")
    other.load_state_dict(state)
    obs = _batch().obs[:2]
    torch.testing.assert_close(other.act(obs, deterministic=True), agent.act(obs, deterministic=True))
    torch.testing.assert_close(other.aux_head(other.encoder(obs)), agent.aux_head(agent.encoder(obs)))


def test_a_tiny_asymmetric_sac_run_trains_logs_the_aux_loss_and_evaluates(lfd):
    import json

    result = lfd("train", *TINY_RUN, "trainer.log_every=100", "env.max_episode_steps=50")
    assert result.code == 0, result.err
    replay = torch.load(result.run_dir / "checkpoints" / "step_300" / "replay.pt")
    assert tuple(replay["state"].shape[2:]) == (STATE,) and replay["frames"].dtype == torch.uint8
    # the loop's rows: within an episode each state is the previous next_state; an episode's last
    # next_state is its final state (not the reset's, which is the next row's state)
    state, next_state, ep_end = replay["state"][:, 0], replay["next_state"][:, 0], replay["ep_end"][:, 0]
    ends = [r for r in range(len(state) - 1) if int(ep_end[r]) == r + 1]
    inside = [r for r in range(len(state) - 1) if int(ep_end[r]) != r + 1]
    assert ends and inside
    assert all(torch.equal(state[r + 1], next_state[r]) for r in inside)
    assert not any(torch.equal(state[r + 1], next_state[r]) for r in ends)
    rows = [json.loads(line) for line in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert any("train/aux_loss" in row for row in rows)
    evaluated = lfd("eval", str(result.run_dir), "episodes=1")
    assert evaluated.code == 0, evaluated.err


@pytest.mark.parametrize("overrides, message", [
    (["algo=sac", "env=pendulum", "algo.asymmetric=true"],
     "algo.asymmetric=true: an asymmetric critic needs image observations for the actor"),
    (["algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "algo.aux=state"],
     "algo.aux=state predicts the state from the actor's image features"),
    (["algo=td3", "env=pendulum", "algo.aux=state"], "use it with algo.asymmetric=true env.obs=pixels"),
    (["algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "algo.asymmetric=true", "algo.aux=goal"],
     "unknown algo.aux 'goal'; valid: grip_pos, none, object_pos, state"),
    (["algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "algo.asymmetric=true",
      "algo.aux=state", "algo.aux_weight=-1"], "aux_weight"),
])
def test_bad_asymmetric_settings_are_one_line_errors(lfd, overrides, message):
    result = lfd("train", *overrides)
    assert result.code != 0
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.err
    assert not result.run_dirs


def test_an_env_without_a_state_in_its_info_is_refused():
    from dataclasses import replace

    from lfd.build import check_asymmetric

    env = make_env(env_cfg())
    try:
        spec = replace(EnvSpec.of(env), state_dim=0)
    finally:
        env.close()
    cfg = OmegaConf.create({"algo": {"asymmetric": True, "aux": None}, "env": {"name": "odd", "id": "Odd-v0"}})
    with pytest.raises(LfdError, match=r"puts no state vector in its info") as info:
        check_asymmetric(cfg, spec)
    assert "\n" not in str(info.value)
