# Observation randomisation: Gaussian noise every step, a per-episode bias, k steps of latency,
# dropped frames (the previous observation repeated). Goal entries of a goal dict stay exact.
name: observation
observation:
  noise_std: 0.01
  bias_std: 0.0
  latency: 0
  drop_prob: 0.0
