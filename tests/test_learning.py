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
