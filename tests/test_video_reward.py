"""reward=video (Aytar et al. 2018): demo videos in Minari datasets and files, the TDC embedding, the
checkpoint and dense rewards, SAC and PPO runs with them (and resume), and the one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from lfd.config import CollectConfig, ExpertConfig, FramesConfig, VideoRewardConfig
from lfd.data.demos import load_demos
from lfd.data.minari_io import dataset_info
from lfd.data.video import load_video
from lfd.demos_cmd import collect_command
from lfd.envs.frames import frame_args
from lfd.envs.make import make_env
from lfd.rewards.video.embedding import FrameEmbedding, TDCClassifier, sample_pairs, train_tdc
from lfd.rewards.video.term import FIELD, VideoTerm, checkpoint_indices
from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

from conftest import read_jsonl

SIZE = 32


def env_cfg(env_id: str):
    return OmegaConf.create({"name": env_id.lower(), "id": env_id, "kwargs": {}, "max_episode_steps": None,
                             "num_envs": 1, "vector_mode": "sync"})


@pytest.fixture(scope="module")
def push_video(tmp_path_factory):
    """One FetchPush-v4 episode of the scripted expert with 32x32 frames, as a Minari dataset."""
    root = tmp_path_factory.mktemp("minari")
    cfg = CollectConfig(env=env_cfg("FetchPush-v4"), expert=ExpertConfig(), episodes=1, dataset="push/video-v0",
                        root=str(root), video=True, frames=FramesConfig(width=SIZE, height=SIZE))
    collect_command(cfg)
    return "push/video-v0", str(root)


def random_frames(env_id: str, steps: int, seed: int = 0) -> np.ndarray:
    env = make_env(env_cfg(env_id), frames=frame_args(SIZE, SIZE))
    env.action_space.seed(seed)
    _, info = env.reset(seed=seed)
    frames = [info["frame"]]
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        frames.append(info["frame"])
        if terminated or truncated:
            break
    env.close()
    return np.stack(frames)


def episode_rewards(term: VideoTerm, frames: np.ndarray) -> np.ndarray:
    """The term's reward for each step of one episode whose observations rendered ``frames``."""
    out = []
    for t in range(1, len(frames)):
        done = np.array([t == len(frames) - 1])
        info = {"frame": frames[t][None], "final_info": {"frame": frames[t][None]}}
        out.append(term.collect(None, info, done)[FIELD][0])
    return np.array(out)


def test_frames_round_trip_through_minari_and_info_shows_them(push_video, tmp_path):
    dataset_id, root = push_video
    frames = load_video(dataset_id, root)
    assert frames.dtype == np.uint8 and frames.shape == (51, SIZE, SIZE, 3)  # one frame per observation
    # the same frames the env renders on a replay of the episode's seed with the same expert, rendered
    # in a fresh process: a second offscreen renderer in a test worker that earlier tests left GL
    # contexts in once returned black frames mid-episode (the stored frames were right)
    import subprocess
    import sys

    out = tmp_path / "replayed.npy"
    script = f"""
import numpy as np, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_video_reward import env_cfg
from lfd.data.collect import collect
from lfd.envs.frames import frame_args
from lfd.envs.make import make_env
from lfd.policy import make_expert
env = make_env(env_cfg("FetchPush-v4"), frames=frame_args({SIZE}, {SIZE}))
buffers, _ = collect(env, make_expert("scripted", env, "FetchPush-v4", None, 0.0, 0).act, 1, 0, True, frames=True)
env.close()
np.save({str(out)!r}, buffers[0].infos["frames"])
"""
    subprocess.run([sys.executable, "-c", script], check=True)
    np.testing.assert_array_equal(frames, np.load(out))
    info = dataset_info(dataset_id, root)
    assert info["frames"] == f"(T+1, {SIZE}, {SIZE}, 3) uint8" and info["has_sim_states"] is True
    demos = load_demos(dataset_id, make_env(env_cfg("FetchPush-v4")), root=root)  # demos still load, states only
    assert "frames" not in demos.states and "qpos" in demos.states


