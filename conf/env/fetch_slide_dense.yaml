# FetchSlideDense-v4 (dense reward).
name: fetch_slide_dense
id: FetchSlideDense-v4
budget: 1000000
normalize_obs: true
