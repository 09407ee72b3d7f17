"""Learning: SAC+HER solves FetchReach, kept short (the RL Zoo recipe, nets [64, 64])."""

from __future__ import annotations


from conftest import final_eval


def test_sac_her_solves_fetch_reach(lfd):
    result = lfd("train", "algo=sac_her", "env=fetch_reach", "model=mlp_small", "seed=0",
                 "trainer.total_steps=4000", "trainer.eval_every=0", "trainer.eval_episodes=20",
                 "trainer.checkpoint_every=0")
    assert result.code == 0, result.err
    final = final_eval(result.run_dir)
    assert final["success_rate"] >= 0.9, final


# Pendulum-v1 (random policy about -1200, solved near -150): test-sized budgets, 1000 random steps,
# nets [64, 64], lr 1e-3. Seeds 0-2 measured: SAC -150/-173/-197 at 5k steps, TD3 -160/-189/-222 at 6k.
PENDULUM = ("env=pendulum", "model=mlp_small", "seed=0", "algo.learning_starts=1000", "algo.actor_lr=1e-3",
            "algo.critic_lr=1e-3", "trainer.eval_every=0", "trainer.eval_episodes=10", "trainer.checkpoint_every=0")


def test_sac_swings_up_pendulum(lfd):
    """SAC (Haarnoja et al. 2018) with its learned temperature."""
    result = lfd("train", "algo=sac", "trainer.total_steps=5000", *PENDULUM)
    assert result.code == 0, result.err
    assert final_eval(result.run_dir)["return_mean"] > -400


def test_td3_swings_up_pendulum(lfd):
    """TD3 (Fujimoto et al. 2018): clipped double Q, delayed actor updates, target smoothing."""
    result = lfd("train", "algo=td3", "trainer.total_steps=6000", *PENDULUM)
    assert result.code == 0, result.err
    assert final_eval(result.run_dir)["return_mean"] > -400
