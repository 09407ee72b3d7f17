# Acrobot-v1 (classic control, discrete actions: for DQN-family algorithms).
name: acrobot
id: Acrobot-v1
budget: 100000
normalize_obs: false
