# Off-policy adversarial imitation (after DAC, Kostrikov et al. 2019): SAC on replay whose rewards
# are rescored by the current GAIL discriminator each time a batch is sampled. Needs demos=<id>.
# Absorbing states are not modelled (see the README).
defaults:
  - /schema/algo/sac@_here_
  - override /reward@_global_.reward: imitation
  - _self_

name: gail_sac
adversary: gail
