"""Do lfd's TD3 updates and stable-baselines3's give the same networks from the same start and data?

    python scripts/bench/td3_sb3_parity.py [updates=5000] [replay_from=<SB3 checkpoint dir>] [seed=0]

Issue 12's Hopper peers (td3_hopper_peers.py) left lfd's TD3 at 0.68 of SB3's IQM with the same
recipe. This script takes the learner out of the loop and checks it alone: it builds SB3's TD3 with
that recipe on Hopper-v5, copies SB3's initial actor, twin critics and targets into lfd's TD3
(lfd.algos.td3; its critics are one batched ensemble, so each SB3 critic's weights become one member),
then runs ``updates`` gradient steps on both with the very same batches (drawn by this script from one
replay) and the very same target-smoothing noise (drawn here and handed to both by patching their noise
calls). After each update it compares the critic losses and, at 1, 2, 10, 100, ... updates, what the
networks compute on 1,000 fixed replay rows (the largest action difference of the actors; the largest
Q_1 difference over the spread of Q_1) and every parameter (the largest absolute difference over actor,
critics and targets, relative to the largest parameter). The parameter gap is the strict one but can
mislead: Adam steps a weight whose gradient is near zero (a dead ReLU's) by about the learning rate
whatever the gradient's size, so a rounding-level gradient difference moves such a weight by ~lr per
update, while the outputs do not change. A different update rule (the loss, the target, the delay, the Polyak step, Adam's
settings) shows at the first or second update as a difference far above float rounding (~1e-7); rounding
alone (lfd batches the twin critics into one matmul and uses fused Adam) starts near 1e-7 and grows
slowly, since training amplifies small differences. The control measures that amplification: a second
lfd TD3 from the same start with every weight nudged by one float32 rounding step (relative 2^-24), on
the same batches and noise. If lfd and SB3 drift apart no faster than lfd and its nudged twin, what
separates them is rounding, not the algorithm.

The replay: ``replay_from`` an SB3 checkpoint dir of td3_hopper_peers (its replay.pkl: the states a
learning policy visits), else ``random_steps`` transitions of uniform random actions collected here.
Prints and writes bench/results/td3_sb3_parity-<stamp>.json.
"""

from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # this checkout's lfd first
from common import script_args, write_result  # noqa: E402

RECIPE = dict(learning_rate=3e-4, batch_size=256, tau=0.005, gamma=0.99, policy_delay=2,
              target_policy_noise=0.2, target_noise_clip=0.5, hidden=[256, 256])
CHECK_AT = {1, 2, 3, 4, 10, 100, 1000, 2000, 5000, 10000, 20000}


def sb3_model(seed: int):
    import gymnasium as gym
    from stable_baselines3 import TD3

    env = gym.make("Hopper-v5")
    r = RECIPE
    model = TD3("MlpPolicy", env, learning_rate=r["learning_rate"], batch_size=r["batch_size"], tau=r["tau"],
               gamma=r["gamma"], policy_delay=r["policy_delay"], target_policy_noise=r["target_policy_noise"],
               target_noise_clip=r["target_noise_clip"], learning_starts=0, buffer_size=1000,
               policy_kwargs=dict(net_arch=r["hidden"]), seed=seed, device="cpu")
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))  # train() records its losses here; nothing is written
    return model


def lfd_agent(obs_dim: int, act_dim: int):
    from lfd.algos.td3 import TD3
    from lfd.config import ModelConfig, TD3Config
    from lfd.models.normalizer import RunningNormalizer

    r = RECIPE
    cfg = TD3Config(actor_lr=r["learning_rate"], critic_lr=r["learning_rate"], batch_size=r["batch_size"],
                    tau=r["tau"], gamma=r["gamma"], policy_delay=r["policy_delay"],
                    target_noise=r["target_policy_noise"], target_noise_clip=r["target_noise_clip"])
    return TD3(cfg, ModelConfig(hidden=list(r["hidden"])), obs_dim, act_dim,
               RunningNormalizer(obs_dim, enabled=False), torch.device("cpu"))


def linears(seq) -> list[torch.nn.Linear]:
    return [m for m in seq if isinstance(m, torch.nn.Linear)]


