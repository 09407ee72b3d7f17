# PETS' probabilistic ensemble (Chua et al. 2018), learned from the run's transitions: members Gaussian
# MLPs predicting (s' - s, r), trained by NLL with early stopping on a held-out split, the elites
# propagating particles by TS1 or TSinf. For algo=pets. Keys: lfd/config.py (EnsembleDynamicsConfig).
defaults:
  - /schema/dynamics/ensemble@_here_
  - _self_

name: ensemble
