# preset=smoke for DAgger: two short rounds.
max_updates: 100
iterations: 2
episodes_per_iteration: 1
initial_expert_episodes: 1
updates_per_iteration: 100
batch_size: 32
