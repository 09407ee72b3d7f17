# Guided cost learning / MaxEnt IRL (Finn et al. 2016): PPO on r = -c(s, a), the cost fitted by
# maximum likelihood of the demos with an importance-sampled partition function (the policy as
# the sampler). The cost is saved in checkpoints; reward=learned reward.path=<this run> reuses it.
defaults:
  - /schema/algo/ppo@_here_
  - override /reward@_global_.reward: imitation
  - _self_

name: gcl
adversary: gcl
n_steps: 1024
