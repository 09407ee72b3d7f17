# DQfD (Hester et al. 2018): DQN + 10-step loss + large-margin loss on demos + L2, demo pre-training.
# Needs demos=<dataset id> with discrete actions.
defaults:
  - /schema/algo/dqfd@_here_
  - _self_

name: dqfd
replay:
  # With sampler=per_demos (the paper's form, demo_share=0): Hester et al.'s priorities,
  # |delta| + eps_a for agent data and |delta| + eps_d (per_demo_bonus) for demos, eps_a = 0.001.
  per_demo_priority: dqfd
  per_eps: 1.0e-3
