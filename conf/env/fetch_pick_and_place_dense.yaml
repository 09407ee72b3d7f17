# FetchPickAndPlaceDense-v4 (dense reward).
name: fetch_pick_and_place_dense
id: FetchPickAndPlaceDense-v4
budget: 1000000
normalize_obs: true
