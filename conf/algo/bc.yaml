# Behaviour cloning from demos=<dataset id>. Hyperparameters: lfd/config.py (BCConfig).
defaults:
  - /schema/algo/bc@_here_
  - _self_

name: bc
