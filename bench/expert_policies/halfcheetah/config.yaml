algo:
  name: td3
  batch_size: 256
  gamma: 0.99
  learning_starts: 10000
  train_every: 1
  updates_per_step: 1.0
  replay:
    capacity: 1000000
    sampler: uniform
    her_strategy: future
    her_k: 4
    n_step: 1
    per_alpha: 0.6
    per_beta0: 0.4
    per_eps: 1.0e-06
    per_demo_bonus: 1.0
    per_demo_priority: ddpgfd
  demo_share: 0.0
  demo_reset_prob: 0.0
  pretrain_updates: 0
  adversary: gail
  tau: 0.005
  actor_lr: 0.0003
  critic_lr: 0.0003
  bc_weight: 0.0
  q_weight: 1.0
  q_filter: true
  residual: none
  residual_path: null
  residual_scale: 1.0
  residual_burn_in: 2000
  residual_l2: 1.0
  augment: none
  asymmetric: false
  aux: null
  aux_weight: 1.0
  policy_delay: 2
  exploration_noise: 0.1
  target_noise: 0.2
  target_noise_clip: 0.5
env:
  name: halfcheetah
  id: HalfCheetah-v5
  kwargs: {}
  num_envs: 1
  vector_mode: sync
  normalize_obs: false
  normalize_clip: 5.0
  normalize_relabelled_goals: true
  max_episode_steps: null
  budget: 100000
  dynamics:
    density:
      field:
      - body_mass
      - body_inertia
      range:
      - 0.75
      - 1.25
    friction:
      field: geom_friction
      range:
      - 0.625
      - 1.375
    power:
      field: actuator_gear
      range:
      - 0.78
      - 1.22
  noisy_tv: 'off'
  noisy_tv_dims: 4
  obs: state
  pixels:
    width: 84
    height: 84
    camera: null
    frame_stack: 3
    grayscale: false
    proprio: false
model:
  name: mlp
  hidden:
  - 256
  - 256
  activation: relu
  conv_layers: 4
  conv_channels: 32
  encoder_features: 50
reward:
  name: task
  bonus: none
  bonus_weight: 0.1
  intrinsic:
    lr: 0.001
    batch_size: 256
    updates: 1
    update_every: 4
    gamma: 0.99
    normalize: true
    normalize_window: 1000
    rnd:
      hidden:
      - 128
      - 128
      embedding: 64
      predictor_fraction: 0.25
      obs_clip: 5.0
    icm:
      hidden:
      - 64
      - 64
      features: 32
      forward_weight: 0.2
      obs_clip: 5.0
    disagreement:
      members: 5
      hidden:
      - 64
      - 64
      obs_clip: 5.0
    count:
      bits: 32
      encoder: raw
      latent: 16
      hidden:
      - 64
      warmup: 1000
      obs_clip: 5.0
    episodic:
      embedding: 32
      hidden:
      - 64
      - 64
      reachable_steps: 5
      negative_gap: 25
      memory: 200
      novelty_threshold: 0.5
      similarity_percentile: 90.0
      trajectory_steps: 2048
randomisation:
  name: none
  params: {}
  dynamics: false
  observation:
    noise_std: 0.0
    bias_std: 0.0
    latency: 0
    drop_prob: 0.0
  action:
    noise_std: 0.0
    latency: 0
    repeat_prob: 0.0
    gain_error: 0.0
  visual: {}
  adr: null
  observe: false
  evaluate: false
dynamics:
  name: none
logger:
  tensorboard: false
  wandb:
    mode: disabled
    project: lfd
    entity: null
  live: plain
demos:
  dataset: null
  episodes: null
  root: null
  collect: true
expert:
  name: scripted
  path: null
  noise: 0.0
trainer:
  total_steps: 1000000
  log_every: 1000
  eval_every: 25000
  eval_episodes: 10
  checkpoint_every: 50000
  keep_checkpoints: 0
  save_replay: true
  objective: return
seed: 0
device: cpu
threads: 1
runs_root: /work/wt-s34/bench/experts/halfcheetah
resume: /work/wt-s34c/bench/experts/halfcheetah/td3/halfcheetah/20261225-020003-s0
deterministic_torch: false
