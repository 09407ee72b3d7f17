"""Demo-state resets (Nair et al. 2018): training episodes that start from recorded demonstration states.

Shared by the off-policy and on-policy loops; needs sync envs and demos with simulator states. Pixel envs
(env.obs=pixels) render the restored state and restack their frames (PixelObservation.restart_from), and the
state vector of the restored observation replaces the reset's in ``info["state"]`` (the asymmetric critic's).
"""

from __future__ import annotations

import numpy as np

from lfd.envs.pixels import pixel_wrapper
from lfd.envs.sim_state import has_states, randomiser, restore_sim_state
from lfd.errors import LfdError


class DemoResets:
    """Start a fraction of training episodes from a state of a demonstration (Nair et al. 2018).

    The state is drawn uniformly over the demo's steps; the goal becomes that demo's final
    achieved goal; the episode then runs its full length. Needs sync envs (the simulator of the
    sub-env is written directly) and demos that recorded simulator states.
    """

    def __init__(self, demos, prob: float, rng: np.random.Generator):
        if not has_states(demos.states):
            raise LfdError(f"dataset {demos.dataset_id} has no recorded simulator states: demo resets are impossible")
        self.demos, self.prob, self.rng = demos, prob, rng
        self.count = 0
        # Rows of states: each episode has one more observation (its final one) than actions.
        self.slices = demos.episode_slices()
        self.state_starts = np.asarray([sl.start + i for i, sl in enumerate(self.slices)])

    def apply(self, envs, next_obs, done: np.ndarray, info: dict | None = None):
        for i in np.flatnonzero(done):
            if self.rng.random() >= self.prob:
                continue
            e = int(self.rng.integers(len(self.slices)))
            length = self.slices[e].stop - self.slices[e].start
            t = int(self.rng.integers(length))
            row = self.state_starts[e] + t
            state = {k: v[row] for k, v in self.demos.states.items()}
            if self.demos.raw_obs is not None:  # the goal: where this demonstration ended up
                state["goal"] = self.demos.raw_obs["achieved_goal"][self.state_starts[e] + length]
            obs = restore_sim_state(envs.envs[i], state, elapsed_steps=0)
            if self.demos.pixels:  # (pixel demos load only into pixel envs) the restored state's frames and vector
                obs, state_vector = pixel_wrapper(envs.envs[i]).restart_from(obs)
                if info is not None and "state" in info:
                    info["state"][i] = state_vector
            randomised = randomiser(envs.envs[i], sampling_params=False)
            if randomised is not None:  # its perturbations restart from the restored observation (frames: as rendered)
                obs = randomised.restart_from(obs)
            if isinstance(next_obs, dict):
                for k in next_obs:
                    next_obs[k][i] = obs[k]
            else:
                next_obs[i] = obs
            self.count += 1
        return next_obs

