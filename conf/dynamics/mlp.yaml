# One deterministic MLP predicting (s' - s, r), trained by squared error: the baseline PETS' ensemble
# is compared against (algo=pets dynamics=mlp algo.particles=1). Keys: lfd/config.py (MLPDynamicsConfig).
defaults:
  - /schema/dynamics/mlp@_here_
  - _self_

name: mlp
