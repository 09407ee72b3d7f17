# InvertedPendulum-v5 (MuJoCo).
name: inverted_pendulum
id: InvertedPendulum-v5
budget: 20000
normalize_obs: false
