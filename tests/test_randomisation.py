"""The randomisation group: dynamics sampling, observation/action perturbations, ADR, and their faults."""

from __future__ import annotations

import json
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from lfd.config import ActionNoiseConfig, ADRConfig, ObservationNoiseConfig, RandomisationConfig
from lfd.envs.randomise import UNSTABLE, RandomisedEnv
from lfd.envs.randomise.adr import ADR
from lfd.envs.randomise.dynamics import parse_params
from lfd.errors import LfdError
from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

DR = RandomisationConfig(name="dynamics", dynamics=True)


def hopper(spec: dict, cfg=DR) -> RandomisedEnv:
    return RandomisedEnv(gym.make("Hopper-v5"), cfg, parse_params(spec))


def test_samples_stay_in_range_and_the_nominal_model_comes_back_exactly():
    env = hopper({"mass": {"field": "body_mass", "names": ["thigh", "leg"], "range": [0.5, 1.5]},
                  "friction": {"field": "geom_friction", "range": [0.8, 1.2]}})
    model = env.unwrapped.model
    nominal_mass, nominal_friction = model.body_mass.copy(), model.geom_friction.copy()
    for episode in range(20):
        env.reset(seed=episode)
        mass, friction = env.parameters()["mass"], env.parameters()["friction"]
        assert 0.5 <= mass <= 1.5 and 0.8 <= friction <= 1.2
        # relative to the nominal model every time: twenty samples do not compound
        np.testing.assert_allclose(model.body_mass[[2, 3]], nominal_mass[[2, 3]] * mass, rtol=1e-12)
        np.testing.assert_array_equal(model.body_mass[[0, 1, 4]], nominal_mass[[0, 1, 4]])  # not matched
        np.testing.assert_allclose(model.geom_friction, nominal_friction * friction, rtol=1e-12)
    env.dynamics.apply(None)
    np.testing.assert_array_equal(model.body_mass, nominal_mass)
    np.testing.assert_array_equal(model.geom_friction, nominal_friction)


def test_the_same_seed_gives_the_same_parameters_and_another_seed_others():
    draws = {}
    for run in ("a", "b"):
        env = hopper({"body_mass": [0.5, 1.5]})
        draws[run] = [(env.reset(seed=s), env.parameters()["body_mass"])[1] for s in (0, 1, 2)]
    assert draws["a"] == draws["b"]
    assert len(set(draws["a"])) == 3
    env = hopper({"body_mass": [0.5, 1.5]})  # later episodes (autoreset: no seed) keep drawing
    env.reset(seed=0)
    assert len({(env.reset(), env.parameters()["body_mass"])[1] for _ in range(5)}) == 5


def test_classic_control_constants_and_their_derived_values():
    env = RandomisedEnv(gym.make("CartPole-v1"), DR, parse_params({"length": [2.0, 2.0], "masspole": [3.0, 3.0]}))
    env.reset(seed=0)
    u = env.unwrapped
    assert u.length == pytest.approx(1.0) and u.masspole == pytest.approx(0.3)
    assert u.polemass_length == pytest.approx(0.3) and u.total_mass == pytest.approx(1.3)


def test_packer_style_extreme_range_never_samples_the_excluded_interval():
    (p,) = parse_params({"m": {"range": [0.5, 1.5], "exclude": [0.75, 1.25]}})
    rng = np.random.default_rng(0)
    draws = np.array([p.sample(rng) for _ in range(2000)])
    assert draws.min() >= 0.5 and draws.max() <= 1.5
    assert not np.any((draws > 0.75) & (draws < 1.25))
    assert 0.4 < np.mean(draws < 1.0) < 0.6  # both sides, each with its share of the length


def test_observation_latency_delays_by_exactly_k_steps():
    cfg = replace(DR, dynamics=False, observation=ObservationNoiseConfig(latency=3))
    env = RandomisedEnv(gym.make("Pendulum-v1"), cfg, [])
    first, _ = env.reset(seed=0)
    true = [first]
    seen = [first]
    for _ in range(10):
        seen.append(env.step(np.array([1.0]))[0])
        true.append(env.unwrapped._get_obs())
    for t in range(len(seen)):
        np.testing.assert_array_equal(seen[t], true[max(t - 3, 0)])


def pendulum_recording_actions(action_cfg: ActionNoiseConfig) -> tuple[RandomisedEnv, list]:
    """Pendulum under these action perturbations, reset, and the list each action the env executes goes to."""
    inner = gym.make("Pendulum-v1")
    env = RandomisedEnv(inner, replace(DR, dynamics=False, action=action_cfg), [])
    env.reset(seed=0)
    applied = []
    original = inner.step
    inner.step = lambda a: (applied.append(float(np.asarray(a).reshape(-1)[0])), original(a))[1]
    return env, applied


