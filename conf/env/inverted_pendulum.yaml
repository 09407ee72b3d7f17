# InvertedPendulum-v5 (MuJoCo).
name: inverted_pendulum
id: InvertedPendulum-v5
budget: 20000
normalize_obs: false
# What randomisation=dynamics|adr samples (factors on the nominal model).
dynamics:
  mass: {field: body_mass, range: [0.5, 1.5]}
  damping: {field: dof_damping, range: [0.5, 1.5]}
