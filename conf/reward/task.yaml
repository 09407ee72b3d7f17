# The environment's own reward, unchanged.
name: task
