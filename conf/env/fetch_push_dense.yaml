# FetchPushDense-v4 (dense reward).
name: fetch_push_dense
id: FetchPushDense-v4
budget: 1000000
normalize_obs: true
