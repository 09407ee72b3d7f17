# FetchReachDense-v4 (dense reward: minus the distance to the goal).
name: fetch_reach_dense
id: FetchReachDense-v4
budget: 5000
normalize_obs: true
