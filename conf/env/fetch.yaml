# Alias of fetch_pick_and_place (the design card's `env=fetch`).
defaults:
  - fetch_pick_and_place
  - _self_
