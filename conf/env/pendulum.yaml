# Pendulum-v1 (classic control, continuous).
name: pendulum
id: Pendulum-v1
budget: 10000
normalize_obs: false
