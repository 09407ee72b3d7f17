# TD3 + HER + demonstrations (Nair et al. 2018): a demo share of every batch (HER-relabelled too),
# a behaviour-cloning loss on demo rows with the Q-filter, and episodes reset to demo states.
# Needs demos=<dataset id>. Ablations are plain overrides: algo.q_filter=false algo.demo_reset_prob=0
# algo.bc_weight=0 algo.demo_share=0.
defaults:
  - /schema/algo/td3@_here_
  - _self_

name: td3_her_demos
gamma: 0.98          # 1 - 1/T for 50-step Fetch episodes (HER baselines)
actor_lr: 1.0e-3
critic_lr: 1.0e-3
batch_size: 512
replay:
  sampler: her
  her_strategy: future
  her_k: 4
demo_share: 0.125    # Nair et al.: 128 of each 1024
bc_weight: 1.0      # Nair et al.'s actor loss: 1e-3 (-mean Q) + mean Q-filtered BC over demo rows
q_weight: 0.001     # (lambda1 = 1e-3, lambda2 = 1/N_D); q_weight=1 was lfd's old, weaker BC (README)
q_filter: true
demo_reset_prob: 0.1
