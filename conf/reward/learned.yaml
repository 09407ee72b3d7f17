# A frozen reward learned by a finished gail, airl or gcl run: reward.path=<run dir or checkpoint>.
# GAIL's is -log(1 - D); AIRL's is its state-only g(s); GCL's is -c(s, a).
defaults:
  - /schema/reward/learned@_here_
  - _self_

name: learned
path: null
