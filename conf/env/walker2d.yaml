# Walker2d-v5 (MuJoCo locomotion).
name: walker2d
id: Walker2d-v5
budget: 100000
normalize_obs: false
