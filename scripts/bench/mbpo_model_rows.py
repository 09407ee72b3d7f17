"""How far MBPO's model rows are from the real ones (issue 15): a finished `algo=mbpo` run's model, one step
from its own real replay rows, against what the env did.

    python scripts/bench/mbpo_model_rows.py run=<mbpo run dir> [rows=3000] [seed=0] [name=mbpo_model_rows]

For the first ``rows`` real transitions of the run's final checkpoint, the model predicts s' three ways:
sampled as MBPO's rollouts sample it (each row a random elite, s' and r drawn from its Gaussian), and as
the elites' mean. Printed and written to bench/results/<name>-*.json:
- per state dimension, the mean |s'_model - s'_real| (sampled, elite mean) beside the spread of s';
- the reward: real, sampled, and the model's mean reward on the rows where the episode really ended;
- terminations (lfd's known termination function on the predicted s'): the share of rows, and the share
  where it disagrees with what the env did. A row terminated by mistake has a TD target of r instead of
  r + gamma Q', an error of about Q: at Q ~ 30 a disagreement rate p adds about 900 p to each critic's
  squared TD error.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, portable, run_name, script_args, write_result  # noqa: E402


def main() -> None:
    args = script_args()
    if "run" not in args:
        raise SystemExit("usage: mbpo_model_rows.py run=<an algo=mbpo run directory> [rows=3000] [seed=0]")
    sys.path.insert(0, str(ROOT))
    import gymnasium as gym
    import torch

    from lfd.algos.mbpo import termination_for
    from lfd.config import from_saved
    from lfd.dynamics import build_dynamics
    from lfd.runs.checkpoint import load_checkpoint, read_meta, resolve_checkpoint

    torch.set_num_threads(1)
    run = Path(args["run"])
    ckpt = resolve_checkpoint(run)
    state, _, replay = load_checkpoint(ckpt, with_replay=True)
    cfg = from_saved(read_meta(ckpt)["config"])
    if cfg.algo.name != "mbpo" or replay is None:
        raise SystemExit(f"{run}: needs an algo=mbpo run whose checkpoint holds its replay")
    model = build_dynamics(cfg.dynamics, gym.make(cfg.env.id, **dict(cfg.env.kwargs)))
    model.load_state_dict(state["model"])
    done_fn, _ = termination_for(cfg.algo.termination, model.env_id, model.env_kwargs)
    n = min(int(args.get("rows", 3000)), replay["obs"].shape[0])
    obs, action, next_obs = (replay[k][:n, 0].float() for k in ("obs", "action", "next_obs"))
    reward, terminated = replay["reward"][:n, 0].float(), replay["terminated"][:n, 0].float()
    generator = torch.Generator().manual_seed(int(args.get("seed", 0)))
    with torch.no_grad():
        sampled, sampled_reward = model.propagate(obs, action, model.new_assignment(n, generator), generator,
                                                  sample_reward=True)
        mean = model.predict_mean(obs, action)
    mean_state, mean_reward = mean[:, :-1], mean[:, -1]
    trained_by = portable(json.loads((run / "run.json").read_text()).get("command", "?"))  # how the run was made
    result = {"run": run_name(run), "run_command": trained_by, "checkpoint_step": read_meta(ckpt).get("step"),
              "rows": n, "next_obs_std": next_obs.std(0).tolist(),
              "abs_error_sampled": (sampled - next_obs).abs().mean(0).tolist(),
              "abs_error_elite_mean": (mean_state - next_obs).abs().mean(0).tolist(),
              "reward_real_mean": float(reward.mean()), "reward_sampled_mean": float(sampled_reward.mean()),
              "reward_sampled_std": float(sampled_reward.std()),
              "model_reward_at_real_terminations": float(mean_reward[terminated > 0].mean())
              if (terminated > 0).any() else None,
              "real_termination_rate": float(terminated.mean())}
    if done_fn is not None:
        on_sampled, on_mean = done_fn(sampled).float(), done_fn(mean_state).float()
        result.update(termination_rate_sampled=float(on_sampled.mean()), termination_rate_mean=float(on_mean.mean()),
                      termination_mismatch_sampled=float((on_sampled != terminated).float().mean()),
                      termination_mismatch_mean=float((on_mean != terminated).float().mean()))
    for key, value in result.items():
        print(f"{key}: {[round(v, 4) for v in value] if isinstance(value, list) else value}")
    write_result(args.get("name", "mbpo_model_rows"), {"command_args": args, **result})


if __name__ == "__main__":
    main()
