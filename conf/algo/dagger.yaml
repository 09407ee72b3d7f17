# DAgger (Ross et al. 2011): the expert (expert=scripted|checkpoint) labels the learner's states.
defaults:
  - /schema/algo/dagger@_here_
  - _self_

name: dagger
