# DQN with double-Q targets and a dueling head (discrete actions). Hyperparameters: lfd/config.py (DQNConfig).
defaults:
  - /schema/algo/dqn@_here_
  - _self_

name: dqn
