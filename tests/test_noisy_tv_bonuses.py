"""The noisy-TV probe (issue 16): which bonuses a channel of pure noise attracts.

A random policy plays MountainCar with ``env.noisy_tv=action`` (its fourth action turns the TV on),
each bonus learns on that stream, and we compare its raw bonus on held-out TV-on transitions with
TV-off ones. ICM's forward-model error cannot fall on noise it cannot predict, so it is drawn to
the TV most; RND's predictor learns the fixed random target over the noise's bounded range, so it
is drawn less; the disagreement of an ensemble vanishes where every member has learned the same
(unpredictable) mean, and episodic curiosity's comparator learns that noise frames are reachable
within k steps of each other, so neither prefers the TV. The ordering needs training: after a
third of these updates RND still prefers the TV as much as ICM does (both about 22x). Measured at
these seeds and sizes: ICM 71x, RND 19x, counts 4x, disagreement 1.35x, episodic 0.89x.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from lfd.config import IntrinsicConfig
from lfd.envs.noisy_tv import NoisyTV
from lfd.rewards.intrinsic import BONUSES
from lfd.rewards.intrinsic.term import IntrinsicTerm

STEPS, HELD_OUT, STATE_DIM, ACTIONS = 6000, 2000, 6, 4  # MountainCar's 2 + 4 TV channels; 3 actions + the TV's


@pytest.fixture(scope="module")
def stream():
    env = NoisyTV(gym.make("MountainCar-v0"), "action", 4)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    rows = {"obs": [], "next_obs": [], "action": [], "tv": [], "done": []}
    for _ in range(STEPS):
        action = int(rng.integers(0, ACTIONS))
        next_obs, _, terminated, truncated, info = env.step(action)
        for key, value in (("obs", obs), ("next_obs", next_obs), ("action", [action]), ("tv", info["tv_on"]),
                           ("done", terminated or truncated)):
            rows[key].append(value)
        obs = env.reset()[0] if terminated or truncated else next_obs
    out = {k: np.array(v) for k, v in rows.items()}
    assert 0.2 < out["tv"].mean() < 0.3  # one action in four turns the TV on
    return out


def tensors(stream, index) -> dict:
    return {"obs": torch.tensor(stream["obs"][index], dtype=torch.float32),
            "next_obs": torch.tensor(stream["next_obs"][index], dtype=torch.float32),
            "action": torch.tensor(stream["action"][index], dtype=torch.float32),
            "terminated": torch.zeros(len(index))}


def tv_preference(name: str, stream) -> float:
    """Mean raw bonus on held-out TV-on transitions over the mean on TV-off ones."""
    icfg = OmegaConf.structured(IntrinsicConfig())
    bonus = BONUSES[name](getattr(icfg, name), icfg, STATE_DIM, ACTIONS, True, torch.device("cpu"), 0)
    held_out = np.arange(STEPS - HELD_OUT, STEPS)
    if name == "episodic":  # its bonus is the memory's verdict at the visit: step through the stream
        scores = []
        for t in range(STEPS):
            rows = tensors(stream, np.array([t]))
            bonus.observe(rows, stream["done"][t:t + 1])
            scores.append(float(bonus.reward(rows)[0]))
            if t % 50 == 49 and t > 500:
                for _ in range(10):
                    bonus.update(rows)
        raw = np.array(scores)[held_out]
    else:
        term = IntrinsicTerm(bonus, icfg, 1, STATE_DIM, torch.device("cpu"), 0)
        for chunk in np.array_split(np.arange(STEPS - HELD_OUT), 20):  # whitening statistics and counts
            bonus.observe(tensors(stream, chunk), stream["done"][chunk])
        term._train(term.states(tensors(stream, np.arange(STEPS - HELD_OUT))), 1000)
        raw = bonus.reward(tensors(stream, held_out)).numpy()
    tv = stream["tv"][held_out]
    return float(raw[tv].mean() / raw[~tv].mean())


def test_the_prediction_error_bonus_is_drawn_to_the_noisy_tv_more_than_rnd(stream):
    icm, rnd = tv_preference("icm", stream), tv_preference("rnd", stream)
    assert icm > 20  # ICM scores noise far above the task's own transitions, however long it trains
    assert rnd < icm / 2  # RND's predictor learns the target over the noise's range


def test_episodic_curiosity_and_disagreement_do_not_prefer_the_noisy_tv(stream):
    assert tv_preference("episodic", stream) < 1.5
    assert tv_preference("disagreement", stream) < 2.0
