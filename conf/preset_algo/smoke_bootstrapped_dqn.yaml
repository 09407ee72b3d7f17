# preset=smoke for bootstrapped DQN: updates start after 100 steps, on small batches.
learning_starts: 100
batch_size: 32
target_update_every: 50
