"""The video reward term: how far along one demo video the agent's frames are (Aytar et al. 2018).

``form=checkpoint`` (the paper's): every ``checkpoint.every`` frames of the demo video is a
checkpoint (the last frame is one too); an episode is paid ``checkpoint.reward`` when its frame's
embedding is within cos > ``checkpoint.alpha`` of the next checkpoint it has not reached (or of one
up to ``checkpoint.skip`` after it), in order, at most once per checkpoint per episode.
``form=dense``: -|phi(o_t) - phi(o_demo_t)| / 2 with the demo frame of the same time step (the
video's last frame after it ends); unit embeddings put it in [-1, 0].

Either is decided when a transition is collected: it depends on the episode's progress (which
checkpoints it has reached, its time step), which replay rows do not carry. So the term's
``collect`` scores each env step's new frames, the loops keep the value with the transition (replay's
``collected_reward`` field, the rollout's ``collected``), and ``score`` hands it to the reward mix as
the ``imitation`` term, which weighs it with the task reward (``lam``) like GAIL's. The agent's
frames are the newest frame of the observation (``env.obs=pixels``) or the frame
:class:`lfd.envs.frames.RenderFrame` renders beside the state (``info["frame"]``).

phi is trained once, on the demo video, before the first frame is scored; with
``embedding.refresh_every`` it is trained further every so many env steps on the demo and the
agent's recent episodes (rewards already in replay keep the phi they were collected with).
"""

from __future__ import annotations

import logging
from collections import deque

import numpy as np
import torch

from lfd.envs.frames import FRAME_KEY
from lfd.errors import LfdError
from lfd.rewards.video.embedding import (FrameEmbedding, TDCClassifier, check_bins, embed, to_channels_first,
                                         train_tdc)

FORMS = ("checkpoint", "dense")
FIELD = "collected_reward"  # the replay / rollout field the loops keep the collected value in

log = logging.getLogger("lfd")


def checkpoint_indices(length: int, every: int) -> np.ndarray:
    """Frames every ``every`` of a ``length``-frame video, and its last frame (the first frame is the start, not a goal)."""
    idx = list(range(every, length, every))
    if not idx or idx[-1] != length - 1:
        idx.append(length - 1)
    return np.asarray(idx, dtype=np.int64)