def test_action_latency_applies_the_action_of_k_steps_ago():
    env, applied = pendulum_recording_actions(ActionNoiseConfig(latency=2))
    for k in range(5):
        env.step(np.array([0.1 * (k + 1)], dtype=np.float32))
    assert applied == pytest.approx([0.0, 0.0, 0.1, 0.2, 0.3])


def test_observation_noise_leaves_the_goal_entries_exact():
    cfg = replace(DR, dynamics=False, observation=ObservationNoiseConfig(noise_std=0.5))
    from lfd.envs.make import register_robotics

    register_robotics()
    env = RandomisedEnv(gym.make("FetchReach-v4"), cfg, [])
    obs, _ = env.reset(seed=0)
    exact = env.unwrapped._get_obs()
    np.testing.assert_array_equal(obs["desired_goal"], exact["desired_goal"])
    assert np.abs(obs["observation"] - exact["observation"]).max() > 0.05


def test_observe_appends_the_parameters():
    env = hopper({"body_mass": [0.5, 1.5]}, replace(DR, observe=True))
    obs, _ = env.reset(seed=3)
    assert env.observation_space.shape == (12,) and obs.shape == (12,)
    assert obs[-1] == pytest.approx(env.parameters()["body_mass"], rel=1e-6)


def test_a_sample_that_blows_up_the_simulator_ends_the_episode_flagged():
    env = RandomisedEnv(gym.make("InvertedPendulum-v5"), DR, parse_params({"body_mass": [1e-9, 1e-9]}))
    env.reset(seed=0)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        if terminated or truncated:
            break
    assert truncated and info.get(UNSTABLE) and reward == 0.0 and np.all(np.isfinite(obs))


def test_adr_widens_on_success_and_narrows_on_failure():
    (p,) = parse_params({"m": [0.5, 2.0]})
    adr = ADR([p], ADRConfig(boundary_prob=1.0, buffer_size=3, low_threshold=0.2, high_threshold=0.8, delta=0.1,
                             metric="success", initial=[1.0, 1.0]))
    for _ in range(3):
        adr.report((0, 1), 1.0)  # succeeding at the upper bound: it moves out
    assert adr.bounds[0].tolist() == pytest.approx([1.0, 1.1])
    for _ in range(6):
        adr.report((0, 0), 1.0)  # two decisions at the lower bound
    assert adr.bounds[0].tolist() == pytest.approx([0.8, 1.1])
    for _ in range(3):
        adr.report((0, 0), 0.0)  # failing there: back in by delta
    assert adr.bounds[0].tolist() == pytest.approx([0.9, 1.1])
    for _ in range(30):
        adr.report((0, 1), 0.0)  # never inside the initial range
    assert adr.bounds[0, 1] == pytest.approx(1.0)
    for _ in range(300):
        adr.report((0, 0), 1.0)  # never outside the limits
    assert adr.bounds[0, 0] == pytest.approx(0.5)
    adr.report((0, 1), 0.5)  # between the thresholds: no move
    values, pin = adr.sample(np.random.default_rng(0))
    assert pin is not None and values[0] == adr.bounds[0, pin[1]]


def test_adr_config_errors():
    (p,) = parse_params({"m": [0.5, 2.0]})
    with pytest.raises(LfdError, match="low_threshold .* must be < high_threshold"):
        ADR([p], ADRConfig(low_threshold=0.8, high_threshold=0.8))
    with pytest.raises(LfdError, match="must lie inside"):
        ADR([p], ADRConfig(low_threshold=0.1, high_threshold=0.8, initial=[0.2, 1.0]))


