# Imitation from one demo video, frames only (Aytar et al. 2018): a frame embedding learned by temporal
# distance classification, and a reward for reaching the video's checkpoints in order (form=checkpoint)
# or for staying close to its time-aligned frame (form=dense). r = lam r_video + (1 - lam) r_task.
# Needs reward.video=<dataset id with frames | .npy/.npz/.mp4 file>.
defaults:
  - /schema/reward/video@_here_
  - _self_

name: video
lam: 1.0
