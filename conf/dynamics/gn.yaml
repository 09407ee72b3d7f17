# A graph network as a learnable physics engine (Sanchez-Gonzalez et al. 2018): the env's MjModel as a
# graph (bodies -> nodes with mass and inertia; joints -> edges with type, axis, range, damping and the
# controls acting on them; a global with the timestep and gravity), an encode-process-decode network
# predicting each joint's change of position and velocity, and the reward. Plans on the simulator state
# (qpos, qvel): the observation of InvertedPendulum, HalfCheetah, Hopper, Walker2d, Swimmer. For
# algo=pets (algo.particles=1: it is deterministic). Schema: lfd/config.py (GNDynamicsConfig);
# model: lfd/dynamics/graph.py.
defaults:
  - /schema/dynamics/gn@_here_
  - _self_

name: gn
hidden: 128  # units per hidden layer of every MLP
layers: 2  # hidden layers per MLP, SiLU
latent: 64  # size of each node's, edge's and the global's latent vector
message_steps: 2  # GN blocks (message-passing steps)
noise_std: 0.01  # Gaussian input-state noise in training, times each coordinate's spread (against rollout drift)
lr: 0.001  # Adam's learning rate
weight_decay: 5.0e-05  # Adam's L2 penalty
batch_size: 128  # graphs per gradient step
epochs: 100  # passes over the training split at most per fit
patience: 10  # a fit stops after this many epochs without a held-out MSE `improvement` better (the best weights are kept)
improvement: 0.01  # the relative fall in held-out MSE that counts as better (MBPO's code, mbrl-lib: 0.01)
holdout_fraction: 0.2  # share of transitions held out for early stopping (none under 10 transitions)
# env: the nodes' masses are those of the env each transition came from and each plan is made in (read
# off the simulator; under randomisation=dynamics, the episode's sampled masses); nominal: the masses of
# the env as built, always (the model is not told what the randomiser changed)
masses: env
