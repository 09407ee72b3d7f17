# Action randomisation: noise (a fraction of each dimension's half range), k steps of latency,
# sticky actions (the previous one applied again), a per-episode gain error per dimension.
name: action
action:
  noise_std: 0.05
  latency: 0
  repeat_prob: 0.0
  gain_error: 0.1
