# DDPGfD (Vecerik et al. 2017): DDPG with demos and agent data in one prioritised pool (demo
# bonus eps_D), 1-step + n-step critic losses, |grad_a Q|^2 in the priorities, demo pre-training.
# Needs demos=<dataset id>. Not in the paper's form: no L2 term, no HER.
defaults:
  - /schema/algo/ddpgfd@_here_
  - _self_

name: ddpgfd
gamma: 0.98
actor_lr: 1.0e-3
critic_lr: 1.0e-3
replay:
  sampler: per_demos
  per_demo_bonus: 1.0
  per_demo_priority: ddpgfd  # delta^2 + lambda3 |grad_a Q|^2 + eps, plus eps_D for demos
