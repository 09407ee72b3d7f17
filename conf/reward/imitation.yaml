# The discriminator's reward alone: GAIL's -log(1 - D), AIRL's f - log pi or GCL's -c, as
# algo.adversary says. Needs demos=<id>. Discriminator settings: reward.discriminator.*.
defaults:
  - /schema/reward/imitation@_here_
  - _self_

name: imitation
