# Any registered gymnasium id: `lfd train env=gym env.id=LunarLanderContinuous-v3`.
# The run directory is named after the id.
name: ${slug:${env.id}}
id: ???
budget: 50000
normalize_obs: false
