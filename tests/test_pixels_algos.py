"""Pixel observations beyond SAC/TD3 (issue 17): PPO and TRPO (a shared or own conv encoder, uint8 rollouts),
DQN and bootstrapped DQN (the encoder inside the Q-network), and BC from pixel demonstrations
(datasets collected with env.obs=pixels), with their one-line refusals.

The learning tests use a synthetic pixel env registered here: a 16x16 grayscale frame whose bright half
(left or right, drawn afresh each step) names the rewarded action. Chance scores 5 of the 10 steps; a policy
that reads the pixel scores 10.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import final_eval, read_jsonl
from lfd.config import BCConfig, BootstrappedDQNConfig, DQNConfig, ModelConfig, PPOConfig, TRPOConfig
from lfd.data.rollout import Rollout, RolloutBatch
from lfd.models.normalizer import RunningNormalizer

SIZE = 16
SHAPE = (1, SIZE, SIZE)
SMALL_CNN = ["model=cnn", "model.conv_layers=2", "model.conv_channels=16", "model.hidden=[64]",
             "trainer.eval_episodes=5"]


class BrightSide(gym.Env):
    """Frames (1, 16, 16) uint8 with one half lit; reward 1 for the action naming that half (0 left, 1 right;
    continuous: the sign of the action), 10 steps an episode."""

    def __init__(self, discrete: bool = True, render_mode=None):
        self.observation_space = gym.spaces.Box(0, 255, SHAPE, np.uint8)
        self.action_space = gym.spaces.Discrete(2) if discrete else gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.discrete, self.side, self.t = discrete, 0, 0

    def _obs(self) -> np.ndarray:
        obs = np.zeros(SHAPE, np.uint8)
        half = SIZE // 2
        (obs[0, 4:-4, half:] if self.side else obs[0, 4:-4, :half]).fill(255)
        return obs

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.side, self.t = int(self.np_random.integers(2)), 0
        return self._obs(), {}

    def step(self, action):
        choice = int(np.asarray(action).reshape(-1)[0] > 0) if not self.discrete else int(action)
        reward = float(choice == self.side)
        self.side, self.t = int(self.np_random.integers(2)), self.t + 1
        return self._obs(), reward, False, self.t >= 10, {}


def expert_action(obs) -> int:
    """The side the bright half is on."""
    frame = np.asarray(obs)[0]
    return int(frame[:, SIZE // 2:].sum() > frame[:, :SIZE // 2].sum())


@pytest.fixture(autouse=True, scope="module")
def bright_side():
    for env_id, discrete in (("LfdTestBrightSide-v0", True), ("LfdTestBrightSideBox-v0", False)):
        if env_id not in gym.registry:
            # by name, not the class: Minari serialises the env spec of a dataset written from it
            gym.register(env_id, entry_point=f"{__name__}:BrightSide", kwargs={"discrete": discrete})


def env_args(env_id="LfdTestBrightSide-v0"):
    return ["env=gym", f"env.id={env_id}"]


# ---------------------------------------------------------------------------------------------- shapes
def test_a_pixel_rollout_keeps_uint8_frames_and_the_vectors_beside_them():
    rollout = Rollout(4, 2, 9 * 8 * 8 + 3, 1, frame_shape=(9, 8, 8), vector_dim=3)
    assert rollout.obs.dtype == np.uint8 and rollout.obs.shape == (4, 2, 9, 8, 8)
    assert rollout.next_obs.dtype == np.uint8 and rollout.vector.shape == (4, 2, 3)
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (2, 9, 8, 8)).astype(np.float32)
    vectors = rng.normal(size=(2, 3)).astype(np.float32)
    x = np.concatenate([frames.reshape(2, -1), vectors], axis=1)  # the loop's policy input (lfd.envs.make)
    rollout.add(x, np.zeros((2, 1)), np.zeros(2), np.zeros(2), np.zeros(2), x, np.zeros(2), np.zeros(2))
    np.testing.assert_array_equal(rollout.obs[0], frames.astype(np.uint8))
    np.testing.assert_array_equal(rollout.vector[0], vectors)
    batch = RolloutBatch(torch.from_numpy(rollout.flat("obs")), *([None] * 5),
                         vector=torch.from_numpy(rollout.flat("vector")))
    inputs = batch.inputs(torch.tensor([0, 1]))
    assert inputs.dtype == torch.float32 and inputs.shape == (2, 9 * 8 * 8 + 3)
    np.testing.assert_array_equal(inputs.numpy(), x)
    alone = RolloutBatch(torch.zeros(3, *SHAPE, dtype=torch.uint8), *([None] * 5), vector=torch.zeros(3, 0))
    assert alone.inputs().shape == (3, *SHAPE) and alone.inputs().dtype == torch.float32  # frames stay (C, H, W)


def _model():
    return ModelConfig(name="cnn", hidden=[32], conv_layers=2, conv_channels=8, encoder_features=16)


def _on_policy(cls, cfg, vector_dim=0):
    size = int(np.prod(SHAPE)) + vector_dim
    return cls(cfg, _model(), size, 2, RunningNormalizer(vector_dim), torch.device("cpu"), discrete=True,
               obs_shape=SHAPE, vector_dim=vector_dim)


def test_ppo_shares_one_encoder_between_policy_and_value_and_trpo_gives_each_its_own():
    from lfd.algos.ppo import PPO
    from lfd.algos.trpo import TRPO

    torch.manual_seed(0)
    ppo = _on_policy(PPO, PPOConfig())
    encoder = {id(p) for p in ppo.encoder.parameters()}
    assert encoder <= {id(p) for p in ppo.params} and ppo.vf_encoder is None
    assert len(ppo.params) == len({id(p) for p in ppo.params})  # the shared encoder once in the optimiser
    trpo = _on_policy(TRPO, TRPOConfig(), vector_dim=2)
    assert encoder.isdisjoint({id(p) for p in trpo.value_parameters()})
    pi_encoder = {id(p) for p in trpo.encoder.parameters()}
    assert pi_encoder <= {id(p) for p in trpo.pi_params}  # the trust region covers the policy's encoder
    assert pi_encoder.isdisjoint({id(p) for p in trpo.value_parameters()})
    assert not torch.equal(trpo.encoder.head[0].weight, trpo.vf_encoder.head[0].weight)  # own initial weights

    obs = torch.cat([torch.randint(0, 256, (5, int(np.prod(SHAPE)))).float(), torch.randn(5, 2)], dim=1)
    action, log_prob, value = trpo.explore(obs)
    assert action.shape == (5, 1) and log_prob.shape == (5,) and value.shape == (5,)
    state = trpo.state_dict()
    other = _on_policy(TRPO, TRPOConfig(), vector_dim=2)
    other.load_state_dict(state)
    torch.testing.assert_close(other.value(obs), trpo.value(obs))
    torch.testing.assert_close(other.log_prob(obs, action), trpo.log_prob(obs, action))


def test_a_ppo_update_trains_the_shared_encoder_from_uint8_minibatches():
    from lfd.algos.ppo import PPO

    torch.manual_seed(0)
    agent = _on_policy(PPO, PPOConfig(epochs=1, batch_size=8))
    frames = torch.randint(0, 256, (16, *SHAPE), dtype=torch.uint8)
    action, log_prob, value = agent.explore(frames.float())
    data = RolloutBatch(frames, action, log_prob, value, torch.randn(16), torch.randn(16), vector=torch.zeros(16, 0))
    before = [p.detach().clone() for p in agent.encoder.parameters()]
    metrics = agent.update(data)
    assert metrics["minibatches"] == 2 and np.isfinite(metrics["value_loss"])
    assert any(not torch.equal(b, p) for b, p in zip(before, agent.encoder.parameters()))


@pytest.mark.parametrize("name", ["dqn", "bootstrapped_dqn"])
def test_the_q_network_holds_the_encoder_and_its_target_a_copy_of_both(name):
    from lfd.algos.bootstrapped_dqn import BootstrappedDQN
    from lfd.algos.dqn import DQN
    from lfd.data.storage import Batch

    torch.manual_seed(0)
    cls, cfg = {"dqn": (DQN, DQNConfig(target_update_every=1)),
                "bootstrapped_dqn": (BootstrappedDQN, BootstrappedDQNConfig(heads=3, target_update_every=1))}[name]
    agent = cls(cfg, _model(), int(np.prod(SHAPE)), 2, RunningNormalizer(0), torch.device("cpu"), obs_shape=SHAPE)
    assert {id(p) for p in agent.encoder.parameters()} <= {id(p) for p in agent.q.parameters()}
    assert {id(p) for p in agent.encoder.parameters()}.isdisjoint({id(p) for p in agent.q_target.parameters()})
    obs = torch.randint(0, 256, (8, *SHAPE)).float()
    assert agent.act(obs, deterministic=True).shape == (8, 1)
    batch = Batch(obs=obs, action=torch.randint(0, 2, (8, 1)).float(), reward=torch.ones(8),
                  next_obs=torch.randint(0, 256, (8, *SHAPE)).float(), terminated=torch.zeros(8),
                  index=np.stack([np.arange(8), np.zeros(8, np.int64)]))
    before = [p.detach().clone() for p in agent.encoder.parameters()]
    assert torch.isfinite(agent.update(batch)["loss"])
    assert any(not torch.equal(b, p) for b, p in zip(before, agent.encoder.parameters()))  # the TD loss trains it
    target_encoder = agent.q_target.encoder  # target_update_every=1: the copy followed
    assert all(torch.equal(a, b) for a, b in zip(agent.encoder.parameters(), target_encoder.parameters()))


# ------------------------------------------------------------------------------------------ runs
def test_ppo_from_pixels_runs_checkpoints_and_resumes(lfd):
    first = lfd("train", "algo=ppo", *env_args("LfdTestBrightSideBox-v0"), *SMALL_CNN, "trainer.total_steps=128",
                "algo.n_steps=64", "algo.batch_size=32", "algo.epochs=1", "trainer.checkpoint_every=64",
                "trainer.log_every=64")
    assert first.code == 0, first.err
    state = torch.load(first.run_dir / "checkpoints" / "step_128" / "state.pt", weights_only=False)
    assert "encoder" in state["agent"] and "vf_encoder" not in state["agent"]
    resumed = lfd("train", f"resume={first.run_dir}", "trainer.total_steps=256")
    assert resumed.code == 0, resumed.err
    status = json.loads((first.run_dir / "run.json").read_text())
    assert status["status"] == "done" and status["step"] == 256
    updates = [e["updates"] for e in read_jsonl(first.run_dir / "metrics.jsonl") if "sps" in e]
    assert updates[-1] == 4  # 2 rollouts before the resume, 2 after


def test_ppo_learns_to_read_the_bright_half(lfd):
    """About 7 s: chance scores 5 of 10; PPO's greedy policy, from the pixels alone, scores 10 (seeds 0, 1, 2
    did from the second rollout of 256 steps on; at algo.lr=3e-4 it takes about 2,000)."""
    result = lfd("train", "algo=ppo", *env_args(), *SMALL_CNN, "trainer.total_steps=768", "algo.n_steps=256",
                 "algo.batch_size=64", "algo.lr=1e-3", "trainer.eval_every=0", "trainer.checkpoint_every=0")
    assert result.code == 0, result.err
    assert final_eval(result.run_dir)["return_mean"] >= 9.5


def test_trpo_from_pixels_learns_it_too(lfd):
    result = lfd("train", "algo=trpo", *env_args(), *SMALL_CNN, "trainer.total_steps=1024", "algo.n_steps=256",
                 "trainer.eval_every=0", "trainer.checkpoint_every=0")
    assert result.code == 0, result.err
    assert final_eval(result.run_dir)["return_mean"] >= 9.5


def test_dqn_learns_to_read_the_bright_half(lfd):
    """Seeds 0, 1, 2 scored 10 by step 200 (100 updates); 400 leaves a margin."""
    result = lfd("train", "algo=dqn", *env_args(), *SMALL_CNN, "trainer.total_steps=400", "algo.learning_starts=100",
                 "algo.exploration_steps=300", "algo.target_update_every=50", "algo.batch_size=32",
                 "trainer.eval_every=0", "trainer.checkpoint_every=400")
    assert result.code == 0, result.err
    assert final_eval(result.run_dir)["return_mean"] >= 9.5
    replay = torch.load(result.run_dir / "checkpoints" / "step_400" / "replay.pt")
    assert replay["obs"].dtype == torch.uint8


# ------------------------------------------------------------------------------------------- BC
def _write_bright_demos(dataset_id: str, episodes: int, root) -> None:
    from lfd.data.collect import collect
    from lfd.data.minari_io import write_dataset

    env = gym.make("LfdTestBrightSide-v0")
    buffers, _ = collect(env, expert_action, episodes, seed=0, success_only=False)
    write_dataset(dataset_id, buffers, env, root, "expert", "{}")
    env.close()


def test_bc_from_pixel_demos_matches_the_expert_on_held_out_frames(lfd, tmp_path, monkeypatch):
    from lfd.algos.bc import BC
    from lfd.data.demos import load_demos
    from lfd.data.supervised import split_episodes
    from lfd.envs.make import EnvSpec

    root = tmp_path / "minari"
    _write_bright_demos("bright/expert-v0", 30, root)
    env = gym.make("LfdTestBrightSide-v0")
    demos = load_demos("bright/expert-v0", env, root=str(root))
    assert demos.pixels and demos.obs.dtype == np.uint8 and demos.obs.shape == (300, *SHAPE)
    spec = EnvSpec.of(env)
    train, held = split_episodes(demos, spec, 0.2, np.random.default_rng(0), 1)
    assert train.obs.dtype == np.uint8 and held.all().obs.dtype == torch.float32
    constant = min(float(held.actions.mean()), 1 - float(held.actions.mean()))  # the best constant's error rate
    torch.manual_seed(0)
    agent = BC(BCConfig(batch_size=32), _model(), int(np.prod(SHAPE)), 2, RunningNormalizer(0), torch.device("cpu"),
               discrete=True, obs_shape=SHAPE)
    rng = np.random.default_rng(0)
    for _ in range(150):
        agent.update(train.sample(rng, 32))
    assert agent.action_error(held.all()) <= 0.05 < constant

    result = lfd("train", "algo=bc", *env_args(), *SMALL_CNN, "demos=bright/expert-v0", f"demos.root={root}",
                 "trainer.total_steps=150", "algo.batch_size=32", "algo.check_every=50")
    assert result.code == 0, result.err
    assert final_eval(result.run_dir)["return_mean"] >= 9.5


@pytest.fixture(scope="module")
def fetch_pixel_demos(tmp_path_factory):
    """Two scripted FetchReach episodes collected with env.obs=pixels at 16x16 (about 3 s)."""
    from lfd.config import CollectConfig, ExpertConfig
    from lfd.demos_cmd import collect_command
    from omegaconf import OmegaConf

    root = tmp_path_factory.mktemp("minari")
    cfg = OmegaConf.structured(CollectConfig(expert=ExpertConfig()))
    overrides = {"env": {"name": "fetch_reach", "id": "FetchReach-v4", "obs": "pixels",
                         "pixels": {"width": 16, "height": 16}},
                 "episodes": 2, "dataset": "fetch/pixels-v0", "root": str(root)}
    summary = collect_command(OmegaConf.to_object(OmegaConf.merge(cfg, overrides)))
    return root, summary


def test_collect_with_pixels_stores_the_frame_stacks_and_the_expert_acts_on_the_state(fetch_pixel_demos):
    from lfd.data.minari_io import _lfd_description, minari_root, open_dataset

    root, summary = fetch_pixel_demos
    assert summary["expert_success_rate"] == 1.0  # the scripted expert read the state, not the frames
    dataset = open_dataset("fetch/pixels-v0", minari_root(str(root)))
    space = dataset.observation_space["observation"]
    assert space.shape == (9, 16, 16) and space.dtype == np.uint8
    episode = next(dataset.iterate_episodes())
    frames = episode.observations["observation"]
    assert frames.dtype == np.uint8 and frames.shape[1:] == (9, 16, 16)
    np.testing.assert_array_equal(frames[0, :3], frames[0, 6:])  # a reset's stack: its first frame three times
    recorded = _lfd_description(dataset.storage.metadata)["pixels"]
    assert recorded["camera"] == "external_camera_0" and recorded["frame_stack"] == 3


@pytest.mark.parametrize("overrides, message", [
    (["env.pixels.width=20", "env.pixels.height=20"],
     "dataset fetch/pixels-v0 has 16x16 frames, 9 channels (RGB or grayscale x frame_stack) (width=16, height=16, "
     "frame_stack=3, grayscale=False); this env's env.pixels settings give 20x20 frames"),
    (["env.pixels.grayscale=true"], "this env's env.pixels settings give 16x16 frames, 3 channels"),
    (["env.pixels.camera=head_camera_rgb"], "was rendered from camera external_camera_0; this env renders from "
                                            "head_camera_rgb"),
    (["env.obs=state", "model=mlp"], "records pixel observations (16x16 frames, 9 channels"),
])
def test_pixel_demos_that_do_not_match_the_env_are_one_line_errors(lfd, fetch_pixel_demos, overrides, message):
    root, _ = fetch_pixel_demos
    base = ["algo=bc", "env=fetch_reach", "env.obs=pixels", "env.pixels.width=16", "env.pixels.height=16",
            "model=cnn", "demos=fetch/pixels-v0", f"demos.root={root}", "trainer.total_steps=10"]
    result = lfd("train", *base, *overrides)
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert result.code != 0 and len(lines) == 1 and message in lines[0], result.err


def test_a_state_dataset_for_bc_from_pixels_is_one_line(lfd, tmp_path):
    from lfd.data.collect import collect
    from lfd.data.minari_io import write_dataset

    env = gym.make("InvertedPendulum-v5")
    buffers, _ = collect(env, lambda obs: np.zeros(1, np.float32), 1, seed=0, success_only=False)
    write_dataset("pendulum/state-v0", buffers, env, tmp_path / "minari", "zero", "{}")
    result = lfd("train", "algo=bc", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "env.pixels.width=16",
                 "env.pixels.height=16", "demos=pendulum/state-v0", f"demos.root={tmp_path / 'minari'}")
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert result.code != 0 and len(lines) == 1, result.err
    assert "records state observations; BC from pixels needs the env's own pixel observations" in lines[0]


@pytest.mark.parametrize("overrides, message", [
    (["algo=dagger", "env=fetch_reach", "env.obs=pixels"], "for now, not algo=dagger"),
    (["algo=gail", "env=inverted_pendulum", "env.obs=pixels"], "for now, not algo=gail"),
    (["algo=ppo", "env=inverted_pendulum", "env.obs=pixels", "algo.bc_warmstart_updates=10", "demos=x/y-v0"],
     "does not support demonstrations with algo=ppo (BC warm starts and demo resets)"),
    (["algo=dqn", *env_args(), "algo.replay.n_step=3"], "does not support n-step returns"),
    (["algo=bc_rnn", "env=inverted_pendulum", "env.obs=pixels", "demos=x/y-v0"], "for now, not algo=bc_rnn"),
])
def test_what_pixels_still_refuse_is_one_line(lfd, overrides, message):
    result = lfd("train", "model=cnn", "env.pixels.width=16", "env.pixels.height=16", *overrides)
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert result.code != 0 and len(lines) == 1 and message in lines[0], result.err
