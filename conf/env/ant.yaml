# Ant-v5 (MuJoCo locomotion).
name: ant
id: Ant-v5
budget: 100000
normalize_obs: false
