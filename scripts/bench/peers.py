"""lfd against stable-baselines3 at the same hyperparameters: env steps/s and env steps to a threshold.

    python scripts/bench/peers.py [tasks=sac_her_fetch_reach,dqn_cartpole] [seeds=0] [eval_episodes=20]

Tasks (each: lfd's run, then SB3's, alternating over seeds, one torch thread each):
  sac_her_fetch_reach  SAC+HER, FetchReach-v4, RL Zoo settings (lr 1e-3, gamma 0.95, batch 256,
                       future k=4, 1000 random steps, nets 64x64, observations normalised);
                       threshold: eval success >= 0.95; 5,000 steps, eval every 500.
  dqn_cartpole         DQN, CartPole-v1 (lfd with double=false dueling=false, which is SB3's DQN:
                       lr 5e-4, batch 256, gamma 0.99, target copy every 500 updates, eps 1 -> 0.05 over
                       10k steps, 1000 random steps, nets 64x64, Huber loss, grad clip 10);
                       threshold: eval return >= 475; 30,000 steps, eval every 2,000.
Both sides evaluate with deterministic actions on the same episode seeds (lfd's evaluation seeds).
Prints, per task, the median env steps/s and steps-to-threshold of each, and lfd / SB3 ratios.

Internal mode: `peers.py _sb3 task=<task> seed=<s> eval_episodes=<n>` prints one `SB3_RESULT {json}`.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import SB3_TAG, eval_curve, run_lfd, sb3_child_result, script_args, write_result  # noqa: E402

EVAL_SEED_OFFSET = 1_000_000  # lfd.loops.base.EVAL_SEED_OFFSET
TASKS = {
    "sac_her_fetch_reach": {"env_id": "FetchReach-v4", "steps": 5000, "eval_every": 500, "key": "eval/success",
                            "threshold": 0.95,
                            "lfd": ["algo=sac_her", "env=fetch_reach", "model=mlp_small", "algo.batch_size=256"]},
    "dqn_cartpole": {"env_id": "CartPole-v1", "steps": 30000, "eval_every": 2000, "key": "eval/return",
                     "threshold": 475.0,
                     "lfd": ["algo=dqn", "env=cartpole", "model=mlp_small", "algo.double=false", "algo.dueling=false",
                             "algo.batch_size=256", "algo.exploration_steps=10000", "algo.learning_starts=1000"]},
}


def first_at(curve, threshold):
    return next((s for s, _, v in curve if v >= threshold), None)


def lfd_once(task: str, seed: int, episodes: int, root: Path) -> dict:
    t = TASKS[task]
    run = run_lfd([*t["lfd"], f"seed={seed}", f"trainer.total_steps={t['steps']}", f"trainer.eval_every={t['eval_every']}",
                   f"trainer.eval_episodes={episodes}", f"trainer.checkpoint_every={t['steps']}"], root)
    curve = eval_curve(run, t["key"])
    wall = curve[-1][1]
    return {"curve": curve, "first": first_at(curve, t["threshold"]), "sps": t["steps"] / wall, "wall_s": wall}


def sb3_once(task: str, seed: int, episodes: int) -> dict:
    return sb3_child_result(__file__, [f"task={task}", f"seed={seed}", f"eval_episodes={episodes}"])


def sb3_child(task: str, seed: int, episodes: int) -> None:
    import gymnasium as gym
    import gymnasium_robotics
    import numpy as np
    import torch
    from stable_baselines3 import DQN, SAC, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    gym.register_envs(gymnasium_robotics)
    t = TASKS[task]
    eval_env = gym.make(t["env_id"])
    curve: list = []

    def evaluate(model, normalize) -> float:
        values = []
        for i in range(episodes):
            obs, _ = eval_env.reset(seed=seed + EVAL_SEED_OFFSET + i)
            done, total, info = False, 0.0, {}
            while not done:
                x = normalize(obs) if normalize else obs
                action, _ = model.predict(x, deterministic=True)
                # A VecNormalize'd observation carries a batch axis, so the action does too.
                action = np.asarray(action).reshape(eval_env.action_space.shape)
                obs, reward, term, trunc, info = eval_env.step(action if action.shape else int(action))
                total += float(reward)
                done = term or trunc
            values.append(float(info["is_success"]) if t["key"] == "eval/success" else total)
        return float(np.mean(values))

    class Evaluator(BaseCallback):
        def __init__(self, normalize):
            super().__init__()
            self.normalize, self.t0 = normalize, time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps % t["eval_every"] == 0:
                wall = time.perf_counter() - self.t0
                curve.append((self.num_timesteps, wall, evaluate(self.model, self.normalize)))
            return True

    if task == "sac_her_fetch_reach":
        env = VecNormalize(DummyVecEnv([lambda: gym.make(t["env_id"])]), norm_obs=True, norm_reward=False)
        model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                    replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
                    learning_rate=1e-3, gamma=0.95, batch_size=256, learning_starts=1000, train_freq=1,
                    gradient_steps=1, policy_kwargs=dict(net_arch=[64, 64]), seed=seed, device="cpu")
        callback = Evaluator(lambda o: env.normalize_obs({k: v[None] for k, v in o.items()}))
    else:
        env = DummyVecEnv([lambda: gym.make(t["env_id"])])
        model = DQN("MlpPolicy", env, learning_rate=5e-4, batch_size=256, gamma=0.99, learning_starts=1000,
                    target_update_interval=500, exploration_fraction=10000 / t["steps"], exploration_final_eps=0.05,
                    train_freq=1, gradient_steps=1, max_grad_norm=10.0, buffer_size=1_000_000,
                    policy_kwargs=dict(net_arch=[64, 64]), seed=seed, device="cpu")
        callback = Evaluator(None)
    model.learn(total_timesteps=t["steps"], callback=callback)
    print(SB3_TAG + json.dumps({"curve": curve, "first": first_at(curve, t["threshold"]),
                                "sps": t["steps"] / curve[-1][1], "wall_s": curve[-1][1]}), flush=True)


def main() -> None:
    args = script_args([a for a in sys.argv[1:] if a != "_sb3"])
    if sys.argv[1:2] == ["_sb3"]:
        sb3_child(args["task"], int(args["seed"]), int(args["eval_episodes"]))
        return
    tasks = args.get("tasks", "sac_her_fetch_reach,dqn_cartpole").split(",")
    seeds = [int(s) for s in args.get("seeds", "0").split(",")]
    episodes = int(args.get("eval_episodes", 20))
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for task in tasks:
            runs = {"lfd": [], "sb3": []}
            for seed in seeds:  # alternate, so a slow spell on the machine hits both
                runs["lfd"].append(lfd_once(task, seed, episodes, Path(tmp)))
                runs["sb3"].append(sb3_once(task, seed, episodes))
            summary = {}
            for side, rs in runs.items():
                firsts = [r["first"] for r in rs]
                summary[side] = {"sps_median": statistics.median(r["sps"] for r in rs), "first": firsts,
                                 "first_median": statistics.median(firsts) if None not in firsts else None,
                                 "curves": [r["curve"] for r in rs]}
            sps_ratio = summary["lfd"]["sps_median"] / summary["sb3"]["sps_median"]
            a, b = summary["lfd"]["first_median"], summary["sb3"]["first_median"]
            steps_ratio = a / b if a and b else None
            summary.update(sps_ratio=sps_ratio, steps_to_threshold_ratio=steps_ratio, threshold=TASKS[task]["threshold"])
            results[task] = summary
            print(f"{task}: env steps/s lfd {summary['lfd']['sps_median']:.0f} vs SB3 {summary['sb3']['sps_median']:.0f} "
                  f"(ratio {sps_ratio:.2f}); steps to {TASKS[task]['key']} >= {TASKS[task]['threshold']}: "
                  f"lfd {summary['lfd']['first']} vs SB3 {summary['sb3']['first']}"
                  + (f" (ratio {steps_ratio:.2f})" if steps_ratio else ""), flush=True)
    write_result("peers", {"seeds": seeds, "eval_episodes": episodes, "results": results})


if __name__ == "__main__":
    main()