def test_adr_ranges_survive_a_checkpoint_and_resume(lfd):
    adr = ["randomisation=adr", "randomisation.adr.metric=return", "randomisation.adr.boundary_prob=1.0",
           "randomisation.adr.buffer_size=1", "randomisation.adr.low_threshold=-1e9",
           "randomisation.adr.high_threshold=-1e8", "randomisation.adr.delta=0.01"]  # every boundary episode widens
    result = lfd("train", "algo=td3", "env=pendulum", "preset=smoke", "trainer.total_steps=800", *adr)
    assert result.code == 0, result.err
    state = load_checkpoint(resolve_checkpoint(result.run_dir))[0]
    bounds = np.array(state["adr"]["bounds"])
    assert state["adr"]["moves"] == 4  # 800 steps: 4 episodes, each widening the bound it pinned by delta
    assert np.sum(bounds[:, 1] - bounds[:, 0]) == pytest.approx(4 * 0.01)
    resumed = lfd("train", f"resume={result.run_dir}", "trainer.total_steps=1200")
    assert resumed.code == 0, resumed.err
    state2 = load_checkpoint(resolve_checkpoint(result.run_dir))[0]
    assert state2["adr"]["moves"] == 6  # continued from the checkpoint's ranges, not from the initial ones
    widened = np.array(state2["adr"]["bounds"])
    assert np.all(widened[:, 0] <= bounds[:, 0]) and np.all(widened[:, 1] >= bounds[:, 1])
    assert np.sum(widened[:, 1] - widened[:, 0]) == pytest.approx(6 * 0.01)
    rows = [json.loads(x) for x in (result.run_dir / "randomisation.jsonl").read_text().splitlines()]
    # 5 episodes started in the first 800 steps (the 5th at the very end, by autoreset), 3 after the resume
    assert len(rows) == 8 and all("boundary" in r and set(r["params"]) == {"mass", "length"} for r in rows)


def test_training_under_dynamics_logs_each_episodes_parameters(lfd):
    result = lfd("train", "algo=sac", "env=pendulum", "preset=smoke", "randomisation=dynamics",
                 "randomisation.params.m=[0.5,0.6]")
    assert result.code == 0, result.err
    rows = [json.loads(x) for x in (result.run_dir / "randomisation.jsonl").read_text().splitlines()]
    assert [r["episode"] for r in rows] == [1, 2]  # 300 steps of 200-step episodes: two started
    assert all(0.5 <= r["params"]["m"] <= 0.6 for r in rows)


@pytest.mark.parametrize("overrides, message", [
    (["randomisation.params.body_mass=[1.5,0.5]"], "low > high"),
    (["randomisation.params.body_mass=[-1,1]"], "would make body_mass negative"),
    (["randomisation.params.m={field:body_mass,names:nope,range:[0.5,1]}"], "match no body of Hopper-v5; its bodies"),
    (["randomisation.params.m={field:no_field,range:[0.5,1]}"], "'no_field' is not a model field"),
])
def test_bad_dynamics_parameters_are_one_line_errors(lfd, overrides, message):
    result = lfd("train", "algo=td3", "env=hopper", "preset=smoke", "randomisation=dynamics", *overrides)
    assert result.code == 2 and message in result.err and "Traceback" not in result.err
    assert not result.run_dirs  # refused before the run started: nothing left behind


def test_more_one_line_errors(lfd):
    no_params = lfd("train", "algo=sac_her", "env=fetch_reach", "preset=smoke", "randomisation=dynamics")
    assert no_params.code == 2 and "has no parameters for env fetch_reach" in no_params.err
    thresholds = lfd("train", "algo=sac_her", "env=fetch_push", "preset=smoke", "randomisation=adr",
                     "randomisation.adr.low_threshold=0.9")
    assert thresholds.code == 2 and "must be < high_threshold" in thresholds.err
    classic = lfd("train", "algo=dqn", "env=cartpole", "preset=smoke", "randomisation=dynamics",
                  "randomisation.params.m={field:mass,range:[0.5,1]}")
    assert classic.code == 2 and "has no constant 'mass'; it has: gravity, masscart" in classic.err
    noise = lfd("train", "algo=dqn", "env=cartpole", "preset=smoke", "randomisation=action")
    assert noise.code == 2 and "need continuous actions" in noise.err


def test_demos_collected_under_randomisation_record_and_replay_their_parameters(lfd):
    collected = lfd("demos", "collect", "env=fetch_push", "episodes=3", "randomisation=dynamics",
                    "randomisation.params.object_mass={field:body_mass,names:object0,range:[0.2,0.4]}")
    assert collected.code == 0, collected.err
    import minari

    from lfd.data.minari_io import minari_root
    from lfd.demos_cmd import validate_command
    from lfd.envs.make import make_env
    from lfd.envs.sim_state import restore_sim_state

    dataset = minari.load_dataset("fetch_push/scripted-v0")
    episodes = list(dataset.iterate_episodes())
    per_episode = [ep.infos["randomisation"][:, 0] for ep in episodes]
    assert all(np.all(v == v[0]) for v in per_episode)  # one sample per episode, on every step's state
    assert len({float(v[0]) for v in per_episode}) == 3 and all(0.2 <= v[0] <= 0.4 for v in per_episode)
    from omegaconf import OmegaConf

    env_cfg = OmegaConf.create({"id": "FetchPush-v4", "name": "fetch_push", "kwargs": {}, "max_episode_steps": None,
                                "dynamics": {}})
    report = validate_command("fetch_push/scripted-v0", env_cfg, None, None)
    assert report["valid"] and report["max_replay_error"] < 1e-9, report
    nominal = make_env(env_cfg)
    nominal.reset(seed=0)
    with pytest.raises(LfdError, match="collected under dynamics randomisation"):
        restore_sim_state(nominal, {k: v[0] for k, v in episodes[0].infos.items()})
    refused = lfd("train", "algo=td3_her_demos", "env=fetch_push", "demos=fetch_push/scripted-v0", "preset=smoke")
    assert refused.code == 2 and "collected under dynamics randomisation" in refused.err
    assert minari_root(None).exists()