def test_the_video_reward_is_higher_along_the_demo_than_for_a_random_trajectory(push_video):
    dataset_id, root = push_video
    video = load_video(dataset_id, root)
    rand = random_frames("FetchPush-v4", 50)
    cfg = VideoRewardConfig(video=dataset_id, form="checkpoint")
    cfg.embedding.steps = 150
    checkpoint = VideoTerm(cfg, video, 1, "cpu", seed=0)
    demo = episode_rewards(checkpoint, video)
    assert np.all(np.diff(np.cumsum(demo)) >= 0) and demo.sum() == 0.5 * len(checkpoint_indices(51, 5))
    assert episode_rewards(checkpoint, rand).sum() < demo.sum() / 2
    assert list(checkpoint.finished_ckpts)[0] == len(checkpoint.ckpt_frames)  # every checkpoint, logged per episode

    dense = VideoTerm(VideoRewardConfig(video=dataset_id, form="dense"), video, 1, "cpu", seed=0)
    dense.load_state_dict(checkpoint.state_dict())  # the same phi
    along_demo, along_random = episode_rewards(dense, video), episode_rewards(dense, rand)
    assert np.all(along_demo > -1e-3) and np.all(along_demo <= 0) and np.all(along_random >= -1)
    assert along_random.mean() < along_demo.mean() - 0.1


def test_checkpoints_are_rewarded_in_order_and_at_most_once_per_episode():
    video = np.zeros((11, 8, 8, 3), np.uint8)
    cfg = VideoRewardConfig(video="x", form="checkpoint")
    cfg.checkpoint.every, cfg.checkpoint.skip, cfg.checkpoint.alpha = 5, 0, 0.9
    term = VideoTerm(cfg, video, 2, "cpu", seed=0)
    assert term.ckpt_frames.tolist() == [5, 10]
    term.demo_emb, term.trained = torch.eye(11), True  # frame t embeds as the t-th unit vector
    e = torch.eye(11)
    # env 0 sees checkpoint 2 first (out of order: nothing), then 1, 1 again, then 2; env 1 sees 1 then 2
    seen = [(e[10], e[5]), (e[5], e[10]), (e[5], e[0]), (e[10], e[10])]
    paid = np.stack([term._checkpoint_rewards(torch.stack(pair)) for pair in seen])
    assert paid[:, 0].tolist() == [0.0, 0.5, 0.0, 0.5] and paid[:, 1].tolist() == [0.5, 0.5, 0.0, 0.0]
    term.next_ckpt[:] = 0  # a new episode: the first checkpoint pays again
    assert term._checkpoint_rewards(torch.stack([e[5], e[10]])).tolist() == [0.5, 0.0]
    term.next_ckpt[:] = 0
    term.ccfg.skip = 1  # the checkpoint after the next one may be reached directly
    assert term._checkpoint_rewards(torch.stack([e[10], e[0]])).tolist() == [0.5, 0.0]
    assert term.next_ckpt.tolist() == [2, 0]


