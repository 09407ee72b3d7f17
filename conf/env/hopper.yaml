# Hopper-v5 (MuJoCo locomotion).
name: hopper
id: Hopper-v5
budget: 100000
normalize_obs: false
