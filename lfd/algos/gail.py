"""GAIL's discriminator, and the feature selection every adversarial reward shares.

Ho & Ermon (2016), "Generative Adversarial Imitation Learning"; the gradient penalty on
interpolates follows Kostrikov et al. (2019), "Discriminator-Actor-Critic" (after Gulrajani et
al. 2017); the logit-entropy bonus follows the GAIL reference code.

Convention (documented in the README): D(x) = sigmoid(logit(x)) is the probability that x came
from the EXPERT. The discriminator minimises binary cross-entropy with expert label 1, policy 0:

    L_D = -mean_E log D(x) - mean_pi log(1 - D(x)) + lambda_gp mean (|grad logit(x_hat)| - 1)^2
          - c_H mean H(D(x))

and the policy's reward is r = -log(1 - D(x)) = softplus(logit) >= 0 (``reward_form: gail``), or
r = log D(x) = -softplus(-logit) <= 0 (``reward_form: log_d``). The first rewards staying alive
(a survival bonus), the second penalises it; pick by whether episodes should end early.

x is built from (s, a), s, or (s, s') (``input``), over all of the policy input or the features
named in ``features`` (indices, or named fields of Fetch observations: Zhu et al. 2018 hid the
arm's proprioception from the discriminator).

Absorbing states (DAC, ``absorbing: true``): every terminated transition also leads to an
absorbing state, a zero input with an extra indicator 1, which the discriminator classifies like
any other (a policy episode that ends early gives it policy-labelled absorbing rows, an expert
episode that ends gives expert-labelled ones). The reward function then values termination as
staying in that state forever, r_abs / (1 - gamma), instead of an implicit 0, which removes the
survival bonus of -log(1 - D) and the survival penalty of log D (Kostrikov et al. 2019).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from lfd.errors import LfdError
from lfd.models.mlp import mlp
from lfd.models.normalizer import RunningNormalizer

INPUTS = ("sa", "s", "ss")
# gymnasium-robotics Fetch observations (FetchEnv._get_obs), field -> slice of `observation`.
FETCH_OBJECT_FIELDS = {"grip_pos": (0, 3), "object_pos": (3, 6), "object_rel_pos": (6, 9), "gripper_state": (9, 11),
                       "object_rot": (11, 14), "object_velp": (14, 17), "object_velr": (17, 20),
                       "grip_velp": (20, 23), "gripper_vel": (23, 25)}
FETCH_REACH_FIELDS = {"grip_pos": (0, 3), "gripper_state": (3, 5), "grip_velp": (5, 8), "gripper_vel": (8, 10)}


def named_fields(spec) -> dict[str, tuple[int, int]]:
    """Names usable in reward.discriminator.features for this env's policy input."""
    fields = {}
    obs_dim = spec.obs_dim - spec.goal_dim
    if spec.goal and obs_dim == 25:
        fields.update(FETCH_OBJECT_FIELDS)
    elif spec.goal and obs_dim == 10:
        fields.update(FETCH_REACH_FIELDS)
    fields["observation"] = (0, obs_dim)
    if spec.goal:
        fields["desired_goal"] = (obs_dim, spec.obs_dim)
    return fields


def feature_indices(features, spec) -> np.ndarray:
    """Indices into the policy input for ``features`` (null: all of it)."""
    if features is None:
        return np.arange(spec.obs_dim)
    fields = named_fields(spec)
    out: list[int] = []
    for item in features:
        if isinstance(item, int) and not isinstance(item, bool):
            if not 0 <= item < spec.obs_dim:
                raise LfdError(f"reward.discriminator.features: index {item} is outside the policy input "
                               f"(0..{spec.obs_dim - 1})")
            out.append(item)
        elif isinstance(item, str) and item in fields:
            out.extend(range(*fields[item]))
        else:
            raise LfdError(f"reward.discriminator.features: unknown key '{item}'; valid: indices "
                           f"0..{spec.obs_dim - 1} or {', '.join(sorted(fields))}")
    if not out:
        raise LfdError("reward.discriminator.features selects nothing")
    return np.asarray(out)


