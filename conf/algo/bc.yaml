# @package _global_
# Behaviour cloning from demos=<dataset id>. Hyperparameters: lfd/config.py (BCConfig).
# Its budget and evaluations count gradient updates: trainer.total_steps, trainer.eval_every.
defaults:
  - /schema/algo/bc@algo
  - _self_

algo:
  name: bc
trainer:
  total_steps: 5000  # gradient updates (early stopping on held-out error may end it sooner)
  eval_every: 1000  # updates between evaluations
