"""Issue 15's ask: PETS' planning milliseconds per env step and model samples per second, against this
machine's matmul GFLOP/s.

    python scripts/bench/pets_model_throughput.py [envs=inverted_pendulum,pendulum,halfcheetah]
        [configs=default,small] [calls=3] [rounds=3] [baseline=<git rev>] [pairs=3]

For each env, lfd's probabilistic ensemble at its defaults (7 members, 5 elites, 3 hidden layers of
200, SiLU; lfd/dynamics/learned.py) plans with CEM (lfd/algos/pets.py) at two planner sizes:
``default`` (population 200, particles 20, horizon 25, iterations 5: PETSConfig's defaults) and
``small`` (population 100, particles 5, horizon 20, iterations 3: what scripts/bench/pets.py ran
with to keep its first CPU run short). The model is not fitted: its weights are random, and a plan's
cost does not depend on them. It measures, on one torch thread:

1. plan: the milliseconds of one ``PETS.plan(x)`` (one env step's planning: iterations x (a
   population x particles rollout of horizon steps, the rewards, the CEM refit)), the best and the
   median of ``rounds`` rounds of ``calls`` calls;
2. model samples/s: the (state, action) rows the ensemble predicts per second inside that plan
   (iterations x horizon x population x particles per plan), and the GFLOP/s that is, counting the
   ensemble's matmuls (2 x in x out per layer per row);
3. the peak: the best GFLOP/s of ``torch.baddbmm`` on the plan's own largest layer shape (5 elites x
   rows/5 x 200 @ 200 x 200) and of a plain 256x256 matmul, so ``fraction of peak`` says how much of
   a plan is matmul and how much the rest (indexing rows by elite, sampling, nonlinearities, CEM).

With ``baseline=<rev>``, the same measurement also runs on that commit's ``lfd`` (``git archive`` of
its lfd/ into bench/work/pets_model_throughput/, imported in place of this checkout's), the two sides
taking turns in fresh processes ``pairs`` times (A B A B ...: a drift in the machine's speed hits both),
and the ratio baseline / this of the median plan milliseconds is printed. Each measurement is its own
process on one thread, one at a time. A few minutes with a baseline. Run it on a quiet machine (the
result records the load average). Results go to bench/results/pets_model_throughput-*.json.

Internal mode: ``pets_model_throughput.py _measure root=<dir with lfd/> env=E config=C calls=N rounds=K``
prints one measurement as JSON.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, best_seconds, script_args, write_result  # noqa: E402

WORK = ROOT / "bench" / "work" / "pets_model_throughput"

ENV_IDS = {"inverted_pendulum": "InvertedPendulum-v5", "pendulum": "Pendulum-v1", "halfcheetah": "HalfCheetah-v5"}
CONFIGS = {"default": {"population": 200, "particles": 20, "horizon": 25, "iterations": 5},
           "small": {"population": 100, "particles": 5, "horizon": 20, "iterations": 3}}


def matmul_peak(rows: int, width: int, elites: int, calls: int, rounds: int) -> dict:
    """GFLOP/s of baddbmm on (elites, rows / elites, width) @ (elites, width, width), and of mm 256^3."""
    import torch

    per = -(-rows // elites)
    bias, x, w = torch.randn(elites, 1, width), torch.randn(elites, per, width), torch.randn(elites, width, width)
    a, b = torch.randn(256, 256), torch.randn(256, 256)
    out = {}
    for name, fn, flop in ((f"baddbmm {elites}x({per}x{width} @ {width}x{width})", lambda: torch.baddbmm(bias, x, w),
                            2 * elites * per * width * width),
                           ("mm 256x256 @ 256x256", lambda: torch.mm(a, b), 2 * 256 ** 3)):
        for _ in range(5):
            fn()
        best, _ = best_seconds(fn, calls * 20, rounds)
        out[name] = flop / best / 1e9
    return out


def row_flop(inputs: int, outputs: int, hidden: int, layers: int) -> int:
    """Multiply-add FLOPs of one member's forward on one row: 2 x in x out per layer (mean and log-variance head)."""
    sizes = [inputs] + [hidden] * layers + [2 * outputs]
    return sum(2 * a * b for a, b in zip(sizes, sizes[1:]))


def measure(env_name: str, config: str, calls: int, rounds: int) -> dict:
    import gymnasium as gym
    import numpy as np
    import torch
    from omegaconf import OmegaConf

    from lfd.algos.pets import PETS
    from lfd.config import EnsembleDynamicsConfig, PETSConfig
    from lfd.dynamics.learned import LearnedDynamics

    torch.manual_seed(0)
    env = gym.make(ENV_IDS[env_name])
    dyn_cfg = OmegaConf.structured(EnsembleDynamicsConfig)
    sizes = CONFIGS[config]
    cfg = OmegaConf.merge(OmegaConf.structured(PETSConfig), sizes)
    dynamics = LearnedDynamics(dyn_cfg, env)
    planner = PETS(cfg, dynamics)
    obs, _ = env.reset(seed=0)
    x = np.asarray(obs, dtype=np.float64)
    planner.plan(x)  # warm-up: allocator, first-call costs
    best, median = best_seconds(lambda: planner.plan(x), calls, rounds)
    rows = sizes["population"] * sizes["particles"]
    samples = sizes["iterations"] * sizes["horizon"] * rows  # (s, a) rows through the model per plan
    inputs, outputs = dynamics.state_size + dynamics.action_size, dynamics.state_size + 1
    flop = samples * row_flop(inputs, outputs, dyn_cfg.hidden, dyn_cfg.layers)
    peak = matmul_peak(rows, dyn_cfg.hidden, dyn_cfg.elites, calls, rounds)
    env.close()
    return {"env": env_name, "env_id": ENV_IDS[env_name], "config": config, **sizes,
            "model": {"members": dyn_cfg.members, "elites": dyn_cfg.elites, "hidden": dyn_cfg.hidden,
                      "layers": dyn_cfg.layers, "inputs": inputs, "outputs": outputs},
            "plan_ms_best": 1e3 * best, "plan_ms_median": 1e3 * median, "samples_per_plan": samples,
            "plan_gflop": flop / 1e9, "matmul_gflops": peak, "peak_gflops": max(peak.values())}


