"""The on-policy loop (PPO, TRPO; GAIL and AIRL when the reward is learned).

Each iteration collects ``algo.n_steps`` steps from every env with the current policy, sets the
rollout's reward (the task's, or the reward function's: a discriminator trained on this rollout
against the demos, or a mix), computes GAE advantages and runs one policy update. Logs,
evaluations and checkpoints follow the step schedule of :class:`EnvLoop`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from lfd.algos.actor_value import VALUE_CHUNK
from lfd.data.rollout import Rollout, RolloutBatch, gae, stream_gae
from lfd.envs.make import policy_input
from lfd.loops.base import EnvLoop, final_observations, log, unstable_envs
from lfd.loops.guard import check_actions, check_metrics, check_state


class OnPolicyLoop(EnvLoop):
    def __init__(self, cfg, run, envs, eval_env, spec, agent, policy, normalizer, rng, logger, display,
                 demo_resets=None, reward=None):
        super().__init__(cfg, run, envs, eval_env, spec, agent, policy, normalizer, rng, logger, display,
                         demo_resets, reward)
        agent.generator.manual_seed(cfg.seed)

    def _begin(self) -> None:
        super()._begin()
        # Updates come per whole rollout: where the last one ends past trainer.total_steps, say so. Here, not in
        # __init__, because a resumed run's step is known only once its checkpoint is loaded.
        rollout, step, total = self.algo.n_steps * self.n, self.counters.step, self.trainer.total_steps
        end = step + -(-(total - step) // rollout) * rollout
        if end != total:
            log.info("trainer.total_steps=%d is not a whole number of rollouts (algo.n_steps x env.num_envs = %d "
                     "steps): the run ends at step %d", total, rollout, end)

    def _iteration(self) -> None:
        agent, spec = self.agent, self.spec
        rollout = Rollout(self.algo.n_steps, self.n, spec.obs_dim, spec.stored_act_dim,
                          spec.obs_shape if spec.pixels else None, spec.vector_dim)
        obs = self.obs
        # Ctrl-C mid-rollout stops within a step instead of finishing n_steps (seconds to minutes).
        # The partial rollout is discarded and the counters go back to where it started, so the
        # checkpoint saved at the stop is the state after the last completed update: its step count
        # covers exactly the data the networks learnt from. Counting the discarded steps would make
        # a resumed run learn from fewer steps than an uninterrupted one for the same
        # trainer.total_steps and shift its rollouts off the uninterrupted run's step grid. (Resume
        # starts fresh episodes anyway, so nothing of the partial rollout is needed later.)
        before = replace(self.counters)
        for _ in range(self.algo.n_steps):
            if self.stop_requested:
                self.counters = before
                return
            x = policy_input(obs)
            action, log_prob, value = (t.cpu().numpy() for t in agent.explore(torch.as_tensor(x, device=agent.device)))
            check_actions(action, self.counters.step, self.state_dict)  # no NaN action reaches the env
            next_obs, reward, terminated, truncated, info = self.envs.step(spec.to_env_action(action))
            done = np.logical_or(terminated, truncated)
            # An unstable randomised sample: the wrapper ended the episode with reward 0 and the last
            # finite observation (a rollout has fixed size, so the step stays in it, truncated).
            self.unstable_episodes += int(unstable_envs(info, self.n).sum())
            raw_final = final_observations(next_obs, info, done)
            final = policy_input(raw_final)
            # values fixed now (reward=video's, by the episode's progress)
            collected = self.reward.collect(raw_final, info, done) if self.reward is not None else None
            rollout.add(x, action, log_prob, value, reward, final, terminated, done, collected)
            if self.reward is not None:  # counts, memories and statistics of exploration bonuses
                self.reward.observe(x, action, final, terminated, done)
            if self.demo_resets is not None:
                next_obs = self.demo_resets.apply(self.envs, next_obs, done, info)
            self._track_episodes(reward, done, info)
            self.counters.step += self.n
            obs = next_obs
        self.obs = obs

        metrics = {}
        if self.reward is None:
            rollout.reward = rollout.task_reward
        else:
            rollout.reward, metrics = self.reward.on_rollout(rollout, agent)
        metrics.update(agent.update(self._batch(rollout)))
        self.update_metrics.add(metrics)
        self.counters.updates += 1
        # Once per rollout (a sync of a few scalars): NaN weights would fail inside the next rollout's
        # sampling (torch rejects NaN probabilities) with a traceback instead of this one line.
        check_metrics(metrics, self.counters.step)
        check_state(self.agent.state_dict(), self.counters.step)
        # After the update, so the rollout's log-probs and values were taken under one set of statistics.
        # (pixels: the vectors beside the frames, never the frames)
        self.normalizer.update(rollout.flat("vector") if spec.pixels else rollout.flat("obs"))

    def _batch(self, rollout: Rollout) -> RolloutBatch:
        device = self.agent.device

        def t(x):  # (T, n, ...) -> (T * n, ...); the sizes spelt out, as a vector part may be 0 wide
            return torch.as_tensor(x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:]), device=device)

        next_value = self._values(t(rollout.next_obs), None if rollout.frame_shape is None else t(rollout.next_vector))
        next_value = next_value.reshape(rollout.reward.shape)
        intrinsic = rollout.intrinsic_reward if getattr(self.agent, "vf_int", None) is not None else None
        task = rollout.reward if intrinsic is None else rollout.reward - intrinsic  # V_E's reward: all but the bonus
        adv = gae(task.astype(np.float32), rollout.value, next_value, rollout.terminated, rollout.done,
                  self.algo.gamma, self.algo.gae_lambda)
        ret, ret_int = adv + rollout.value, None
        if intrinsic is not None:
            adv_int, value_int = self._intrinsic_advantage(rollout, intrinsic, t)
            adv, ret_int = adv + adv_int, t(adv_int + value_int)
        vector = None if rollout.frame_shape is None else t(rollout.vector)  # pixels: uint8 frames in obs
        return RolloutBatch(t(rollout.obs), t(rollout.action), t(rollout.log_prob), t(rollout.value), t(adv),
                            t(ret), vector=vector, ret_int=ret_int)

    def _values(self, obs: torch.Tensor, vector: torch.Tensor | None, intrinsic: bool = False) -> np.ndarray:
        """V(rows) of flat policy inputs (``vector``: pixels' uint8 frames in ``obs``, cast a chunk at a time:
        a whole rollout's would be 4x its bytes)."""
        if vector is None:
            return self.agent.value(obs, intrinsic).cpu().numpy()
        frames = RolloutBatch(obs, *([None] * 5), vector=vector)
        chunks = torch.arange(len(frames)).split(VALUE_CHUNK)
        return torch.cat([self.agent.value(frames.inputs(idx), intrinsic) for idx in chunks]).cpu().numpy()

    def _intrinsic_advantage(self, rollout: Rollout, intrinsic: np.ndarray, t) -> tuple[np.ndarray, np.ndarray]:
        """V_I's GAE of the bonus, non-episodic (:func:`stream_gae`), and V_I of the rollout's states; the
        stream goes on from the states the next rollout starts at."""
        value = self._values(t(rollout.obs), None if rollout.frame_shape is None else t(rollout.vector), True)
        value = value.reshape(rollout.reward.shape)
        x = torch.as_tensor(np.asarray(policy_input(self.obs), np.float32), device=self.agent.device)
        after = self.agent.value(x, True).cpu().numpy()
        gamma = self.cfg.reward.intrinsic.gamma
        return stream_gae(intrinsic.astype(np.float32), value, after, gamma, self.algo.gae_lambda), value
