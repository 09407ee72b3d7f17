# preset=smoke for DDPGfD: a short demo pre-training, then updates after 100 steps.
learning_starts: 100
batch_size: 32
pretrain_updates: 20
