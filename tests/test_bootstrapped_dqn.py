"""Bootstrapped DQN: heads, bootstrap masks, a head per episode, the vote, resume, a run that learns."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from conftest import read_jsonl
from lfd.algos.bootstrapped_dqn import BootstrappedDQN, bootstrap_masks
from lfd.config import BootstrappedDQNConfig, ModelConfig
from lfd.data.storage import Batch, ReplayStorage
from lfd.data.samplers import UniformSampler
from lfd.models.normalizer import RunningNormalizer

OBS, ACTIONS = 3, 2


def make_agent(seed=0, **overrides):
    torch.manual_seed(seed)
    cfg = OmegaConf.merge(OmegaConf.structured(BootstrappedDQNConfig), overrides)
    return BootstrappedDQN(cfg, OmegaConf.structured(ModelConfig(hidden=[16, 16])), OBS, ACTIONS,
                           RunningNormalizer(OBS, enabled=False), torch.device("cpu"))


def random_batch(n=64, rows=None):
    rows = np.arange(n) if rows is None else rows
    return Batch(obs=torch.randn(n, OBS), action=torch.randint(0, ACTIONS, (n, 1)).float(), reward=torch.randn(n),
                 next_obs=torch.randn(n, OBS), terminated=torch.zeros(n), index=np.stack([rows, np.zeros(n, int)]))


def test_heads_shapes_and_the_target_is_a_copy_of_the_whole_network():
    agent = make_agent(heads=4, dueling=False)
    q = agent.q(torch.randn(5, OBS))
    assert q.shape == (5, 4, ACTIONS)
    assert agent.bootstrap(torch.randn(5, OBS)).shape == (5, 4)
    assert agent.q_target.state_dict().keys() == agent.q.state_dict().keys()
    for a, b in zip(agent.q.parameters(), agent.q_target.parameters()):
        assert torch.equal(a, b)
    assert make_agent(heads=4, dueling=True).q(torch.randn(5, OBS)).shape == (5, 4, ACTIONS)
    agent.episodes_ended(np.ones(3, bool))
    assert agent.act(torch.randn(3, OBS)).shape == (3, 1) and agent.act(torch.randn(3, OBS), True).shape == (3, 1)


def test_masks_are_fixed_per_transition_and_have_the_right_mean():
    rows, envs = np.arange(20_000) % 5000, np.arange(20_000) // 5000
    masks = bootstrap_masks(123, rows, envs, 10, 0.3)
    assert masks.shape == (20_000, 10) and set(np.unique(masks)) == {0.0, 1.0}
    assert masks.mean() == pytest.approx(0.3, abs=0.01)
    assert np.abs(masks.mean(0) - 0.3).max() < 0.03  # every head, and independent across heads:
    assert np.abs(np.corrcoef(masks.T)[np.triu_indices(10, 1)]).max() < 0.05
    assert not np.array_equal(masks[:5000], masks[5000:10_000])  # envs differ
    again = bootstrap_masks(123, rows[::-1], envs[::-1], 10, 0.3)[::-1]  # any order, any batch: the same
    np.testing.assert_array_equal(masks, again)
    assert not np.array_equal(masks, bootstrap_masks(124, rows, envs, 10, 0.3))  # another seed, other masks
    assert bootstrap_masks(1, rows, envs, 3, 1.0).min() == 1.0

    # Through the real sampler: the same transition gets the same mask every time it is drawn.
    storage = ReplayStorage(100, 2, (OBS,), 1)
    for t in range(50):
        storage.add({"obs": np.full((2, OBS), t), "next_obs": np.zeros((2, OBS)), "action": np.zeros((2, 1)),
                     "reward": np.zeros(2), "terminated": np.zeros(2)}, np.zeros(2, bool))
    agent = make_agent(heads=6)
    sampler = UniformSampler(storage, np.random.default_rng(0))
    seen = {}
    for _ in range(20):
        batch = sampler.sample(32)
        for (row, env), mask in zip(batch.index.T, agent.masks(batch).numpy()):
            assert np.array_equal(seen.setdefault((row, env), mask), mask)
    assert len(seen) > 50


def test_a_head_whose_mask_is_zero_gets_no_gradient_and_the_torso_gets_the_mean():
    agent = make_agent(heads=3, dueling=False)
    batch = random_batch(32)
    mask = torch.ones(32, 3)
    mask[:, 1] = 0.0  # head 1 sees none of this batch
    q_all = agent.q(batch.obs)
    loss, _ = agent.masked_loss(batch, q_all, mask)
    agent.optimizer.zero_grad()
    loss.backward()
    grad_w = agent.q.q_heads.weight.grad.view(3, ACTIONS, -1)
    grad_b = agent.q.q_heads.bias.grad.view(3, ACTIONS)
    assert torch.all(grad_w[1] == 0) and torch.all(grad_b[1] == 0)
    assert grad_w[0].abs().sum() > 0 and grad_w[2].abs().sum() > 0
    # The torso's gradient is 1/K of the summed heads' losses' gradient.
    torso = [p.grad.clone() for p in agent.q.torso.parameters()]
    agent.optimizer.zero_grad()
    h = agent.q.torso(batch.obs)  # the same forward without the 1/K hook
    q = agent.q.q_heads(h).view(32, 3, ACTIONS)
    (agent.masked_loss(batch, q, mask)[0] / 3).backward()
    for g, p in zip(torso, agent.q.torso.parameters()):
        torch.testing.assert_close(g, p.grad)
    # Rows a head does see: its loss is the mean over those rows alone.
    only = torch.zeros(32, 3)
    only[:4, 0] = 1.0
    loss_few, _ = agent.masked_loss(batch, agent.q(batch.obs), only)
    loss_first, _ = agent.masked_loss(Batch(**{**batch.__dict__, "obs": batch.obs[:4], "action": batch.action[:4],
                                               "reward": batch.reward[:4], "next_obs": batch.next_obs[:4],
                                               "terminated": batch.terminated[:4], "index": None}),
                                      agent.q(batch.obs[:4]), only[:4])
    torch.testing.assert_close(loss_few, loss_first)


def test_updates_fit_each_head_to_its_targets():
    agent = make_agent(heads=4, lr=1e-2, target_update_every=10)
    batch = random_batch(64)
    batch.terminated = torch.ones(64)  # terminal: targets are the rewards
    first = float(agent.update(batch)["td_loss"])
    for _ in range(150):
        metrics = agent.update(batch)
    assert float(metrics["td_loss"]) < 0.3 * first
    assert 0.3 < float(metrics["mask_mean"]) < 0.7


def test_a_head_is_kept_within_an_episode_and_redrawn_when_it_ends():
    agent = make_agent(heads=50)
    agent.episodes_ended(np.ones(4, bool))
    first = agent.active.clone()
    for _ in range(20):
        agent.episodes_ended(np.zeros(4, bool))
        assert torch.equal(agent.active, first)
    changed = torch.zeros(4, dtype=torch.bool)
    for _ in range(5):
        before = agent.active.clone()
        agent.episodes_ended(np.array([False, True, False, True]))
        assert torch.equal(agent.active[[0, 2]], first[[0, 2]])
        changed |= agent.active != before
    assert changed[[1, 3]].all()  # 50 heads: redrawn to the same one five times running is ~1e-8
    # Acting follows the active head: each env's action is its head's argmax.
    obs = torch.randn(4, OBS)
    q = agent.q(obs)
    expected = q[torch.arange(4), agent.active].argmax(-1)
    assert torch.equal(agent.act(obs)[:, 0].long(), expected)


def test_greedy_evaluation_is_the_heads_majority_vote():
    agent = make_agent(heads=5)
    q = torch.tensor([[[1.0, 0.0, 0.0]] * 3 + [[0.0, 9.0, 0.0]] * 2])  # 3 heads vote 0, 2 vote 1 (with a larger Q)
    agent.n_actions = 3
    assert agent.vote(q).tolist() == [0]
    tie = torch.tensor([[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 5.0, 0.0], [0.0, 0.0, 3.0]]])
    assert agent.vote(tie).tolist() == [1]  # 2-2-1: the tied action with the higher mean Q
    agent.n_actions = ACTIONS
    obs = torch.randn(16, OBS)
    with torch.no_grad():
        votes = agent.q(obs).argmax(-1)
    majority = (votes == 1).sum(-1) > 2
    assert torch.equal(agent.act(obs, deterministic=True)[:, 0].bool(), majority)
    active = agent.active.clone()
    agent.act(obs, deterministic=True)
    assert torch.equal(agent.active, active)  # evaluation draws no heads


def test_resume_restores_the_heads_and_their_generator_exactly():
    agent = make_agent(seed=0, heads=8)
    agent.episodes_ended(np.ones(3, bool))
    for t in range(10):
        agent.act(torch.randn(3, OBS))
        agent.episodes_ended(np.array([t % 3 == 0, False, t % 4 == 0]))
    state = {k: (v.clone() if isinstance(v, torch.Tensor) else v) for k, v in agent.state_dict().items()}
    other = make_agent(seed=1, heads=8)  # other weights, mask seed and generator
    assert other.mask_seed != agent.mask_seed
    other.load_state_dict(state)
    assert other.mask_seed == agent.mask_seed and torch.equal(other.active, agent.active)
    batch = random_batch(16)
    assert torch.equal(other.masks(batch), agent.masks(batch))
    obs = torch.randn(40, 3, OBS)
    for t in range(40):
        assert torch.equal(agent.act(obs[t]), other.act(obs[t]))
        done = np.array([t % 2 == 0, t % 5 == 0, True])
        agent.episodes_ended(done)
        other.episodes_ended(done)
        assert torch.equal(agent.active, other.active)


def test_through_the_cli_a_checkpoint_holds_the_heads_and_resume_continues(lfd):
    from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

    first = lfd("train", "algo=bootstrapped_dqn", "env=cartpole", "preset=smoke", "algo.heads=3")
    assert first.code == 0, first.err
    state, _, _ = load_checkpoint(resolve_checkpoint(first.run_dir))
    agent = state["agent"]
    assert agent["active"].shape == (1,) and 0 <= int(agent["active"][0]) < 3 and "generator" in agent
    events = read_jsonl(first.run_dir / "metrics.jsonl")
    assert 0.3 < [e for e in events if "train/mask_mean" in e][-1]["train/mask_mean"] < 0.7
    resumed = lfd("train", f"resume={first.run_dir}", "trainer.total_steps=400")
    assert resumed.code == 0, resumed.err
    assert [e["step"] for e in read_jsonl(first.run_dir / "metrics.jsonl") if "sps" in e] == [100, 200, 300, 400]


@pytest.mark.parametrize("args, message", [
    (["env=pendulum"], "algo bootstrapped_dqn needs discrete actions; env pendulum (Pendulum-v1) has continuous"),
    (["env=cartpole", "algo.heads=0"], "algo.heads must be >= 1, got 0"),
    (["env=cartpole", "algo.mask_prob=0"], "algo.mask_prob must be > 0 and <= 1, got 0"),
    (["env=cartpole", "algo.mask_prob=1.5"], "algo.mask_prob must be > 0 and <= 1, got 1.5"),
    (["env=cartpole", "algo.replay.sampler=per"], "only algo.replay.sampler=uniform reports"),
])
def test_bad_input_is_one_line_and_leaves_no_run_dir(lfd, args, message):
    result = lfd("train", "algo=bootstrapped_dqn", "preset=smoke", *args)
    assert result.code == 2, result.err
    assert message in result.err and result.err.strip().count("\n") == 0, result.err
    assert not result.runs_root.exists() or not any(result.runs_root.iterdir())


def test_bootstrapped_dqn_learns_cartpole_beyond_random(lfd):
    # Random actions hold CartPole-v1's pole for ~22 steps; a few thousand steps of bootstrapped
    # DQN (no epsilon: the sampled heads explore) hold it far longer.
    result = lfd("train", "algo=bootstrapped_dqn", "env=cartpole", "model.hidden=[64,64]", "algo.heads=5",
                 "trainer.total_steps=6000", "trainer.eval_every=0", "trainer.log_every=1000",
                 "trainer.eval_episodes=5", "trainer.checkpoint_every=0", "algo.learning_starts=500",
                 "algo.batch_size=64", "algo.lr=1e-3", "algo.target_update_every=100")
    assert result.code == 0, result.err
    final = [e for e in read_jsonl(result.run_dir / "metrics.jsonl") if "eval/return" in e][-1]
    assert final["eval/return"] > 100, final
