"""Prioritised replay (sum tree, importance weights) and n-step targets."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lfd.data.priority import PrioritizedSampler, SumTree
from lfd.data.samplers import UniformSampler
from lfd.data.storage import ReplayStorage
from lfd.errors import LfdError


def test_sum_tree_sums_and_finds():
    tree = SumTree(5)  # padded to 8 leaves
    tree.update(np.arange(5), np.array([1.0, 2.0, 0.0, 3.0, 4.0]))
    assert tree.total == 10.0
    np.testing.assert_array_equal(tree.find(np.array([0.0, 0.99, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99])),
                                  [0, 0, 1, 1, 3, 3, 4, 4])  # leaf 2 (priority 0) is never found
    tree.update(np.array([4, 4]), np.array([1.0, 1.0]))  # duplicates in one update
    assert tree.total == 7.0


def storage_with(n: int, rewards=None, terminated=None, done=None) -> ReplayStorage:
    s = ReplayStorage(n, 1, (1,), 1)
    for i in range(n):
        s.add({"obs": np.array([[i]]), "next_obs": np.array([[i + 1]]), "action": np.zeros((1, 1)),
               "reward": np.array([0.0 if rewards is None else rewards[i]]),
               "terminated": np.array([0.0 if terminated is None else terminated[i]])},
              np.array([False if done is None else done[i]]))
    return s


def test_sampling_follows_priorities_and_weights_correct_for_it():
    s = storage_with(4)
    sampler = PrioritizedSampler(s, np.random.default_rng(0), alpha=1.0, beta0=1.0)
    sampler.sample(4)  # admits the rows with the max priority
    sampler.update_priorities(np.arange(4), torch.tensor([1.0, 2.0, 3.0, 4.0]) - 1e-6)
    counts = np.zeros(4)
    for _ in range(200):
        batch = sampler.sample(100)
        counts += np.bincount(batch.index, minlength=4)
    np.testing.assert_allclose(counts / counts.sum(), [0.1, 0.2, 0.3, 0.4], atol=0.01)
    # w_i = (N P(i))^-beta / max_j w_j with beta = 1: P = p/10, so w = (0.4 P)^-1 / (0.4 * 0.1)^-1
    batch = sampler.sample(100)
    probs = np.array([0.1, 0.2, 0.3, 0.4])[batch.index]
    np.testing.assert_allclose(batch.weight.numpy(), (4 * probs) ** -1 / (4 * 0.1) ** -1, rtol=1e-5)


def test_beta_anneals_on_env_steps_not_on_sample_calls():
    """beta_steps is the run's env steps: beta = beta0 + (1 - beta0) * step / beta_steps, however many
    batches were drawn by then (updates_per_step * num_envs per step)."""
    s = storage_with(4)
    sampler = PrioritizedSampler(s, np.random.default_rng(0), alpha=1.0, beta0=0.4, beta_steps=1000)
    sampler.set_env_step(500)
    for _ in range(300):
        batch = sampler.sample(4)
    assert sampler.beta == pytest.approx(0.7)
    sampler.update_priorities(np.arange(4), torch.tensor([1.0, 2.0, 3.0, 4.0]) - 1e-6)
    batch = sampler.sample(100)
    probs = np.array([0.1, 0.2, 0.3, 0.4])[batch.index]
    np.testing.assert_allclose(batch.weight.numpy(), (4 * probs) ** -0.7 / (4 * 0.1) ** -0.7, rtol=1e-5)
    sampler.set_env_step(2000)
    assert sampler.beta == 1.0  # capped


def test_off_policy_loop_anneals_beta_on_env_steps_through_a_resume(lfd, monkeypatch):
    """4 envs, a quarter update per env step: one batch per loop iteration, so a count of sample()
    calls would say beta had moved a quarter as far as the env steps say."""
    from lfd.data import priority as priority_module

    seen = []  # beta of each batch the loop draws

    class Recorded(PrioritizedSampler):
        def sample(self, batch_size):
            batch = super().sample(batch_size)
            seen.append(self.beta)
            return batch

    monkeypatch.setattr(priority_module, "PrioritizedSampler", Recorded)  # build_sampler imports it when called
    args = ("algo=dqn", "env=cartpole", "env.num_envs=4", "algo.updates_per_step=0.25", "algo.replay.sampler=per")
    first = lfd("train", *args, "preset=smoke")  # 300 steps, updates from step 100
    assert first.code == 0, first.err
    # one batch per iteration at steps 100, 104, ..., 296 (the step count before each iteration)
    assert len(seen) == 50
    np.testing.assert_allclose(seen, 0.4 + 0.6 * np.arange(100, 300, 4) / 300)
    seen.clear()
    resumed = lfd("train", f"resume={first.run_dir}", "trainer.total_steps=600")
    assert resumed.code == 0, resumed.err
    # the sampler is rebuilt on resume (its priorities come back with the replay); beta follows the restored
    # step count, against the run's new total
    assert len(seen) == 75
    np.testing.assert_allclose(seen, 0.4 + 0.6 * np.arange(300, 600, 4) / 600)


def test_a_resumed_run_samples_with_the_priorities_the_checkpoint_saved(lfd, monkeypatch):
    from lfd.data import priority as priority_module
    from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

    built = []

    class Recorded(PrioritizedSampler):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            built.append(self)

    monkeypatch.setattr(priority_module, "PrioritizedSampler", Recorded)
    first = lfd("train", "algo=dqn", "env=cartpole", "algo.replay.sampler=per", "preset=smoke")
    assert first.code == 0, first.err
    saved_tree = built[-1].tree.tree.copy()
    _, _, replay = load_checkpoint(resolve_checkpoint(first.run_dir), with_replay=True)
    np.testing.assert_array_equal(replay["sampler.tree"].numpy(), saved_tree)
    assert len(np.unique(saved_tree[built[-1].tree.size:][:300])) > 10  # learned priorities, not all equal
    resumed = lfd("train", f"resume={first.run_dir}", "trainer.total_steps=301")
    assert resumed.code == 0, resumed.err
    restored = built[-1]
    assert restored.max_priority == built[0].max_priority and restored.seen_rows >= 300
    leaves = restored.tree.size + np.arange(300)
    assert np.mean(restored.tree.tree[leaves] == saved_tree[leaves]) > 0.8  # (one batch updated since)


def test_new_transitions_enter_with_the_largest_priority():
    s = storage_with(2)
    sampler = PrioritizedSampler(s, np.random.default_rng(0), alpha=1.0)
    sampler.sample(2)
    sampler.update_priorities(np.array([0, 1]), torch.tensor([5.0, 0.0]))
    s2 = s  # append two more rows to the same storage (capacity 2 wraps: rows overwritten)
    s2.add({"obs": np.array([[9]]), "next_obs": np.array([[9]]), "action": np.zeros((1, 1)), "reward": np.zeros(1),
            "terminated": np.zeros(1)}, np.array([False]))
    sampler.sample(2)
    assert sampler.tree.leaves(np.array([0]))[0] == pytest.approx(5.0)  # the overwritten row got max priority


def test_n_step_targets_stop_at_terminations_and_episode_ends():
    gamma = 0.5
    # episode A: steps 0-3, terminated at step 3; episode B: steps 4-6, truncated (ends, not terminal)
    rewards = [1.0, 2.0, 3.0, 4.0, 10.0, 20.0, 30.0]
    terminated = [0, 0, 0, 1, 0, 0, 0]
    done = [False, False, False, True, False, False, True]
    s = storage_with(7, rewards, terminated, done)
    sampler = UniformSampler(s, np.random.default_rng(0), n_step=3, gamma=gamma)
    from lfd.data.nstep import n_step_targets
    from lfd.data.storage import to_batch

    rows = np.arange(7)
    batch = to_batch(s, rows, np.zeros(7, np.int64), None, None, "cpu")
    n_step_targets(batch, s, rows, np.zeros(7, np.int64), 3, gamma, "cpu")
    expected_reward = [1 + 0.5 * 2 + 0.25 * 3, 2 + 0.5 * 3 + 0.25 * 4, 3 + 0.5 * 4, 4, 10 + 0.5 * 20 + 0.25 * 30,
                       20 + 0.5 * 30, 30]
    np.testing.assert_allclose(batch.reward.numpy(), expected_reward)
    np.testing.assert_allclose(batch.discount.numpy(), [0.125, 0.125, 0.25, 0.5, 0.125, 0.25, 0.5])
    np.testing.assert_array_equal(batch.terminated.numpy(), [0, 1, 1, 1, 0, 0, 0])  # truncation still bootstraps
    np.testing.assert_array_equal(batch.next_obs.numpy()[:, 0], [3, 4, 4, 4, 7, 7, 7])
    assert sampler.sample(16).discount is not None


def test_ddpgfd_pool_holds_demos_for_good_and_lets_priorities_set_their_share():
    from lfd.data.priority import PrioritizedDemoMixSampler

    own, demos = storage_with(100), storage_with(20, rewards=[1.0] * 20)  # demo rows carry reward 1
    sampler = PrioritizedDemoMixSampler(own, demos, np.random.default_rng(0), demo_bonus=1.0, alpha=1.0)
    batch = sampler.sample(1200)
    np.testing.assert_array_equal(batch.demo.numpy() == 1, batch.reward.numpy() == 1)  # rows and mask agree
    # everything starts at priority 1 (+1 for demos): 20 * 2 of 100 + 20 * 2 = 40 / 140 of the mass
    assert float(batch.demo.mean()) == pytest.approx(40 / 140, abs=0.03)
    own_leaves = batch.index[batch.demo.numpy() == 0]
    sampler.update_priorities(batch.index, torch.zeros(1200), np.where(batch.demo.numpy() == 1, 0.0, 3.0))
    assert sampler.tree.leaves(own_leaves).min() == pytest.approx(3.0 + 1e-6)
    assert sampler.tree.leaves(np.array([sampler.offset])) == pytest.approx(1.0 + 1e-6)  # eps_D stays
    for _ in range(300):  # the agent's storage wraps many times; the demos are still there
        own.add({k: np.zeros_like(v[:1]) for k, v in own.fields.items()}, np.array([False]))
    assert float(sampler.sample(512).reward.sum()) > 0
    assert float(sampler.sample_demos(64).demo.mean()) == 1.0


def test_per_demos_priorities_follow_dqfd_or_ddpgfd():
    """Hester et al. (2018): p = |delta| + eps_a (agent), |delta| + eps_d (demos); Vecerik et al. (2017):
    p = delta^2 + lambda3 |grad_a Q|^2 + eps, + eps_D for demos. Stored as p ** alpha."""
    from lfd.data.priority import PrioritizedDemoMixSampler

    alpha, eps, bonus = 0.6, 1e-3, 1.0
    td = np.array([0.5, 2.0, 0.0, 0.5, 3.0])
    extra = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    for form in ("dqfd", "ddpgfd"):
        sampler = PrioritizedDemoMixSampler(storage_with(4), storage_with(3), np.random.default_rng(0),
                                            demo_bonus=bonus, priority=form, alpha=alpha, eps=eps)
        sampler.sample(8)
        leaves = np.array([0, 1, 3, sampler.offset, sampler.offset + 2])  # three agent rows, two demo rows
        is_demo = leaves >= sampler.offset
        if form == "dqfd":
            sampler.update_priorities(leaves, torch.tensor(td))
            expected = (td + np.where(is_demo, bonus, eps)) ** alpha
        else:
            sampler.update_priorities(leaves, torch.tensor(td), extra)
            expected = (td ** 2 + extra + eps + np.where(is_demo, bonus, 0.0)) ** alpha
        np.testing.assert_allclose(sampler.tree.leaves(leaves), expected, rtol=1e-12, err_msg=form)
    with pytest.raises(LfdError, match="priority form"):
        PrioritizedDemoMixSampler(storage_with(4), storage_with(3), np.random.default_rng(0), priority="per")


def test_ddpg_reports_the_action_gradient_priority_term():
    from lfd.algos.ddpgfd import DDPGfD
    from lfd.config import DDPGfDConfig, ModelConfig
    from lfd.data.storage import Batch
    from lfd.models.normalizer import RunningNormalizer

    agent = DDPGfD(DDPGfDConfig(), ModelConfig(hidden=[8]), 3, 2,
                 RunningNormalizer(3, enabled=False), torch.device("cpu"))
    batch = Batch(torch.randn(16, 3), torch.rand(16, 2) * 2 - 1, torch.randn(16), torch.randn(16, 3), torch.zeros(16))
    agent.update(batch)
    assert agent.priority_extra.shape == (16,) and (agent.priority_extra >= 0).all() and agent.priority_extra.sum() > 0
