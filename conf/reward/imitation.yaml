# The discriminator's reward alone (lam = 1): GAIL's -log(1 - D), or AIRL's f - log pi with
# algo.adversary=airl. Needs demos=<id>.
name: imitation
lam: 1.0
