# Pendulum-v1 (classic control, continuous).
name: pendulum
id: Pendulum-v1
budget: 10000
normalize_obs: false
# What randomisation=dynamics|adr samples (factors): Packer et al. (2018)'s "random" ranges.
dynamics:
  mass: {field: m, range: [0.75, 1.25]}
  length: {field: l, range: [0.75, 1.25]}
