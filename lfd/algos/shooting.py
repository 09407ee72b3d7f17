"""Sampling-based trajectory optimisers for model-predictive control (``algo.planner`` of algo=pets).

Each one searches action sequences (T, m) inside the action bounds for the highest return an
``objective(plans (C, T, m)) -> returns (C,)`` gives, where all C candidates are evaluated as one batch
(the model rolls them and their particles out together). ``optimise(objective, mean)`` starts from
``mean``, the previous plan shifted one step (the warm start); it returns the plan to act with and
metrics of the search.

- ``random``: random shooting (Nagabandi et al. 2018, "Neural Network Dynamics for Model-Based Deep RL
  with Model-Free Fine-Tuning"): ``population`` uniform sequences, the best one.
- ``cem``: the cross-entropy method as PETS uses it (Chua et al. 2018; Botev et al. 2013): sample from
  a diagonal Gaussian, refit it to the ``elites`` best, smoothed by ``alpha`` (the weight kept of the
  old mean and variance), for ``iterations`` rounds; act with the final mean. Samples are clipped to the
  bounds (PETS' code truncates the Gaussian instead; clipping keeps every sample at the same cost).
- ``icem``: improved CEM (Pinneri et al. 2020, "Sample-efficient Cross-Entropy Method for Real-time
  Planning"): temporally correlated (coloured, power spectrum 1/f^beta) noise, a population that
  shrinks by ``population_decay`` each iteration, a ``keep_fraction`` of the elites carried into the
  next iteration (and, shifted one step, into the next env step's first), the mean itself added to the
  last iteration's samples, and the best sequence ever seen as the plan; the next env step starts from the
  shifted mean, not from that plan.
- ``mppi``: model-predictive path integral control (Williams, Aldrich & Theodorou 2017, "Information
  Theoretic MPC for Model-Based Reinforcement Learning"), in the form mbrl-lib gives PETS: ``population``
  Gaussian perturbations (std ``noise_std`` times the action half-range) around the warm-started mean,
  each candidate weighted by exp((R - max R) / ``temperature``), the mean replaced by the weighted
  average of the sequences, for ``iterations`` rounds; the noise std stays fixed (MPPI adapts only the
  mean). ``smoothing`` > 0 low-passes each sampled sequence, a_t <- (1 - s)(mean_t + eps_t) +
  s (mean_{t-1} + eps_{t-1}) (the first step against the last action taken), as mbrl-lib's beta does.
"""

from __future__ import annotations

import math

import torch

from lfd.errors import LfdError, one_of

PLANNERS = ("random", "cem", "icem", "mppi")


def coloured_noise(beta: float, shape: tuple, generator: torch.Generator | None = None) -> torch.Tensor:
    """Gaussian noise of ``shape`` (..., T) whose power spectrum along the last axis is 1/f^beta, each
    sequence scaled to unit variance (beta = 0: white; 1: pink; 2: brown). As the ``colorednoise``
    package that iCEM uses: white noise in frequency space, amplitudes times f^(-beta/2)."""
    steps = shape[-1]
    freqs = torch.fft.rfftfreq(steps)
    freqs[0] = 1.0 / steps  # the zero frequency gets the lowest one's amplitude (no infinite DC power)
    scale = freqs ** (-beta / 2.0)
    real = torch.randn(*shape[:-1], len(freqs), generator=generator) * scale
    imag = torch.randn(*shape[:-1], len(freqs), generator=generator) * scale
    # the DC term (and an even length's Nyquist term) is real: its one part carries both parts' power
    imag[..., 0] = 0.0
    real[..., 0] *= math.sqrt(2.0)
    if steps % 2 == 0:
        imag[..., -1] = 0.0
        real[..., -1] *= math.sqrt(2.0)
    noise = torch.fft.irfft(torch.complex(real, imag), n=steps)
    # its exact standard deviation: each complex term adds 4 s^2 / T^2, each real one 2 s^2 / T^2
    middle = scale[1:-1] if steps % 2 == 0 else scale[1:]
    edges = scale[0] ** 2 + (scale[-1] ** 2 if steps % 2 == 0 else 0.0)
    sigma = torch.sqrt(2 * edges + 4 * torch.sum(middle ** 2)) / steps
    return noise / sigma


class Shooting:
    """The seam: ``optimise(objective, mean) -> (plan (T, m), metrics)``; ``reset()`` at episode ends.
    After a search, ``search_mean`` is what the next env step's warm start shifts: the sampling distribution's
    mean (iCEM acts with its best sample but shifts the mean, Pinneri et al. 2020, Algorithm 1), or None to
    shift the plan acted with."""

    def __init__(self, cfg, low: torch.Tensor, high: torch.Tensor, generator: torch.Generator | None = None):
        self.cfg, self.low, self.high, self.generator = cfg, low, high, generator
        self.init_std = (high - low) / 4.0  # PETS' initial variance (ub - lb)^2 / 16
        self.search_mean: torch.Tensor | None = None

    def reset(self) -> None:
        pass

    def clip(self, plans: torch.Tensor) -> torch.Tensor:
        return torch.maximum(torch.minimum(plans, self.high), self.low)

    def optimise(self, objective, mean: torch.Tensor):
        raise NotImplementedError


class RandomShooting(Shooting):
    def optimise(self, objective, mean):
        steps, size = mean.shape
        plans = self.low + (self.high - self.low) * torch.rand(self.cfg.population, steps, size, generator=self.generator)
        returns = objective(plans)
        best = int(torch.argmax(returns))
        return plans[best], {"plan_return": float(returns[best])}


