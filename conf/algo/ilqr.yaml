# @package _global_
# iLQR as model-predictive control (Li & Todorov 2004; Tassa et al. 2012): every env step, iLQR
# plans algo.horizon steps ahead on the known dynamics (dynamics=true) from the true state,
# warm-started by the last plan shifted by one, and the first action is taken; on a learned model
# (dynamics=ensemble|mlp|gn|residual) it learns that model as PETS does (algo.random_steps, then a
# refit every algo.train_every). Keys: lfd/config.py (ILQRConfig); the cost is algo.cost (auto:
# Pendulum-v1's own -reward, a learned Reacher-v5's with its distance squared; quadratic elsewhere).
defaults:
  - /schema/algo/ilqr@algo
  - override /dynamics@dynamics: "true"
  - _self_

algo:
  name: ilqr
trainer:
  total_steps: 400  # env steps of acting (a planner learns nothing from them)
  eval_every: 0  # evaluate at the end only: the planner does not change
  eval_episodes: 5  # each step of each episode is a plan
