# TRPO (Schulman et al. 2015): KL-constrained natural-gradient steps (conjugate gradient and a
# backtracking line search), value network by Adam regression.
defaults:
  - /schema/algo/trpo@_here_
  - _self_

name: trpo
n_steps: 1024