class CEM(Shooting):
    def optimise(self, objective, mean):
        cfg = self.cfg
        std = self.init_std.expand_as(mean).clone()
        best_return = -math.inf
        for _ in range(cfg.iterations):
            noise = torch.randn(cfg.population, *mean.shape, generator=self.generator)
            plans = self.clip(mean + std * noise)
            returns = objective(plans)
            elites = plans[torch.topk(returns, cfg.elites).indices]
            mean = cfg.alpha * mean + (1 - cfg.alpha) * elites.mean(0)
            # PETS smooths the variance, not the standard deviation
            std = torch.sqrt(cfg.alpha * std ** 2 + (1 - cfg.alpha) * elites.var(0, unbiased=False))
            best_return = max(best_return, float(returns.max()))
        return mean, {"plan_return": best_return}


class ICEM(Shooting):
    def __init__(self, cfg, low, high, generator=None):
        super().__init__(cfg, low, high, generator)
        self.kept: torch.Tensor | None = None  # elites of the last env step's search, shifted on

    def reset(self) -> None:
        self.kept = None

    def population_at(self, iteration: int) -> int:
        """N_i = max(N gamma^-i, 2 K) (Pinneri et al., section 3)."""
        return max(int(self.cfg.population * self.cfg.population_decay ** -iteration), 2 * self.cfg.elites)

    def optimise(self, objective, mean):
        cfg = self.cfg
        steps, size = mean.shape
        std = self.init_std.expand_as(mean).clone()
        keep = int(round(cfg.keep_fraction * cfg.elites))
        carried = self._shifted_kept(keep)
        best_plan, best_return = mean, -math.inf
        for i in range(cfg.iterations):
            noise = coloured_noise(cfg.beta, (self.population_at(i), size, steps), self.generator).transpose(1, 2)
            plans = self.clip(mean + std * noise)
            if carried is not None:
                plans = torch.cat([plans, carried])
            if i == cfg.iterations - 1:
                plans = torch.cat([plans, mean[None]])  # the mean itself: what plain CEM would act with
            returns = objective(plans)
            order = torch.topk(returns, min(cfg.elites, len(plans))).indices
            elites = plans[order]
            if float(returns[order[0]]) > best_return:
                best_plan, best_return = plans[order[0]], float(returns[order[0]])
            mean = cfg.alpha * mean + (1 - cfg.alpha) * elites.mean(0)
            std = cfg.alpha * std + (1 - cfg.alpha) * elites.std(0, unbiased=False)
            carried = elites[:keep] if keep else None
        self.kept = elites[:keep] if keep else None
        self.search_mean = mean  # shifted into the next step's search; the best sample is only acted with
        return best_plan, {"plan_return": best_return}

    def _shifted_kept(self, keep: int):
        """The last env step's kept elites, one step on: their tail gets fresh coloured noise around 0
        (as iCEM's reference code refills the shifted elites' final step)."""
        if self.kept is None or keep == 0:
            return None
        steps, size = self.kept.shape[1:]
        tail = self.init_std * coloured_noise(self.cfg.beta, (len(self.kept), size, steps), self.generator)[..., -1]
        return self.clip(torch.cat([self.kept[:, 1:], tail[:, None]], 1))


class MPPI(Shooting):
    def __init__(self, cfg, low, high, generator=None):
        super().__init__(cfg, low, high, generator)
        self.std = cfg.noise_std * (high - low) / 2.0  # noise_std is in units of the action's half-range
        self.previous: torch.Tensor | None = None  # the last action taken (what smoothing starts from)

    def reset(self) -> None:
        self.previous = None

    def optimise(self, objective, mean):
        cfg = self.cfg
        best_return = -math.inf
        for _ in range(cfg.iterations):
            plans = mean + self.std * torch.randn(cfg.population, *mean.shape, generator=self.generator)
            if cfg.smoothing > 0:
                plans = self._smooth(plans)
            plans = self.clip(plans)
            returns = objective(plans)
            best_return = max(best_return, float(returns.max()))
            # -inf (a diverged candidate) weighs 0; all -inf: every candidate counts the same
            returns = torch.where(torch.isnan(returns), -math.inf, returns)
            top = returns.max()
            shifted = returns - top if torch.isfinite(top) else torch.zeros_like(returns)
            weights = torch.softmax(shifted / cfg.temperature, 0)
            mean = torch.einsum("c,ctm->tm", weights, plans)  # a convex combination: inside the bounds
        self.previous = mean[0].clone()
        return mean, {"plan_return": best_return}

    def _smooth(self, plans: torch.Tensor) -> torch.Tensor:
        s = self.cfg.smoothing
        before = torch.cat([(plans[:, :1] if self.previous is None else self.previous.expand_as(plans[:, :1])),
                            plans[:, :-1]], 1)
        return (1 - s) * plans + s * before


def check_planner_config(cfg) -> None:
    """The planner's own keys, said as one line before anything is built (build.py calls it too)."""
    if cfg.planner not in PLANNERS:
        raise one_of("algo.planner", cfg.planner, PLANNERS)
    if cfg.planner in ("cem", "icem") and cfg.population < cfg.elites:
        raise LfdError(f"algo.population ({cfg.population}) must be >= algo.elites ({cfg.elites}): "
                       f"{cfg.planner} refits to the best algo.elites of them")
    if cfg.planner == "mppi":
        if cfg.temperature <= 0 or cfg.noise_std <= 0:
            raise LfdError(f"algo.temperature ({cfg.temperature}) and algo.noise_std ({cfg.noise_std}) must be > 0")
        if not 0.0 <= cfg.smoothing < 1.0:
            raise LfdError(f"algo.smoothing must be in [0, 1), got {cfg.smoothing}")


def build_shooting(cfg, low, high, generator=None) -> Shooting:
    check_planner_config(cfg)
    return {"random": RandomShooting, "cem": CEM, "icem": ICEM, "mppi": MPPI}[cfg.planner](cfg, low, high, generator)
