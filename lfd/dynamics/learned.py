"""Learned dynamics models: a probabilistic ensemble (``dynamics=ensemble``) and one deterministic MLP
(``dynamics=mlp``, the baseline it is compared against).

Chua, Calandra, McAllister & Levine (2018), "Deep Reinforcement Learning in a Handful of Trials using
Probabilistic Dynamics Models" (PETS): N members, each a Gaussian MLP that predicts the state's change
and the reward, mean and log-variance, from (s, a):

    (s' - s, r) ~ N(mu_theta(s, a), diag(exp(logvar_theta(s, a))))

- log-variance bounded softly, as the paper's code does: logvar = max - softplus(max - raw), then
  logvar = min + softplus(logvar - min), with ``max`` and ``min`` learned per output and pulled
  together by 0.01 (sum max - sum min) in the loss (so the bounds tighten to the data's noise);
- inputs (s, a) and targets (s' - s, r) normalised by the data's mean and standard deviation, fitted
  on the training split at each fit;
- trained by the Gaussian NLL on bootstrap resamples (one per member) of the training split, with a
  held-out split and early stopping on its MSE; each member keeps its best held-out weights, and the
  ``elites`` members with the lowest held-out MSE are the ones that propagate particles (that MSE is
  the state's and the reward's, or the state's alone where the planner computes the reward itself:
  ``reward_scored``);
- members are one batched computation: every layer's weights are an (N, in, out) tensor applied with
  ``torch.baddbmm``, so N members and all particles of all candidates cost one call per layer.

Propagation (the paper's trajectory sampling): each particle is carried by one elite; TS1 draws a new
elite for every particle at every step, TSinf draws it once per plan and keeps it. A particle's next
state is sampled from its member's Gaussian; the reward head's mean is the learned reward.

The planning state is the observation (``read_state``): a learned model plans on what it sees.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from lfd.dynamics.base import Dynamics, env_identity
from lfd.errors import LfdError

PROPAGATIONS = ("ts1", "tsinf")
LOGVAR_BOUND_WEIGHT = 0.01  # the paper's code: 0.01 * (sum max_logvar - sum min_logvar)


class BatchedLinear(torch.nn.Module):
    """N independent linear layers as one (N, in, out) weight: y_n = x_n W_n + b_n for all n at once."""

    def __init__(self, members: int, inputs: int, outputs: int):
        super().__init__()
        bound = 1.0 / math.sqrt(inputs)  # torch.nn.Linear's default init, per member
        self.weight = torch.nn.Parameter(torch.empty(members, inputs, outputs).uniform_(-bound, bound))
        self.bias = torch.nn.Parameter(torch.empty(members, 1, outputs).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # x: (N, B, in)
        return torch.baddbmm(self.bias, x, self.weight)


class GaussianEnsemble(torch.nn.Module):
    """N MLPs (SiLU, as the paper's swish) predicting mean and bounded log-variance, or only the mean."""

    def __init__(self, members: int, inputs: int, outputs: int, hidden: int, layers: int, probabilistic: bool):
        super().__init__()
        sizes = [inputs] + [hidden] * layers
        self.hidden = torch.nn.ModuleList(BatchedLinear(members, a, b) for a, b in zip(sizes, sizes[1:]))
        self.head = BatchedLinear(members, sizes[-1], 2 * outputs if probabilistic else outputs)
        self.members, self.outputs, self.probabilistic = members, outputs, probabilistic
        # The soft bounds start wide (the paper's -10 and 0.5, in normalised units) and are learned.
        self.max_logvar = torch.nn.Parameter(torch.full((members, 1, outputs), 0.5))
        self.min_logvar = torch.nn.Parameter(torch.full((members, 1, outputs), -10.0))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(mean, logvar) of shape (N, B, outputs) for inputs (N, B, in); logvar is None if deterministic."""
        for layer in self.hidden:
            x = F.silu(layer(x))
        out = self.head(x)
        if not self.probabilistic:
            return out, None
        mean, raw = out[..., :self.outputs], out[..., self.outputs:]
        logvar = self.max_logvar - F.softplus(self.max_logvar - raw)
        logvar = self.min_logvar + F.softplus(logvar - self.min_logvar)
        return mean, logvar

    def loss(self, mean, logvar, target) -> torch.Tensor:
        """Gaussian NLL (constant dropped) summed over outputs, mean over rows, summed over members;
        the deterministic model's is the squared error."""
        if logvar is None:
            return ((mean - target) ** 2).sum(-1).mean(-1).sum()
        nll = (((mean - target) ** 2) * torch.exp(-logvar) + logvar).sum(-1).mean(-1).sum()
        return nll + LOGVAR_BOUND_WEIGHT * (self.max_logvar.sum() - self.min_logvar.sum())


class Standardiser:
    """x -> (x - mean) / std, fitted on data (std floored: a constant input stays finite)."""

    def __init__(self, size: int):
        self.mean, self.std = torch.zeros(size), torch.ones(size)

    def fit(self, data: torch.Tensor) -> None:
        self.mean = data.mean(0)
        self.std = data.std(0).clamp_min(1e-6) if len(data) > 1 else torch.ones(data.shape[1])

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def state_dict(self) -> dict:
        return {"mean": self.mean.clone(), "std": self.std.clone()}

    def load_state_dict(self, state: dict) -> None:
        self.mean, self.std = state["mean"].float(), state["std"].float()


class LearnedDynamics(Dynamics):
    """A model learned from the transitions the planning loop collects; see the module docstring.
    ``dynamics=ensemble``: N probabilistic members, ``elites`` of them propagate; ``dynamics=mlp``: one
    deterministic member (its TS is trivial: every particle follows the mean)."""

    learned = True
    state_names = "(the observation)"

    def __init__(self, cfg, env, state_size: int | None = None):
        """``state_size``: the length of the state it models (default: the env's flat observation's;
        lfd/dynamics/residual.py gives the simulator state's)."""
        obs_shape = env.observation_space.shape if state_size is None else (state_size,)
        if obs_shape is None or len(obs_shape) != 1:
            raise LfdError(f"dynamics={cfg.name} models flat observations; this env's are {env.observation_space}")
        self.cfg = cfg
        self.probabilistic = cfg.name == "ensemble"
        self.members = cfg.members if self.probabilistic else 1
        self.elite_count = cfg.elites if self.probabilistic else 1
        if self.elite_count > self.members:
            raise LfdError(f"dynamics.elites ({self.elite_count}) must be <= dynamics.members ({self.members})")
        self.propagation = cfg.propagation if self.probabilistic else "tsinf"
        if self.propagation not in PROPAGATIONS:
            raise LfdError(f"unknown dynamics.propagation '{self.propagation}'; valid: {', '.join(PROPAGATIONS)}")
        self.state_size = self.tangent_size = int(obs_shape[0])
        self.position_size = 0
        self.action_size = int(env.action_space.shape[0])
        self.action_low = np.asarray(env.action_space.low, dtype=np.float64)
        self.action_high = np.asarray(env.action_space.high, dtype=np.float64)
        unwrapped = env.unwrapped
        self.dt = float(getattr(unwrapped, "dt", 1.0))
        self.env_id, self.env_kwargs = env_identity(env, type(unwrapped).__name__)
        inputs, outputs = self.state_size + self.action_size, self.state_size + 1  # (s, a) -> (s' - s, r)
        self.net = GaussianEnsemble(self.members, inputs, outputs, cfg.hidden, cfg.layers, self.probabilistic)
        self.input_norm, self.target_norm = Standardiser(inputs), Standardiser(outputs)
        self.elites = torch.arange(self.elite_count)
        self.assignment: torch.Tensor | None = None  # each particle's elite (index into self.elites), last rollout
        self.fitted = False
        # Whether the held-out score that stops training and picks the elites counts the reward output. A
        # planner that computes rewards itself (PETS with a known reward) sets it False: a reward the model
        # can't predict (InvertedPendulum's 0 at the terminal step: most of the held-out error) then
        # can't stop the state outputs' training after a few epochs.
        self.reward_scored = True

    # ------------------------------------------------------------------------ the Dynamics seam
    def read_state(self, env, obs) -> np.ndarray:
        return np.asarray(obs, dtype=np.float64).reshape(-1)

    def default_setpoint(self) -> np.ndarray:
        raise LfdError(f"dynamics={self.cfg.name} is a learned model: it has no setpoint; give algo.setpoint= "
                       "(and algo.state_weights=) for a quadratic cost, or plan with algo=pets")

    @torch.no_grad()
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The elites' mean prediction of s'."""
        mean = self.predict_mean(torch.as_tensor(x, dtype=torch.float32)[None],
                                 torch.as_tensor(self.clip_action(u), dtype=torch.float32)[None])
        return mean[0, :-1].double().numpy()

    def linearise(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians of the elites' mean prediction of s', by autograd."""
        xs, us = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(u, dtype=torch.float32)
        a, b = torch.autograd.functional.jacobian(lambda s, v: self.predict_mean(s[None], v[None])[0, :-1], (xs, us))
        return a.double().numpy(), b.double().numpy()

    # ---------------------------------------------------------------------------- predictions
    def forward_members(self, states: torch.Tensor, actions: torch.Tensor):
        """Every member on the same rows: (mean, logvar) of (s' - s, r) in env units, (N, B, state + 1)."""
        inputs = self.input_norm(torch.cat([states, actions], -1)).expand(self.members, -1, -1)
        mean, logvar = self.net(inputs)
        std = self.target_norm.std
        return mean * std + self.target_norm.mean, None if logvar is None else logvar + 2 * torch.log(std)

    def predict_mean(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The elites' mean (s', r), averaged over elites: (B, state + 1)."""
        mean, _ = self.forward_members(states, actions)
        mean = mean[self.elites].mean(0)
        return torch.cat([states + mean[:, :-1], mean[:, -1:]], -1)

    def new_assignment(self, rows: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """Each row's elite, balanced: a random permutation dealt round the elites."""
        order = torch.randperm(rows, generator=generator)
        assignment = torch.empty(rows, dtype=torch.long)
        assignment[order] = torch.arange(rows) % self.elite_count
        return assignment

    def propagate(self, states: torch.Tensor, actions: torch.Tensor, assignment: torch.Tensor,
                  generator: torch.Generator | None = None,
                  sample_reward: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """One step of every particle through its own elite: (s' sampled, r mean), shapes (R, state), (R,);
        ``sample_reward`` draws r from its Gaussian too (MBPO's rollouts: the paper samples both).

        Rows are grouped by elite into one (E, R / E, in) batch (padded with a dummy row where R is not
        a multiple of E), so each row runs through only its own member, all in one batched forward."""
        rows = len(states)
        index = self._group_index(assignment)
        grouped = self._grouped(torch.cat([states, actions], -1), index)  # (E, per_member, in)
        delta, reward = self._grouped_step(grouped, self._elite_weights(), generator, sample_reward)
        out = self._ungrouped(torch.cat([delta, reward], -1), index, rows)
        return states + out[:, :-1], out[:, -1]

    def _group_index(self, assignment: torch.Tensor) -> torch.Tensor:
        """(E, per_member) row numbers, each elite's rows in order, padded with the dummy row ``R``."""
        rows, elites = len(assignment), self.elite_count
        per_member = -(-rows // elites)
        sorted_rows = torch.argsort(assignment, stable=True)
        counts = torch.bincount(assignment, minlength=elites)
        slot = torch.arange(rows) - torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
        index = torch.full((elites, per_member), rows, dtype=torch.long)
        index[assignment[sorted_rows], slot] = sorted_rows
        return index

    @staticmethod
    def _grouped(x: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """Rows (R, ...) to groups (E, per_member, ...); the dummy row repeats row 0 (its results are dropped)."""
        return torch.cat([x, x[:1]], 0)[index]

    @staticmethod
    def _ungrouped(x: torch.Tensor, index: torch.Tensor, rows: int) -> torch.Tensor:
        """Groups (E, per_member, ...) back to rows (R, ...), the dummy row dropped."""
        out = torch.empty(rows + 1, *x.shape[2:])
        out[index.reshape(-1)] = x.reshape(-1, *x.shape[2:])
        return out[:rows]

    def _elite_weights(self) -> dict:
        """The elites' slices of the ensemble's weights (indexing copies them: a rollout takes them once)."""
        elites = self.elites
        weights = {"layers": [(layer.bias[elites], layer.weight[elites]) for layer in self.net.hidden],
                   "head": (self.net.head.bias[elites], self.net.head.weight[elites])}
        if self.probabilistic:
            weights["logvar_bounds"] = (self.net.max_logvar[elites], self.net.min_logvar[elites])
        return weights

    def _grouped_step(self, inputs: torch.Tensor, weights: dict, generator: torch.Generator | None,
                      sample_reward: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Grouped (s, a) rows (E, B, in) through their elites: (delta sampled, r) in env units, (E, B, n), (E, B, 1)."""
        mean, logvar = self._elite_forward(self.input_norm(inputs), weights)
        std = self.target_norm.std
        mean = mean * std + self.target_norm.mean
        if logvar is None:
            return mean[..., :-1], mean[..., -1:]
        noise = torch.randn(mean.shape, generator=generator)
        sampled = mean + torch.exp(0.5 * logvar) * std * noise
        return sampled[..., :-1], sampled[..., -1:] if sample_reward else mean[..., -1:]

    def _elite_forward(self, x: torch.Tensor, weights: dict):
        """The elites' forward on (E, B, in) with :meth:`_elite_weights`' slices."""
        for bias, weight in weights["layers"]:
            x = F.silu(torch.baddbmm(bias, x, weight))
        bias, weight = weights["head"]
        out = torch.baddbmm(bias, x, weight)
        if not self.probabilistic:
            return out, None
        n = self.net.outputs
        mean, raw = out[..., :n], out[..., n:]
        hi, lo = weights["logvar_bounds"]
        logvar = hi - F.softplus(hi - raw)
        return mean, lo + F.softplus(logvar - lo)

    @torch.no_grad()
    def rollout_batch(self, x0: np.ndarray, plans: torch.Tensor, particles: int,
                      generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Every candidate plan (C, T, m), ``particles`` particles each, from x0: states (C, P, T + 1, n)
        and learned rewards (C, P, T). TSinf keeps ``self.assignment`` for the whole rollout; TS1 draws
        a new one every step (``self.assignment`` is then the last step's).

        TSinf's particles keep their elite, so the rollout stays grouped by elite from the first step to
        the last (one grouping, one ungrouping, the elites' weights sliced once); TS1 regroups every step
        (:meth:`propagate`). Both draw the same noise in the same order, so they agree on one assignment."""
        candidates, steps, _ = plans.shape
        rows = candidates * particles
        state = torch.as_tensor(x0, dtype=torch.float32).expand(rows, -1)
        actions = plans.repeat_interleave(particles, 0)  # row = candidate * P + particle
        assignment = self.new_assignment(rows, generator)
        if self.propagation == "tsinf":
            states, rewards = self._rollout_grouped(state, actions, assignment, generator)
        else:
            states, rewards = [state], []
            for t in range(steps):
                if t > 0:
                    assignment = self.new_assignment(rows, generator)
                state, reward = self.propagate(state, actions[:, t], assignment, generator)
                states.append(state)
                rewards.append(reward)
            states, rewards = torch.stack(states, 1), torch.stack(rewards, 1)
        self.assignment = assignment
        return states.reshape(candidates, particles, steps + 1, -1), rewards.reshape(candidates, particles, steps)

    def _rollout_grouped(self, state: torch.Tensor, actions: torch.Tensor, assignment: torch.Tensor,
                         generator: torch.Generator | None) -> tuple[torch.Tensor, torch.Tensor]:
        """Rows (R, n) and their actions (R, T, m), each on its one elite for all T steps: (R, T + 1, n), (R, T)."""
        rows, steps = actions.shape[:2]
        index, weights = self._group_index(assignment), self._elite_weights()
        state, actions = self._grouped(state, index), self._grouped(actions, index)
        states, rewards = [state], []
        for t in range(steps):
            delta, reward = self._grouped_step(torch.cat([state, actions[:, :, t]], -1), weights, generator)
            state = state + delta
            states.append(state)
            rewards.append(reward[..., 0])
        return (self._ungrouped(torch.stack(states, 2), index, rows),
                self._ungrouped(torch.stack(rewards, 2), index, rows))

    # ------------------------------------------------------------------------------- training
    def fit(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
            generator: torch.Generator | None = None) -> dict:
        """Train on all transitions (see the module docstring); returns train/val NLL and MSE."""
        cfg = self.cfg
        inputs = torch.as_tensor(np.concatenate([obs, actions], -1), dtype=torch.float32)
        targets = torch.as_tensor(np.concatenate([next_obs - obs, rewards[:, None]], -1), dtype=torch.float32)
        rows = len(inputs)
        held = int(round(cfg.holdout_fraction * rows)) if rows >= 10 else 0
        order = torch.randperm(rows, generator=generator)
        val, train = order[:held], order[held:]
        self.input_norm.fit(inputs[train])
        self.target_norm.fit(targets[train])
        x, y = self.input_norm(inputs), self.target_norm(targets)
        # one bootstrap resample of the training split per member (the deterministic MLP: the split itself)
        boot = (train[torch.randint(len(train), (self.members, len(train)), generator=generator)]
                if self.probabilistic else train[None])
        optimiser = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        epochs, best = fit_with_early_stopping(
            self.net, cfg.epochs, cfg.patience, lambda: self._epoch(x, y, boot, optimiser, generator),
            (lambda: self._held_out_score(x[val], y[val])) if held else None, per_member=True,
            improvement=cfg.improvement)
        if held:
            self.elites = torch.sort(torch.argsort(best)[:self.elite_count]).values
        self.fitted = True
        return self._fit_metrics(x, y, train, val, epochs)

    def _epoch(self, x, y, boot, optimiser, generator) -> None:
        size = boot.shape[1]
        shuffled = boot[:, torch.randperm(size, generator=generator)]
        for start in range(0, size, self.cfg.batch_size):
            index = shuffled[:, start:start + self.cfg.batch_size]  # (N, B): each member its own rows
            mean, logvar = self.net(x[index])
            loss = self.net.loss(mean, logvar, y[index])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()

    @torch.no_grad()
    def _held_out_score(self, x, y) -> torch.Tensor:
        """Each member's MSE (normalised units) over the scored outputs: the state's, and the reward's
        if ``reward_scored``."""
        mean, _ = self.net(x.expand(self.members, -1, -1))
        scored = self.state_size + (1 if self.reward_scored else 0)
        return ((mean - y)[..., :scored] ** 2).mean((1, 2))

    @torch.no_grad()
    def _member_errors(self, x, y) -> tuple[torch.Tensor, torch.Tensor]:
        """Each member's MSE and Gaussian NLL (per output, normalised units) on rows (x, y)."""
        mean, logvar = self.net(x.expand(self.members, -1, -1))
        mse = ((mean - y) ** 2).mean((1, 2))
        if logvar is None:
            return mse, mse
        nll = 0.5 * (((mean - y) ** 2) * torch.exp(-logvar) + logvar + math.log(2 * math.pi)).mean((1, 2))
        return mse, nll

    def _fit_metrics(self, x, y, train, val, epochs: int) -> dict:
        mse, nll = self._member_errors(x[train], y[train])
        out = {"model_train_mse": float(mse[self.elites].mean()), "model_train_nll": float(nll[self.elites].mean()),
               "model_epochs": epochs, "model_rows": len(x)}
        if len(val):
            mse, nll = self._member_errors(x[val], y[val])
            out.update(model_val_mse=float(mse[self.elites].mean()), model_val_nll=float(nll[self.elites].mean()),
                       model_val_score=float(self._held_out_score(x[val], y[val])[self.elites].mean()))
        return out

    # ----------------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict:
        return {"net": {k: v.clone() for k, v in self.net.state_dict().items()},
                "input_norm": self.input_norm.state_dict(), "target_norm": self.target_norm.state_dict(),
                "elites": self.elites.clone(), "fitted": torch.tensor(self.fitted)}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.input_norm.load_state_dict(state["input_norm"])
        self.target_norm.load_state_dict(state["target_norm"])
        self.elites = state["elites"].long()
        self.fitted = bool(state["fitted"])

    def describe(self) -> str:
        if self.probabilistic:
            return (f"ensemble of {self.members} Gaussian MLPs ({self.cfg.layers}x{self.cfg.hidden}), "
                    f"{self.elite_count} elites, {self.propagation.upper()} propagation")
        return f"deterministic MLP ({self.cfg.layers}x{self.cfg.hidden})"


def fit_with_early_stopping(net: torch.nn.Module, epochs: int, patience: int, run_epoch, held_out_score=None,
                            per_member: bool = False, improvement: float = 0.01) -> tuple[int, torch.Tensor | None]:
    """The learned models' training schedule: up to ``epochs`` calls of ``run_epoch``; after each, the
    held-out score (lower is better: a float, or one per ensemble member). Each member keeps the weights
    of its best score (``per_member``: every parameter's first axis is the member; else the whole net is
    one). Training stops after ``patience`` epochs in which no member's score fell by more than the
    fraction ``improvement`` below its score at its last such gain: Janner et al.'s MBPO code and
    mbrl-lib stop at 1%. Slow gains add up: a member gaining 0.5% an epoch resets the count every second
    epoch. With no held-out rows (``held_out_score`` None) every epoch runs and the last weights stay.
    Returns (epochs run, best scores or None)."""
    best_state = {k: v.clone() for k, v in net.state_dict().items()}
    best = reference = None  # each member's best score; its score at its last gain of more than ``improvement``
    stale, done = 0, 0
    for done in range(1, epochs + 1):
        run_epoch()
        if held_out_score is None:
            continue
        score = torch.as_tensor(held_out_score()).reshape(-1)
        if best is None:
            best, reference = torch.full_like(score, math.inf), torch.full_like(score, math.inf)
        better = score < best  # any gain keeps the weights; only a large one keeps training going
        if better.any():
            best = torch.where(better, score, best)
            for name, value in net.state_dict().items():
                if per_member:
                    best_state[name][better] = value[better]
                else:
                    best_state[name] = value.clone()
        gained = score < reference * (1 - improvement)
        if gained.any():
            reference = torch.where(gained, score, reference)
            stale = 0
        else:
            stale += 1
            if stale >= patience:
                break
    if held_out_score is not None:
        net.load_state_dict(best_state)
    return done, best
