"""Learned dynamics models judged by open-loop k-step prediction: the graph network (dynamics=gn,
Sanchez-Gonzalez et al. 2018) against PETS' probabilistic ensemble and one MLP (Chua et al. 2018).

    python scripts/bench/dynamics_kstep.py [envs=HalfCheetah-v5,Swimmer-v5] [mass=1.5] [train_segments=100]
        [test_segments=40] [segment=25] [seeds=0,1,2] [ks=1,5,20] [epochs=] [train_mass=<low>:<high>]

Per env and seed: random-action segments of ``segment`` steps from reset states (the unwrapped env,
scripts/bench/residual_physics.py's collector), ``train_segments`` of them on the env as shipped to fit
every model on (the same rows), and ``test_segments`` held out twice: on the env as shipped and on a
copy with every body's mass times ``mass`` (the same resets and actions). All models work in the same
state, x = (qpos, qvel) (the observation made that state: exclude_current_positions_from_observation=
False), so one error serves them all: the open-loop MSE after k steps from every window of the held-out
segments, each dimension divided by its standard deviation in the training data, mean over dimensions
(``raw`` in the result file: the same without the division). Models: conf defaults (``epochs=`` caps
every model's epochs, for a smoke run); the ensemble by its elites' mean. On the heavier env every model
is the one fitted on the nominal data; ``gn`` there reads the heavier masses from the env's model (its
static node features: a gn built on that env with the fitted weights loaded), and ``gn-nominal-masses``
is the same network given the nominal masses, so the difference between the two is what the mass
inputs buy. Reported: mean [min, max] over seeds.

``train_mass=low:high`` trains as Sanchez-Gonzalez et al. do for generalisation: every training
segment comes from its own copy of the env with every body's mass times a factor drawn uniformly
from [low, high] (seeded), the gn is told each row's masses (GraphNetworkDynamics.fit's params)
and the ensemble and mlp get the same rows without them; the tests are as above (the file is then
named dynamics_kstep-train_mass).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from common import script_args, write_result  # noqa: E402
from residual_physics import collect, k_step_mse, make_env  # noqa: E402

from lfd.config import EnsembleDynamicsConfig, GNDynamicsConfig, MLPDynamicsConfig  # noqa: E402
from lfd.dynamics import build_dynamics  # noqa: E402
from lfd.dynamics_eval import predictor  # noqa: E402

DEFAULTS = {"envs": "HalfCheetah-v5,Swimmer-v5", "mass": "1.5", "train_segments": "100", "test_segments": "40",
            "segment": "25", "seeds": "0,1,2", "ks": "1,5,20", "epochs": "", "train_mass": ""}
MODELS = {"gn": GNDynamicsConfig, "ensemble": EnsembleDynamicsConfig, "mlp": MLPDynamicsConfig}
ROWS = ("gn", "gn-nominal-masses", "ensemble", "mlp")  # gn-nominal-masses: the heavier env only
TESTS = ("nominal", "heavy")


def training_segments(env_id: str, nominal, args: dict, seed: int):
    """Training segments (S, T + 1, n), their actions (S, T, m), and each segment's body masses (S, nbody)
    (None when all come from the env as shipped)."""
    count, length = int(args["train_segments"]), int(args["segment"])
    if not args["train_mass"]:
        return (*collect(nominal, count, length, seed), None)
    low, high = (float(v) for v in args["train_mass"].split(":"))
    factors = np.random.default_rng(seed).uniform(low, high, count)
    parts = [collect(make_env(env_id, float(f)), 1, length, seed * 1000 + i) for i, f in enumerate(factors)]
    masses = nominal.unwrapped.model.body_mass[None] * factors[:, None]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]), masses


def one_seed(env_id: str, args: dict, seed: int) -> dict:
    nominal, heavy = make_env(env_id, 1.0), make_env(env_id, float(args["mass"]))
    length, held = int(args["segment"]), int(args["test_segments"])
    train_s, train_a, train_mass = training_segments(env_id, nominal, args, seed)
    tests = {"nominal": collect(nominal, held, length, 10_000 + seed), "heavy": collect(heavy, held, length, 10_000 + seed)}
    n = train_s.shape[-1]
    x, u, x_next = train_s[:, :-1].reshape(-1, n), train_a.reshape(-1, train_a.shape[-1]), train_s[:, 1:].reshape(-1, n)
    scale = np.maximum(train_s.reshape(-1, n).std(0), 1e-6)
    overrides = {"epochs": int(args["epochs"])} if args["epochs"] else {}
    predictors, fit_s, fits = {}, {}, {}
    for name, schema in MODELS.items():
        torch.manual_seed(seed)
        model = build_dynamics(schema(**overrides), nominal)
        start = time.perf_counter()
        told = {"params": np.repeat(train_mass, length, 0)} if name == "gn" and train_mass is not None else {}
        fits[name] = model.fit(x, u, np.zeros(len(x)), x_next, **told)
        fit_s[name] = time.perf_counter() - start
        predictors[name] = {"nominal": predictor(model), "heavy": predictor(model)}
        if name == "gn":  # the same weights on the heavier env's graph: it sees the new masses
            on_heavy = build_dynamics(schema(**overrides), heavy)
            on_heavy.load_state_dict(model.state_dict())
            predictors["gn"]["heavy"] = predictor(on_heavy)
            predictors["gn-nominal-masses"] = {"heavy": predictor(model)}
    ks = [int(k) for k in args["ks"].split(",")]
    errors = {name: {test: {k: {"norm": k_step_mse(p, *tests[test], k, scale), "raw": k_step_mse(p, *tests[test], k)}
                            for k in ks} for test, p in by_test.items()} for name, by_test in predictors.items()}
    return {"errors": errors, "fit_s": fit_s, "fit": fits, "train_rows": len(x), "state_size": n}


def main(argv: list[str]) -> None:
    args = dict(DEFAULTS, **script_args(argv))
    torch.set_num_threads(1)
    seeds = [int(s) for s in args["seeds"].split(",")]
    ks = [int(k) for k in args["ks"].split(",")]
    table, runs = {}, {}
    for env_id in args["envs"].split(","):
        runs[env_id] = {seed: one_seed(env_id, args, seed) for seed in seeds}
        first = runs[env_id][seeds[0]]
        print(f"{env_id}: {first['train_rows']} training transitions, state (qpos, qvel) of {first['state_size']}, "
              f"seeds {seeds}: held-out k-step MSE per dimension / its training std^2 (mean [min, max] over seeds); "
              f"nominal | masses x{args['mass']}")
        table[env_id] = {}
        for name in ROWS:
            table[env_id][name], cells = {}, []
            for test in TESTS:
                if test not in first["errors"][name]:  # gn-nominal-masses: the heavier env only
                    cells += [f"k={k}: -" for k in ks] + ["|"]
                    continue
                table[env_id][name][test] = {}
                for k in ks:
                    values = [runs[env_id][s]["errors"][name][test][k]["norm"] for s in seeds]
                    table[env_id][name][test][k] = {"mean": statistics.mean(values), "min": min(values),
                                                    "max": max(values)}
                    cells.append(f"k={k}: {statistics.mean(values):.3g} [{min(values):.3g}, {max(values):.3g}]")
                cells.append("|")
            fit = (f"  (fit {statistics.mean(runs[env_id][s]['fit_s'][name] for s in seeds):.1f}s)"
                   if name in MODELS else "")
            print(f"  {name:18s} " + "  ".join(cells[:-1]) + fit)
    name = "dynamics_kstep-train_mass" if args["train_mass"] else "dynamics_kstep"
    write_result(name, {"args": args, "table": table, "runs": runs})


if __name__ == "__main__":
    main(sys.argv[1:])
