# Dynamics randomisation: every training episode samples the env's physical parameters
# (env.dynamics, or randomisation.params when given) uniformly from their ranges; the nominal
# model is restored before each sample. Evaluation stays on the nominal env unless
# randomisation.evaluate=true. e.g. randomisation.params.body_mass=[0.5,1.5]
name: dynamics
dynamics: true
