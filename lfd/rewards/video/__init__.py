"""reward=video: imitation from a single demo video, frames only (Aytar et al. 2018, "Playing hard
exploration games by watching YouTube").

- ``embedding.py``: the frame embedding phi, trained by temporal distance classification (TDC)
- ``term.py``: :class:`VideoTerm`, the checkpoint or dense reward, the ``imitation`` term of
  :class:`lfd.rewards.mix.RewardMix` (r = lam r_video + (1 - lam) r_task)

The video is read by :mod:`lfd.data.video` (a dataset collected with ``video=true``, or a file).
"""

from __future__ import annotations

from lfd.errors import LfdError, one_of
from lfd.rewards.video.term import FORMS, VideoTerm


def check_video_config(cfg) -> None:
    """One-line errors for reward=video settings that cannot work (before anything is built)."""
    rcfg = cfg.reward
    if rcfg.form not in FORMS:
        raise one_of("reward.form", rcfg.form, FORMS)
    if not rcfg.video:
        raise LfdError("reward=video imitates a demo video: give reward.video=<dataset id with frames, or a "
                       ".npy/.npz/.mp4 file of (T, H, W, 3) frames> (collect one with `lfd demos collect ... video=true`)")
    if getattr(cfg.algo, "demo_share", 0) > 0 or getattr(cfg.algo, "bc_weight", 0) > 0:
        raise LfdError("reward=video scores transitions by the agent's own frames; demo rows in replay batches have "
                       "none: use algo.demo_share=0 algo.bc_weight=0")
    if getattr(cfg.algo, "demo_reset_prob", 0) > 0:
        raise LfdError("reward=video pays the agent's progress along the video from the episode's start; an episode "
                       "restored part-way through a demo starts at the video's beginning: use algo.demo_reset_prob=0")


def agent_frame_size(cfg, video_shape: tuple) -> tuple[int, int]:
    """(height, width) of the agent's frames: env.pixels' with pixel observations, else reward.height/width
    (null: the video's own)."""
    from lfd.envs.pixels import pixels_args

    pixels = pixels_args(cfg.env)
    if pixels is not None:
        return pixels["height"], pixels["width"]
    return (cfg.reward.height or video_shape[1]), (cfg.reward.width or video_shape[2])


def build_video_term(cfg, spec, device) -> VideoTerm:
    """The video term for this run: the video read and fitted to the agent's frame size, phi untrained."""
    from lfd.data.video import load_video, resize_frames
    from lfd.envs.pixels import pixels_args

    rcfg = cfg.reward
    video = load_video(rcfg.video, rcfg.root, rcfg.episode)
    height, width = agent_frame_size(cfg, video.shape)
    if (height, width) != video.shape[1:3]:
        if not rcfg.resize:
            where = "env.pixels.width/height" if spec.pixels else "reward.width/height"
            raise LfdError(f"reward=video: the demo video's frames are {video.shape[2]}x{video.shape[1]}, the agent's "
                           f"{width}x{height} ({where}): make them equal, or reward.resize=true to resize the video")
        video = resize_frames(video, height, width)
    pixels = pixels_args(cfg.env)
    grayscale = bool(pixels and pixels["grayscale"])
    channels = 0 if pixels is None else (1 if grayscale else 3)
    return VideoTerm(rcfg, video, cfg.env.num_envs, device, cfg.seed, pixel_channels=channels, grayscale=grayscale)


def render_args(cfg, mix) -> dict | None:
    """What the training envs must render beside the state for the run's video term (lfd.envs.frames),
    or None: no video term, or pixel observations (the frames are the observation)."""
    from lfd.envs.frames import frame_args

    term = None if mix is None else mix.terms.get("imitation")
    if not isinstance(term, VideoTerm) or term.pixel_channels:
        return None
    return frame_args(term.video.shape[3], term.video.shape[2], cfg.reward.camera)
