# GAIL as published (Ho & Ermon 2016): TRPO policy steps on the discriminator's reward. Needs demos=<id>.
defaults:
  - /schema/algo/trpo@_here_
  - override /reward@_global_.reward: imitation
  - _self_

name: gail_trpo
adversary: gail
n_steps: 1024
