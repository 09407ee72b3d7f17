# preset=smoke for behaviour cloning: a few hundred updates.
max_updates: 300
check_every: 100
eval_every: 200
batch_size: 32
