# @package _global_
# DAgger (Ross et al. 2011): the expert (expert=scripted|checkpoint) labels the learner's states.
# Its budget counts gradient updates: algo.initial_updates, then rounds of
# algo.updates_per_iteration until trainer.total_steps (default: 1000 + 8 rounds of 1000).
defaults:
  - /schema/algo/dagger@algo
  - _self_

algo:
  name: dagger
trainer:
  total_steps: 9000  # gradient updates, all rounds included
  eval_every: 1000  # updates between evaluations (each round also ends with one)
