# Residual physics (Zeng et al. 2019 "TossingBot"; Ajay et al. 2018): the nominal MuJoCo simulator
# (the env as shipped, blind to randomisation=dynamics' changes) plus one deterministic MLP trained on
# the real transitions to predict x' - f_sim(x, u); before its first fit it predicts exactly the
# simulator. It plans on the simulator state (qpos, qvel), which must be the env's observation
# (InvertedPendulum-v5). For algo=pets (algo.particles=1: it is deterministic).
# Schema: lfd/config.py (ResidualDynamicsConfig); model: lfd/dynamics/residual.py.
defaults:
  - /schema/dynamics/residual@_here_
  - _self_

name: residual
hidden: 64  # units per hidden layer of the correction g (it learns the simulator's error, not the physics)
layers: 2  # hidden layers, SiLU
lr: 0.001  # Adam's learning rate
weight_decay: 5.0e-05  # Adam's L2 penalty
batch_size: 64  # rows per gradient step
epochs: 200  # passes over the training split at most per fit
patience: 20  # a fit stops after this many epochs without a held-out MSE `improvement` better (the best weights are kept)
improvement: 0.01  # the relative fall in held-out MSE that counts as better (MBPO's code, mbrl-lib: 0.01)
holdout_fraction: 0.2  # share of transitions held out for early stopping (none under 10 transitions)
fd_eps: 1.0e-06  # the simulator's Jacobians (linearise): finite-difference step, as dynamics=true's
fd_centered: true  # centred differences: twice the steps of one-sided ones, error O(eps^2)
