# metrics.jsonl is always written; these are the extra sinks.
tensorboard: true
wandb:
  mode: disabled   # offline | online (online needs an account) | disabled
  project: lfd
live: auto         # rich display on a terminal, plain lines otherwise
