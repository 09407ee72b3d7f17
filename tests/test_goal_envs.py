"""Goal envs other than Fetch: HER refuses a compute_reward that reads info, the input normaliser
sees HER's relabelled goals, and nested dict observations are flattened (no HER)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from lfd.envs.make import EnvSpec, make_env, register_robotics
from lfd.errors import LfdError
from omegaconf import OmegaConf


class PointGoalEnv(gym.Env):
    """A point on a plane moved by the action (0.1 per unit), 20 steps, goal far away at about
    (5, 5): achieved goals stay near the origin, so statistics of desired and achieved goals differ.
    ``reward_uses_info`` makes compute_reward read ``info["scale"]`` (as some goal envs read info)."""

    metadata = {"render_modes": []}

    def __init__(self, reward_uses_info: bool = False, nested: bool = False, render_mode=None):
        self.reward_uses_info, self.nested, self.render_mode = reward_uses_info, nested, render_mode
        box = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)
        goal = gym.spaces.Dict({"xy": box}) if nested else box
        self.observation_space = gym.spaces.Dict({"observation": box, "achieved_goal": goal, "desired_goal": goal})
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def _obs(self):
        ach, des = self.pos.copy(), self.goal.copy()
        if self.nested:
            ach, des = {"xy": ach}, {"xy": des}
        return {"observation": self.pos.copy(), "achieved_goal": ach, "desired_goal": des}

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = np.zeros(2)
        self.goal = 5.0 + self.np_random.uniform(-0.5, 0.5, 2)
        return self._obs(), {}

    def step(self, action):
        self.pos = self.pos + 0.1 * np.clip(action, -1.0, 1.0)
        info = {"scale": 2.0}
        if self.nested:
            reward = -float(np.linalg.norm(self.pos - self.goal))
        else:
            reward = float(self.compute_reward(self.pos, self.goal, info))
        return self._obs(), reward, False, False, info

    def compute_reward(self, achieved, desired, info):
        dist = np.linalg.norm(np.asarray(achieved) - np.asarray(desired), axis=-1)
        scale = info["scale"] if self.reward_uses_info else 1.0
        return -scale * (dist > 0.05).astype(np.float32)


IDS = {"LfdTestPointGoal-v0": {}, "LfdTestInfoRewardGoal-v0": {"reward_uses_info": True},
       "LfdTestNestedGoal-v0": {"nested": True}}


@pytest.fixture(autouse=True)
def registered():
    for env_id, kwargs in IDS.items():
        gym.register(id=env_id, entry_point=PointGoalEnv, max_episode_steps=20, kwargs=kwargs)
    yield
    for env_id in IDS:
        gym.registry.pop(env_id, None)


def one_line_error(result) -> str:
    assert result.code == 2, (result.code, result.err[-2000:])
    assert "Traceback" not in result.err
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1, result.err
    return lines[0]


# ------------------------------------------------------------------- task: HER and info
def test_her_refuses_a_goal_env_whose_compute_reward_reads_info(lfd):
    result = lfd("train", "algo=sac_her", "env=gym", "env.id=LfdTestInfoRewardGoal-v0", "preset=smoke")
    line = one_line_error(result)
    assert "LfdTestInfoRewardGoal-v0" in line and "empty info" in line and "without HER" in line


def test_her_probe_passes_fetch_and_info_free_goal_envs():
    from lfd.data.samplers import check_reward_ignores_info

    register_robotics()
    for env_id in ("FetchReach-v4", "LfdTestPointGoal-v0"):
        env = gym.make(env_id)
        check_reward_ignores_info(env)  # no error
        env.close()
    env = gym.make("LfdTestInfoRewardGoal-v0")
    with pytest.raises(LfdError, match="empty info"):
        check_reward_ignores_info(env)


def test_her_probe_refuses_a_reward_that_changes_with_info():
    """Not only a KeyError: an info-dependent value (here a scale the env sets to 2) is refused too."""
    from lfd.data.samplers import check_reward_ignores_info

    class Lenient(PointGoalEnv):
        def compute_reward(self, achieved, desired, info):
            dist = np.linalg.norm(np.asarray(achieved) - np.asarray(desired), axis=-1)
            return -info.get("scale", 1.0) * (dist > 0.05)

    with pytest.raises(LfdError, match="empty info"):
        check_reward_ignores_info(gym.wrappers.TimeLimit(Lenient(), 20))


# --------------------------------------------------------- task: normalising relabelled goals
def her_run_state(lfd, *extra):
    """A smoke SAC+HER run on the point-goal env with normalisation: its last checkpoint's
    normaliser statistics and replay buffer."""
    result = lfd("train", "algo=sac_her", "env=gym", "env.id=LfdTestPointGoal-v0", "preset=smoke",
                 "env.normalize_obs=true", "trainer.save_replay=true", *extra)
    assert result.code == 0, result.err[-3000:]
    root = result.run_dir / "checkpoints"
    ckpt = root / (root / "latest").read_text().strip()
    return torch.load(ckpt / "state.pt", weights_only=True)["normalizer"], torch.load(ckpt / "replay.pt", weights_only=True)


def test_her_normaliser_sees_relabelled_goals(lfd):
    """The HER baselines normalise the goals the critic sees, i.e. after relabelling: with k = 4
    about 4/5 of them are achieved goals. Here desired goals sit near (5, 5) and achieved goals
    near the origin, so the goal columns' mean tells which ones were counted."""
    norm, replay = her_run_state(lfd, "algo.replay.her_k=4")
    ended = replay["ep_end"].numpy()[:, 0] >= 0  # the normaliser counts finished episodes only
    desired = replay["desired_goal"].numpy()[ended, 0].mean(0)
    achieved = replay["next_achieved_goal"].numpy()[ended, 0].mean(0)
    goal_mean = norm["mean"].numpy()[-2:]
    assert float(norm["count"]) == ended.sum()  # each stored row of a finished episode once
    expected = desired / 5 + achieved * 4 / 5  # HER's mix: 1/(k+1) real goals, k/(k+1) achieved ones
    np.testing.assert_allclose(goal_mean, expected, atol=0.3)
    assert np.all(goal_mean < desired - 2.0)  # not the desired goals' statistics (the old behaviour)
    obs_mean = norm["mean"].numpy()[:2]  # the observation columns still see every stored row
    np.testing.assert_allclose(obs_mean, replay["obs"].numpy()[ended, 0].mean(0), atol=1e-6)


