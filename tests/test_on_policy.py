"""The on-policy loop (PPO, TRPO) and what it shares with the adversarial imitation runs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from conftest import final_eval, read_jsonl
from lfd.algos.actor_value import GaussianPolicy
from lfd.algos.trpo import conjugate_gradient, full_step
from lfd.data.rollout import gae
from lfd.registry import ALGORITHMS
from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

ON_POLICY = sorted(name for name, entry in ALGORITHMS.items() if entry.loop == "on_policy")
ADVERSARIAL = ("gail", "gail_trpo", "airl", "gcl")


@pytest.mark.parametrize("algo", ON_POLICY)
def test_every_on_policy_algo_runs_end_to_end(lfd, algo, tmp_path, monkeypatch):
    demos = []
    if algo in ADVERSARIAL:
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
        assert lfd("demos", "collect", "env=pendulum", "episodes=2").code == 0
        demos = ["demos=pendulum/scripted-v0"]
    result = lfd("train", f"algo={algo}", "env=pendulum", "preset=smoke", "env.num_envs=2", *demos)
    assert result.code == 0, result.err
    run = result.run_dir
    assert run.parts[-3:-1] == (algo, "pendulum")
    events = read_jsonl(run / "metrics.jsonl")
    train = [e for e in events if "sps" in e]
    # Rollouts of 64 steps x 2 envs: log lines at the first rollout end past each 100 steps.
    assert [e["step"] for e in train] == [128, 256, 384]
    assert train[-1]["updates"] == 3
    assert ("train/policy_loss" if "trpo" not in algo else "train/line_search_accepted") in train[-1]
    if algo in ADVERSARIAL:
        assert ("train/gcl_loss" if algo == "gcl" else "train/disc_loss") in train[-1]
        assert "train/reward/imitation" in train[-1]
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "done" and status["step"] == 384
    state, meta, _ = load_checkpoint(resolve_checkpoint(run))
    assert ("reward" in state) == (algo in ADVERSARIAL)


def test_gae_bootstraps_truncations_and_stops_at_terminations():
    gamma, lam = 0.9, 0.8
    reward = np.array([[1.0], [1.0], [1.0]], np.float32)
    value = np.array([[0.5], [0.4], [0.3]], np.float32)
    next_value = np.array([[0.4], [2.0], [9.0]], np.float32)  # step 1 ends by truncation: V(final obs) = 2
    terminated = np.array([[0.0], [0.0], [1.0]], np.float32)
    done = np.array([[0.0], [1.0], [1.0]], np.float32)
    adv = gae(reward, value, next_value, terminated, done, gamma, lam)
    d2 = 1.0 - 0.3  # terminated: no bootstrap
    d1 = 1.0 + gamma * 2.0 - 0.4  # truncated: bootstrap from the final observation, no lambda-sum past it
    d0 = 1.0 + gamma * 0.4 - 0.5
    assert np.allclose(adv[:, 0], [d0 + gamma * lam * d1, d1, d2])


def test_stream_gae_runs_through_episode_ends():
    """An exploration bonus's return is non-episodic (Burda et al. 2018): with lambda 1 each step's target
    is the discounted bonus of the whole stream after it, across an episode's end, plus V of where it goes on."""
    from lfd.data.rollout import stream_gae

    gamma = 0.9
    reward = np.array([[1.0], [2.0], [4.0]], np.float32)  # an episode ends after step 0: it does not matter
    value = np.array([[0.5], [0.4], [0.3]], np.float32)
    adv = stream_gae(reward, value, np.array([10.0], np.float32), gamma, 1.0)
    targets = [1 + gamma * 2 + gamma**2 * 4 + gamma**3 * 10, 2 + gamma * 4 + gamma**2 * 10, 4 + gamma * 10]
    assert np.allclose(adv[:, 0] + value[:, 0], targets)
    one_step = stream_gae(reward, value, np.array([10.0], np.float32), gamma, 0.0)  # TD(0): the next row's V
    assert np.allclose(one_step[:, 0], [1 + gamma * 0.4 - 0.5, 2 + gamma * 0.3 - 0.4, 4 + gamma * 10 - 0.3])


def test_conjugate_gradient_solves_a_positive_definite_system():
    rng = np.random.default_rng(0)
    m = rng.standard_normal((6, 6))
    a = torch.as_tensor(m @ m.T + 6 * np.eye(6), dtype=torch.float64)
    b = torch.as_tensor(rng.standard_normal(6), dtype=torch.float64)
    x = conjugate_gradient(lambda v: a @ v, b, iters=20)
    assert torch.allclose(a @ x, b, atol=1e-8)


def test_gaussian_kl_and_log_prob_match_torch_distributions():
    mean0, log_std0 = torch.randn(5, 3), torch.randn(5, 3) * 0.3
    mean1, log_std1 = torch.randn(5, 3), torch.randn(5, 3) * 0.3
    p = torch.distributions.Normal(mean0, log_std0.exp())
    q = torch.distributions.Normal(mean1, log_std1.exp())
    kl = GaussianPolicy.kl((mean0, log_std0), (mean1, log_std1))
    assert torch.allclose(kl, torch.distributions.kl_divergence(p, q).sum(-1), atol=1e-5)
    a = torch.randn(5, 3)
    assert torch.allclose(GaussianPolicy.log_prob_of((mean0, log_std0), a), p.log_prob(a).sum(-1), atol=1e-5)
    assert torch.allclose(GaussianPolicy.entropy_of((mean0, log_std0)), p.entropy().sum(-1), atol=1e-5)


