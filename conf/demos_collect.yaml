# `lfd demos collect`: roll out an expert and store the episodes as a Minari dataset.
# Values and meanings: lfd/config.py (CollectConfig).
defaults:
  - collect_schema
  - env: fetch_pick_and_place
  - expert: scripted
  - randomisation: none
  - _self_