def test_her_normaliser_update_can_be_switched_off(lfd):
    """env.normalize_relabelled_goals=false keeps the per-step update with the episode's desired goal."""
    norm, replay = her_run_state(lfd, "env.normalize_relabelled_goals=false")
    np.testing.assert_allclose(norm["mean"].numpy()[-2:], replay["desired_goal"].numpy()[:, 0].mean(0), atol=1e-5)


# ------------------------------------------------------------- task: nested dict observations
def test_nested_goal_dicts_are_flattened_not_goal_spaces():
    env = make_env(OmegaConf.create({"id": "LfdTestNestedGoal-v0", "kwargs": {}, "max_episode_steps": None}))
    spec = EnvSpec.of(env)  # crashed before: obs_space["desired_goal"].shape is None for a Dict
    assert not spec.goal and spec.goal_dim == 0 and spec.obs_dim == 6  # observation, achieved, desired: 2 each
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6,)
    env.close()


def test_sac_runs_on_a_nested_dict_env_and_her_is_one_line(lfd):
    result = lfd("train", "algo=sac", "env=gym", "env.id=LfdTestNestedGoal-v0", "preset=smoke")
    assert result.code == 0, result.err[-3000:]
    assert json.loads((result.run_dir / "run.json").read_text())["status"] == "done"
    line = one_line_error(lfd("train", "algo=sac_her", "env=gym", "env.id=LfdTestNestedGoal-v0", "preset=smoke"))
    assert "goal-conditioned" in line
