# DQfD (Hester et al. 2018): DQN + 10-step loss + large-margin loss on demos + L2, demo pre-training.
# Needs demos=<dataset id> with discrete actions.
defaults:
  - /schema/algo/dqfd@_here_
  - _self_

name: dqfd
