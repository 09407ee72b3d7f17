# DDPG without goal relabelling. Hyperparameters: lfd/config.py (DDPGConfig).
defaults:
  - /schema/algo/ddpg@_here_
  - _self_

name: ddpg
