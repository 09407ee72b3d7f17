"""DQN and DQfD: the large-margin loss, targets, exploration, and runs through the CLI."""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

from conftest import read_jsonl
from lfd.algos.dqfd import margin_loss
from lfd.algos.dqn import DQN
from lfd.config import DQNConfig, ModelConfig
from lfd.data.storage import Batch
from lfd.models.normalizer import RunningNormalizer


def test_margin_loss_is_zero_exactly_when_the_expert_action_leads_by_the_margin():
    demo = torch.ones(1)
    expert = torch.tensor([[1.0]])
    assert float(margin_loss(torch.tensor([[0.0, 0.8, 0.0]]), expert, 0.8, demo)) == 0.0  # leads by 0.8
    assert float(margin_loss(torch.tensor([[0.0, 1.5, 0.2]]), expert, 0.8, demo)) == 0.0  # by more
    assert float(margin_loss(torch.tensor([[0.0, 0.5, 0.0]]), expert, 0.8, demo)) == pytest.approx(0.3)
    assert float(margin_loss(torch.tensor([[1.0, 0.5, 0.0]]), expert, 0.8, demo)) == pytest.approx(1.3)
    # only demonstration rows count
    q = torch.tensor([[1.0, 0.5, 0.0], [5.0, 0.0, 0.0]])
    assert float(margin_loss(q, torch.tensor([[1.0], [1.0]]), 0.8, torch.tensor([1.0, 0.0]))) == pytest.approx(1.3)


