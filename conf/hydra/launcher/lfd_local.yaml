# Local processes through joblib, one job per core: each job sets its own torch thread count
# (`threads`, default 1), so n_jobs jobs use n_jobs cores. Same as hydra/launcher=joblib with
# hydra.launcher.n_jobs=2; sized for a 2-core laptop.
defaults:
  - joblib

n_jobs: 2
backend: loky
