"""The test ranges of Packer et al. 2018, "Assessing Generalization in Deep Reinforcement Learning"
(arXiv:1810.12282): per env, a Random range R and a wider Extreme range E; E is sampled with R
cut out, so Extreme episodes never fall inside R.

The paper gives absolute values for roboschool's models (e.g. Hopper power R [0.6, 0.9] around a
nominal 0.75, CartPole length R [0.25, 0.75] around 0.5); they are converted here to factors of
the nominal model (value / nominal), so they apply to gymnasium's MuJoCo models, whose nominal
values differ from roboschool's. Density scales body_mass and body_inertia together, friction
scales geom_friction, power scales actuator_gear.
"""

from __future__ import annotations

from typing import Optional

from lfd.envs.randomise.dynamics import Param

DENSITY, FRICTION, POWER = ("body_mass", "body_inertia"), ("geom_friction",), ("actuator_gear",)

# env family (the gymnasium id before its version) -> label -> (fields, R, E), as factors
PACKER_RANGES = {
    "HalfCheetah": {"density": (DENSITY, (0.75, 1.25), (0.5, 1.5)),
                    "friction": (FRICTION, (0.625, 1.375), (0.25, 3.125)),
                    "power": (POWER, (0.78, 1.22), (0.56, 1.44))},
    "Hopper": {"density": (DENSITY, (0.75, 1.25), (0.5, 1.5)),
               "friction": (FRICTION, (0.625, 1.375), (0.25, 3.125)),
               "power": (POWER, (0.8, 1.2), (0.53, 1.47))},
    "CartPole": {"force_mag": (("force_mag",), (0.5, 1.5), (0.1, 2.0)),
                 "length": (("length",), (0.5, 1.5), (0.1, 2.0)),
                 "masspole": (("masspole",), (0.5, 5.0), (0.1, 10.0))},
}


def family(env_id: str) -> str:
    """'Hopper-v5' -> 'Hopper'."""
    return str(env_id).split(":")[-1].split("-")[0]


def packer_params(env_id: str, regime: str) -> Optional[list[Param]]:
    """The env's parameters for regime 'R' (Random) or 'E' (Extreme: R excluded); None: no preset."""
    ranges = PACKER_RANGES.get(family(env_id))
    if ranges is None:
        return None
    out = []
    for label, (fields, random, extreme) in ranges.items():
        if regime == "R":
            out.append(Param(label, fields, None, *random))
        else:
            out.append(Param(label, fields, None, *extreme, exclude=random))
    return out
