"""The GAIL paper's behaviour-cloning table with an expert trained by lfd itself.

    python scripts/bench/bc_table.py [env=halfcheetah] [trajectories=4,11,18,25] [expert=<run dir>]
        [expert_steps=100000] [bc_updates=10000] [eval_episodes=10] [seed=0]

Without expert=, it first trains TD3 for expert_steps (kept under bench/experts/<env>/, so the
table can be rebuilt from the same expert by passing expert=). It then collects max(trajectories)
expert episodes as a Minari dataset, runs BC (Gaussian, maximum likelihood) on each subset, and
reports scaled return (0 = random policy, 1 = the expert's own return on these seeds).
Ho & Ermon (2016) report BC at 4 / 25 trajectories: Hopper 0.01 / 0.95, HalfCheetah -0.04 / 0.84
(their experts were TRPO policies trained far longer than this one).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, run_lfd, write_result  # noqa: E402


def lfd_eval(path: Path, episodes: str, environ: dict) -> dict:
    out = subprocess.run([sys.executable, "-m", "cli.main", "eval", str(path), f"episodes={episodes}"], cwd=ROOT,
                         capture_output=True, text=True, env={**os.environ, **environ})
    if out.returncode != 0:
        raise SystemExit(out.stderr)
    return json.loads((path / "eval.json").read_text())


def random_return(env_name: str, episodes: int, seed: int) -> float:
    import yaml

    sys.path.insert(0, str(ROOT))
    from lfd.envs.experts import RandomExpert
    from lfd.envs.make import make_env
    from lfd.loops.off_policy import EVAL_SEED_OFFSET
    from lfd.runs.evaluate import evaluate

    env_cfg = yaml.safe_load((ROOT / "conf" / "env" / f"{env_name}.yaml").read_text())
    from omegaconf import OmegaConf

    env = make_env(OmegaConf.create({"id": env_cfg["id"], "kwargs": {}, "max_episode_steps": None}))
    return float(evaluate(RandomExpert(env.action_space, seed), env, episodes, seed + EVAL_SEED_OFFSET)["return_mean"])


def main() -> None:
    args = dict(a.split("=", 1) for a in sys.argv[1:])
    env = args.get("env", "halfcheetah")
    sizes = [int(x) for x in args.get("trajectories", "4,11,18,25").split(",")]
    seed, evals = int(args.get("seed", 0)), args.get("eval_episodes", "10")
    expert = Path(args["expert"]) if "expert" in args else None
    if expert is None:
        steps = int(args.get("expert_steps", 100_000))
        expert = run_lfd(["algo=td3", f"env={env}", f"seed={seed}", f"trainer.total_steps={steps}",
                          "algo.learning_starts=10000", f"trainer.eval_every={steps // 10}", "trainer.eval_episodes=5",
                          f"trainer.checkpoint_every={steps}"], ROOT / "bench" / "experts" / env)
        print(f"trained expert {expert}")
    with tempfile.TemporaryDirectory() as tmp:
        environ = {"MINARI_DATASETS_PATH": str(Path(tmp) / "minari")}
        expert_eval = lfd_eval(expert, evals, environ)
        rand = random_return(env, int(evals), seed)
        out = subprocess.run([sys.executable, "-m", "cli.main", "demos", "collect", f"env={env}", "expert=checkpoint",
                              f"expert.path={expert}", f"episodes={max(sizes)}", "success_only=false"], cwd=ROOT,
                             capture_output=True, text=True, env={**os.environ, **environ})
        if out.returncode != 0:
            raise SystemExit(out.stderr)
        rows = {}
        for n in sizes:
            run = run_lfd(["algo=bc", f"env={env}", f"seed={seed}", f"demos={env}/checkpoint-v0", f"demos.episodes={n}",
                           f"algo.max_updates={args.get('bc_updates', 10000)}", f"trainer.eval_episodes={evals}",
                           "algo.eval_every=0"], Path(tmp) / "runs", env=environ)
            ret = json.loads((run / "run.json").read_text())["final_eval"]["return_mean"]
            scaled = (ret - rand) / (expert_eval["return_mean"] - rand)
            rows[n] = {"return": ret, "scaled": scaled}
            print(f"BC {env} {n:3d} trajectories: return {ret:9.1f}  scaled {scaled:5.2f}")
    print(f"expert return {expert_eval['return_mean']:.1f}, random {rand:.1f}")
    write_result("bc_table", {"env": env, "expert": str(expert), "expert_return": expert_eval["return_mean"],
                              "random_return": rand, "rows": rows})


if __name__ == "__main__":
    main()