def test_visual_randomisation_changes_colours_lights_and_contrast_per_episode():
    cfg = replace(DR, dynamics=False, visual={"geom_rgba": {"field": "geom_rgba", "range": [0.5, 0.9]},
                                               "light_pos": {"field": "light_pos", "range": [-0.5, 0.5], "mode": "add"},
                                               "contrast": [0.5, 0.6]})
    env = RandomisedEnv(gym.make("Hopper-v5", render_mode="rgb_array", width=64, height=64), cfg, [])
    model = env.unwrapped.model
    nominal_rgba, nominal_light = model.geom_rgba.copy(), model.light_pos.copy()
    env.reset(seed=0)
    first = model.geom_rgba.copy()
    ratio = first[nominal_rgba > 0] / nominal_rgba[nominal_rgba > 0]
    assert np.all((ratio >= 0.5 - 1e-9) & (ratio <= 0.9 + 1e-9)) and np.allclose(ratio, ratio[0])
    assert np.all(np.abs(model.light_pos - nominal_light) <= 0.5) and not np.allclose(model.light_pos, nominal_light)
    frame = env.render()
    plain = env.env.render()
    assert frame.std() < plain.std()  # contrast < 1 pulls every pixel towards the frame's mean
    env.reset(seed=1)
    assert not np.allclose(model.geom_rgba, first)
    env.close()  # free the GL context while EGL is still loaded


def test_dynamics_on_an_env_with_no_known_constants_is_refused():
    from lfd.envs.randomise.dynamics import Dynamics

    with pytest.raises(LfdError, match="needs a MuJoCo env or a classic-control env with known constants"):
        Dynamics(gym.make("FrozenLake-v1"), parse_params({"m": [0.5, 1.5]}))


def test_contact_own_makes_a_lowered_friction_the_contacts_friction_and_nominal_restores_priorities(caplog):
    """contact: own raises object0's geom_priority while a sample is written, so MuJoCo takes the object's
    friction for its contacts with the table and the fingers: 0.1x reaches them. The other contact
    parameters come along (lfd says so once); apply(None) is the nominal model, priorities included."""
    import mujoco

    import lfd.envs.randomise.dynamics as dynamics
    from lfd.envs.make import register_robotics

    register_robotics()
    dynamics._WARNED.clear()
    spec = {"object_friction": {"field": "geom_friction", "names": ["object0"], "range": [0.1, 1.5], "contact": "own"}}
    with caplog.at_level("WARNING", logger="lfd"):
        env = RandomisedEnv(gym.make("FetchPickAndPlace-v4"), DR, parse_params(spec))
    lines = [r.getMessage() for r in caplog.records]
    assert not [m for m in lines if "larger friction of its two geoms" in m]  # nothing is masked now
    assert not [m for m in lines if "contact: own changes nothing" in m]  # the object has partners
    assert [m for m in lines if "take their own condim, solref and solimp" in m and "robot0:" in m]
    model, data = env.unwrapped.model, env.unwrapped.data
    nominal_priority = model.geom_priority.copy()
    env.reset(seed=0)
    obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "object0")

    def object_contact_friction():
        mujoco.mj_forward(model, data)
        return [c.friction[0] for c in data.contact[:data.ncon] if obj in (c.geom1, c.geom2)]

    env.dynamics.apply(np.array([0.1]))
    assert model.geom_priority[obj] > np.delete(model.geom_priority, obj).max()
    assert object_contact_friction() and all(f == pytest.approx(0.1) for f in object_contact_friction())
    env.dynamics.apply(np.array([0.6]))
    assert all(f == pytest.approx(0.6) for f in object_contact_friction())
    env.dynamics.apply(None)
    np.testing.assert_array_equal(model.geom_priority, nominal_priority)
    assert all(f == pytest.approx(1.0) for f in object_contact_friction())


@pytest.mark.parametrize("entry, message", [
    ({"field": "geom_friction", "range": [0.5, 1.5], "contact": "min"}, "contact must be max .* or own"),
    ({"field": "body_mass", "range": [0.5, 1.5], "contact": "own"}, "contact=own applies to geom_friction"),
])
def test_bad_contact_settings_are_one_line_errors(entry, message):
    with pytest.raises(LfdError, match=message):
        parse_params({"p": entry})


