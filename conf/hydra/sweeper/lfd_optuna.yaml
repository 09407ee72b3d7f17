# Hyperparameter search with Optuna (TPE) on the final evaluation: `trainer.objective`
# (return | success) of each trial's run. Example:
#   lfd train -m hydra/sweeper=lfd_optuna hydra.sweeper.n_trials=20 algo=sac env=pendulum \
#       'algo.actor_lr=tag(log, interval(1e-4, 3e-3))' 'algo.batch_size=choice(128, 256)'
# Each trial is a normal run directory under the sweep directory; `lfd report <sweep dir>` compares them.
defaults:
  - optuna

direction: maximize
study_name: lfd
n_trials: 10
n_jobs: 1
sampler:
  seed: 0
