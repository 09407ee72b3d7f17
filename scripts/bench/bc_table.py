"""The GAIL paper's behaviour-cloning table with an expert trained by lfd itself.

    python scripts/bench/bc_table.py [env=halfcheetah] [trajectories=4,11,18,25] [expert=<run dir>|scripted]
        [expert_steps=100000] [bc_updates=10000] [eval_episodes=10] [seed=0]
    python scripts/bench/bc_table.py env=cartpole trajectories=1,4,7,10 expert=scripted

With expert=scripted it uses lfd's scripted controller (CartPole, Acrobot, MountainCar). Without
expert=, it first trains TD3 for expert_steps (kept under bench/experts/<env>/, so the
table can be rebuilt from the same expert by passing expert=). It then collects max(trajectories)
expert episodes as a Minari dataset, runs BC (Gaussian, maximum likelihood) on each subset, and
reports scaled return (0 = random policy, 1 = the expert's own return on these seeds).
Ho & Ermon (2016) report BC at 4 / 25 trajectories: Hopper 0.01 / 0.95, HalfCheetah -0.04 / 0.84
(their experts were TRPO policies trained far longer than this one).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, collect_demos, lfd_eval, run_lfd, write_result  # noqa: E402


def baseline_return(env_name: str, kind: str, episodes: int, seed: int) -> float:
    """Mean return of the random policy or the scripted expert on the evaluation seeds."""
    import yaml
    from omegaconf import OmegaConf

    sys.path.insert(0, str(ROOT))
    from lfd.envs.experts import RandomExpert, ScriptedExpert
    from lfd.envs.make import make_env
    from lfd.loops.base import EVAL_SEED_OFFSET
    from lfd.runs.evaluate import evaluate

    env_id = yaml.safe_load((ROOT / "conf" / "env" / f"{env_name}.yaml").read_text())["id"]
    env = make_env(OmegaConf.create({"id": env_id, "kwargs": {}, "max_episode_steps": None}))
    actor = ScriptedExpert(env_id) if kind == "scripted" else RandomExpert(env.action_space, seed)
    return float(evaluate(actor, env, episodes, seed + EVAL_SEED_OFFSET)["return_mean"])


def main() -> None:
    args = dict(a.split("=", 1) for a in sys.argv[1:])
    env = args.get("env", "halfcheetah")
    sizes = [int(x) for x in args.get("trajectories", "4,11,18,25").split(",")]
    seed, evals = int(args.get("seed", 0)), args.get("eval_episodes", "10")
    scripted = args.get("expert") == "scripted"
    expert = Path(args["expert"]) if "expert" in args and not scripted else None
    if expert is None and not scripted:
        steps = int(args.get("expert_steps", 100_000))
        expert = run_lfd(["algo=td3", f"env={env}", f"seed={seed}", f"trainer.total_steps={steps}",
                          "algo.learning_starts=10000", f"trainer.eval_every={steps // 10}", "trainer.eval_episodes=5",
                          f"trainer.checkpoint_every={steps}"], ROOT / "bench" / "experts" / env)
        print(f"trained expert {expert}")
    with tempfile.TemporaryDirectory() as tmp:
        environ = {"MINARI_DATASETS_PATH": str(Path(tmp) / "minari")}
        rand = baseline_return(env, "random", int(evals), seed)
        source = ["expert=scripted"] if scripted else ["expert=checkpoint", f"expert.path={expert}"]
        collect_demos([f"env={env}", *source, f"episodes={max(sizes)}", "success_only=false",
                       f"dataset={env}/expert-v0"], environ)
        expert_return = baseline_return(env, "scripted", int(evals), seed) if scripted \
            else lfd_eval(expert, evals, environ)["return_mean"]
        rows = {}
        for n in sizes:
            run = run_lfd(["algo=bc", f"env={env}", f"seed={seed}", f"demos={env}/expert-v0", f"demos.episodes={n}",
                           f"trainer.total_steps={args.get('bc_updates', 10000)}", f"trainer.eval_episodes={evals}",
                           "trainer.eval_every=0"], Path(tmp) / "runs", env=environ)
            ret = json.loads((run / "run.json").read_text())["final_eval"]["return_mean"]
            scaled = (ret - rand) / (expert_return - rand)
            rows[n] = {"return": ret, "scaled": scaled}
            print(f"BC {env} {n:3d} trajectories: return {ret:9.1f}  scaled {scaled:5.2f}")
    print(f"expert return {expert_return:.1f}, random {rand:.1f}")
    write_result("bc_table", {"env": env, "expert": "scripted" if scripted else str(expert), "expert_return": expert_return,
                              "random_return": rand, "rows": rows})


if __name__ == "__main__":
    main()