def test_tdc_training_lowers_its_loss_on_a_tiny_video():
    t = np.arange(30)
    video = np.zeros((30, 16, 16, 3), np.uint8)
    for k in t:  # a bright square moving across the frame
        video[k, 6:10, k // 2:k // 2 + 4] = 255
    frames = torch.as_tensor(video.transpose(0, 3, 1, 2))
    edges = [0, 1, 2, 3, 5, 21, 201]
    i, j, label = sample_pairs(30, edges, 500, torch.Generator().manual_seed(0))
    assert int((i - j).abs().max()) <= 29 and set(label.tolist()) == {0, 1, 2, 3, 4, 5}
    torch.manual_seed(0)
    phi, tau = FrameEmbedding((3, 16, 16), 16, 8), TDCClassifier(16, 6)
    phi.set_mean_frame(frames)
    losses = train_tdc(phi, tau, frames, edges, 150, 3e-3, 64, torch.Generator().manual_seed(0))
    assert np.mean(losses[-15:]) < np.mean(losses[:15]) - 0.3


def test_a_refresh_trains_phi_on_the_agents_episodes_and_resumes_its_schedule(push_video):
    dataset_id, root = push_video
    video = load_video(dataset_id, root)
    cfg = VideoRewardConfig(video=dataset_id, form="dense")
    cfg.embedding.steps, cfg.embedding.refresh_every, cfg.embedding.refresh_steps = 20, 30, 10
    term = VideoTerm(cfg, video, 1, "cpu", seed=0)
    episode_rewards(term, video[:21])  # 20 steps: one agent episode ends, no refresh is due yet
    assert term.refreshes == 0 and len(term.agent_videos) == 1
    before = term.demo_emb.clone()
    episode_rewards(term, video[:21])  # step 30 passes: a refresh on the demo and the agent's episodes
    assert term.refreshes == 1 and not torch.allclose(before, term.demo_emb)
    again = VideoTerm(cfg, video, 1, "cpu", seed=0)
    again.load_state_dict(term.state_dict())
    assert again.refreshes == 1 and again.steps_seen == 40 and torch.allclose(again.demo_emb, term.demo_emb)


FAST = ["trainer.eval_episodes=1", "trainer.log_every=100", "trainer.eval_every=0", "model.hidden=[32,32]",
        "reward.embedding.steps=30", "logger.tensorboard=false"]


@pytest.fixture
def reacher_npy(tmp_path):
    path = tmp_path / "reacher.npy"
    np.save(path, random_frames("Reacher-v5", 50, seed=3))
    return path


def test_sac_with_the_video_reward_mixed_runs_and_resumes(lfd, reacher_npy):
    first = lfd("train", "algo=sac", "env=reacher", "reward=video", f"reward.video={reacher_npy}", "reward.lam=0.5",
                "reward.form=dense", "trainer.total_steps=300", "algo.learning_starts=100", "algo.batch_size=32",
                "trainer.checkpoint_every=200", *FAST)
    assert first.code == 0, first.err
    run = first.run_dir
    last = [m for m in read_jsonl(run / "metrics.jsonl") if "train/reward/imitation" in m][-1]
    assert -1.0 <= last["train/reward/imitation"] <= 0.0 and "train/video/reward_mean" in last
    state, _, replay = load_checkpoint(resolve_checkpoint(run), with_replay=True)
    assert "phi" in state["reward"]["terms"]["imitation"] and replay["collected_reward"].abs().sum() > 0
    resumed = lfd("train", f"resume={run}", "trainer.total_steps=400")
    assert resumed.code == 0, resumed.err
    assert load_checkpoint(resolve_checkpoint(run))[0]["counters"]["step"] == 400


def test_ppo_with_the_checkpoint_video_reward_runs(lfd, reacher_npy):
    result = lfd("train", "algo=ppo", "env=reacher", "reward=video", f"reward.video={reacher_npy}", "reward.lam=1",
                 "trainer.total_steps=256", "algo.n_steps=128", "algo.batch_size=64", *FAST)
    assert result.code == 0, result.err
    logged = [m for m in read_jsonl(result.run_dir / "metrics.jsonl") if "train/video/checkpoints" in m]
    assert logged and "train/video/checkpoints_per_episode" in logged[-1]


def test_a_dataset_without_frames_is_one_line(lfd, tmp_path):
    collect_command(CollectConfig(env=env_cfg("FetchReach-v4"), expert=ExpertConfig(), episodes=1,
                                  dataset="reach/plain-v0", root=str(tmp_path / "minari")))
    result = lfd("train", "algo=sac", "env=fetch_reach", "reward=video", "reward.video=reach/plain-v0", *FAST)
    assert result.code == 2 and "dataset reach/plain-v0 has no frames" in result.err, result.err
    assert len(result.err.strip().splitlines()) == 1


@pytest.mark.parametrize("overrides, message", [
    (["reward.video=/nonexistent/video.npy"], "reward.video=/nonexistent/video.npy: no such file"),
    (["reward.video=NPY", "reward.width=24"], "the demo video's frames are 32x32, the agent's 24x32"),
    ([], "reward=video imitates a demo video: give reward.video="),
    (["reward.video=NPY", "reward.form=sparse"], "unknown reward.form 'sparse'; valid: checkpoint, dense"),
    (["reward.video=NPY", "algo.demo_reset_prob=0.5"], "starts at the video's beginning: use algo.demo_reset_prob=0"),
])
def test_bad_video_settings_are_one_line_errors(lfd, reacher_npy, overrides, message):
    overrides = [o.replace("NPY", str(reacher_npy)) for o in overrides]
    result = lfd("train", "algo=sac", "env=reacher", "reward=video", *overrides, *FAST)
    assert result.code == 2 and message in result.err, result.err
    assert len(result.err.strip().splitlines()) == 1, result.err


def test_resize_fits_the_video_to_the_agents_frames(lfd, reacher_npy):
    result = lfd("train", "algo=sac", "env=reacher", "reward=video", f"reward.video={reacher_npy}",
                 "reward.width=16", "reward.height=16", "reward.resize=true", "trainer.total_steps=150",
                 "algo.learning_starts=100", "algo.batch_size=16", *FAST)
    assert result.code == 0, result.err


def test_pixel_observations_give_the_agent_frames_and_a_size_mismatch_is_one_line(lfd, tmp_path):
    path = tmp_path / "pendulum.npy"
    np.save(path, random_frames("InvertedPendulum-v5", 20))
    pixels = ["algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "env.pixels.width=32",
              "env.pixels.height=32", "reward=video", f"reward.video={path}", "algo.batch_size=16"]
    result = lfd("train", *pixels, "trainer.total_steps=150", "algo.learning_starts=100", *FAST)
    assert result.code == 0, result.err
    wrong = lfd("train", *pixels[:4], "env.pixels.width=24", "env.pixels.height=24", *pixels[6:], *FAST)
    assert wrong.code == 2 and "the agent's 24x24 (env.pixels.width/height)" in wrong.err, wrong.err


def test_the_video_reward_reads_the_frames_of_a_dict_pixel_observation(lfd, tmp_path):
    """env.pixels.proprio=true (and Fetch from pixels) observe {observation: frames, ...}: the reward reads the
    frames (before: an IndexError traceback on the dict)."""
    path = tmp_path / "pendulum.npy"
    np.save(path, random_frames("InvertedPendulum-v5", 20))
    result = lfd("train", "algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "env.pixels.width=32",
                 "env.pixels.height=32", "env.pixels.proprio=true", "reward=video", f"reward.video={path}",
                 "algo.batch_size=16", "trainer.total_steps=200", "algo.learning_starts=100", *FAST)
    assert result.code == 0, result.err
    rows = [m for m in read_jsonl(result.run_dir / "metrics.jsonl") if "train/reward/imitation" in m]
    assert rows and rows[-1]["train/reward/imitation"] >= 0.0


def test_demos_collect_video_on_a_mujoco_env_and_info_shows_the_frames(lfd, tmp_path):
    collected = lfd("demos", "collect", "env=reacher", "expert=random", "episodes=1", "video=true", "frames.width=16",
                    "frames.height=16", "dataset=reacher/video-v0")
    assert collected.code == 0, collected.err
    info = lfd("demos", "info", "reacher/video-v0")
    assert info.code == 0 and "(T+1, 16, 16, 3) uint8" in info.out, info.out
    frames = load_video("reacher/video-v0")
    assert frames.shape == (51, 16, 16, 3) and frames.std() > 0
    bad = lfd("demos", "collect", "env=fetch_reach", "episodes=1", "video=true", "frames.camera=head",
              "dataset=reach/cam-v0")
    assert bad.code == 2 and "renders from its default view" in bad.err, bad.err


def test_the_embedding_is_deterministic_from_the_seed():
    video = np.zeros((20, 16, 16, 3), np.uint8)
    for k in range(20):
        video[k, 4:8, k // 2:k // 2 + 4] = 200
    cfg = VideoRewardConfig(video="x")
    cfg.embedding.steps = 20
    terms = [VideoTerm(cfg, video, 1, "cpu", seed=s) for s in (0, 0, 1)]
    for term in terms:
        term.ensure_trained()
    assert torch.equal(terms[0].demo_emb, terms[1].demo_emb) and not torch.equal(terms[0].demo_emb, terms[2].demo_emb)


def test_every_env_step_advances_the_video_reward_a_step_that_blew_up_too(lfd, tmp_path, monkeypatch):
    """A randomised sample that blows the simulator up keeps its step out of replay, but the video's progress
    must still move on (and reset at the episode's end), or the next episode starts at the old one's place."""
    from lfd.rewards.mix import RewardMix

    path = tmp_path / "pendulum.npy"
    np.save(path, random_frames("InvertedPendulum-v5", 30, seed=3))
    calls = []
    original = RewardMix.collect
    monkeypatch.setattr(RewardMix, "collect", lambda self, *a: (calls.append(a[2].copy()), original(self, *a))[1])
    result = lfd("train", "algo=sac", "env=inverted_pendulum", "reward=video", f"reward.video={path}",
                 "randomisation=dynamics", "randomisation.params.body_mass=[1e-9,1e-9]", "trainer.total_steps=120",
                 "algo.learning_starts=100", "algo.batch_size=16", "trainer.log_every=120",
                 *[f for f in FAST if not f.startswith("trainer.log_every")])
    assert result.code == 0, result.err
    unstable = [m["train/unstable_episodes"] for m in read_jsonl(result.run_dir / "metrics.jsonl")
                if "train/unstable_episodes" in m]
    assert unstable and unstable[-1] > 0  # the tiny masses blew up
    assert len(calls) == 120  # every env step, the unstable ones included
