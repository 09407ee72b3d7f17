"""Trust Region Policy Optimisation: the natural-gradient policy step GAIL was published with.

Schulman, Levine, Moritz, Jordan, Abbeel (2015), "Trust Region Policy Optimization"; used as the
policy step of Ho & Ermon (2016), "Generative Adversarial Imitation Learning".

    maximise  L(theta) = mean pi(a|s) / pi_old(a|s) A     s.t.  mean KL(pi_old || pi) <= delta

The step direction x solves F x = g by conjugate gradient, F the Fisher matrix (Hessian of the
mean KL, applied as Hessian-vector products, plus damping); the full step sqrt(2 delta / x'Fx) x
is the largest step along x whose quadratic model of the KL, 0.5 s'Fs, equals delta (Schulman et
al. 2015, Appendix C). It is shrunk geometrically until the KL bound holds and the surrogate
improves. The value network is fitted separately by Adam regression on the returns.

Pixel observations (model=cnn): the policy and the value network each have their own conv encoder
(lfd/algos/actor_value.py); the policy's is part of theta, so the trust region, the conjugate gradient
and the line search cover it, on the whole rollout at once (every frame's activations are held for the
Fisher-vector products: keep frames small and n_steps * num_envs modest).
"""

from __future__ import annotations

import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from lfd.algos.actor_value import ActorValue, minibatches
from lfd.algos.common import adam
from lfd.data.rollout import RolloutBatch


def conjugate_gradient(matvec, b: torch.Tensor, iters: int, tol: float = 1e-10) -> torch.Tensor:
    """Solve A x = b for symmetric positive definite A given only x -> A x."""
    x = torch.zeros_like(b)
    r, p = b.clone(), b.clone()
    rr = r @ r
    for _ in range(iters):
        ap = matvec(p)
        alpha = rr / (p @ ap)
        x += alpha * p
        r -= alpha * ap
        rr_new = r @ r
        if rr_new < tol:
            break
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


def full_step(direction: torch.Tensor, f_direction: torch.Tensor, max_kl: float) -> torch.Tensor:
    """The step beta x along the CG direction x whose quadratic KL, 0.5 (beta x)' F (beta x), is max_kl.

    Schulman et al. (2015), Appendix C: beta = sqrt(2 delta / x'Fx). ``f_direction`` is F x. (Writing
    shs = 0.5 x'Fx, as OpenAI's implementation does, the same step is x sqrt(delta / shs); using
    sqrt(2 delta / shs) instead would predict a KL of 2 delta and leave the line search to absorb it.)
    """
    xfx = direction @ f_direction
    return direction * torch.sqrt(2.0 * max_kl / xfx.clamp(min=1e-12))


def flat(grads) -> torch.Tensor:
    """Gradients as one vector. (parameters_to_vector views each tensor, which a conv weight's gradient,
    not always contiguous, refuses.)"""
    return torch.cat([g.reshape(-1) for g in grads])


class TRPO(ActorValue):
    shared_encoder = False  # pixels: the value regression must not move the policy's encoder

    def __init__(self, cfg, model_cfg, obs_dim, act_dim, normalizer, device, discrete=False, obs_shape=None,
                 vector_dim=0, intrinsic_value=False):
        super().__init__(cfg, model_cfg, obs_dim, act_dim, normalizer, device, discrete, obs_shape, vector_dim,
                         intrinsic_value)
        self.pi_params = self.policy_parameters()
        self.vf_opt = adam(self.value_parameters(), cfg.vf_lr)
        self.generator = torch.Generator().manual_seed(0)

    def update(self, data: RolloutBatch) -> dict:
        cfg = self.cfg
        pixels = self.encoder is not None
        obs = data.inputs() if pixels else self.normalizer(data.obs)
        # the policy's input: fixed for vectors; for pixels recomputed through the encoder, part of theta
        pi_input = self.pi_input if pixels else (lambda x: x)
        adv = data.advantage
        if cfg.normalize_advantage and len(adv) > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        with torch.no_grad():
            old = tuple(t.detach() for t in self.pi.params(pi_input(obs)))

        def surrogate() -> torch.Tensor:
            log_prob = self.pi.log_prob_of(self.pi.params(pi_input(obs)), data.action)
            return (torch.exp(log_prob - data.log_prob) * adv).mean()

        def mean_kl() -> torch.Tensor:
            return self.pi.kl(old, self.pi.params(pi_input(obs))).mean()

        loss = surrogate()
        g = flat(torch.autograd.grad(loss, self.pi_params))
        grad_kl = flat(torch.autograd.grad(mean_kl(), self.pi_params, create_graph=True))

        def fisher_vector(v: torch.Tensor) -> torch.Tensor:
            hv = torch.autograd.grad(grad_kl @ v, self.pi_params, retain_graph=True)
            return flat(hv) + cfg.cg_damping * v

        direction = conjugate_gradient(fisher_vector, g, cfg.cg_iters)
        step = full_step(direction, fisher_vector(direction), cfg.max_kl)
        # The quadratic model's KL of the full step (delta, unless x'Fx was clamped): a check on the
        # step's scale, which the line search below would otherwise hide.
        kl_pred = 0.5 * step @ fisher_vector(step)
        expected = g @ step
        theta = parameters_to_vector(self.pi_params).detach()
        accepted, kl, improvement, fraction = False, torch.zeros(()), torch.zeros(()), 1.0
        full_step_kl = None
        with torch.no_grad():
            for _ in range(cfg.line_search_steps):
                vector_to_parameters(theta + fraction * step, self.pi_params)
                improvement, kl = surrogate() - loss.detach(), mean_kl()
                if full_step_kl is None:
                    full_step_kl = float(kl)  # the true mean KL of the full step
                if kl <= cfg.max_kl and improvement > 0:
                    accepted = True
                    break
                fraction *= cfg.line_search_decay
            if not accepted:  # no step keeps the trust region: stay where we were
                vector_to_parameters(theta, self.pi_params)

        value_loss, value_terms = torch.zeros(()), {"value_loss": torch.zeros(())}
        for _ in range(cfg.vf_epochs):
            for idx in minibatches(len(data), cfg.batch_size, self.generator):
                x = self.vf_input(obs[idx]) if pixels else obs[idx]
                ret_int = None if data.ret_int is None else data.ret_int[idx]
                value_loss, value_terms = self.value_loss(x, data.ret[idx], ret_int)
                self.vf_opt.zero_grad(set_to_none=True)
                value_loss.backward()
                self.vf_opt.step()
        with torch.no_grad():
            entropy = float(self.pi.entropy_of(self.pi.params(pi_input(obs))).mean())
        metrics = {"surrogate_gain": float(improvement) if accepted else 0.0, "kl": float(kl) if accepted else 0.0,
                   "expected_gain": float(expected.detach()), "full_step_kl_pred": float(kl_pred.detach()),
                   "full_step_kl": full_step_kl if full_step_kl is not None else 0.0,
                   "step_fraction": fraction if accepted else 0.0,
                   "line_search_accepted": float(accepted), "entropy": entropy,
                   **{k: float(v.detach()) for k, v in value_terms.items()}}
        if not self.discrete:
            metrics["std"] = float(self.pi.log_std.detach().exp().mean())
        return metrics

    def state_dict(self) -> dict:
        return {**self._base_state(), "vf_opt": self.vf_opt.state_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self._load_base(state)
        self.vf_opt.load_state_dict(state["vf_opt"])
        self.generator.set_state(state["generator"])
