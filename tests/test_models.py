"""Networks, normaliser, and that each loss's gradient reaches only its own network."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from lfd.algos.common import TanhGaussianActor
from lfd.config import DDPGConfig, ModelConfig, SACConfig, TD3Config
from lfd.data.storage import Batch
from lfd.models.mlp import QEnsemble
from lfd.models.normalizer import RunningNormalizer
from lfd.registry import ALGORITHMS


def test_tanh_gaussian_log_prob_matches_torch_distributions():
    torch.manual_seed(0)
    actor = TanhGaussianActor(5, 3, [16], "relu")
    obs = torch.randn(64, 5)
    torch.manual_seed(1)
    action, log_prob = actor(obs)
    torch.manual_seed(1)
    mean, log_std = actor.net(obs).chunk(2, -1)
    u = mean + log_std.exp() * torch.randn_like(mean)
    reference = torch.distributions.Normal(mean, log_std.exp()).log_prob(u).sum(-1) \
        - torch.log(1 - torch.tanh(u) ** 2).sum(-1)
    torch.testing.assert_close(log_prob, reference, atol=1e-4, rtol=1e-4)
    assert action.abs().max() <= 1.0


def test_q_ensemble_members_are_independent():
    q = QEnsemble(2, 3, 1, [8], "relu")
    x, a = torch.randn(4, 3), torch.randn(4, 1)
    out = q(x, a)
    assert out.shape == (2, 4) and not torch.allclose(out[0], out[1])
    out[0].sum().backward()
    assert q.members.net[0].weight.grad[1].abs().sum() == 0  # member 1 untouched by member 0's loss


def test_normalizer_matches_numpy_over_several_updates():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(1000, 4))
    norm = RunningNormalizer(4, clip=100.0)
    for chunk in np.array_split(data, 7):
        norm.update(chunk)
    np.testing.assert_allclose(norm.mean, data.mean(0), rtol=1e-10)
    np.testing.assert_allclose(norm.var, data.var(0), rtol=1e-10)
    z = norm(torch.as_tensor(data, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-4)
    off = RunningNormalizer(4, enabled=False)
    off.update(data)
    x = torch.randn(3, 4)
    assert torch.equal(off(x), x)


SCHEMAS = {"sac": SACConfig, "td3": TD3Config, "ddpg": DDPGConfig}


def make_agent(name):
    cfg = OmegaConf.structured(SCHEMAS[name.split("_")[0]])
    model = OmegaConf.structured(ModelConfig(hidden=[16, 16]))
    return ALGORITHMS[name].agent(cfg, model, 6, 2, RunningNormalizer(6), torch.device("cpu"))


def batch(n=32):
    return Batch(torch.randn(n, 6), torch.rand(n, 2) * 2 - 1, torch.randn(n), torch.randn(n, 6), torch.zeros(n))


@pytest.mark.parametrize("name", ["sac", "td3", "ddpg"])
def test_each_update_moves_networks_and_keeps_targets_close(name):
    torch.manual_seed(0)
    agent = make_agent(name)
    before = {k: [p.clone() for p in getattr(agent, k).parameters()] for k in ("actor", "critic", "critic_target")}
    for _ in range(4):
        metrics = agent.update(batch())
    assert all(torch.isfinite(torch.as_tensor(v)).all() for v in metrics.values())
    for key, params in before.items():
        moved = any(not torch.equal(p, q) for p, q in zip(params, getattr(agent, key).parameters()))
        assert moved, key
    # polyak: the target moves by about tau per step, far less than the online critic
    drift_target = sum((p - q).abs().sum() for p, q in zip(before["critic_target"], agent.critic_target.parameters()))
    drift_online = sum((p - q).abs().sum() for p, q in zip(before["critic"], agent.critic.parameters()))
    assert drift_target < 0.1 * drift_online


def test_actor_loss_gradient_reaches_only_the_actor():
    """SAC's actor step flows through the critic; it must not change the critic's weights."""
    from lfd.algos.common import step_on

    torch.manual_seed(0)
    agent = make_agent("sac")
    b = batch()
    critic_before = [p.clone() for p in agent.critic.parameters()]
    action, log_prob = agent.actor(b.obs)
    loss = (0.1 * log_prob - agent.critic(b.obs, action).min(0).values).mean()
    step_on(loss, agent.actor_params, agent.actor_opt)
    assert all(torch.equal(p, q) for p, q in zip(critic_before, agent.critic.parameters()))
    assert all(p.grad is None for p in agent.critic.parameters())


def test_sac_with_demos_clones_the_policy_mean_not_a_sample():
    """Nair et al.'s BC term for SAC: ||tanh(mu(s)) - a_demo||^2 on demo rows (without the Q-filter
    here, so every demo row counts). Cloning a sampled action instead adds the policy's own noise."""
    from lfd.algos.sac import SAC

    torch.manual_seed(0)
    agent = SAC(SACConfig(bc_weight=1.0, q_filter=False), ModelConfig(hidden=[16]), 3, 2,
                RunningNormalizer(3, enabled=False), torch.device("cpu"))
    n = 32
    batch = Batch(obs=torch.randn(n, 3), action=torch.rand(n, 2) * 2 - 1, reward=torch.randn(n),
                  next_obs=torch.randn(n, 3), terminated=torch.zeros(n),
                  demo=torch.cat([torch.zeros(n // 2), torch.ones(n // 2)]))
    with torch.no_grad():
        mean_action = agent.actor(batch.obs, deterministic=True)[0]
    expected = ((mean_action - batch.action).pow(2).sum(-1) * batch.demo).sum() / batch.demo.sum()
    metrics = agent.update(batch)
    # The critic steps before the actor loss, but the actor's weights are those the mean was read from.
    assert float(metrics["bc_loss"]) == pytest.approx(float(expected), rel=1e-5)
    assert float(metrics["q_filter_pass"]) == 1.0


def test_nair_weighting_scales_the_q_term_of_the_actor_loss():
    """algo.q_weight is Nair et al.'s lambda1: with it at 1e-3 the actor loss is 1e-3 (-mean Q) + BC."""
    from lfd.algos.td3 import TD3

    losses = {}
    for q_weight in (1.0, 1e-3):
        torch.manual_seed(0)
        agent = TD3(TD3Config(bc_weight=1.0, q_weight=q_weight, q_filter=False, policy_delay=1),
                    ModelConfig(hidden=[16]), 3, 2, RunningNormalizer(3, enabled=False), torch.device("cpu"))
        torch.manual_seed(1)
        n = 16
        batch = Batch(obs=torch.randn(n, 3), action=torch.rand(n, 2) * 2 - 1, reward=torch.randn(n),
                      next_obs=torch.randn(n, 3), terminated=torch.zeros(n), demo=torch.ones(n))
        metrics = agent.update(batch)
        losses[q_weight] = (float(metrics["actor_loss"]), float(metrics["bc_loss"]))
    (full, bc_full), (paper, bc_paper) = losses[1.0], losses[1e-3]
    assert bc_full == pytest.approx(bc_paper)  # same seed, same critic step: the same BC term
    q_term = full - bc_full  # -mean Q
    assert paper == pytest.approx(1e-3 * q_term + bc_paper, rel=1e-5)
