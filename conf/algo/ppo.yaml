# PPO (Schulman et al. 2017) with the clipped surrogate and GAE. Works on the task reward, or on
# any reward group option (reward=imitation makes it GAIL; see algo=gail).
defaults:
  - /schema/algo/ppo@_here_
  - _self_

name: ppo
