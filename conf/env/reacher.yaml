# Reacher-v5 (MuJoCo two-link arm).
name: reacher
id: Reacher-v5
budget: 50000
normalize_obs: false
