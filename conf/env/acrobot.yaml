# Acrobot-v1 (classic control, discrete actions: for DQN-family algorithms).
name: acrobot
id: Acrobot-v1
budget: 100000
normalize_obs: false
# What randomisation=dynamics|adr samples (factors): Packer et al. (2018)'s "random" ranges.
dynamics:
  mass: {field: [LINK_MASS_1, LINK_MASS_2], range: [0.75, 1.25]}
  length: {field: [LINK_LENGTH_1, LINK_LENGTH_2], range: [0.75, 1.25]}
  inertia: {field: LINK_MOI, range: [0.75, 1.25]}
