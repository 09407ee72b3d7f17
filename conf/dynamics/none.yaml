# No model of the dynamics: what every model-free algorithm uses (they learn from env steps alone).
defaults:
  - /schema/dynamics/none@_here_
  - _self_

name: none