def test_margin_loss_on_a_hand_made_example():
    """J_E = max_a [Q(s,a) + l(a_E,a)] - Q(s,a_E) (Hester et al. 2018), averaged over demo rows only."""
    q = torch.tensor([[1.0, 2.0, 0.0]])
    expert = torch.tensor([[0.0]])
    # max(1 + 0, 2 + 0.8, 0 + 0.8) - 1
    assert float(margin_loss(q, expert, 0.8, torch.ones(1))) == pytest.approx(1.8)
    # a_E = 0 leads by 1 > 0.8: max(3 + 0, 2 + 0.8, 0 + 0.8) - 3 = 0
    assert float(margin_loss(torch.tensor([[3.0, 2.0, 0.0]]), expert, 0.8, torch.ones(1))) == 0.0
    # rows 0 and 2 are demos (1.8 and 0.3), row 1 is not (it would add 9.8): the mean is over the demos
    q = torch.tensor([[1.0, 2.0, 0.0], [-9.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
    expert = torch.tensor([[0.0], [0.0], [1.0]])
    assert float(margin_loss(q, expert, 0.8, torch.tensor([1.0, 0.0, 1.0]))) == pytest.approx((1.8 + 0.3) / 2)
    assert float(margin_loss(q, expert, 0.8, torch.zeros(3))) == 0.0  # no demo rows: no loss


def make_dqn(**overrides):
    cfg = OmegaConf.merge(OmegaConf.structured(DQNConfig), overrides)
    return DQN(cfg, OmegaConf.structured(ModelConfig(hidden=[16, 16])), 3, 2, RunningNormalizer(3, enabled=False),
               torch.device("cpu"))


def test_double_dqn_target_uses_the_online_argmax_and_the_target_value():
    torch.manual_seed(0)
    agent = make_dqn(double=True, dueling=False)
    next_obs = torch.randn(64, 3)
    with torch.no_grad():
        for p in agent.q_target.parameters():
            p.add_(torch.randn_like(p))  # the two networks now disagree
        online, target = agent.q(next_obs), agent.q_target(next_obs)
    expected = target.gather(-1, online.argmax(-1, keepdim=True)).squeeze(-1)
    torch.testing.assert_close(agent.bootstrap(next_obs), expected)
    agent.cfg.double = False
    torch.testing.assert_close(agent.bootstrap(next_obs), target.max(-1).values)


def test_epsilon_falls_linearly_and_updates_reduce_the_td_loss():
    torch.manual_seed(0)
    agent = make_dqn(exploration_steps=100, eps_start=1.0, eps_end=0.0, lr=1e-2, target_update_every=10)
    for _ in range(50):
        agent.act(torch.zeros(1, 3))
    assert agent.epsilon == pytest.approx(0.5)
    batch = Batch(obs=torch.randn(64, 3), action=torch.randint(0, 2, (64, 1)).float(), reward=torch.randn(64),
                  next_obs=torch.randn(64, 3), terminated=torch.ones(64))  # terminal: targets are the rewards
    first = float(agent.update(batch)["td_loss"])
    for _ in range(200):
        last = float(agent.update(batch)["td_loss"])
    assert last < 0.2 * first


def test_dqn_and_dqfd_through_the_cli(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=cartpole", "episodes=2").code == 0
    dqn = lfd("train", "algo=dqn", "env=cartpole", "preset=smoke")
    assert dqn.code == 0, dqn.err
    dqfd = lfd("train", "algo=dqfd", "env=cartpole", "preset=smoke", "demos=cartpole/scripted-v0",
               runs_root=tmp_path / "dqfd")
    assert dqfd.code == 0, dqfd.err
    events = read_jsonl(dqfd.run_dir / "metrics.jsonl")
    assert events[0]["step"] == 0 and events[0]["pretrain/updates"] == 50 and events[0]["pretrain/demo_share"] == 1.0
    last = [e for e in events if "sps" in e][-1]
    # J_E is >= 0 by construction (the max includes a = a_E); what can go wrong is its absence
    assert "pretrain/margin_loss" in events[0] and "train/margin_loss" in last and "train/n_step_loss" in last
    assert lfd("eval", str(dqfd.run_dir), "episodes=2").code == 0


def test_discrete_and_continuous_mismatches(lfd, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=mountain_car", "episodes=1").code == 0
    result = lfd("train", "algo=dqn", "env=pendulum", "preset=smoke")
    assert result.code == 2 and "needs discrete actions" in result.err
    result = lfd("train", "algo=dqfd", "env=acrobot", "preset=smoke", "demos=mountain_car/scripted-v0")
    assert result.code == 2 and "observation space" in result.err
    result = lfd("train", "algo=dqfd", "env=mountain_car", "preset=smoke", "demos.collect=false")
    assert result.code == 2 and "demos=<dataset id>" in result.err


def test_dqfd_in_its_paper_form_shares_the_prioritised_pool(lfd, tmp_path, monkeypatch):
    import numpy as np

    from lfd.data import priority as priority_module
    from lfd.data.priority import PrioritizedDemoMixSampler

    built = []

    class Recorded(PrioritizedDemoMixSampler):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            built.append(self)

    monkeypatch.setattr(priority_module, "PrioritizedDemoMixSampler", Recorded)  # build_sampler imports it when called
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert lfd("demos", "collect", "env=cartpole", "episodes=2").code == 0
    result = lfd("train", "algo=dqfd", "env=cartpole", "preset=smoke", "demos=cartpole/scripted-v0",
                 "algo.replay.sampler=per_demos", "algo.demo_share=0")
    assert result.code == 0, result.err
    # Hester et al.'s priorities, not DDPGfD's: |delta| + eps_a (0.001) for agent rows, |delta| + eps_d for demos
    (sampler,) = built
    leaves = np.array([0, sampler.offset])
    sampler.update_priorities(leaves, torch.tensor([0.5, 0.5]))
    np.testing.assert_allclose(sampler.tree.leaves(leaves), np.array([0.5 + 1e-3, 0.5 + 1.0]) ** sampler.alpha)
    last = [e for e in read_jsonl(result.run_dir / "metrics.jsonl") if "sps" in e][-1]
    assert 0.0 < last["train/demo_share"] < 1.0 and 0.0 < last["train/is_weight_mean"] <= 1.0
    assert "train/margin_loss" in last  # demo rows drawn from the shared pool get J_E
