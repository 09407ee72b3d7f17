"""Random and expert returns, for normalised scores: (x - random) / (expert - random).

MuJoCo rows are D4RL's reference scores (Fu et al. 2020, "D4RL", its REF_MIN_SCORE and
REF_MAX_SCORE: a uniformly random policy and an expert SAC policy on the v2 envs; the v5 envs
have the same dynamics and rewards up to small fixes, so treat them as approximate). Classic
control rows are lfd's own: a uniform random policy and lfd's scripted experts, measured with
``python scripts/bench/gail_table.py`` on the evaluation seeds (10 episodes).
"""

REFERENCES: dict[str, tuple[float, float]] = {
    # env id: (random return, expert return)
    "HalfCheetah-v5": (-280.178953, 12135.0),
    "Hopper-v5": (-20.272305, 3234.3),
    "Walker2d-v5": (1.629008, 4592.3),
    "Ant-v5": (-325.6, 3879.7),
    "CartPole-v1": (16.8, 500.0),
    "Acrobot-v1": (-500.0, -130.3),
    "MountainCar-v0": (-200.0, -119.5),
    "Pendulum-v1": (-1134.3, -145.8),
}


def normalise(env_id: str, value: float) -> float | None:
    if env_id not in REFERENCES:
        return None
    low, high = REFERENCES[env_id]
    return (value - low) / (high - low)
