# MountainCar-v0 (classic control, discrete actions: for DQN-family algorithms).
name: mountain_car
id: MountainCar-v0
budget: 100000
normalize_obs: false
