# TD3 + hindsight experience replay (Andrychowicz et al. 2017) for goal-conditioned envs.
# Settings follow the RL Zoo's FetchReach recipe (gamma 0.95, lr 1e-3, future strategy, k = 4).
defaults:
  - /schema/algo/td3@_here_
  - _self_

name: td3_her
gamma: 0.95
actor_lr: 1.0e-3
critic_lr: 1.0e-3
replay:
  sampler: her
  her_strategy: future
  her_k: 4
