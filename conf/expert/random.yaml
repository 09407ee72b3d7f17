# Uniform random actions (the 0 of normalised scores).
name: random
noise: 0.0
