# Swimmer-v5 (MuJoCo locomotion: three links pushed along by a viscous medium).
name: swimmer
id: Swimmer-v5
budget: 100000
normalize_obs: false
# What randomisation=dynamics|adr samples (factors on the nominal model): density (mass and inertia)
# and actuator power, HalfCheetah's ranges (Packer et al. 2018's "random" ones); no friction: the
# swimmer moves by the medium's viscosity, not by contact.
dynamics:
  density: {field: [body_mass, body_inertia], range: [0.75, 1.25]}
  power: {field: actuator_gear, range: [0.78, 1.22]}
