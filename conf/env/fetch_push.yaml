# FetchPush-v4 (sparse reward, goal dict).
name: fetch_push
id: FetchPush-v4
budget: 1000000
normalize_obs: true
