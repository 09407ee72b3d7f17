# preset=smoke for off-policy algorithms: updates start after 100 steps, on small batches.
learning_starts: 100
batch_size: 32
