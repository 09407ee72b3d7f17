# `lfd train`: the top-level config. Each group below is one axis a user turns; pick an option
# with e.g. `algo=td3 env=hopper`, change a value with e.g. `algo.batch_size=512`.
# Every value and its meaning is declared in lfd/config.py; `lfd train --cfg job` prints them all.
defaults:
  - train_schema
  - reward: task  # before algo: algo=gail switches it to imitation (a command-line reward= still wins)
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
