# preset=smoke for mbpo: updates and the first model fit after 100 steps, on small batches.
learning_starts: 100
batch_size: 32
model_train_every: 100
rollout_every: 100
rollout_batch: 64
updates_per_step: 1
