# preset=smoke for DQfD: a short demo pre-training, then updates after 100 steps.
learning_starts: 100
batch_size: 32
target_update_every: 50
pretrain_updates: 50
