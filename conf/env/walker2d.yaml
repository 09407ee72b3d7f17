# Walker2d-v5 (MuJoCo locomotion).
name: walker2d
id: Walker2d-v5
budget: 100000
normalize_obs: false
# What randomisation=dynamics|adr samples (factors on the nominal model): Packer et al. (2018)'s
# "random" ranges for density (mass and inertia), friction and actuator power, as factors.
dynamics:
  density: {field: [body_mass, body_inertia], range: [0.75, 1.25]}
  friction: {field: geom_friction, range: [0.625, 1.375]}
  power: {field: actuator_gear, range: [0.8, 1.2]}
