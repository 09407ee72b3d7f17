# Off-policy adversarial imitation (after DAC, Kostrikov et al. 2019): SAC on replay whose rewards
# are rescored by the current GAIL discriminator each time a batch is sampled. Needs demos=<id>.
# Terminations lead to the discriminator's absorbing state (reward.discriminator.absorbing), as on-policy GAIL's.
defaults:
  - /schema/algo/sac@_here_
  - override /reward@_global_.reward: imitation
  - _self_

name: gail_sac
adversary: gail
