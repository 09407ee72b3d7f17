# MountainCarContinuous-v0 (classic control, continuous).
name: mountain_car_continuous
id: MountainCarContinuous-v0
budget: 50000
normalize_obs: false
