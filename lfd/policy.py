"""The ``act(obs) -> action`` seam: a trained agent seen from the environment's side.

It flattens goal observations, keeps the batch dimension the env gave, and maps the networks'
[-1, 1] actions to the env's bounds. Evaluation, and later DAgger and demo collection, use this
seam for learned policies and scripted experts alike.
"""

from __future__ import annotations

import numpy as np
import torch

from lfd.envs.make import EnvSpec, policy_input


class Policy:
    def __init__(self, agent, spec: EnvSpec, device: torch.device):
        self.agent, self.spec, self.device = agent, spec, device

    def act(self, obs, deterministic: bool = True) -> np.ndarray:
        x = policy_input(obs)
        single = x.ndim == 1
        x = torch.as_tensor(x[None] if single else x, device=self.device)
        action = self.agent.act(x, deterministic).cpu().numpy()
        action = self.spec.to_env_action(action[0] if single else action)
        return action.astype(np.float32)
