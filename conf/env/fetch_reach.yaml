# FetchReach-v4 (sparse reward, goal dict). Solved by SAC+HER in ~5k steps.
name: fetch_reach
id: FetchReach-v4
budget: 5000
normalize_obs: true
