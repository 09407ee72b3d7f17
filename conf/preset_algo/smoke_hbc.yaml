# preset=smoke for behaviour cloning: a few hundred updates (trainer.total_steps from the preset).
check_every: 100
batch_size: 32
