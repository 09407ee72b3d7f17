# Any lfd run directory (its latest checkpoint) or one checkpoints/step_<n>: expert.path=...
name: checkpoint
path: ???
noise: 0.0