def with_rates(r: dict) -> dict:
    """The model's samples/s and GFLOP/s at the row's median plan time, and that against its matmul peak."""
    seconds = r["plan_ms_median"] / 1e3
    r["model_samples_per_s"] = r["samples_per_plan"] / seconds
    r["model_gflops"] = r["plan_gflop"] / seconds
    r["fraction_of_peak"] = r["model_gflops"] / r["peak_gflops"]
    return r


def measure_in_process(root: Path, env_name: str, config: str, calls: int, rounds: int) -> dict:
    """One measurement in a fresh process, importing the ``lfd`` under ``root``."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "_measure", f"root={root}", f"env={env_name}",
           f"config={config}", f"calls={calls}", f"rounds={rounds}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)  # the child puts ``root`` first on sys.path
    if proc.returncode != 0:
        sys.exit(f"pets_model_throughput: {' '.join(cmd)} failed: {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def baseline_tree(rev: str) -> Path:
    """That commit's lfd/ package, unpacked under bench/work (so its imports are the baseline's)."""
    out = WORK / f"baseline-{rev}"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", rev, "lfd"], cwd=ROOT, capture_output=True)
    if archive.returncode != 0:
        sys.exit(f"pets_model_throughput: git archive {rev} failed: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive.stdout, check=True)
    return out


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "_measure":
        a = dict(x.split("=", 1) for x in sys.argv[2:])
        sys.path.insert(0, a["root"])
        import torch

        torch.set_num_threads(1)
        print(json.dumps(measure(a["env"], a["config"], int(a["calls"]), int(a["rounds"]))))
        return
    args = {"envs": "inverted_pendulum,pendulum,halfcheetah", "configs": "default,small", "calls": "3",
            "rounds": "3", "pairs": "3"}
    args.update(script_args())
    known = set(ENV_IDS) | set(CONFIGS)
    for name in args["envs"].split(",") + args["configs"].split(","):
        if name not in known:
            sys.exit(f"pets_model_throughput: unknown env or config '{name}'; envs: {', '.join(ENV_IDS)}; "
                     f"configs: {', '.join(CONFIGS)}")
    sides = {"this": ROOT}
    if args.get("baseline"):
        sides["baseline"] = baseline_tree(args["baseline"])
    pairs = int(args["pairs"]) if len(sides) > 1 else 1
    load_before = [round(v, 2) for v in os.getloadavg()]
    rows = []
    for env_name in args["envs"].split(","):
        for config in args["configs"].split(","):
            runs = {side: [] for side in sides}
            for _ in range(pairs):  # A B A B ...
                for side, root in sides.items():
                    runs[side].append(measure_in_process(root, env_name, config, int(args["calls"]),
                                                         int(args["rounds"])))
            r = dict(runs["this"][0])
            r["plan_ms_median"] = statistics.median(x["plan_ms_median"] for x in runs["this"])
            r["plan_ms_runs"] = [round(x["plan_ms_median"], 2) for x in runs["this"]]
            r["peak_gflops"] = statistics.median(x["peak_gflops"] for x in runs["this"])
            with_rates(r)
            line = (f"{env_name:<18} {config:<8} plan {r['plan_ms_median']:8.1f} ms/step; "
                    f"{r['model_samples_per_s'] / 1e6:6.2f} M model samples/s = {r['model_gflops']:5.1f} GFLOP/s, "
                    f"{r['fraction_of_peak']:.0%} of the {r['peak_gflops']:.1f} GFLOP/s matmul peak")
            if "baseline" in runs:
                base = statistics.median(x["plan_ms_median"] for x in runs["baseline"])
                r["baseline"] = {"rev": args["baseline"], "plan_ms_median": base,
                                 "plan_ms_runs": [round(x["plan_ms_median"], 2) for x in runs["baseline"]],
                                 "speedup": base / r["plan_ms_median"]}
                line += f"; baseline {base:.1f} ms/step: {base / r['plan_ms_median']:.2f}x"
            rows.append(r)
            print(line, flush=True)
    if "baseline" in sides:
        shutil.rmtree(sides["baseline"])
    write_result("pets_model_throughput", {"args": args, "threads": 1, "load_average_before": load_before,
                                           "load_average_after": [round(v, 2) for v in os.getloadavg()],
                                           "rows": rows})


if __name__ == "__main__":
    main()
