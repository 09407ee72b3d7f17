"""Proximal Policy Optimisation with the clipped surrogate.

Schulman, Wolski, Dhariwal, Radford, Klimov (2017), "Proximal Policy Optimization Algorithms".

    r_t(theta) = pi(a|s) / pi_old(a|s)
    L_clip     = -mean min(r A, clip(r, 1 - eps, 1 + eps) A)
    L          = L_clip + c_v mean (V(s) - R)^2 - c_H mean H(pi(.|s))

``epochs`` passes over the rollout in minibatches; advantages normalised per minibatch; the
gradient norm clipped; an optional early stop once the approximate KL passes ``target_kl``.

Pixel observations (model=cnn): one conv encoder shared by policy and value heads (lfd/algos/actor_value.py),
trained by L; each minibatch's uint8 frames are cast to float only as it is used.
"""

from __future__ import annotations

import torch

from lfd.algos.actor_value import ActorValue, minibatches
from lfd.algos.common import adam
from lfd.data.rollout import RolloutBatch


class PPO(ActorValue):
    def __init__(self, cfg, model_cfg, obs_dim, act_dim, normalizer, device, discrete=False, obs_shape=None,
                 vector_dim=0, intrinsic_value=False):
        super().__init__(cfg, model_cfg, obs_dim, act_dim, normalizer, device, discrete, obs_shape, vector_dim,
                         intrinsic_value)
        self.params = self.policy_parameters() + self.value_parameters()
        self.opt = adam(self.params, cfg.lr)
        self.generator = torch.Generator().manual_seed(0)  # reseeded by the loop from the run's seed

    def update(self, data: RolloutBatch) -> dict:
        cfg = self.cfg
        sums: dict[str, float] = {}
        count, stopped = 0, False
        # vectors: normalised once for the whole rollout; pixels: per minibatch, through the encoder
        obs = self.normalizer(data.obs) if self.encoder is None else None
        for _ in range(cfg.epochs):
            for idx in minibatches(len(data), cfg.batch_size, self.generator):
                mb = data.take(idx)
                x = obs[idx] if obs is not None else self.pi_input(data.inputs(idx))
                dist = self.pi.params(x)
                log_prob = self.pi.log_prob_of(dist, mb.action)
                log_ratio = log_prob - mb.log_prob
                ratio = log_ratio.exp()
                adv = mb.advantage
                if cfg.normalize_advantage and len(adv) > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                pg_loss = -torch.min(ratio * adv, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv).mean()
                value_loss, value_terms = self.value_loss(x, mb.ret, mb.ret_int)
                entropy = self.pi.entropy_of(dist).mean()
                loss = pg_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.max_grad_norm > 0:
                    torch.nn.utils.clip_grad_norm_(self.params, cfg.max_grad_norm)
                self.opt.step()
                with torch.no_grad():  # Schulman's unbiased low-variance KL estimator
                    approx_kl = ((ratio - 1) - log_ratio).mean()
                    clip_frac = ((ratio - 1).abs() > cfg.clip).float().mean()
                for k, v in (("policy_loss", pg_loss), *value_terms.items(), ("entropy", entropy),
                             ("approx_kl", approx_kl), ("clip_fraction", clip_frac)):
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
                count += 1
                if cfg.target_kl is not None and approx_kl > 1.5 * cfg.target_kl:
                    stopped = True
                    break
            if stopped:
                break
        metrics = {k: v / max(count, 1) for k, v in sums.items()}
        metrics["minibatches"] = count
        if not self.discrete:
            # log_std is a trainable parameter: detach before reading it as a number, or torch warns
            # that a tensor which requires grad is turned into a Python scalar.
            metrics["std"] = float(self.pi.log_std.detach().exp().mean())
        return metrics

    def state_dict(self) -> dict:
        return {**self._base_state(), "opt": self.opt.state_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self._load_base(state)
        self.opt.load_state_dict(state["opt"])
        self.generator.set_state(state["generator"])
