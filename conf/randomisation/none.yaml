# No domain randomisation: the simulator as shipped.
name: none
