# Bootstrapped DQN (Osband et al. 2016; discrete actions): K heads on a shared torso, each on its own
# bootstrap mask of the replay; each training episode acts with one head drawn at its start.
# Hyperparameters: lfd/config.py (BootstrappedDQNConfig, which extends DQNConfig).
defaults:
  - /schema/algo/bootstrapped_dqn@_here_
  - _self_

name: bootstrapped_dqn
heads: 10  # K
mask_prob: 0.5  # each head sees a transition with this probability (1.0: all heads see all)
# No epsilon-greedy: the head sampled per episode (posterior sampling) is the exploration.
eps_start: 0.0
eps_end: 0.0
