# `lfd train`: the top-level config. Each group below is one axis a user turns; pick an option
# with e.g. `algo=td3 env=hopper`, change a value with e.g. `algo.batch_size=512`.
# Every value and its meaning is declared in lfd/config.py; `lfd train --cfg job` prints them all.
defaults:
  - train_schema
  - reward: task  # before algo: algo=gail switches it to imitation (a command-line reward= still wins)
  - dynamics: none  # before algo: algo=lqr|ilqr switch it to true (the env's own dynamics)
  - algo: sac_her
  - env: fetch_reach
  - model: mlp
  - randomisation: none
  - logger: default
  - expert: scripted
  - optional preset: null  # preset=smoke: a few hundred steps, for tests and a quick look
  - optional preset_algo@algo: ${preset}_${algo}  # the preset's settings for this algo, if any
  - _self_

seed: 0
runs_root: runs

hydra:
  run:
    dir: ${runs_root}/${algo.name}/${env.name}/${now:%Y%m%d-%H%M%S}-s${seed}
  sweep:
    dir: ${runs_root}/multirun/${now:%Y%m%d-%H%M%S}
    subdir: ${hydra.job.num}-${algo.name}-${env.name}-s${seed}
  job:
    name: train  # Hydra's log file: <run>/train.log
    chdir: false
  # Hydra's own log lines (the launcher's). hydra-joblib-launcher logs its whole Joblib.Parallel(...)
  # argument list at INFO before every sweep: dropped by a filter, its other lines kept.
  hydra_logging:
    filters:
      no_joblib_banner:
        (): lfd.runs.progress.DropJoblibBanner
    loggers:
      hydra_plugins.hydra_joblib_launcher._core:
        filters: [no_joblib_banner]
  # Each job's log (console and <run>/train.log): lfd's lines at INFO; PyOpenGL's "No
  # OpenGL_accelerate module loaded" (MUJOCO_GL=egl imports it) is noise to a user.
  job_logging:
    loggers:
      OpenGL:
        level: WARNING
