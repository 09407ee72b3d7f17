# The RL Zoo's FetchReach size: overhead-bound, fast on a CPU.
name: mlp_small
hidden: [64, 64]
activation: relu
