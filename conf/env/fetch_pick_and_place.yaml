# FetchPickAndPlace-v4 (sparse reward, goal dict).
name: fetch_pick_and_place
id: FetchPickAndPlace-v4
budget: 1000000
normalize_obs: true
# What randomisation=dynamics|adr samples: the object's mass and friction and the table's friction
# (the arm is mocap-driven: its own masses barely matter). A contact takes the larger friction of its two
# geoms (MuJoCo), so factors below 1 on object0 or table0 do not lower their contacts with geoms of higher
# friction (the fingers' and the object's are 1.0); lfd logs a warning when a range does this.
# `env.dynamics.object_friction.contact=own` makes the sampled friction the contacts' (raised geom
# priority; those contacts then take the object's condim/solref/solimp too: see README, randomisation).
dynamics:
  object_mass: {field: body_mass, names: object0, range: [0.5, 2.0]}
  object_friction: {field: geom_friction, names: object0, range: [0.5, 1.5]}
  table_friction: {field: geom_friction, names: table0, range: [0.5, 1.5]}
