# HalfCheetah-v5 (MuJoCo locomotion).
name: halfcheetah
id: HalfCheetah-v5
budget: 100000
normalize_obs: false
