# AIRL (Fu et al. 2018): PPO on f(s, a, s') - log pi(a|s), with f = g(s) + gamma h(s') - h(s).
# The learned reward g(s) is saved in checkpoints; reward=learned reward.path=<this run> retrains on it.
defaults:
  - /schema/algo/ppo@_here_
  - override /reward@_global_.reward: imitation
  - _self_

name: airl
adversary: airl
n_steps: 1024
