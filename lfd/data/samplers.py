"""Samplers: what a batch is. Uniform, HER (relabelling at sample time), demo mixes, and (in
``priority.py``) prioritised replay; all share the ``sample(batch_size) -> Batch`` seam.
:func:`build_sampler` is the one place a run's sampler is assembled from its config.
"""

from __future__ import annotations

import copy
from typing import Callable

import numpy as np
import torch

from lfd.data.nstep import add_n_step_views
from lfd.data.storage import Batch, ReplayStorage, concat_batches, to_batch
from lfd.errors import LfdError, one_of


class UniformSampler:
    """Every stored transition equally likely, with the reward it was stored with (n-step optional)."""

    def __init__(self, storage: ReplayStorage, rng: np.random.Generator, device="cpu", n_step: int = 1,
                 gamma: float = 0.99, extra_n_step: int = 0):
        self.storage, self.rng, self.device = storage, rng, torch.device(device)
        self.n_step, self.gamma, self.extra_n_step = n_step, gamma, extra_n_step

    def sample(self, batch_size: int) -> Batch:
        rows, envs = self.storage.sample_rows(self.rng, batch_size)
        goal = None
        if self.storage.goal_dim:
            goal = self.storage.fields["desired_goal"][rows % self.storage.rows, envs]
        batch = to_batch(self.storage, rows, envs, goal, None, self.device)
        return add_n_step_views(batch, self.storage, rows, envs, self.n_step, self.extra_n_step, self.gamma,
                                self.device)


HER_STRATEGIES = ("future", "final", "episode")


