# @package _global_
# PETS (Chua et al. 2018): MPC on a learned probabilistic ensemble (dynamics=ensemble, or the
# deterministic baseline dynamics=mlp). Every env step algo.planner (cem | icem | mppi | random) searches
# algo.horizon-step action sequences on the model, algo.particles particles per candidate, and takes
# the first action; the first algo.random_steps act at random and the model is refitted on all data
# every algo.train_every steps. The plan's reward (algo.reward=auto): Pendulum-v1's, InvertedPendulum's
# and Reacher-v5's own (computed from s, a, s'), else the model's learned reward; the run's log
# says which. dynamics=true plans on the simulator itself with the env's own reward and learns nothing
# (InvertedPendulum: its observation is the simulator state). Keys: lfd/config.py (PETSConfig,
# EnsembleDynamicsConfig).
defaults:
  - /schema/algo/pets@algo
  - override /dynamics@dynamics: ensemble
  - _self_

algo:
  name: pets
trainer:
  total_steps: 2000
  log_every: 200
  eval_every: 0  # evaluate at the end only: every eval step is a plan
  eval_episodes: 3