class VideoTerm:
    needs_log_prob = False
    collects = (FIELD,)

    def __init__(self, rcfg, video: np.ndarray, num_envs: int, device, seed: int, pixel_channels: int = 0,
                 grayscale: bool = False):
        """``video``: (T, H, W, 3) uint8 at the agent's frame size; ``pixel_channels`` > 0: the agent's frame
        is the last that many channels of its (pixel) observation, else ``info["frame"]``."""
        self.cfg, self.device, self.seed = rcfg, device, seed
        self.form, self.ccfg, self.ecfg = rcfg.form, rcfg.checkpoint, rcfg.embedding
        self.pixel_channels, self.grayscale = pixel_channels, grayscale
        self.video = torch.as_tensor(to_channels_first(video, grayscale), device=device)  # (T, C, H, W) uint8
        self.length = self.video.shape[0]
        self.edges = check_bins(self.ecfg.bins)
        with torch.random.fork_rng(devices=[]):  # phi's initial weights from the seed, the global stream untouched
            torch.manual_seed(seed + 17)
            self.phi = FrameEmbedding(tuple(self.video.shape[1:]), self.ecfg.dim, self.ecfg.channels).to(device)
            self.tau = TDCClassifier(self.ecfg.dim, len(self.edges) - 1).to(device)
        self.generator = torch.Generator().manual_seed(seed + 17)
        self.ckpt_frames = checkpoint_indices(self.length, self.ccfg.every)
        self.trained, self.tdc_loss = False, (float("nan"), float("nan"))
        self.demo_emb = None  # phi of every demo frame (T, dim), once trained
        # Per-env episode progress: it starts over with every episode (a resumed run starts new ones)
        self.t = np.zeros(num_envs, np.int64)
        self.next_ckpt = np.zeros(num_envs, np.int64)
        self.finished_ckpts: deque = deque(maxlen=100)  # checkpoints reached by the last finished episodes
        self.recent_rewards: deque = deque(maxlen=1000)
        # reward.embedding.refresh_every: the running episodes' frames, the last finished ones, env steps seen
        self.refreshing = self.ecfg.refresh_every > 0
        self.running: list[list] = [[] for _ in range(num_envs)]
        self.agent_videos: deque = deque(maxlen=self.ecfg.agent_episodes)
        self.steps_seen, self.refreshes = 0, 0

    # ----------------------------------------------------------------------------- embedding
    def ensure_trained(self) -> None:
        """TDC on the demo video, once, before the first frame is scored (a resumed run loads phi instead)."""
        if self.trained:
            return
        self.phi.set_mean_frame(self.video)  # the demo's: a refresh keeps it (agent frames are scored against it)
        losses = train_tdc(self.phi, self.tau, self.video, self.edges, self.ecfg.steps, self.ecfg.lr,
                           self.ecfg.batch_size, self.generator)
        if losses:
            k = max(1, len(losses) // 10)
            self.tdc_loss = (float(np.mean(losses[:k])), float(np.mean(losses[-k:])))
            log.info("reward=video: TDC embedding trained on %d frames, %d steps: loss %.3f -> %.3f",
                     self.length, len(losses), *self.tdc_loss)
        self._set_trained()

    def refresh(self) -> None:
        """More TDC steps on the demo video (half the batches) and the agent's recent episodes (the rest)."""
        videos = [v for v in self.agent_videos if v.shape[0] >= 2]
        if not videos:
            return
        self.phi.train()
        weights = [0.5] + [0.5 / len(videos)] * len(videos)
        losses = train_tdc(self.phi, self.tau, [self.video, *videos], self.edges, self.ecfg.refresh_steps,
                           self.ecfg.lr, self.ecfg.batch_size, self.generator, weights)
        self.tdc_loss = (self.tdc_loss[0], float(np.mean(losses[-max(1, len(losses) // 10):])))
        self.refreshes += 1
        self._set_trained()

    def _remember(self, frames: torch.Tensor, done: np.ndarray) -> None:
        for i in range(len(frames)):
            self.running[i].append(frames[i])
        for i in np.flatnonzero(done):
            self.agent_videos.append(torch.stack(self.running[i]))
            self.running[i] = []
        self.steps_seen += len(frames)
        if self.steps_seen // self.ecfg.refresh_every > self.refreshes:
            self.refresh()

    def _set_trained(self) -> None:
        self.phi.eval()
        self.demo_emb = embed(self.phi, self.video)
        self.trained = True

    # ------------------------------------------------------------------------------ collect
    def agent_frames(self, next_obs, info: dict, done: np.ndarray) -> torch.Tensor:
        """The frames (N, C, H, W) of the observations each env's step reached (the final ones where episodes ended)."""
        if self.pixel_channels:  # the newest frame of each stack (goal envs and proprio: the dict's frames)
            stacks = next_obs["observation"] if isinstance(next_obs, dict) else next_obs
            frames = np.asarray(stacks)[:, -self.pixel_channels:]
        else:
            if FRAME_KEY not in info:
                raise LfdError("reward=video: the env's info has no rendered frame (info['frame'])")
            frames = np.array(info[FRAME_KEY])
            for i in np.flatnonzero(done):  # same-step autoreset: the reset's frame in info, the last in final_info
                frames[i] = info["final_info"][FRAME_KEY][i]
            frames = to_channels_first(frames, self.grayscale)
        frames = torch.as_tensor(np.ascontiguousarray(frames), device=self.device)
        if tuple(frames.shape[1:]) != tuple(self.video.shape[1:]):
            raise LfdError(f"reward=video: the agent's frames are {tuple(frames.shape[1:])} (C, H, W), the demo "
                           f"video's {tuple(self.video.shape[1:])}")
        return frames

    def collect(self, next_obs, info: dict, done: np.ndarray) -> dict:
        """This env step's video reward per env, from its new frames; episode progress advances and,
        where an episode ended, starts over."""
        self.ensure_trained()
        done = np.asarray(done, dtype=bool)
        frames = self.agent_frames(next_obs, info, done)
        emb = embed(self.phi, frames)
        self.t += 1
        if self.form == "dense":
            target = self.demo_emb[torch.as_tensor(np.minimum(self.t, self.length - 1), device=self.device)]
            reward = (-(emb - target).norm(dim=-1) / 2.0).cpu().numpy().astype(np.float32)
        else:
            reward = self._checkpoint_rewards(emb)
        for i in np.flatnonzero(done):
            self.finished_ckpts.append(int(self.next_ckpt[i]))
        self.t[done], self.next_ckpt[done] = 0, 0
        self.recent_rewards.extend(reward.tolist())
        if self.refreshing:  # after scoring: this step's reward used the phi it was collected with
            self._remember(frames, done)
        return {FIELD: reward}

    def _checkpoint_rewards(self, emb: torch.Tensor) -> np.ndarray:
        """ccfg.reward where a frame reaches the next unreached checkpoint (or one of the ``skip`` after it)."""
        ckpt = self.demo_emb[torch.as_tensor(self.ckpt_frames, device=self.device)]  # (K, dim)
        cos = (emb @ ckpt.T).cpu().numpy()  # (N, K): unit embeddings
        reward = np.zeros(len(emb), np.float32)
        k_total = len(self.ckpt_frames)
        for i in range(len(emb)):
            k = int(self.next_ckpt[i])
            window = np.arange(k, min(k + self.ccfg.skip + 1, k_total))
            hit = window[cos[i, window] > self.ccfg.alpha]
            if hit.size:
                self.next_ckpt[i] = int(hit[0]) + 1
                reward[i] = self.ccfg.reward
        return reward

    # ------------------------------------------------------------------------------ scoring
    def score(self, rows: dict) -> tuple[np.ndarray, dict]:
        if FIELD not in rows:
            raise LfdError("reward=video: these transitions carry no collected video reward (demo rows in replay "
                           "batches have none: use algo.demo_share=0)")
        metrics = {"video/reward_mean": float(np.mean(self.recent_rewards)) if self.recent_rewards else 0.0,
                   "video/tdc_loss": self.tdc_loss[1]}
        if self.refreshing:
            metrics["video/refreshes"] = float(self.refreshes)
        if self.form == "checkpoint":
            metrics["video/checkpoints"] = float(len(self.ckpt_frames))
            if self.finished_ckpts:
                metrics["video/checkpoints_per_episode"] = float(np.mean(self.finished_ckpts))
        return rows[FIELD].cpu().numpy().astype(np.float64), metrics

    def with_log_pi(self, rows: dict, agent) -> dict:
        return rows

    def train_on_rollout(self, rows: dict, agent) -> dict:
        return {}  # phi is trained once, before RL

    def maybe_update(self, step: int, sample, agent) -> dict:
        return {}

    # --------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        self.ensure_trained()
        return {"phi": self.phi.state_dict(), "tau": self.tau.state_dict(),
                "tdc_loss": torch.tensor(self.tdc_loss, dtype=torch.float64), "generator": self.generator.get_state(),
                "steps_seen": torch.tensor(self.steps_seen), "refreshes": torch.tensor(self.refreshes)}

    def load_state_dict(self, state: dict) -> None:
        self.phi.load_state_dict(state["phi"])
        self.tau.load_state_dict(state["tau"])
        self.tdc_loss = tuple(float(x) for x in state["tdc_loss"])
        self.generator.set_state(state["generator"])
        # the refresh schedule goes on; the episodes it learns from start over (a resumed run starts new ones)
        self.steps_seen, self.refreshes = int(state["steps_seen"]), int(state["refreshes"])
        self._set_trained()
