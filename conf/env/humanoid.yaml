# Humanoid-v5 (MuJoCo locomotion).
name: humanoid
id: Humanoid-v5
budget: 100000
normalize_obs: false
