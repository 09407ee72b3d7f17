# @package _global_
# A few hundred steps end to end: every code path, no learning. Used by the smoke tests.
# The algorithm's part of the preset is conf/preset_algo/smoke_<algo>.yaml.
trainer:
  total_steps: 300
  log_every: 100
  eval_every: 200
  eval_episodes: 2
  checkpoint_every: 200
logger:
  tensorboard: false
