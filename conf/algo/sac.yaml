# SAC without goal relabelling. Hyperparameters: lfd/config.py (SACConfig).
defaults:
  - /schema/algo/sac@_here_
  - _self_

name: sac
