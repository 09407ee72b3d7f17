# @package _global_
# MBPO (Janner et al. 2019): SAC trained on short rollouts of a learned probabilistic ensemble
# (dynamics=ensemble) branched from real states, batches mixing algo.real_ratio real transitions
# with model ones. The model is fitted on the real replay every algo.model_train_every env steps;
# algo.rollout_batch rollouts of algo.rollout_length steps go to the model buffer every
# algo.rollout_every. Keys: lfd/config.py (MBPOConfig, SACConfig, EnsembleDynamicsConfig).
defaults:
  - /schema/algo/mbpo@algo
  - override /dynamics@dynamics: ensemble
  - _self_

algo:
  name: mbpo
