# MountainCar-v0 (classic control, discrete actions: for DQN-family algorithms).
name: mountain_car
id: MountainCar-v0
budget: 100000
normalize_obs: false
# What randomisation=dynamics|adr samples (factors on the nominal constants).
dynamics:
  force: {field: force, range: [0.75, 1.25]}
  gravity: {field: gravity, range: [0.75, 1.25]}
