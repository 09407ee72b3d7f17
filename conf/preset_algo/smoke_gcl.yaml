# preset=smoke for on-policy algorithms: short rollouts, few passes.
n_steps: 64
batch_size: 32
epochs: 2
