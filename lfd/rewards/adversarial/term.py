"""The imitation reward term: an adversary trained on policy rows against demo rows, and the
reward it gives each transition.

Both loop families use it. On-policy: each rollout first trains the adversary (``updates`` steps
per ``update_every`` env steps of the rollout), then is scored. Off-policy: every sampled batch is
rescored by the current adversary (old transitions get today's reward), and the adversary trains
on replay every ``update_every`` env steps. A terminated row also gets the absorbing state's value
gamma r_abs / (1 - gamma) in place of the 0 that follows an episode's end (DAC, Kostrikov et al. 2019).
"""

from __future__ import annotations

import numpy as np
import torch


class AdversarialTerm:
    """``learn=True``: trained while the policy learns (reward=imitation|mix); ``False``: a frozen,
    exported reward (reward=learned), scored with the adversary's ``learned_reward``."""

    def __init__(self, adversary, dcfg, gamma: float, device, seed: int, expert: dict | None, learn: bool = True):
        self.adversary, self.dcfg, self.gamma, self.device = adversary, dcfg, gamma, device
        self.expert, self.learn = expert, learn
        self.generator = torch.Generator().manual_seed(seed)
        self.last_update_step = 0

    @property
    def needs_log_prob(self) -> bool:
        return self.adversary.needs_log_prob

    # ------------------------------------------------------------------------------ scoring
    def score(self, rows: dict) -> tuple[np.ndarray, dict]:
        """The term per row (rows: obs, action, next_obs, terminated, and log_pi where needed)."""
        fn = self.adversary.reward if self.learn else self.adversary.learned_reward
        reward = fn(rows).cpu().numpy()
        if not self.adversary.absorbing:
            return reward, {}
        r_abs = self.adversary.absorbing_reward(learned=not self.learn)
        reward = reward + self.gamma * rows["terminated"].cpu().numpy() * r_abs / (1.0 - self.gamma)
        return reward, {"reward/absorbing": r_abs}

    def with_log_pi(self, rows: dict, agent) -> dict:
        if self.needs_log_prob and "log_pi" not in rows:
            with torch.no_grad():
                rows["log_pi"] = agent.log_prob(rows["obs"], rows["action"])
        return rows

    # ----------------------------------------------------------------------------- training
    def train_on_rollout(self, rows: dict, agent) -> dict:
        """On-policy: as many adversary steps per env step as off-policy (updates per update_every)."""
        if not self.learn:
            return {}
        n = rows["obs"].shape[0]
        return self._train(rows, agent, max(self.dcfg.updates, round(self.dcfg.updates * n / self.dcfg.update_every)))

    def maybe_update(self, step: int, sample, agent) -> dict:
        """Off-policy: every ``update_every`` env steps, ``updates`` adversary steps on replay."""
        if not self.learn or step - self.last_update_step < self.dcfg.update_every:
            return {}
        self.last_update_step = step
        batch = sample(self.dcfg.batch_size * self.dcfg.updates)
        rows = batch_rows(batch)
        if batch.demo is not None:  # demo rows mixed into replay batches are not the policy's
            keep = batch.demo == 0
            rows = {k: v[keep] for k, v in rows.items()}
        return self._train(self.with_log_pi(rows, agent), agent, self.dcfg.updates)

    def _train(self, policy_rows: dict, agent, steps: int) -> dict:
        """``steps`` adversary steps, each on a minibatch of policy rows and one of demo rows."""
        n_policy, n_expert = policy_rows["obs"].shape[0], self.expert["obs"].shape[0]
        size = min(self.dcfg.batch_size, n_policy)  # as many policy rows as demo rows (the gradient penalty pairs them)
        sums: dict[str, float] = {}
        for _ in range(steps):
            ip = torch.randint(0, n_policy, (size,), generator=self.generator)
            ie = torch.randint(0, n_expert, (size,), generator=self.generator)
            expert = self.with_log_pi({k: v[ie] for k, v in self.expert.items()}, agent)
            for k, v in self.adversary.update({k: v[ip] for k, v in policy_rows.items()}, expert).items():
                sums[k] = sums.get(k, 0.0) + v
        return {k: v / steps for k, v in sums.items()}

    def state_dict(self) -> dict:
        return {"adversary": self.adversary.state_dict(), "generator": self.generator.get_state(),
                "last_update_step": torch.tensor(self.last_update_step)}

    def load_state_dict(self, state: dict) -> None:
        self.adversary.load_state_dict(state["adversary"])
        self.generator.set_state(state["generator"])
        self.last_update_step = int(state["last_update_step"])


def batch_rows(batch) -> dict:
    """A replay batch as the rows dict reward terms read (with the reward fixed at collection, where replay keeps one)."""
    rows = {"obs": batch.obs, "action": batch.action, "next_obs": batch.next_obs, "terminated": batch.terminated}
    if batch.collected_reward is not None:
        rows["collected_reward"] = batch.collected_reward
    return rows