@torch.no_grad()
def copy_sb3_into_lfd(model, agent) -> None:
    """SB3's weights into lfd's networks: the actor's mu, and each SB3 critic as one ensemble member
    (lfd's EnsembleLinear keeps (member, in, out), nn.Linear (out, in))."""
    pairs = [(model.actor.mu, agent.actor.net), (model.actor_target.mu, agent.actor_target.net)]
    for src, dst in pairs:
        for a, b in zip(linears(src), linears(dst), strict=True):
            b.weight.copy_(a.weight)
            b.bias.copy_(a.bias)
    for sb3_critic, ensemble in ((model.critic, agent.critic), (model.critic_target, agent.critic_target)):
        layers = [m for m in ensemble.members.net if hasattr(m, "weight")]
        for i, q_net in enumerate(sb3_critic.q_networks):
            for a, b in zip(linears(q_net), layers, strict=True):
                b.weight[i].copy_(a.weight.T)
                b.bias[i, 0].copy_(a.bias)


def sb3_params(model) -> list[torch.Tensor]:
    """SB3's parameters in the order of :func:`lfd_params` (critic members stacked as lfd keeps them)."""
    out = []
    for net in (model.actor.mu, model.actor_target.mu):
        for layer in linears(net):
            out += [layer.weight, layer.bias]
    for critic in (model.critic, model.critic_target):
        nets = [linears(q) for q in critic.q_networks]
        for depth in range(len(nets[0])):
            out += [torch.stack([n[depth].weight.T for n in nets]), torch.stack([n[depth].bias[None] for n in nets])]
    return out


def lfd_params(agent) -> list[torch.Tensor]:
    out = []
    for net in (agent.actor.net, agent.actor_target.net):
        for layer in linears(net):
            out += [layer.weight, layer.bias]
    for ensemble in (agent.critic, agent.critic_target):
        for layer in (m for m in ensemble.members.net if hasattr(m, "weight")):
            out += [layer.weight, layer.bias]
    return out


def params_of(learner) -> list[torch.Tensor]:
    return lfd_params(learner) if hasattr(learner, "updates") else sb3_params(learner)


