# @package _global_
# Infinite-horizon LQR about a setpoint (Kalman 1960): A, B linearise one env step of the known
# dynamics (dynamics=true) at (algo.setpoint, algo.action_setpoint), P solves the discrete algebraic
# Riccati equation, u = u* - K (x - x*). Keys: lfd/config.py (PlannerConfig); the cost is algo.cost.
# It learns nothing: a short run acts with the controller and evaluates it; `lfd eval` reloads K.
defaults:
  - /schema/algo/lqr@algo
  - override /dynamics@dynamics: "true"
  - _self_

algo:
  name: lqr
trainer:
  total_steps: 2000  # env steps of acting with the controller (nothing is learnt from them)
  eval_every: 0  # evaluate at the end only: the controller does not change
