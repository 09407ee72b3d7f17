"""What the off-policy loop writes to replay, checked against the env itself.

A short DQN run on CartPole with a 15-step TimeLimit has both kinds of episode end: poles that
fall (terminated) and episodes cut at 15 steps (truncated). The run's replay (saved with
``trainer.save_replay=true``) is then replayed action by action in fresh envs seeded as the loop
seeds them (vector env copy i resets with ``seed + i * ENV_SEED_SPREAD``, later episodes autoreset unseeded), so
every stored observation, flag and episode bound can be compared with what the env produced.
Bootstrapping must stop only at real terminations (Pardo et al. 2018, "Time limits in
reinforcement learning"), and the last transition's next observation must be the final one, not
the next episode's reset observation (same-step autoreset puts that one in ``next_obs``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from lfd.loops.base import ENV_SEED_SPREAD

LIMIT = 15


@pytest.mark.parametrize("num_envs", [1, 3])
def test_replay_matches_what_the_env_produced(lfd, num_envs):
    result = lfd("train", "algo=dqn", "env=cartpole", "preset=smoke", "seed=3", f"env.num_envs={num_envs}",
                 f"env.max_episode_steps={LIMIT}", "trainer.save_replay=true")
    assert result.code == 0, result.err[-3000:]
    root = result.run_dir / "checkpoints"
    replay = torch.load(root / (root / "latest").read_text().strip() / "replay.pt", weights_only=True)
    rows = int(replay["rows_written"])
    assert rows == 300 // num_envs and replay["obs"].shape[:2] == (rows, num_envs)  # no wrap-around here
    obs, next_obs = replay["obs"].numpy(), replay["next_obs"].numpy()
    action, terminated = replay["action"].numpy(), replay["terminated"].numpy()
    ep_start, ep_end = replay["ep_start"].numpy(), replay["ep_end"].numpy()

    kinds = {"terminated": 0, "truncated": 0}
    for i in range(num_envs):
        env = gym.make("CartPole-v1", max_episode_steps=LIMIT)
        o, _ = env.reset(seed=3 + i * ENV_SEED_SPREAD)
        start = 0
        for r in range(rows):
            np.testing.assert_array_equal(obs[r, i], o, err_msg=f"env {i} row {r}: stored obs")
            o2, _, term, trunc, _ = env.step(int(action[r, i, 0]))
            # the true next observation, also at the end of an episode (never the reset one)
            np.testing.assert_array_equal(next_obs[r, i], o2, err_msg=f"env {i} row {r}: stored next_obs")
            assert terminated[r, i] == float(term), (i, r, term, trunc)  # truncation is not termination
            assert ep_start[r, i] == start, (i, r)
            if term or trunc:
                kinds["terminated" if term else "truncated"] += 1
                # every row of the episode knows where it ends (exclusive, in unwrapped rows)
                np.testing.assert_array_equal(ep_end[start:r + 1, i], r + 1)
                start = r + 1
                o, _ = env.reset()
            else:
                o = o2
        assert np.all(ep_end[start:, i] == -1)  # the episode still running at the end has no end yet
        env.close()
    # both kinds of end occurred, so the checks above covered both
    assert kinds["terminated"] >= 2 and kinds["truncated"] >= 2, kinds
