"""Demonstrations for the off-policy demo algorithms from pixels (td3_her_demos, sac_her_demos with env.obs=pixels):
pixel datasets record the state vector, the demo storage is uint8 with shared frames and returns exactly the
dataset's stacks and states, the Q-filtered BC term trains the asymmetric actor's encoder, demo-state resets
restack the restored state's frames, and a tiny run trains, checkpoints and resumes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from lfd.config import ModelConfig, TD3Config
from lfd.data.demos import load_demos
from lfd.data.samplers import UniformSampler, demo_storage
from lfd.data.storage import ReplayStorage
from lfd.envs.make import EnvSpec, make_env, make_vec_env
from lfd.errors import LfdError
from lfd.models.normalizer import RunningNormalizer

SHAPE, GOAL, STATE = (9, 32, 32), 3, 10  # FetchReach-v4 at 32x32, 3 frames; its observation: 10 numbers
PIXELS = {"width": 32, "height": 32, "camera": None, "frame_stack": 3, "grayscale": False, "proprio": False}
TINY = ["env=fetch_reach", "env.obs=pixels", "model=cnn", "env.pixels.width=32", "env.pixels.height=32",
        "model.hidden=[16,16]", "model.conv_layers=2", "model.conv_channels=8", "algo.batch_size=16",
        "trainer.eval_episodes=1", "algo.learning_starts=40", "env.max_episode_steps=20"]


def env_cfg(num_envs=1):
    return OmegaConf.create({"id": "FetchReach-v4", "kwargs": {}, "max_episode_steps": 20, "num_envs": num_envs,
                             "vector_mode": "sync", "obs": "pixels", "pixels": dict(PIXELS)})


@pytest.fixture(scope="module")
def reach_pixel_demos(tmp_path_factory):
    """Two scripted FetchReach episodes of 20 steps collected with env.obs=pixels at 32x32 (about 1 s)."""
    from lfd.config import CollectConfig, ExpertConfig
    from lfd.demos_cmd import collect_command

    root = tmp_path_factory.mktemp("minari")
    cfg = OmegaConf.structured(CollectConfig(expert=ExpertConfig()))
    overrides = {"env": {"name": "fetch_reach", "id": "FetchReach-v4", "obs": "pixels", "max_episode_steps": 20,
                         "pixels": {"width": 32, "height": 32}},
                 "episodes": 2, "dataset": "fetch/pixels-v0", "root": str(root)}
    collect_command(OmegaConf.to_object(OmegaConf.merge(cfg, overrides)))
    env = make_env(env_cfg())
    demos = load_demos("fetch/pixels-v0", env, root=str(root))
    return root, demos, env


def test_pixel_demos_record_the_state_vector_of_every_observation(reach_pixel_demos):
    _, demos, _ = reach_pixel_demos
    n = len(demos)
    assert demos.obs.dtype == np.uint8 and demos.obs.shape == (n, *SHAPE)
    assert demos.state.dtype == np.float32 and demos.state.shape == (n, STATE) == demos.next_state.shape
    # FetchReach's achieved goal is the gripper's position, the state's first 3 numbers
    np.testing.assert_allclose(demos.next_state[:, :3], demos.next_achieved_goal, atol=1e-6)
    for sl in demos.episode_slices():  # next_state is the next step's state within an episode
        np.testing.assert_array_equal(demos.next_state[sl.start:sl.stop - 1], demos.state[sl.start + 1:sl.stop])
    assert "state_vector" not in demos.states and "qpos" in demos.states  # simulator states stay apart
    assert "observation" not in demos.raw_obs  # the frames are not kept twice


def test_pixel_demo_obs_and_next_obs_read_one_copy_of_each_episodes_frames(reach_pixel_demos):
    _, demos, _ = reach_pixel_demos
    n, frames = len(demos), demos.obs.frames
    assert demos.next_obs.frames is frames and len(frames) == n + demos.num_episodes  # T + 1 rows an episode
    assert frames.nbytes == (n + demos.num_episodes) * int(np.prod(SHAPE))
    for sl in demos.episode_slices():  # next_obs[t] is obs[t + 1] within an episode, and the final one after
        np.testing.assert_array_equal(demos.next_obs[sl.start:sl.stop - 1], demos.obs[sl.start + 1:sl.stop])
    ends = [sl.stop - 1 for sl in demos.episode_slices()]
    assert not np.array_equal(demos.next_obs[ends], demos.obs[ends])  # a real final frame, not a repeat
    assert np.asarray(demos.obs, dtype=np.float32).shape == (n, *SHAPE)


def test_bcs_train_and_held_out_splits_index_the_demos_frames_without_copying_them(reach_pixel_demos):
    from lfd.data.supervised import split_episodes

    _, demos, env = reach_pixel_demos
    train, held = split_episodes(demos, EnvSpec.of(env), 0.5, np.random.default_rng(0), 1)  # one episode each
    assert train.obs.frames is demos.obs.frames and held.obs.frames is demos.obs.frames
    first, second = demos.episode_slices()
    starts = {int(train.obs.rows[0]), int(held.obs.rows[0])}
    assert starts == {int(demos.obs.rows[first.start]), int(demos.obs.rows[second.start])}  # one episode each
    for part in (train, held):  # each split reads exactly its episode's rows, in order
        sl = first if part.obs.rows[0] == demos.obs.rows[first.start] else second
        np.testing.assert_array_equal(np.asarray(part.obs), demos.obs[sl])
        np.testing.assert_array_equal(part.vectors, demos.vectors[sl])
    batch = train.batch(np.array([0, len(train) - 1]))
    assert batch.obs.dtype == torch.float32 and batch.obs.shape[0] == 2


def test_the_pixel_demo_storage_returns_the_datasets_stacks_and_states_at_one_frame_per_transition(reach_pixel_demos):
    _, demos, env = reach_pixel_demos
    spec = EnvSpec.of(env)
    like = ReplayStorage(64, 1, spec.obs_shape, spec.stored_act_dim, spec.goal_dim, obs_dtype=np.uint8,
                         state_dim=STATE, frame_stack=3)
    store = demo_storage(demos, spec, like)
    n = len(demos)
    assert store.frame_stack == 3 and "obs" not in store.fields and len(store) == n
    rows, envs = np.arange(n), np.zeros(n, np.int64)
    obs, next_obs = store.obs_at(rows, envs), store.next_obs_at(rows, envs)
    assert obs.dtype == np.uint8 and next_obs.dtype == np.uint8
    np.testing.assert_array_equal(obs, demos.obs)
    np.testing.assert_array_equal(next_obs, demos.next_obs)  # the final frames included
    np.testing.assert_array_equal(store.fields["state"][:n, 0], demos.state)
    np.testing.assert_array_equal(store.fields["next_state"][:n, 0], demos.next_state)
    frame = int(np.prod(SHAPE)) // 3  # one 32x32 RGB frame: 3,072 bytes
    assert store.frames.nbytes + store.finals.nbytes <= (n + 3 + 16) * frame  # ~one frame per transition
    assert store.nbytes < 2 * n * frame  # whole float32 stacks would be 2 * n * 9 * 4 frames' worth
    batch = UniformSampler(store, np.random.default_rng(0)).sample(8)  # sampled rows: the dataset's, exactly
    picked = batch.index[0]
    image = int(np.prod(SHAPE))
    np.testing.assert_array_equal(batch.obs[:, :image].numpy().reshape(8, *SHAPE), demos.obs[picked])
    np.testing.assert_array_equal(batch.obs[:, image:].numpy(), demos.vectors[picked])  # the desired goal
    np.testing.assert_array_equal(batch.state.numpy(), demos.state[picked])
    np.testing.assert_array_equal(batch.next_state.numpy(), demos.next_state[picked])


def test_an_asymmetric_run_on_pixel_demos_without_state_vectors_is_one_line(reach_pixel_demos):
    _, demos, env = reach_pixel_demos
    spec = EnvSpec.of(env)
    like = ReplayStorage(64, 1, spec.obs_shape, spec.stored_act_dim, spec.goal_dim, obs_dtype=np.uint8,
                         state_dim=STATE, frame_stack=3)
    old = type(demos)(**{**demos.__dict__, "state": None, "next_state": None})  # a dataset collected before
    with pytest.raises(LfdError, match="records no state vectors .* or use algo.asymmetric=false"):
        demo_storage(old, spec, like)
    symmetric = ReplayStorage(64, 1, spec.obs_shape, spec.stored_act_dim, spec.goal_dim, obs_dtype=np.uint8,
                              frame_stack=3)
    assert "state" not in demo_storage(old, spec, symmetric).fields  # the symmetric critic needs none


def _demo_batch(demos, spec, demo: float):
    like = ReplayStorage(64, 1, spec.obs_shape, spec.stored_act_dim, spec.goal_dim, obs_dtype=np.uint8,
                         state_dim=STATE, frame_stack=3)
    batch = UniformSampler(demo_storage(demos, spec, like), np.random.default_rng(0)).sample(16)
    batch.demo = torch.full((16,), demo)
    return batch


@pytest.mark.parametrize("q_filter", [False, True])
def test_the_bc_loss_on_demo_rows_trains_the_asymmetric_actors_encoder(reach_pixel_demos, q_filter):
    from lfd.algos.td3 import TD3

    _, demos, env = reach_pixel_demos
    spec = EnvSpec.of(env)

    def agent():
        torch.manual_seed(0)
        # q_weight=0: the actor's only loss is BC (the Q-filter asks the state-reading critic)
        cfg = TD3Config(batch_size=16, asymmetric=True, policy_delay=1, bc_weight=1.0, q_weight=0.0,
                        q_filter=q_filter)
        return TD3(cfg, ModelConfig(name="cnn", hidden=[16, 16], conv_layers=2, conv_channels=8),
                   spec.obs_dim, spec.act_dim, RunningNormalizer(GOAL), torch.device("cpu"), obs_shape=SHAPE,
                   state_dim=STATE, vector_dim=GOAL, goal_dim=GOAL)

    trained = agent()
    before = [p.detach().clone() for p in trained.encoder.parameters()]
    metrics = trained.update(_demo_batch(demos, spec, 1.0))
    assert "bc_loss" in metrics and 0.0 <= float(metrics["q_filter_pass"]) <= 1.0
    if q_filter:  # the filter judged by the critic of the state (it read mu's features before: a shape error)
        return
    assert float(metrics["bc_loss"]) > 0
    assert any(not torch.equal(b, p) for b, p in zip(before, trained.encoder.parameters()))
    if not q_filter:  # without demo rows the BC term is 0, so nothing reaches the encoder
        untouched = agent()
        before = [p.detach().clone() for p in untouched.encoder.parameters()]
        untouched.update(_demo_batch(demos, spec, 0.0))
        assert all(torch.equal(b, p) for b, p in zip(before, untouched.encoder.parameters()))


def test_a_demo_state_reset_on_pixels_renders_and_restacks_the_restored_state(reach_pixel_demos):
    from lfd.loops.demo_resets import DemoResets

    _, demos, _ = reach_pixel_demos
    envs = make_vec_env(env_cfg())
    try:
        next_obs, info = envs.reset(seed=5)
        info = {k: np.array(v) for k, v in info.items()}
        resets = DemoResets(demos, 1.0, np.random.default_rng(3))
        next_obs = resets.apply(envs, next_obs, np.array([True]), info)
        assert resets.count == 1
        # the restored observation's state: one of the demo's, with its frame three times in the stack
        t = int(np.flatnonzero(np.all(demos.state == info["state"][0].astype(np.float32), axis=1))[0])
        frames = next_obs["observation"][0]
        np.testing.assert_array_equal(frames, np.concatenate([demos.obs[t][-3:]] * 3))
        np.testing.assert_allclose(next_obs["achieved_goal"][0], demos.state[t][:3], atol=1e-6)
    finally:
        envs.close()


def test_a_tiny_asymmetric_td3_her_demos_run_from_pixels_trains_checkpoints_and_resumes(lfd, reach_pixel_demos):
    from tests.conftest import read_jsonl

    root, _, _ = reach_pixel_demos
    result = lfd("train", "algo=td3_her_demos", *TINY, "algo.asymmetric=true", "demos=fetch/pixels-v0",
                 f"demos.root={root}", "algo.demo_reset_prob=0.5", "trainer.total_steps=100",
                 "trainer.checkpoint_every=80", "trainer.log_every=50")
    assert result.code == 0, result.err
    rows = read_jsonl(result.run_dir / "metrics.jsonl")
    logged = {k: v for row in rows for k, v in row.items()}
    assert "train/bc_loss" in logged and logged["train/demo_resets"] > 0, sorted(logged)
    state = torch.load(result.run_dir / "checkpoints" / "step_100" / "state.pt", weights_only=False)
    assert float(state["agent"]["state_normalizer"]["count"]) == 100 + 40  # visited states and the demos'
    resumed = lfd("train", f"resume={result.run_dir}", "trainer.total_steps=120")
    assert resumed.code == 0, resumed.err
    replay = torch.load(result.run_dir / "checkpoints" / "step_120" / "replay.pt")
    assert int(replay["rows_written"]) == 120 and replay["frames"].dtype == torch.uint8


def test_a_tiny_symmetric_sac_her_demos_run_from_pixels_trains_on_demo_rows(lfd, reach_pixel_demos):
    from tests.conftest import read_jsonl

    root, _, _ = reach_pixel_demos
    result = lfd("train", "algo=sac_her_demos", *TINY, "demos=fetch/pixels-v0", f"demos.root={root}",
                 "algo.augment=shift", "trainer.total_steps=60", "trainer.log_every=60")
    assert result.code == 0, result.err
    logged = {k: v for row in read_jsonl(result.run_dir / "metrics.jsonl") for k, v in row.items()}
    assert logged["train/demo_share"] == pytest.approx(2 / 16) and "train/bc_loss" in logged, sorted(logged)


@pytest.mark.parametrize("overrides, message", [
    (["algo=ddpgfd"], "for now, not algo=ddpgfd"),
    (["algo=td3_her_demos", "algo.replay.sampler=per_demos", "algo.demo_share=0"],
     "does not support algo.replay.sampler=per_demos"),
])
def test_what_pixel_demos_still_refuse_is_one_line(lfd, overrides, message):
    result = lfd("train", *TINY, "demos=x/y-v0", *overrides)
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert result.code != 0 and len(lines) == 1 and message in lines[0], result.err


def test_under_randomisation_a_pixel_demo_reset_restacks_the_frames_before_the_randomiser_restarts(reach_pixel_demos):
    """The randomiser's latency pipe restarts from the restored state's frames (not from its raw state vector)."""
    from lfd.config import ObservationNoiseConfig, RandomisationConfig
    from lfd.envs.make import randomise_args
    from lfd.loops.demo_resets import DemoResets

    _, demos, _ = reach_pixel_demos
    randomisation = RandomisationConfig(name="observation", observation=ObservationNoiseConfig(latency=2))
    envs = make_vec_env(env_cfg(), randomise=randomise_args(randomisation, env_cfg()))
    try:
        next_obs, info = envs.reset(seed=5)
        info = {k: np.array(v) for k, v in info.items()}
        next_obs = DemoResets(demos, 1.0, np.random.default_rng(3)).apply(envs, next_obs, np.array([True]), info)
        t = int(np.flatnonzero(np.all(demos.state == info["state"][0].astype(np.float32), axis=1))[0])
        restored = np.concatenate([demos.obs[t][-3:]] * 3)
        np.testing.assert_array_equal(next_obs["observation"][0], restored)
        stepped, *_ = envs.step(np.zeros((1, 4), dtype=np.float32))
        np.testing.assert_array_equal(stepped["observation"][0], restored)  # latency 2: still the restored frames
    finally:
        envs.close()
