# A hand-written controller (FetchReach, FetchPush, FetchPickAndPlace and their Dense variants).
name: scripted
noise: 0.0
