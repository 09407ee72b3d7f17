# TD3 without goal relabelling. Hyperparameters: lfd/config.py (TD3Config).
defaults:
  - /schema/algo/td3@_here_
  - _self_

name: td3
