# Behaviour cloning with a GRU over the last `window` observations (robomimic's BC-RNN).
defaults:
  - /schema/algo/bc_rnn@_here_
  - _self_

name: bc_rnn