class HerSampler:
    """Hindsight experience replay (Andrychowicz et al. 2017) as a sampler, relabelling at sample time.

    A fraction ``k / (k + 1)`` of each batch gets its desired goal replaced by a goal achieved in
    the same episode: a later one (``future``), the last one (``final``) or any (``episode``).
    Rewards of the whole batch are recomputed with the env's ``compute_reward(achieved, goal, info)``
    (Fetch ignores ``info``), so stored and relabelled transitions follow one reward function.
    """

    def __init__(self, storage: ReplayStorage, rng: np.random.Generator, compute_reward: Callable,
                 strategy: str = "future", k: int = 4, device="cpu"):
        if not storage.goal_dim:
            raise LfdError("HER needs a goal-conditioned env (a dict observation with achieved and "
                           "desired goals); this env has none: use an algo without _her")
        if strategy not in HER_STRATEGIES:
            raise one_of("algo.replay.her_strategy", strategy, HER_STRATEGIES)
        if k < 0:
            raise LfdError(f"algo.replay.her_k must be >= 0, got {k}")
        self.storage, self.rng, self.compute_reward = storage, rng, compute_reward
        self.strategy, self.relabel_prob, self.device = strategy, k / (k + 1.0), torch.device(device)

    def relabelled_goals(self, rows: np.ndarray, envs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Goals for a batch, and the mask of which were relabelled."""
        s = self.storage
        goal = s.fields["desired_goal"][rows % s.rows, envs].copy()
        relabel = self.rng.random(len(rows)) < self.relabel_prob
        r_rows, r_envs = rows[relabel], envs[relabel]
        end = s.episode_end(r_rows, r_envs)
        if self.strategy == "future":  # a state at or after t: the achieved goal after step t' >= t
            source = self.rng.integers(r_rows, end)
        elif self.strategy == "final":
            source = end - 1
        else:  # episode: any step of the same episode still in storage
            start = np.maximum(s.ep_start[r_rows % s.rows, r_envs], s.oldest_row)
            source = self.rng.integers(start, end)
        goal[relabel] = s.fields["next_achieved_goal"][source % s.rows, r_envs]
        return goal, relabel

    def sample(self, batch_size: int) -> Batch:
        s = self.storage
        rows, envs = s.sample_rows(self.rng, batch_size)
        goal, _ = self.relabelled_goals(rows, envs)
        achieved = s.fields["next_achieved_goal"][rows % s.rows, envs]
        reward = np.asarray(self.compute_reward(achieved, goal, {}), dtype=np.float32)
        return to_batch(s, rows, envs, goal, reward, self.device)

    def relabelled_inputs(self, rows: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """Policy inputs (observation ++ goal; pixels: proprio ++ goal, the normaliser's part) of stored rows,
        goals relabelled as :meth:`sample` would.

        For the input normaliser: the HER baselines (Andrychowicz et al. 2017; Plappert et al. 2018)
        update the goal statistics with each finished episode's transitions after relabelling, so
        the critic's inputs (mostly achieved goals, a share k/(k+1)) are what gets normalised.
        """
        goal, _ = self.relabelled_goals(rows, envs)
        f, pos = self.storage.fields, rows % self.storage.rows
        # pixels: the normaliser tracks the vectors beside the frames (proprio, goal), never the frames
        parts = [] if self.storage.obs_dtype == np.uint8 else [f["obs"][pos, envs].reshape(len(rows), -1)]
        if "proprio" in f:
            parts.append(f["proprio"][pos, envs])
        return np.concatenate([*parts, goal], axis=1).astype(np.float32)


def check_reward_ignores_info(env) -> None:
    """Refuse a goal env whose ``compute_reward`` reads ``info``: HER relabels with an empty info.

    Stored transitions keep no ``info``, so :class:`HerSampler` calls
    ``compute_reward(achieved, goal, {})``. Fetch ignores ``info``; an env that reads it would get
    wrong rewards (or raise) on every sampled batch. One reset (seed 0) and one random step tell:
    the reward with the step's real info must equal the reward with an empty one.
    """
    env_id = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
    refuse = LfdError(f"{env_id}: HER relabels with an empty info, and this env's compute_reward uses info, so it "
                      "cannot be used with HER; use a sampler without HER (algo.replay.sampler=uniform|per)")
    space = copy.deepcopy(env.action_space)  # a copy: the probe leaves the env's action-space RNG alone
    space.seed(0)
    env.reset(seed=0)
    obs, _, _, _, info = env.step(space.sample())
    compute = env.unwrapped.compute_reward
    with_info = compute(obs["achieved_goal"], obs["desired_goal"], info)
    try:
        without = compute(obs["achieved_goal"], obs["desired_goal"], {})
    except Exception:  # e.g. KeyError on the missing info entry
        raise refuse from None
    if not np.allclose(np.asarray(with_info, dtype=np.float64), np.asarray(without, dtype=np.float64), equal_nan=True):
        raise refuse


class DemoMixSampler:
    """A fixed share of every batch from demonstrations, the rest from the agent's own replay.

    Nair et al. (2018) drew 128 of each 1024 transitions from a separate demo buffer that is never
    overwritten. Both parts use their own sampler (so demo transitions get HER relabelling too)
    and the batch carries a ``demo`` mask for the behaviour-cloning term.
    """

    def __init__(self, replay_sampler, demo_sampler, demo_share: float):
        if not 0.0 < demo_share < 1.0:
            raise LfdError(f"algo.demo_share must be in (0, 1), got {demo_share}")
        self.replay, self.demos, self.demo_share = replay_sampler, demo_sampler, demo_share

    def sample(self, batch_size: int) -> Batch:
        n_demo = max(1, int(round(self.demo_share * batch_size)))
        own = self.replay.sample(batch_size - n_demo)
        batch = concat_batches([own, self.demos.sample(n_demo)])
        batch.demo = torch.cat([torch.zeros(batch_size - n_demo), torch.ones(n_demo)]).to(own.obs.device)
        return batch

    def sample_demos(self, batch_size: int) -> Batch:
        """Demo rows only (pre-training before interaction)."""
        batch = self.demos.sample(batch_size)
        batch.demo = torch.ones_like(batch.reward)
        return batch


def demo_storage(demos, spec, like: ReplayStorage | None = None) -> ReplayStorage:
    """Demonstrations as a replay storage of their own (one env, episodes in order, never evicted), laid out
    as ``like``, the run's replay: for pixel demos uint8 frames shared between stacks (``like.frame_stack``:
    about one frame per transition, not float32 stacks), the state vectors where the run's replay keeps them
    (algo.asymmetric: the dataset must have recorded them) and proprio beside the frames."""
    storage, observed = _pixel_demo_layout(demos, spec, like) if demos.pixels else _state_demo_layout(demos, spec)
    for sl in demos.episode_slices():
        for t in range(sl.start, sl.stop):
            row = {**observed(t), "action": spec.to_stored_action(demos.actions[t]), "reward": demos.rewards[t],
                   "terminated": demos.terminations[t]}
            if spec.goal_dim:
                row["next_achieved_goal"] = demos.next_achieved_goal[t]
            storage.add({k: np.asarray(v)[None] for k, v in row.items()}, np.array([t == sl.stop - 1]))
    return storage


def _state_demo_layout(demos, spec):
    """State demos: whole float observations; a goal env's policy input ends with the desired goal."""
    storage = ReplayStorage(len(demos), 1, spec.obs_shape, spec.stored_act_dim, spec.goal_dim)
    obs_dim = int(np.prod(spec.obs_shape))

    def observed(t: int) -> dict:
        row = {"obs": demos.obs[t, :obs_dim], "next_obs": demos.next_obs[t, :obs_dim]}
        if spec.goal_dim:
            row["desired_goal"] = demos.obs[t, obs_dim:]
        return row

    return storage, observed


def _pixel_demo_layout(demos, spec, like: ReplayStorage | None):
    """Pixel demos: uint8 frame stacks (shared as the run's replay shares them), the vectors beside them
    (proprio, then the desired goal: lfd.data.demos.split_pixel_observations) and the critic's state."""
    frame_stack = like.frame_stack if like is not None else 0
    state_dim = like.fields["state"].shape[-1] if like is not None and "state" in like.fields else 0
    if state_dim and demos.state is None:
        raise LfdError(f"algo.asymmetric=true: dataset {demos.dataset_id} records no state vectors (info['state']) "
                       "for the critic to read on demo rows; collect it again with `lfd demos collect env.obs=pixels` "
                       "(which records them now), or use algo.asymmetric=false")
    storage = ReplayStorage(len(demos), 1, spec.obs_shape, spec.stored_act_dim, spec.goal_dim, obs_dtype=np.uint8,
                            state_dim=state_dim, proprio_dim=spec.proprio_dim, frame_stack=frame_stack)
    p = spec.proprio_dim

    def observed(t: int) -> dict:
        row = {"obs": demos.obs[t], "next_obs": demos.next_obs[t]}
        if p:
            row.update(proprio=demos.vectors[t, :p], next_proprio=demos.next_vectors[t, :p])
        if spec.goal_dim:
            row["desired_goal"] = demos.vectors[t, p:]
        if state_dim:
            row.update(state=demos.state[t], next_state=demos.next_state[t])
        return row

    return storage, observed


def build_sampler(algo, storage: ReplayStorage, demos, spec, env, rng: np.random.Generator, device,
                  total_steps: int):
    """The sampler ``algo.replay`` describes over ``storage``, with the demos mixed in as the algo asks:
    a fixed share (``algo.demo_share``, their own storage, the same kind of sampler) or, for
    ``sampler=per_demos``, one prioritised pool with a demo bonus (DDPGfD, DQfD in the paper's form)."""
    from lfd.config import extra_n_step
    from lfd.data.priority import PrioritizedDemoMixSampler, PrioritizedSampler

    replay = algo.replay
    extra_n = extra_n_step(algo)
    if replay.sampler == "per_demos":
        if demos is None:
            raise LfdError("algo.replay.sampler=per_demos puts demonstrations in the prioritised pool: give demos=<id>")
        return PrioritizedDemoMixSampler(storage, demo_storage(demos, spec, storage), rng, replay.per_demo_bonus,
                                         priority=replay.per_demo_priority, alpha=replay.per_alpha, beta0=replay.per_beta0, beta_steps=total_steps,
                                         eps=replay.per_eps, gamma=algo.gamma, n_step=replay.n_step, device=device,
                                         extra_n_step=extra_n)

    if replay.sampler == "her" and storage.goal_dim:
        check_reward_ignores_info(env)  # once per run, before the replay and demo samplers are built

    def over(store: ReplayStorage):
        if replay.sampler == "uniform":
            return UniformSampler(store, rng, device, replay.n_step, algo.gamma, extra_n)
        if replay.sampler == "her":
            if replay.n_step > 1:
                raise LfdError("algo.replay.n_step > 1 is not combined with HER (relabelled rewards would need "
                               "recomputing along each k-step path); use n_step=1 or sampler=uniform|per")
            return HerSampler(store, rng, env.unwrapped.compute_reward, replay.her_strategy, replay.her_k, device)
        if replay.sampler == "per":
            return PrioritizedSampler(store, rng, replay.per_alpha, replay.per_beta0, total_steps, replay.per_eps,
                                      algo.gamma, replay.n_step, device, extra_n)
        raise one_of("algo.replay.sampler", replay.sampler, ("uniform", "her", "per", "per_demos"))

    sampler = over(storage)
    if demos is None or algo.demo_share <= 0:
        return sampler
    if replay.sampler == "per":
        raise LfdError("prioritised replay with a fixed demo share is not built; for priorities over demos and "
                       "agent data use algo.replay.sampler=per_demos algo.demo_share=0, for a fixed share "
                       "algo.replay.sampler=uniform or her")
    return DemoMixSampler(sampler, over(demo_storage(demos, spec, storage)), algo.demo_share)