def test_trpo_full_step_puts_the_quadratic_kl_at_max_kl():
    """Schulman et al. (2015), App. C: beta = sqrt(2 delta / x'Fx), so 0.5 (beta x)' F (beta x) = delta."""
    rng = np.random.default_rng(0)
    m = rng.standard_normal((5, 5))
    fisher = torch.as_tensor(m @ m.T + 0.1 * np.eye(5), dtype=torch.float64)
    x = torch.as_tensor(rng.standard_normal(5), dtype=torch.float64)
    step = full_step(x, fisher @ x, 0.01)
    assert float(0.5 * step @ fisher @ step) == pytest.approx(0.01, rel=1e-9)
    assert torch.allclose(step / step.norm(), x / x.norm())  # only the length changes


def test_trpo_update_reports_a_full_step_of_max_kl():
    """The line search only ever accepts steps inside the bound, so a logged KL <= max_kl cannot show a
    wrong full step; its predicted (quadratic) KL and its true KL can. With a small delta the two agree."""
    from omegaconf import OmegaConf

    from lfd.algos.trpo import TRPO
    from lfd.config import ModelConfig, TRPOConfig
    from lfd.data.rollout import RolloutBatch
    from lfd.models.normalizer import RunningNormalizer

    torch.manual_seed(0)
    cfg = OmegaConf.merge(OmegaConf.structured(TRPOConfig),
                          {"max_kl": 1e-4, "cg_iters": 20, "cg_damping": 1e-3, "vf_epochs": 0})
    agent = TRPO(cfg, OmegaConf.structured(ModelConfig(hidden=[16])), 3, 2, RunningNormalizer(3, enabled=False),
                 torch.device("cpu"))
    obs = torch.randn(256, 3)
    action, log_prob, value = agent.explore(obs)
    advantage = torch.randn(256)
    metrics = agent.update(RolloutBatch(obs, action, log_prob, value, advantage, advantage + value))
    assert metrics["full_step_kl_pred"] == pytest.approx(1e-4, rel=1e-3)
    assert metrics["full_step_kl"] == pytest.approx(1e-4, rel=0.25)  # the true mean KL at fraction 1
    assert metrics["line_search_accepted"] == 1.0 and metrics["kl"] <= 1e-4


def test_ppo_resume_continues_from_the_checkpoint(lfd):
    first = lfd("train", "algo=ppo", "env=cartpole", "preset=smoke")
    assert first.code == 0, first.err
    resumed = lfd("train", f"resume={first.run_dir}", "trainer.total_steps=600")
    assert resumed.code == 0, resumed.err
    status = json.loads((first.run_dir / "run.json").read_text())
    assert status["status"] == "done" and status["step"] == 640
    updates = [e["updates"] for e in read_jsonl(first.run_dir / "metrics.jsonl") if "sps" in e]
    assert updates[-1] == 10  # 5 rollouts of 64 before the resume, 5 after
    log = (first.run_dir / "train.log").read_text()  # 600 is not a whole number of rollouts: the run says so
    assert "trainer.total_steps=600 is not a whole number of rollouts (algo.n_steps x env.num_envs = 64 steps): " \
           "the run ends at step 640" in log
    assert "trainer.total_steps=320 is not" not in log  # the first run's 320 is five whole rollouts
    # No replay buffer to miss: an on-policy resume does not warn about one.
    assert "no replay buffer" not in resumed.out + resumed.err


def test_resume_judges_overrides_against_the_runs_own_algo(lfd):
    """An override of a key of the run's (non-default) algo is judged against its schema: a PPO key
    is a resume conflict, not "Key ... not in 'SACConfig'" (the default algo's)."""
    first = lfd("train", "algo=ppo", "env=cartpole", "preset=smoke")
    assert first.code == 0, first.err
    changed = lfd("train", f"resume={first.run_dir}", "algo.n_steps=32")
    assert changed.code == 2 and "SACConfig" not in changed.err
    assert "resume: algo.n_steps=32 conflicts with the run's algo.n_steps=64" in changed.err


def test_on_policy_runs_reproduce_from_the_seed(lfd, tmp_path):
    a = lfd("train", "algo=ppo", "env=pendulum", "preset=smoke", runs_root=tmp_path / "a")
    b = lfd("train", "algo=ppo", "env=pendulum", "preset=smoke", runs_root=tmp_path / "b")
    assert a.code == b.code == 0
    assert final_eval(a.run_dir)["return_mean"] == final_eval(b.run_dir)["return_mean"]


def test_ppo_learns_cartpole(lfd):
    """About 15 s: PPO on the task reward balances the pole for the full 500 steps."""
    result = lfd("train", "algo=ppo", "env=cartpole", "model=mlp_small", "trainer.total_steps=20000",
                 "trainer.eval_every=0", "trainer.eval_episodes=5", "seed=0")
    assert result.code == 0, result.err
    assert final_eval(result.run_dir)["return_mean"] >= 475
