# @package _global_
# Hierarchical BC (robomimic's HBC): a cVAE proposes subgoals, a goal-conditioned BC policy reaches them.
# Hyperparameters: lfd/config.py (HBCConfig). Continuous actions, state observations.
# Its budget and evaluations count gradient updates: trainer.total_steps, trainer.eval_every.
defaults:
  - /schema/algo/hbc@algo
  - _self_

algo:
  name: hbc
trainer:
  total_steps: 5000  # gradient updates (early stopping on held-out error may end it sooner)
  eval_every: 1000  # updates between evaluations