class DiscriminatorInput:
    """Turns (obs, action, next_obs) rows into the discriminator's input vector."""

    def __init__(self, kind: str, features, spec, device):
        if kind not in INPUTS:
            raise LfdError(f"unknown reward.discriminator.input '{kind}'; valid: {', '.join(INPUTS)}")
        self.kind, self.spec = kind, spec
        self.index = torch.as_tensor(feature_indices(features, spec), device=device)
        width = len(self.index)
        self.dim = {"s": width, "ss": 2 * width, "sa": width + spec.act_dim}[kind]

    def of(self, rows: dict) -> torch.Tensor:
        """The input vector of each row of a rows dict (obs, action, next_obs)."""
        return self(rows["obs"], rows["action"], rows["next_obs"])

    def __call__(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        s = obs[:, self.index]
        if self.kind == "s":
            return s
        if self.kind == "ss":
            return torch.cat([s, next_obs[:, self.index]], -1)
        if self.spec.discrete:
            a = F.one_hot(action[:, 0].long(), self.spec.act_dim).float()
        else:  # the env clips actions: an out-of-range sample must not give the policy away
            a = action.clamp(-1.0, 1.0)
        return torch.cat([s, a], -1)


def classifier(in_dim: int, dcfg, out_dim: int = 1) -> torch.nn.Module:
    net = mlp(in_dim, list(dcfg.hidden), out_dim, dcfg.activation)
    if dcfg.spectral_norm:
        for i, layer in enumerate(net):
            if isinstance(layer, torch.nn.Linear):
                net[i] = torch.nn.utils.parametrizations.spectral_norm(layer)
    return net


def absorbing_input(dim: int, device) -> torch.Tensor:
    """The absorbing state's input: zero features, indicator 1."""
    x = torch.zeros(1, dim + 1, device=device)
    x[0, -1] = 1.0
    return x


def not_absorbing(x: torch.Tensor) -> torch.Tensor:
    """Normalised inputs with the absorbing indicator 0."""
    return torch.cat([x, torch.zeros_like(x[:, :1])], -1)


def gradient_penalty(logit_fn, x_expert: torch.Tensor, x_policy: torch.Tensor, generator,
                     dims: int | None = None) -> torch.Tensor:
    """mean (|grad_x logit(x_hat)| - 1)^2 on random interpolates of expert and policy inputs,
    the gradient taken over the first ``dims`` input columns (all of them by default)."""
    eps = torch.rand(x_expert.shape[0], 1, generator=generator).to(x_expert.device)
    x_hat = (eps * x_expert + (1 - eps) * x_policy).requires_grad_(True)
    grad = torch.autograd.grad(logit_fn(x_hat).sum(), x_hat, create_graph=True)[0]
    return (grad[:, :dims].norm(dim=-1) - 1.0).pow(2).mean()


def bce_metrics(logit_e: torch.Tensor, logit_p: torch.Tensor) -> tuple[torch.Tensor, dict]:
    loss = F.binary_cross_entropy_with_logits(logit_e, torch.ones_like(logit_e)) + \
        F.binary_cross_entropy_with_logits(logit_p, torch.zeros_like(logit_p))
    with torch.no_grad():
        metrics = {"disc_loss": float(loss), "disc_expert_acc": float((logit_e > 0).float().mean()),
                   "disc_policy_acc": float((logit_p < 0).float().mean()),
                   "disc_expert_d": float(torch.sigmoid(logit_e).mean()),
                   "disc_policy_d": float(torch.sigmoid(logit_p).mean())}
    return loss, metrics


class GAILDiscriminator:
    needs_log_prob = False

    def __init__(self, dcfg, spec, device, gamma: float):
        self.cfg, self.device = dcfg, device
        self.absorbing = dcfg.absorbing
        self.inputs = DiscriminatorInput(dcfg.input, dcfg.features, spec, device)
        self.net = classifier(self.inputs.dim + 1, dcfg).to(device)  # + the absorbing indicator
        self.normalizer = RunningNormalizer(self.inputs.dim, enabled=dcfg.normalize, device=device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=dcfg.lr)
        self.generator = torch.Generator().manual_seed(0)
        self.absorbing_x = absorbing_input(self.inputs.dim, device)

    def _x(self, raw: torch.Tensor) -> torch.Tensor:
        return not_absorbing(self.normalizer(raw))

    def _form(self, logit: torch.Tensor) -> torch.Tensor:
        return F.softplus(logit) if self.cfg.reward_form == "gail" else -F.softplus(-logit)

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        return self._form(self.net(self._x(self.inputs.of(rows))).squeeze(-1))

    learned_reward = reward  # what reward=learned retrains on

    @torch.no_grad()
    def absorbing_reward(self, learned: bool = False) -> float:
        """r of the absorbing state (used only with ``absorbing``; the exported reward is the same)."""
        return float(self._form(self.net(self.absorbing_x).squeeze(-1)))

    def _with_absorbing(self, x: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """``x`` plus one absorbing row per terminated transition."""
        n_abs = int(terminated.sum()) if self.absorbing else 0
        return torch.cat([x, self.absorbing_x.expand(n_abs, -1)]) if n_abs else x

    def update(self, policy: dict, expert: dict) -> dict:
        raw_p, raw_e = self.inputs.of(policy), self.inputs.of(expert)
        self.normalizer.update(torch.cat([raw_p, raw_e]).cpu().numpy())
        x_p, x_e = self._x(raw_p), self._x(raw_e)

        def logit_fn(x):
            return self.net(x).squeeze(-1)

        logit_e = logit_fn(self._with_absorbing(x_e, expert["terminated"]))
        logit_p = logit_fn(self._with_absorbing(x_p, policy["terminated"]))
        loss, metrics = bce_metrics(logit_e, logit_p)
        if self.absorbing:
            metrics["disc_absorbing_d"] = float(torch.sigmoid(logit_fn(self.absorbing_x)).detach().squeeze())
        if self.cfg.grad_penalty > 0:
            # Over the features only: a penalty on the absorbing indicator's direction would cap how far
            # D(absorbing) can move from D(a mean state), and with it the value of ending an episode.
            gp = gradient_penalty(logit_fn, x_e, x_p, self.generator, dims=self.inputs.dim)
            loss = loss + self.cfg.grad_penalty * gp
            metrics["disc_grad_penalty"] = float(gp.detach())
        if self.cfg.entropy_bonus > 0:
            logits = torch.cat([logit_e, logit_p])
            entropy = (F.softplus(logits) - logits * torch.sigmoid(logits)).mean()  # Bernoulli entropy
            loss = loss - self.cfg.entropy_bonus * entropy
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return metrics

    def state_dict(self) -> dict:
        return {"net": self.net.state_dict(), "normalizer": self.normalizer.state_dict(), "opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.normalizer.load_state_dict(state["normalizer"])
        self.opt.load_state_dict(state["opt"])
