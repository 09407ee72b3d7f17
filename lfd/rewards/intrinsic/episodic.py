"""Episodic curiosity through reachability.

Savinov, Raichuk, Marinier, Vincent, Pollefeys, Lillicrap, Gelly (2018), "Episodic Curiosity
through Reachability".

An embedding network E and a comparator C, together the reachability network
R(o_i, o_j) = C(E(o_i), E(o_j)) = P(o_j is reachable from o_i within k steps), trained with
binary cross-entropy on pairs of the agent's own observations from one episode,

    y = 1 if |i - j| <= k,   y = 0 if |i - j| >= gamma k,   L = BCE(C(E(o_i), E(o_j)), y).

Each env keeps an episodic memory M of embeddings, emptied when its episode ends and seeded with
the episode's first observation. On every env step the reached observation o' is compared with
every entry,

    c = percentile_p { C(E(o'), m) : m in M }      (p = similarity_percentile, the paper's 90)
    b = 1 - c                                      (the paper's beta - c with beta = 1; alpha is
                                                    reward.bonus_weight)

and E(o') is added to M when b > novelty_threshold (a random entry is replaced when M is full).

The bonus depends on the memory at the moment of the visit, so it is computed at collection time
(in ``observe``) and stored; ``reward(rows)`` returns the stored bonuses of the latest steps. The
pair source lives here too: ``observe`` appends every env's reached observation to a per-env ring
of the last ``trajectory_steps`` steps, with episode ids and the step's bonus. ``update(rows)``
draws its pairs from that ring (``rows`` only gives the batch size: replay and rollout minibatches
have lost the temporal order pairs need). Pairs are balanced: half reachable (gap uniform in
[1, k]), half unreachable (gap uniform in [gamma k, 4 gamma k]), both within one episode of one env;
a step with no valid pair of either kind (episodes still shorter than gamma k) trains nothing.

Only the on-policy loop: a rollout is scored right after it is collected, in collection order
(row t * num_envs + env), so ``reward`` finds its bonuses as the ring's last steps and checks them
against the rows' observations. Replay batches would need a bonus per replay row; off-policy
algorithms are refused by :func:`lfd.rewards.intrinsic.check_bonus_config`.

Checkpoints hold the networks, the optimizer, the whitening statistics, the random generator and
the trajectory ring. Memories are not saved: a resumed on-policy run starts fresh episodes, so each
env's memory starts empty and the ring's episode ids move on (no pair spans the resume).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lfd.errors import LfdError
from lfd.models.mlp import mlp
from lfd.models.normalizer import RunningNormalizer

NEGATIVE_SPAN = 4  # unreachable gaps are drawn from [gamma k, NEGATIVE_SPAN * gamma k]
CANDIDATES = 4  # pair candidates drawn per pair wanted (invalid ones, across episode ends, are dropped)


def masked_percentile(values: torch.Tensor, count: torch.Tensor, q: float) -> torch.Tensor:
    """Per row, the q-th quantile (q in [0, 1], linear interpolation as numpy's default) of the first
    ``count[row]`` entries of ``values`` (rows, width); every count >= 1."""
    width = values.shape[1]
    valid = torch.arange(width, device=values.device)[None, :] < count[:, None]
    ordered = torch.where(valid, values, torch.full_like(values, float("inf"))).sort(dim=1).values
    pos = q * (count - 1).to(values.dtype)
    lo = pos.floor().long()
    hi = torch.minimum(lo + 1, count - 1)
    frac = pos - lo.to(values.dtype)
    v_lo, v_hi = ordered.gather(1, lo[:, None])[:, 0], ordered.gather(1, hi[:, None])[:, 0]
    return v_lo + frac * (v_hi - v_lo)


class EpisodicCuriosity:
    def __init__(self, cfg, icfg, state_dim: int, action_dim: int, discrete: bool, device, seed: int):
        if cfg.negative_gap <= cfg.reachable_steps:
            raise LfdError(f"reward.intrinsic.episodic.negative_gap ({cfg.negative_gap}) must be greater than "
                           f"reachable_steps ({cfg.reachable_steps}): pairs between them would be both labels")
        torch.manual_seed(seed + 17)
        self.cfg, self.device, self.state_dim = cfg, device, state_dim
        self.embed = mlp(state_dim, list(cfg.hidden), cfg.embedding, "relu").to(device)
        self.compare = mlp(2 * cfg.embedding, list(cfg.hidden), 1, "relu").to(device)
        self.optimizer = torch.optim.Adam([*self.embed.parameters(), *self.compare.parameters()], lr=icfg.lr)
        self.whiten = RunningNormalizer(state_dim, clip=5.0, eps=1e-4, device=device)
        self.generator = torch.Generator().manual_seed(seed + 19)  # pair draws and memory replacements
        self.num_envs = 0  # known at the first observed step (or from a checkpoint)

    # ------------------------------------------------------------------------- buffers
    def _allocate(self, num_envs: int) -> None:
        n, steps, d = num_envs, self.cfg.trajectory_steps, self.state_dim
        self.num_envs = n
        self.traj_obs = torch.zeros(n, steps, d, device=self.device)  # reached observations (raw states)
        self.traj_bonus = torch.zeros(n, steps, device=self.device)  # their collection-time bonuses
        self.traj_episode = torch.full((n, steps), -1, dtype=torch.long, device=self.device)  # episode ids
        self.written = 0  # steps written (every env steps together), so ring slot = step % trajectory_steps
        self.episode = torch.zeros(n, dtype=torch.long, device=self.device)  # each env's current episode id
        self._reset_memories()

    def _reset_memories(self) -> None:
        self.memory = torch.zeros(self.num_envs, self.cfg.memory, self.cfg.embedding, device=self.device)
        self.memory_count = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)

    # -------------------------------------------------------------------------- networks
    def _embedding(self, obs: torch.Tensor) -> torch.Tensor:
        return self.embed(self.whiten(obs))

    def _logit(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return self.compare(torch.cat([a, b], dim=-1))[..., 0]

    @torch.no_grad()
    def novelty(self, next_obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """b = 1 - percentile_p C(E(o'), m) over each env's memory (row i against env i's memory),
        and the embeddings E(o'). Every memory holds at least one entry."""
        e = self._embedding(next_obs)
        n, size = self.memory.shape[:2]
        scores = torch.sigmoid(self._logit(e[:, None, :].expand(n, size, -1), self.memory))
        similarity = masked_percentile(scores, self.memory_count, self.cfg.similarity_percentile / 100.0)
        return 1.0 - similarity, e

    # ---------------------------------------------------------------------- the interface
    @torch.no_grad()
    def observe(self, rows: dict, done) -> torch.Tensor:
        """One env step (rows in env order): seed empty memories with the step's first observation,
        score the reached one against the memory, remember it if novel, store step and bonus in the
        ring, and empty the memories of envs whose episode ended; return the step's bonuses."""
        obs, next_obs = rows["obs"], rows["next_obs"]
        if self.num_envs == 0:
            self._allocate(next_obs.shape[0])
        self.whiten.update(next_obs.cpu().numpy())
        fresh = self.memory_count == 0  # a new episode: its first observation is its first memory
        if fresh.any():
            self.memory[fresh, 0] = self._embedding(obs[fresh])
            self.memory_count[fresh] = 1
        bonus, e = self.novelty(next_obs)
        for env in torch.nonzero(bonus > self.cfg.novelty_threshold).flatten().tolist():
            count = int(self.memory_count[env])
            if count < self.cfg.memory:
                slot = count
                self.memory_count[env] = count + 1
            else:
                slot = int(torch.randint(0, self.cfg.memory, (1,), generator=self.generator))
            self.memory[env, slot] = e[env]
        pos = self.written % self.cfg.trajectory_steps
        self.traj_obs[:, pos], self.traj_bonus[:, pos], self.traj_episode[:, pos] = next_obs, bonus, self.episode
        self.written += 1
        ended = torch.as_tensor(done, dtype=torch.bool).to(self.device)
        self.memory_count[ended] = 0
        self.episode[ended] += 1
        return bonus  # the step's bonuses, as reward() reads them back from the ring

    @torch.no_grad()
    def reward(self, rows: dict) -> torch.Tensor:
        """The collection-time bonuses of the latest observed steps, rows t-major (t * num_envs + env):
        a rollout just collected, or the step just observed."""
        x = rows["next_obs"]
        n = self.num_envs
        steps = x.shape[0] // n if n else 0
        if n == 0 or x.shape[0] % n or steps > min(self.written, self.cfg.trajectory_steps):
            raise LfdError(self._not_observed(x.shape[0]))
        pos = torch.arange(self.written - steps, self.written, device=self.device) % self.cfg.trajectory_steps
        if not torch.equal(self.traj_obs[:, pos].transpose(0, 1).reshape(x.shape), x):
            raise LfdError(self._not_observed(x.shape[0]))
        return self.traj_bonus[:, pos].transpose(0, 1).reshape(-1)

    def _not_observed(self, rows: int) -> str:
        return (f"reward.bonus=episodic scores a transition by the episodic memory at its visit: it can score "
                f"only its latest observed steps in collection order, and these {rows} rows are not "
                f"(observed {self.written} steps of {self.num_envs} envs, keeping the last "
                f"{self.cfg.trajectory_steps}: reward.intrinsic.episodic.trajectory_steps)")

    def _pairs(self, wanted: int, low: int, high: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Up to ``wanted`` pairs (env, slot i, slot j) of one episode with gap |i - j| in [low, high]."""
        filled = min(self.written, self.cfg.trajectory_steps)
        draws = CANDIDATES * wanted
        g = self.generator
        env = torch.randint(0, self.num_envs, (draws,), generator=g)
        i = torch.randint(0, filled, (draws,), generator=g)  # chronological: 0 is the oldest kept step
        gap = torch.randint(low, high + 1, (draws,), generator=g)
        j = i + torch.where(torch.rand(draws, generator=g) < 0.5, gap, -gap)
        inside = (j >= 0) & (j < filled)
        env, i, j = env[inside], i[inside], j[inside]
        start = self.written - filled
        si, sj = (start + i) % self.cfg.trajectory_steps, (start + j) % self.cfg.trajectory_steps
        episodes = self.traj_episode.cpu()
        same = episodes[env, si] == episodes[env, sj]
        return env[same][:wanted], si[same][:wanted], sj[same][:wanted]

    def update(self, rows: dict) -> dict:
        """One BCE step of E and C on ``len(rows)`` pairs from the trajectory ring (half of each label)."""
        if self.num_envs == 0:
            return {}
        half = max(1, rows["obs"].shape[0] // 2)
        k, gap = self.cfg.reachable_steps, self.cfg.negative_gap
        positive, negative = self._pairs(half, 1, k), self._pairs(half, gap, NEGATIVE_SPAN * gap)
        m = min(positive[0].shape[0], negative[0].shape[0])
        if m == 0:  # episodes still shorter than negative_gap: no unreachable pair to balance with
            return {}
        env, si, sj = (torch.cat([p[:m], q[:m]]).to(self.device) for p, q in zip(positive, negative))
        label = torch.cat([torch.ones(m), torch.zeros(m)]).to(self.device)
        logit = self._logit(self._embedding(self.traj_obs[env, si]), self._embedding(self.traj_obs[env, sj]))
        loss = F.binary_cross_entropy_with_logits(logit, label)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        accuracy = ((logit > 0).float() == label).float().mean()
        return {"ec_loss": loss.item(), "ec_accuracy": accuracy.item()}

    # -------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        state = {"embed": self.embed.state_dict(), "compare": self.compare.state_dict(),
                 "optimizer": self.optimizer.state_dict(), "whiten": self.whiten.state_dict(),
                 "generator": self.generator.get_state()}
        if self.num_envs:
            state.update(traj_obs=self.traj_obs.clone(), traj_bonus=self.traj_bonus.clone(),
                         traj_episode=self.traj_episode.clone(), written=torch.tensor(self.written),
                         episode=self.episode.clone())
        return state

    def load_state_dict(self, state: dict) -> None:
        self.embed.load_state_dict(state["embed"])
        self.compare.load_state_dict(state["compare"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.whiten.load_state_dict(state["whiten"])
        self.generator.set_state(state["generator"])
        if "traj_obs" in state:
            if state["traj_obs"].shape[1] != self.cfg.trajectory_steps:
                raise LfdError(f"the checkpoint's episodic trajectory ring holds {state['traj_obs'].shape[1]} steps "
                               f"per env; reward.intrinsic.episodic.trajectory_steps={self.cfg.trajectory_steps}")
            self._allocate(state["traj_obs"].shape[0])
            self.traj_obs.copy_(state["traj_obs"])
            self.traj_bonus.copy_(state["traj_bonus"])
            self.traj_episode.copy_(state["traj_episode"])
            self.written = int(state["written"])
            # The run resumes with fresh episodes: empty memories, and new episode ids so that no
            # training pair joins a step before the resume to one after it.
            self.episode.copy_(state["episode"] + 1)