def test_lowering_one_geoms_friction_is_masked_by_mujocos_max_rule_and_lfd_says_so(caplog):
    """MuJoCo gives a contact the larger friction of its two geoms: FetchPickAndPlace's object at 0.1x
    still grips the table at 1.0. lfd warns (once per parameter) where a range lowers a geom's friction
    below a partner's, and not where the parameter covers every geom (Hopper's friction)."""
    import mujoco

    import lfd.envs.randomise.dynamics as dynamics
    from lfd.envs.make import register_robotics

    register_robotics()
    dynamics._WARNED.clear()
    spec = {"object_friction_low": {"field": "geom_friction", "names": ["object0"], "range": [0.1, 1.5]}}
    with caplog.at_level("WARNING", logger="lfd"):
        env = RandomisedEnv(gym.make("FetchPickAndPlace-v4"), DR, parse_params(spec))
        RandomisedEnv(gym.make("FetchPickAndPlace-v4"), DR, parse_params(spec))  # a second env: no second line
    lines = [r.getMessage() for r in caplog.records if "object_friction_low" in r.getMessage()]
    assert len(lines) == 1 and "larger friction of its two geoms" in lines[0] and "friction >= 1 " in lines[0]
    env.reset(seed=0)
    model, data = env.unwrapped.model, env.unwrapped.data
    obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "object0")

    def object_contact_friction():
        mujoco.mj_forward(model, data)
        return [c.friction[0] for c in data.contact[:data.ncon] if obj in (c.geom1, c.geom2)]

    env.dynamics.apply(np.array([0.1]))
    assert model.geom_friction[obj, 0] == pytest.approx(0.1)
    assert object_contact_friction() and all(f == pytest.approx(1.0) for f in object_contact_friction())
    env.dynamics.apply(np.array([1.5]))
    assert all(f == pytest.approx(1.5) for f in object_contact_friction())  # raising it does change contacts
    caplog.clear()
    with caplog.at_level("WARNING", logger="lfd"):
        hopper({"friction_all": {"field": "geom_friction", "range": [0.5, 1.5]}})
    assert not [r for r in caplog.records if "friction_all" in r.getMessage()]


def test_contact_own_on_every_geom_changes_nothing_and_lfd_says_so(caplog):
    """Raising every geom's priority leaves them equal, so MuJoCo's max rule still holds between them:
    contact: own on Hopper's all-geoms friction is moot, and lfd warns once. (Not where the geoms have
    partners: FetchPickAndPlace's object0, above.)"""
    import lfd.envs.randomise.dynamics as dynamics

    dynamics._WARNED.clear()
    with caplog.at_level("WARNING", logger="lfd"):
        env = hopper({"friction_all": {"field": "geom_friction", "range": [0.5, 1.5], "contact": "own"}})
        hopper({"friction_all": {"field": "geom_friction", "range": [0.5, 1.5], "contact": "own"}})
    assert len([r for r in caplog.records if "contact: own changes nothing" in r.getMessage()]) == 1
    model = env.unwrapped.model
    env.dynamics.apply(np.array([0.5]))
    assert len(set(model.geom_priority.tolist())) == 1  # all raised alike: no geom's friction governs another's
    np.testing.assert_allclose(model.geom_friction[:, 0], 0.5 * env.dynamics.nominal["geom_friction"][:, 0])


def test_a_sticky_action_is_last_steps_executed_action_exactly_with_gain_noise_and_latency():
    """Repeats neither compound the gain (a * g^k) nor re-add noise, and latency still delays the agent's actions."""
    env, applied = pendulum_recording_actions(ActionNoiseConfig(repeat_prob=0.5, gain_error=0.2, noise_std=0.05,
                                                                latency=2))
    commands = [0.1 * (k + 1) for k in range(40)]
    for c in commands:
        env.step(np.array([c], dtype=np.float32))
    gain = float(env.gain[0])
    fresh, repeats = 0, 0
    for t, a in enumerate(applied):
        delayed = commands[t - 2] if t >= 2 else 0.0
        if t > 0 and a == applied[t - 1]:
            repeats += 1  # exactly equal: executed again as it was
        else:  # a new execution: the action of 2 steps ago, with gain and a little noise (std 0.05 * 2 / 2)
            fresh += 1
            assert abs(a - np.clip(delayed * gain, -2.0, 2.0)) < 0.25, (t, a, delayed)
    assert repeats > 8 and fresh > 8
