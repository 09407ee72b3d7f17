# The environment's own reward, unchanged.
defaults:
  - /schema/reward/task@_here_
  - _self_

name: task
