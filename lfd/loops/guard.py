"""Divergence checks: a run whose losses, weights or actions stop being finite ends, with one line.

Without them a run with a far too large learning rate logged NaN losses, sent NaN actions to the
env, checkpointed NaN weights and ended ``done``. The checks are placed where they cost nothing
measurable: the update metrics once per log line (their means are synced then anyway), the
state about to be checkpointed or evaluated, and each step's actions (a small numpy array).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from lfd.errors import LfdError


class Diverged(LfdError):
    """Training produced a non-finite loss, weight or action; the last finite checkpoint is kept."""


def _message(step: int, what: str) -> str:
    return (f"training diverged at step {step}: {what} is not finite (NaN or inf); the run stops, and its "
            "checkpoints hold only finite weights (try a lower learning rate)")


def _tensors(state, prefix: str = ""):
    """(dotted name, tensor) for every floating-point tensor in a nested state dict."""
    if isinstance(state, torch.Tensor):
        if state.is_floating_point():
            yield prefix, state
    elif isinstance(state, dict):
        for key, value in state.items():
            yield from _tensors(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(state, (list, tuple)):
        for i, value in enumerate(state):
            yield from _tensors(value, f"{prefix}.{i}")
    elif isinstance(state, float) and not math.isfinite(state):
        yield prefix, torch.tensor(state)


def first_nonfinite(state) -> str | None:
    """The name of the first tensor in ``state`` holding a NaN or inf, or None.

    One device sync for the whole state: the per-tensor flags are stacked before they are read.
    """
    named = list(_tensors(state))
    if not named:
        return None
    flags = torch.stack([torch.isfinite(t).all().to("cpu") for _, t in named])
    if bool(flags.all()):
        return None
    return named[int((~flags).nonzero()[0])][0]


def check_state(state: dict, step: int) -> None:
    """Before a checkpoint or an evaluation: every tensor of the state is finite."""
    bad = first_nonfinite(state)
    if bad is not None:
        raise Diverged(_message(step, f"'{bad}'"))


def check_metrics(metrics: dict, step: int) -> None:
    """The update metrics of a log line (floats, or tensors for the on-policy update)."""
    for key, value in metrics.items():
        if isinstance(value, torch.Tensor):
            value = value.detach().float().mean().item()
        if isinstance(value, float) and not math.isfinite(value):
            raise Diverged(_message(step, f"the update's {key}"))


def check_actions(action: np.ndarray, step: int, state_fn) -> None:
    """Before env.step: a non-finite action never reaches the env. ``state_fn()`` gives the state
    searched for the cause, so the message names the weight that went first, when one did."""
    if np.isfinite(action).all():
        return
    bad = first_nonfinite(state_fn())
    raise Diverged(_message(step, "the policy's action" + (f" (and '{bad}')" if bad else
                                                            " (the weights are finite: check the observations)")))
