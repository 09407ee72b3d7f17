# preset=smoke for DAgger: 100 initial updates, then two short rounds (trainer.total_steps=300).
initial_updates: 100
episodes_per_iteration: 1
initial_expert_episodes: 1
updates_per_iteration: 100
batch_size: 32
