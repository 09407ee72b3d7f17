# FetchPickAndPlace-v4 (sparse reward, goal dict).
name: fetch_pick_and_place
id: FetchPickAndPlace-v4
budget: 1000000
normalize_obs: true
