# InvertedDoublePendulum-v5 (MuJoCo).
name: inverted_double_pendulum
id: InvertedDoublePendulum-v5
budget: 50000
normalize_obs: false
