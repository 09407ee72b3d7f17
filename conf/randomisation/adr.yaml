# Automatic domain randomisation (OpenAI et al. 2019): the dynamics parameters' ranges start at
# `initial` (factors of the nominal model) and widen by `delta` while the policy's performance
# on a boundary stays >= high_threshold (narrow when <= low_threshold), up to the parameters'
# ranges (env.dynamics or randomisation.params). Thresholds are in units of `metric`:
# success for goal envs; for return, set them (e.g. Hopper: low_threshold=1000 high_threshold=2500).
name: adr
dynamics: true
adr:
  boundary_prob: 0.5
  buffer_size: 10
  low_threshold: 0.5
  high_threshold: 0.8
  delta: 0.05
  metric: success
  initial: [1.0, 1.0]
