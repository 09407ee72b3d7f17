"""The off-policy loop, written once for every replay-based algorithm (SAC, TD3, DDPG, DQN, +HER, +demos).

Each iteration steps all ``num_envs`` envs once, writes the transitions to replay, and runs as many
gradient updates as ``algo.updates_per_step`` asks for. The agent only provides ``act`` and
``update(batch) -> metrics``; the sampler decides what a batch is (uniform, HER, demo mixes,
priorities). With a learned reward (``reward=imitation|mix``), each batch's rewards are recomputed
by the reward function when it is sampled, so old transitions are scored by the current
discriminator. Logs, evaluations and checkpoints follow the schedule in :class:`EnvLoop`.
"""

from __future__ import annotations

import numpy as np
import torch

from lfd.envs.make import policy_input
from lfd.errors import LfdError
from lfd.loops.base import EnvLoop, final_observations, final_states, info_states, unstable_envs
from lfd.loops.guard import check_actions, check_state


SAMPLER_KEY = "sampler."  # the replay checkpoint's entries that are the sampler's (PER's priorities)


class OffPolicyLoop(EnvLoop):
    def __init__(self, cfg, run, envs, eval_env, spec, agent, policy, normalizer, storage,
                 sampler, rng: np.random.Generator, logger, display, demo_resets=None, reward=None):
        super().__init__(cfg, run, envs, eval_env, spec, agent, policy, normalizer, rng, logger, display,
                         demo_resets, reward)
        self.storage, self.sampler = storage, sampler
        # HER runs normalise what the critic sees: each finished episode's rows with goals relabelled
        # by the sampler's own strategy, as the HER baselines do (Andrychowicz et al. 2017), instead
        # of the per-step update with the episode's desired goal. DemoMixSampler wraps the HER sampler.
        her = getattr(sampler, "replay", sampler)
        self.relabel_for_normalizer = her if (cfg.env.normalize_relabelled_goals and normalizer.enabled
                                              and hasattr(her, "relabelled_inputs")) else None
        self.overlap = hasattr(envs, "step_async")  # AsyncVectorEnv: simulate while updating
        # algo.asymmetric: replay keeps info["state"] beside the frames (state, next_state) for the critics
        self.keeps_state = "state" in storage.fields
        self.state = None

    # ------------------------------------------------------------------------ checkpoint state
    def load_state_dict(self, state: dict, replay: dict | None) -> None:
        super().load_state_dict(state, replay)
        if replay is not None:
            replay = dict(replay)
            sampler = {k.removeprefix(SAMPLER_KEY): replay.pop(k) for k in list(replay) if k.startswith(SAMPLER_KEY)}
            self.storage.load_state_dict(replay)
            if sampler and hasattr(self.sampler, "load_state_dict"):  # PER's priorities (older checkpoints: none)
                self.sampler.load_state_dict(sampler)
            # Episodes running at the checkpoint are not continued (env state is not saved):
            # they end here, without a terminal flag, so their values still bootstrap.
            self.storage.close_episodes()

    def save(self) -> None:
        state = self.state_dict()
        check_state(state, self.counters.step)  # never a non-finite checkpoint: the last finite one stays latest
        replay = self.storage.state_dict() if self.trainer.save_replay else None
        if replay is not None and hasattr(self.sampler, "state_dict"):
            replay.update({SAMPLER_KEY + k: v for k, v in self.sampler.state_dict().items()})
        self.run.save_checkpoint(self.counters.step, state, replay)

    # ----------------------------------------------------------------------------------- loop
    def _begin(self) -> None:
        super()._begin()
        if self.keeps_state:
            self.state = info_states(self.reset_info, self.n)
        self._episodes_ended(np.ones(self.n, dtype=bool))  # every env starts an episode
        if self.counters.updates == 0 and self.algo.pretrain_updates > 0:
            self._pretrain()

    def _pretrain(self) -> None:
        """Updates on demonstration batches alone, before the first env step (DQfD, DDPGfD)."""
        if not hasattr(self.sampler, "sample_demos"):
            raise LfdError("algo.pretrain_updates > 0 needs demos in the batches: demos=<id> with algo.demo_share > 0 "
                           "or algo.replay.sampler=per_demos")
        for _ in range(self.algo.pretrain_updates):
            self._learn(self.sampler.sample_demos(self.algo.batch_size))
        metrics = {f"pretrain/{k}": v for k, v in self.update_metrics.pop().items()}
        self.logger.log(0, 0.0, {**metrics, "pretrain/updates": self.algo.pretrain_updates})

    def _learn(self, batch) -> None:
        """One update, its metrics (plus the batch's demo share and importance weights), and new
        priorities from its TD errors where the sampler keeps them (DDPGfD adds a gradient term)."""
        metrics = {}
        if self.reward is not None:  # rescored by the current reward terms (the discriminator moves)
            batch, metrics = self.reward.rescore(batch, self.agent)
        metrics.update(self.agent.update(batch))
        if batch.demo is not None:
            metrics["demo_share"] = batch.demo.mean()
        if batch.weight is not None:
            metrics["is_weight_mean"] = batch.weight.mean()
        self.update_metrics.add(metrics)
        if batch.index is not None and hasattr(self.sampler, "update_priorities"):
            self.sampler.update_priorities(batch.index, self.agent.td_error, getattr(self.agent, "priority_extra", None))

    def _iteration(self) -> None:
        """Act, step every env, run this step's updates, store the transitions.

        The updates run before the new transitions are stored. With async envs that lets them run
        while the env processes simulate (one core each); sync envs keep the same order, so both
        modes give the same numbers for the same seed.
        """
        obs = self.obs
        # Warm-up steps act at random, except a residual policy's: it starts as its base controller.
        if self.counters.step < self.algo.learning_starts and not getattr(self.agent, "acts_during_warmup", False):
            if self.spec.discrete:
                unit_action = self.rng.integers(0, self.spec.act_dim, size=(self.n, 1)).astype(np.float32)
            else:
                unit_action = self.rng.uniform(-1.0, 1.0, size=(self.n, self.spec.act_dim))
        else:
            unit_action = self.agent.act(torch.as_tensor(policy_input(obs), device=self.agent.device)).cpu().numpy()
            check_actions(unit_action, self.counters.step, self.state_dict)  # no NaN action reaches the env
        env_action = self.spec.to_env_action(unit_action)
        if self.overlap:
            self.envs.step_async(env_action)
            self._update()
            next_obs, reward, terminated, truncated, info = self.envs.step_wait()
        else:
            next_obs, reward, terminated, truncated, info = self.envs.step(env_action)
            self._update()
        done = np.logical_or(terminated, truncated)
        final_obs = final_observations(next_obs, info, done)
        unstable = unstable_envs(info, self.n)
        # values fixed now (reward=video's, by the episode's progress), on every step: per-env progress must move on
        # with every env and reset where an episode ended, also on a step that is not stored
        collected = self.reward.collect(final_obs, info, done) if self.reward is not None else {}
        if unstable.any():  # a randomised sample blew the simulator up: nothing of this step is learnt from
            # (the row holds every env's transition, so the other envs' transitions of this step go too)
            self.unstable_episodes += int(unstable.sum())
            for i in np.flatnonzero(done):
                self.storage._end_episode(i)
        else:
            row = self._transition(obs, unit_action, reward, final_obs, terminated)
            if self.keeps_state:  # the final state where an episode ended, as final_obs
                row.update(state=self.state, next_state=final_states(info, done))
            row.update(collected)
            self.storage.add(row, done)
        if self.reward is not None:  # counts, memories and statistics of exploration bonuses (every step, as above)
            self.reward.observe(policy_input(obs), unit_action, policy_input(final_obs), terminated, done)
        if self.demo_resets is not None:
            next_obs = self.demo_resets.apply(self.envs, next_obs, done, info)
        if self.relabel_for_normalizer is None:  # (pixels: the vectors beside the frames, never the frames)
            self.normalizer.update(self.spec.normalizer_input(policy_input(obs)))
        elif done.any():
            self._normalize_finished_episodes(done)
        state_normalizer = getattr(self.agent, "state_normalizer", None)
        if self.keeps_state and state_normalizer is not None:  # the asymmetric critic's state, every visited one
            state_normalizer.update(self.state)
        self._track_episodes(reward, done, info)
        self._episodes_ended(done)
        self.counters.step += self.n
        self.obs = next_obs
        if self.keeps_state:  # a finished env's entry is its new episode's first state
            self.state = info_states(info, self.n)

    def _episodes_ended(self, done: np.ndarray) -> None:
        """Tell an agent that keeps per-episode state which envs start a new episode now (bootstrapped
        DQN draws a head for each): ``agent.episodes_ended(done)``, a (num_envs,) bool array, after
        the first reset (all True) and after every step. Agents without the method are not told."""
        if hasattr(self.agent, "episodes_ended"):
            self.agent.episodes_ended(done)

    def _normalize_finished_episodes(self, done: np.ndarray) -> None:
        """Update the normaliser with the stored rows of the episodes that just ended (rows already
        overwritten in the ring are gone), goals relabelled as HER relabels them for the critic.
        Until the first episode ends there are no statistics; acting is random then (learning_starts)."""
        s, last = self.storage, (self.storage.rows_written - 1) % self.storage.rows
        rows, envs = [], []
        for env in np.flatnonzero(done):
            start = max(int(s.ep_start[last, env]), s.oldest_row)
            rows.append(np.arange(start, s.rows_written))
            envs.append(np.full(s.rows_written - start, env))
        self.normalizer.update(self.relabel_for_normalizer.relabelled_inputs(np.concatenate(rows), np.concatenate(envs)))

    def _transition(self, obs, action, reward, next_obs, terminated) -> dict:
        row = {"action": action, "reward": reward, "terminated": terminated}
        if isinstance(obs, dict):  # goal envs, and pixels with proprio: each part of the dict in its own field
            row.update(obs=obs["observation"], next_obs=next_obs["observation"])
            if self.spec.goal:
                row.update(desired_goal=obs["desired_goal"], next_achieved_goal=next_obs["achieved_goal"])
            if self.spec.proprio_dim:
                row.update(proprio=obs["proprio"], next_proprio=next_obs["proprio"])
        elif self.spec.pixels:  # uint8 frames (C, H, W), kept as they are
            row.update(obs=obs, next_obs=next_obs)
        else:
            row.update(obs=np.reshape(obs, (self.n, -1)), next_obs=np.reshape(next_obs, (self.n, -1)))
        return row

    def policy_rows(self, n: int):
        """A batch of the policy's own transitions, the rows a discriminator learns to tell from the demos."""
        return self.sampler.sample(n)

    def _update(self) -> None:
        if self.counters.step < self.algo.learning_starts or len(self.storage) == 0:
            return
        self.counters.update_debt += self.algo.updates_per_step * self.n
        if (self.counters.step // self.n) % self.algo.train_every:
            return
        if hasattr(self.sampler, "set_env_step"):  # PER's beta anneals on env steps (lfd.data.priority)
            self.sampler.set_env_step(self.counters.step)
        if self.reward is not None:  # the discriminator learns on replay vs demos, at its own rate
            metrics = self.reward.maybe_update(self.counters.step, self.policy_rows, self.agent)
            if metrics:
                self.update_metrics.add(metrics)
        for _ in range(int(self.counters.update_debt)):
            self._learn(self.sampler.sample(self.algo.batch_size))
            self.counters.updates += 1
        self.counters.update_debt -= int(self.counters.update_debt)
