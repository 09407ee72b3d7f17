# CartPole-v1 (classic control, discrete actions: for DQN-family algorithms).
name: cartpole
id: CartPole-v1
budget: 50000
normalize_obs: false
