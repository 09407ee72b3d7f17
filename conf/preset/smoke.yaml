# @package _global_
# A few hundred steps end to end: every code path, no learning. Used by the smoke tests.
trainer:
  total_steps: 300
  log_every: 100
  eval_every: 200
  eval_episodes: 2
  checkpoint_every: 200
algo:
  learning_starts: 100
  batch_size: 32
logger:
  tensorboard: false
