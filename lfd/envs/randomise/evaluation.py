"""Evaluation envs: wrapped as the run was trained, with the parameters an evaluation changes.

A policy trained with ``randomisation.observe=true`` reads its run's parameter factors at the end
of every observation, so each env it is evaluated on must carry a wrapper with the same
parameters in the same order, or the input has the wrong size. An evaluation may change other
parameters than the run observed (a robustness grid over ``body_mass`` of a run that observed
``density``), so each parameter it changes is matched to an observed one by what it touches
(fields, element names, scale or offset): a match is written by the observing wrapper, and the
policy sees its true value; the rest go to a second, inner wrapper whose values the policy
cannot see (they are hidden from it, as they would be on a real robot). Observed parameters the
evaluation does not change stay nominal.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import gymnasium as gym

from lfd.envs.randomise import RandomisedEnv, dynamics_params, is_active
from lfd.envs.randomise.dynamics import Param
from lfd.errors import LfdError


@dataclasses.dataclass
class EvalEnv:
    """The env to evaluate on, and the wrappers that set its parameters."""

    env: gym.Env
    observed: Optional[RandomisedEnv]  # the outer wrapper: noise, and the parameters the policy observes
    hidden: Optional[RandomisedEnv]  # the inner wrapper: parameters the policy cannot see
    to_observed: dict  # evaluation label -> the run's observed label it writes

    def fix(self, values: dict) -> None:
        """Pin parameters (evaluation label -> value) for every following episode; the rest nominal."""
        if self.observed is not None and self.observed.params:
            self.observed.fix({self.to_observed[k]: v for k, v in values.items() if k in self.to_observed})
        if self.hidden is not None:
            self.hidden.fix({k: v for k, v in values.items() if k not in self.to_observed})

    def read_back(self) -> dict:
        """Every evaluation parameter's value as the simulator holds it now (evaluation label -> value)."""
        out = {}
        if self.observed is not None and self.observed.dynamics is not None:
            live = dict(zip((p.label for p in self.observed.params), self.observed.dynamics.read_back()))
            out.update({label: live[run_label] for label, run_label in self.to_observed.items()})
        if self.hidden is not None and self.hidden.dynamics is not None:
            out.update(zip((p.label for p in self.hidden.params), self.hidden.dynamics.read_back()))
        return out

    def close(self) -> None:
        self.env.close()


def observed_params(run_cfg) -> list[Param]:
    """The parameters a run appended to its observations (none unless randomisation.observe)."""
    return dynamics_params(run_cfg.randomisation, run_cfg.env) if run_cfg.randomisation.observe else []


def same_target(a: Param, b: Param) -> bool:
    """Whether two parameters write the same elements of the same fields in the same way."""
    return (a.label == b.label or set(a.fields) == set(b.fields)) and a.names == b.names and \
        (a.mode == "add") == (b.mode == "add")


def split_params(params: list[Param], observed: list[Param]) -> tuple[list[Param], list[Param], dict]:
    """(the observing wrapper's parameters, the hidden ones, evaluation label -> observed label)."""
    outer, taken, to_observed = [], set(), {}
    for run_param in observed:
        match = next((p for p in params if p.label not in taken and same_target(p, run_param)), None)
        if match is None:  # observed but not changed: the policy sees its nominal factor
            outer.append(dataclasses.replace(run_param, low=run_param.nominal, high=run_param.nominal, exclude=None))
            continue
        taken.add(match.label)
        to_observed[match.label] = run_param.label
        outer.append(dataclasses.replace(run_param, low=match.low, high=match.high, exclude=match.exclude,
                                         contact=match.contact))  # (lfd eval contact= may set it)
    return outer, [p for p in params if p.label not in taken], to_observed


def build_eval_env(run_cfg, params: list[Param], rcfg=None, render_mode=None) -> EvalEnv:
    """The run's env with ``params`` drawn every episode (or pinned with :meth:`EvalEnv.fix`) and
    ``rcfg``'s observation, action and visual perturbations (None: none); observing as trained."""
    from lfd.config import RandomisationConfig
    from lfd.envs.make import make_env

    rcfg = RandomisationConfig() if rcfg is None else rcfg
    observing = run_cfg.randomisation.observe
    if observing:
        outer_params, hidden, to_observed = split_params(params, observed_params(run_cfg))
    else:
        outer_params, hidden, to_observed = list(params), [], {p.label: p.label for p in params}
    hidden_args = None
    if hidden:  # its own stream: the same reset seed must not give it the observing wrapper's numbers
        hidden_args = {"cfg": RandomisationConfig(name="hidden", dynamics=True), "params": hidden, "adr": None,
                       "active": True, "log_path": None, "stream": 1}
    env = make_env(run_cfg.env, render_mode=render_mode, randomise=hidden_args)
    hidden_env = env if hidden else None
    outer_cfg = dataclasses.replace(rcfg, dynamics=bool(outer_params), adr=None, observe=observing)
    observed_env = None
    if is_active(outer_cfg) or outer_params:
        try:
            observed_env = env = RandomisedEnv(env, outer_cfg, outer_params)
        except LfdError:
            env.close()
            raise
    return EvalEnv(env, observed_env, hidden_env, to_observed)
