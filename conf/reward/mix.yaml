# Zhu et al. (2018): r = lam * r_imitation + (1 - lam) * r_task. lam = 0 is the task reward, 1 the
# imitation reward, exactly. Needs demos=<id>.
defaults:
  - /schema/reward/mix@_here_
  - _self_

name: mix
lam: 0.5
