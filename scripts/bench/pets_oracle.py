"""PETS' planner on InvertedPendulum-v5 with a perfect model: can it hold the pole for 1000 steps at all?

    python scripts/bench/pets_oracle.py [episodes=3] [horizons=20,40] [population=100] [elites=10]
        [iterations=3] [planner=cem] [seed=0]

Issue 15's target for PETS on InvertedPendulum-v5 is a return of 1000 (upright for the whole time
limit) within 2k env steps; lfd's PETS, planning with the env's own reward (+1 per step while
|angle| <= 0.2), has scored about 230 there, with episodes ending as the cart meets the end of its rail.
This asks whether the model is to blame: it runs the same planner (lfd.algos.pets, ``algo.planner``
and its sizes as pets.py's small setting) on the simulator itself (``dynamics=true``: every candidate
rolled out by MuJoCo, exactly) with the same reward, for ``episodes`` evaluation episodes per horizon
(the evaluation seeds lfd uses: seed + 1,000,000 + i). Per episode it reports the return and where it
ended: the cart position |x| (the rail ends at 1) and the pole angle. If the planner falls short with a
perfect model, the shortfall is the planner's and the reward's, and no learned model closes it.
Prints and writes bench/results/pets_oracle-<stamp>.json.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # this checkout's lfd first
from common import script_args, write_result  # noqa: E402

EVAL_SEED_OFFSET = 1_000_000  # lfd.loops.base.EVAL_SEED_OFFSET
RAIL = 1.0  # InvertedPendulum's slider range is [-1, 1]


def oracle_policy(env, horizon: int, args: dict):
    """PETS on dynamics=true for ``env``, built from lfd's own config (as `lfd train` composes it)."""
    import torch

    from cli.main import check_overrides
    from lfd.build import build_agent, build_policy
    from lfd.config import register_schemas, typed
    from lfd.envs.make import EnvSpec

    register_schemas()
    cfg = typed(check_overrides(["algo=pets", "dynamics='true'", "env=inverted_pendulum", f"seed={args['seed']}",
                                 f"algo.planner={args['planner']}", f"algo.horizon={horizon}",
                                 f"algo.population={args['population']}", f"algo.elites={args['elites']}",
                                 f"algo.iterations={args['iterations']}", "algo.particles=1", "threads=1"]))
    agent, _ = build_agent(cfg, EnvSpec.of(env), torch.device("cpu"), env)
    return build_policy(cfg, agent, EnvSpec.of(env), torch.device("cpu"), env)


def episode(env, policy, seed: int) -> dict:
    obs, _ = env.reset(seed=seed)
    policy.reset()
    total, steps, done, start = 0.0, 0, False, time.perf_counter()
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
        total, steps, done = total + float(reward), steps + 1, terminated or truncated
    qpos = env.unwrapped.data.qpos
    return {"return": total, "length": steps, "terminated": bool(terminated), "final_cart_x": float(qpos[0]),
            "final_angle": float(qpos[1]), "at_rail": bool(abs(qpos[0]) >= RAIL - 0.02),
            "ms_per_step": 1000.0 * (time.perf_counter() - start) / steps}


def main() -> None:
    import gymnasium as gym
    import torch

    args = {"episodes": "3", "horizons": "20,40", "population": "100", "elites": "10", "iterations": "3",
            "planner": "cem", "seed": "0"}
    args.update(script_args())
    torch.set_num_threads(1)
    result = {"args": args, "env": "InvertedPendulum-v5", "horizons": {}}
    for horizon in (int(h) for h in args["horizons"].split(",")):
        env = gym.make("InvertedPendulum-v5")
        policy = oracle_policy(env, horizon, args)
        rows = []
        for i in range(int(args["episodes"])):
            rows.append(episode(env, policy, int(args["seed"]) + EVAL_SEED_OFFSET + i))
            r = rows[-1]
            print(f"horizon {horizon}, episode {i}: return {r['return']:.0f} ({'fell' if r['terminated'] else 'time limit'}), "
                  f"cart at x = {r['final_cart_x']:+.3f}, pole at {r['final_angle']:+.3f} rad, "
                  f"{r['ms_per_step']:.0f} ms per step", flush=True)
        returns = [r["return"] for r in rows]
        result["horizons"][horizon] = {"episodes": rows, "mean_return": float(np.mean(returns)),
                                       "ended_at_rail": sum(r["at_rail"] and r["terminated"] for r in rows)}
        print(f"horizon {horizon}: mean return {np.mean(returns):.0f} over {len(rows)} episodes; "
              f"{result['horizons'][horizon]['ended_at_rail']} fell with the cart at the rail", flush=True)
    write_result("pets_oracle", result)


if __name__ == "__main__":
    main()
