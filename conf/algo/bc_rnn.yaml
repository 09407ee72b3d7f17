# @package _global_
# Behaviour cloning with a GRU over the last `window` observations (robomimic's BC-RNN).
# Its budget and evaluations count gradient updates: trainer.total_steps, trainer.eval_every.
defaults:
  - /schema/algo/bc_rnn@algo
  - _self_

algo:
  name: bc_rnn
trainer:
  total_steps: 5000  # gradient updates (early stopping on held-out error may end it sooner)
  eval_every: 1000  # updates between evaluations
