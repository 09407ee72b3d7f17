# GAIL (Ho & Ermon 2016): PPO on the discriminator's reward -log(1 - D(s, a)). Needs demos=<id>.
# The reward group is switched to `imitation`; reward=mix reward.lam=0.5 mixes in the task reward
# (Zhu et al. 2018). Discriminator settings: reward.discriminator.*.
defaults:
  - /schema/algo/ppo@_here_
  - override /reward@_global_.reward: imitation
  - _self_

name: gail
adversary: gail
n_steps: 1024
ent_coef: 0.0
