# A frozen reward learned by a finished gail or airl run: reward.path=<run dir or checkpoint>.
# GAIL's is -log(1 - D); AIRL's is its state-only g(s).
name: learned
lam: 1.0
path: null
