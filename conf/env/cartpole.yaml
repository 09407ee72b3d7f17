# CartPole-v1 (classic control, discrete actions: for DQN-family algorithms).
name: cartpole
id: CartPole-v1
budget: 50000
normalize_obs: false
# What randomisation=dynamics|adr samples (factors): Packer et al. (2018)'s "random" ranges for
# the push force [5, 15], pole length [0.25, 0.75] and pole mass [0.05, 0.5].
dynamics:
  force: {field: force_mag, range: [0.5, 1.5]}
  length: {field: length, range: [0.5, 1.5]}
  pole_mass: {field: masspole, range: [0.5, 5.0]}
