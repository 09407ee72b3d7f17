"""Randomisation with pixel observations (env.obs=pixels): visual randomisation reaches the frames the agent sees
(model fields through the simulator, contrast through PixelObservation's frame filter), the simulator's dynamics
and observation latency apply, demo-state resets restack the frames before the randomiser restarts from them, and
what perturbs state vectors is refused in one line."""

from __future__ import annotations

import numpy as np
from omegaconf import OmegaConf

from lfd.config import ObservationNoiseConfig, RandomisationConfig
from lfd.envs.make import make_env, randomise_args
from lfd.envs.pixels import pixel_wrapper

SMALL = {"width": 32, "height": 32, "camera": None, "frame_stack": 3, "grayscale": False, "proprio": False}
TINY = ["algo=sac", "env=inverted_pendulum", "env.obs=pixels", "model=cnn", "env.pixels.width=32",
        "env.pixels.height=32", "model.hidden=[16,16]", "model.conv_layers=1", "model.conv_channels=4",
        "algo.batch_size=8", "trainer.eval_episodes=1", "algo.learning_starts=30", "trainer.total_steps=60"]


def env_cfg():
    return OmegaConf.create({"id": "InvertedPendulum-v5", "name": "inverted_pendulum", "kwargs": {},
                             "max_episode_steps": None, "num_envs": 1, "vector_mode": "sync", "obs": "pixels",
                             "pixels": dict(SMALL), "dynamics": {}})


def randomised(**cfg):
    randomisation = RandomisationConfig(name="visual", **cfg)
    return make_env(env_cfg(), randomise=randomise_args(randomisation, env_cfg()))


def test_visual_randomisation_changes_the_frames_the_agent_sees_per_episode():
    env = randomised(visual={"geom_rgba": {"field": "geom_rgba", "range": [0.3, 0.6]}, "contrast": [0.4, 0.6]})
    plain = make_env(env_cfg())
    try:
        obs, _ = env.reset(seed=0)
        nominal, _ = plain.reset(seed=0)
        assert obs.shape == nominal.shape == (9, 32, 32) and obs.dtype == np.uint8
        assert 0.4 <= env.contrast <= 0.6
        # the newest frame is the simulator's render (recoloured geoms) with this episode's contrast
        pixels = pixel_wrapper(env)
        pixels.frame_filter = None
        raw = pixels.render_frame()
        pixels.frame_filter = env._contrast_frame
        expected = env._contrast_frame(np.ascontiguousarray(raw.transpose(1, 2, 0))).transpose(2, 0, 1)
        np.testing.assert_array_equal(obs[-3:], expected)
        assert not np.array_equal(raw, nominal[-3:])  # the colours differ from the nominal model's
        assert obs[-3:].astype(float).std() < raw.astype(float).std()  # contrast < 1 pulls pixels to the mean
        first = env.contrast
        env.reset(seed=1)
        assert env.contrast != first  # another episode, another contrast (and colours)
    finally:
        env.close()
        plain.close()


def test_observation_latency_delays_pixel_observations_by_k_steps():
    env = randomised(observation=ObservationNoiseConfig(latency=2))
    try:
        first, _ = env.reset(seed=0)
        seen = [first]
        frames = [pixel_wrapper(env)._observation(env.unwrapped._get_obs())[0]]
        for _ in range(4):
            obs, *_ = env.step(np.full(1, 0.5, dtype=np.float32))
            seen.append(obs)
            frames.append(pixel_wrapper(env)._observation(env.unwrapped._get_obs())[0])
        np.testing.assert_array_equal(seen[1], frames[0])  # the first observation, repeated at the start
        np.testing.assert_array_equal(seen[4], frames[2])  # step 4 shows the frames of step 2
    finally:
        env.close()


def test_a_tiny_pixel_run_trains_under_visual_and_dynamics_randomisation(lfd):
    hopper = [a if a != "env=inverted_pendulum" else "env=hopper" for a in TINY]  # the visual defaults move its light
    result = lfd("train", *hopper, "randomisation=[dynamics,visual]", "randomisation.params.body_mass=[0.5,1.5]")
    assert result.code == 0, result.err
    logged = [line for line in (result.run_dir / "randomisation.jsonl").read_text().splitlines() if line]
    assert logged and "body_mass" in logged[0]


def test_state_vector_perturbations_on_pixels_are_one_line(lfd):
    result = lfd("train", *TINY, "randomisation=observation")
    assert result.code != 0
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and "randomisation.observation.noise_std, bias_std or randomisation.observe" in lines[0]
