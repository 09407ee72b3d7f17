# FetchSlide-v4 (sparse reward, goal dict).
name: fetch_slide
id: FetchSlide-v4
budget: 1000000
normalize_obs: true
