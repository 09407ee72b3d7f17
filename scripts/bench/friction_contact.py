"""Does a lowered object friction reach the simulation? MuJoCo's max rule against `contact: own`, on Fetch.

    python scripts/bench/friction_contact.py [envs=FetchPickAndPlace-v4,FetchPush-v4] [episodes=20]
        [factors=0.05,0.1,0.25,0.5,1.0,1.5]

MuJoCo gives a contact the larger friction of its two geoms, so scaling the object's `geom_friction` below
the fingers' and the table's (all 1.0 on these envs) leaves every one of its contacts as it was: issue 14's
Fetch DR grid showed identical columns for friction factors 0.1, 0.45 and 0.8. `contact: own` raises the
object's geom priority so its own (sampled) friction is its contacts'. For each mode and factor this runs
lfd's scripted expert (no learning: the same controller in every cell) for `episodes` episodes on fixed
seeds, and records its success rate and the friction MuJoCo actually gives the object's contacts (read
from mjData.contact at every step where the object touches something). Two numbers per cell, so the
friction column shows whether the factor reached the contacts and the success column what it did.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, script_args, write_result  # noqa: E402

sys.path.insert(0, str(ROOT))


def run_cell(env_id: str, contact: str, factor: float, episodes: int) -> dict:
    import gymnasium as gym
    import mujoco
    import numpy as np
    from omegaconf import OmegaConf

    from lfd.config import RandomisationConfig
    from lfd.envs.experts import ScriptedExpert
    from lfd.envs.randomise import RandomisedEnv
    from lfd.envs.randomise.dynamics import parse_params

    cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(RandomisationConfig), {"dynamics": True}))
    params = parse_params({"object_friction": {"field": "geom_friction", "names": "object0",
                                               "range": [0.01, 2.0], "contact": contact}})
    env = RandomisedEnv(gym.make(env_id), cfg, params)
    env.fix([factor])
    expert = ScriptedExpert(env_id)
    model, data = env.unwrapped.model, env.unwrapped.data
    obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "object0")
    successes, frictions = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=10_000 + i)  # the same episodes in every cell
        done, info = False, {}
        while not done:
            obs, _, term, trunc, info = env.step(expert.act(obs))
            done = term or trunc
            frictions += [float(c.friction[0]) for c in data.contact[:data.ncon] if obj in (c.geom1, c.geom2)]
        successes.append(float(info.get("is_success", 0.0)))
    env.close()
    return {"success": float(np.mean(successes)),
            "contact_friction_median": float(np.median(frictions)) if frictions else None,
            "contact_friction_min": float(np.min(frictions)) if frictions else None}


def main() -> None:
    import torch

    from lfd.envs.make import register_robotics

    torch.set_num_threads(1)
    register_robotics()
    args = script_args()
    envs = args.get("envs", "FetchPickAndPlace-v4,FetchPush-v4").split(",")
    episodes = int(args.get("episodes", 20))
    factors = [float(f) for f in args.get("factors", "0.05,0.1,0.25,0.5,1.0,1.5").split(",")]
    table = {}
    for env_id in envs:
        for contact in ("max", "own"):
            for factor in factors:
                cell = run_cell(env_id, contact, factor, episodes)
                table.setdefault(env_id, {}).setdefault(contact, {})[str(factor)] = cell
                print(f"{env_id} contact={contact} factor {factor:g}: success {cell['success']:.2f}, object's contact "
                      f"friction median {cell['contact_friction_median']}", flush=True)
    write_result("friction_contact", {"envs": envs, "episodes": episodes, "factors": factors,
                                      "expert": "lfd's scripted expert (lfd/envs/experts.py)", "cells": table})


if __name__ == "__main__":
    main()