@torch.no_grad()
def outputs_of(learner, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(mu(s), Q_1(s, a)) of an lfd agent or an SB3 model."""
    if hasattr(learner, "updates"):
        return learner.actor(obs), learner.critic(obs, action)[0]
    return learner.actor(obs), learner.critic.q1_forward(obs, action).squeeze(-1)


@torch.no_grad()
def gaps(a, b, obs: torch.Tensor, action: torch.Tensor) -> dict[str, float]:
    """How far two learners are apart: the largest |parameter difference| over every parameter
    (and over the largest |parameter|), and on fixed replay rows the largest |mu difference| (in [-1, 1]
    action units) and the largest |Q_1 difference| over the spread of a's Q_1."""
    pa, pb = params_of(a), params_of(b)
    param = max(float((x - y).abs().max()) for x, y in zip(pa, pb, strict=True))
    (mu_a, q_a), (mu_b, q_b) = outputs_of(a, obs, action), outputs_of(b, obs, action)
    return {"max_abs_param_diff": param, "relative_param_diff": param / max(float(x.abs().max()) for x in pa),
            "max_action_diff": float((mu_a - mu_b).abs().max()),
            "max_q1_diff_over_q1_std": float((q_a - q_b).abs().max() / q_a.std().clamp(min=1e-12))}


def replay(args: dict, seed: int) -> dict[str, np.ndarray]:
    if "replay_from" in args:
        with open(Path(args["replay_from"]) / "replay.pkl", "rb") as f:
            buffer = pickle.load(f)
        n = buffer.buffer_size if buffer.full else buffer.pos
        done = buffer.dones[:n, 0] * (1 - buffer.timeouts[:n, 0])  # SB3's stored dones, less time limits
        return {"obs": buffer.observations[:n, 0], "action": buffer.actions[:n, 0], "reward": buffer.rewards[:n, 0],
                "next_obs": buffer.next_observations[:n, 0], "terminated": done}
    import gymnasium as gym

    env, rng = gym.make("Hopper-v5"), np.random.default_rng(seed)
    rows = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated")}
    obs, _ = env.reset(seed=seed)
    for _ in range(int(args.get("random_steps", 20000))):
        action = rng.uniform(-1, 1, 3)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        for k, v in zip(rows, (obs, action, reward, next_obs, terminated)):
            rows[k].append(v)
        obs = env.reset()[0] if terminated or truncated else next_obs
    return {k: np.asarray(v) for k, v in rows.items()}


def main() -> None:
    args = script_args()
    updates, seed = int(args.get("updates", 5000)), int(args.get("seed", 0))
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    data = replay(args, seed)
    tensors = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in data.items()}
    model = sb3_model(seed)
    agent = lfd_agent(data["obs"].shape[1], data["action"].shape[1])
    copy_sb3_into_lfd(model, agent)
    # The control: lfd again, its weights nudged by one float32 rounding step (relative 2^-24) at random
    twin = lfd_agent(data["obs"].shape[1], data["action"].shape[1])
    copy_sb3_into_lfd(model, twin)
    with torch.no_grad():
        for p in lfd_params(twin):
            p.mul_(1 + 2.0**-24 * torch.randn_like(p).sign())
    start = gaps(model, agent, tensors["obs"][:1000], tensors["action"][:1000])["max_abs_param_diff"]
    assert start == 0.0, f"the copied networks differ before any update: {start}"

    from stable_baselines3.common.type_aliases import ReplayBufferSamples
    from lfd.data.storage import Batch

    rng = np.random.default_rng(seed + 1)
    probe = rng.choice(len(data["obs"]), size=1000, replace=False)  # fixed rows for comparing outputs
    probe_obs, probe_action = tensors["obs"][probe], tensors["action"][probe]
    noise = {}  # this update's target-smoothing draw, N(0, 1), for both learners
    real_normal_, real_randn_like = torch.Tensor.normal_, torch.randn_like

    def sb3_normal_(tensor, mean=0.0, std=1.0, *, generator=None):  # SB3: actions.clone().data.normal_(0, sigma)
        return tensor.copy_(mean + std * noise["eps"])

    rows, loss_gap, checks = len(data["obs"]), [], []
    for step in range(1, updates + 1):
        idx = rng.integers(0, rows, size=RECIPE["batch_size"])
        b = {k: v[idx] for k, v in tensors.items()}
        noise["eps"] = torch.randn(RECIPE["batch_size"], b["action"].shape[1])
        samples = ReplayBufferSamples(b["obs"], b["action"], b["next_obs"], b["terminated"][:, None],
                                      b["reward"][:, None])
        model.replay_buffer.sample = lambda batch_size, env=None: samples
        torch.Tensor.normal_ = sb3_normal_
        try:
            model.train(gradient_steps=1, batch_size=RECIPE["batch_size"])
        finally:
            torch.Tensor.normal_ = real_normal_
        sb3_loss = model.logger.name_to_value["train/critic_loss"]
        torch.randn_like = lambda t: noise["eps"].clone()  # lfd: target_noise * randn_like(action)
        try:
            metrics = agent.update(Batch(obs=b["obs"], action=b["action"], reward=b["reward"],
                                         next_obs=b["next_obs"], terminated=b["terminated"]))
        finally:
            torch.randn_like = real_randn_like
        lfd_loss = float(metrics["critic_loss"])
        torch.randn_like = lambda t: noise["eps"].clone()
        try:
            twin.update(Batch(obs=b["obs"], action=b["action"], reward=b["reward"], next_obs=b["next_obs"],
                              terminated=b["terminated"]))
        finally:
            torch.randn_like = real_randn_like
        loss_gap.append(abs(lfd_loss - sb3_loss) / max(abs(sb3_loss), 1e-12))
        if step in CHECK_AT or step == updates:
            lfd_sb3, control = gaps(model, agent, probe_obs, probe_action), gaps(agent, twin, probe_obs, probe_action)
            checks.append({"update": step, "lfd_vs_sb3": lfd_sb3, "lfd_vs_nudged_lfd": control,
                           "critic_loss_sb3": sb3_loss, "critic_loss_lfd": lfd_loss})
            print(f"update {step:6d}  " + "  ".join(
                f"{name}: |mu diff| {g['max_action_diff']:.1e} |Q1 diff|/std {g['max_q1_diff_over_q1_std']:.1e} "
                f"|param diff| {g['relative_param_diff']:.1e}" for name, g in (("lfd-SB3", lfd_sb3), ("lfd-nudged", control))),
                flush=True)
    replay_name = Path(args["replay_from"]).name if "replay_from" in args else "random actions"
    result = {"updates": updates, "seed": seed, "replay": replay_name,
              "replay_rows": rows, "recipe": RECIPE, "checks": checks,
              "critic_loss_relative_gap": {"median": float(np.median(loss_gap)), "max": float(np.max(loss_gap)),
                                           "first_10_max": float(np.max(loss_gap[:10]))}}
    print(f"critic loss relative gap: median {result['critic_loss_relative_gap']['median']:.2e}, "
          f"first 10 updates max {result['critic_loss_relative_gap']['first_10_max']:.2e}")
    write_result("td3_sb3_parity", result)


if __name__ == "__main__":
    main()
