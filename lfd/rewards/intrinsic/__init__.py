"""Exploration bonuses: intrinsic reward terms added to any reward form.

    r = lam r_imitation + (1 - lam) r_task + bonus_weight * r_intrinsic

``reward.bonus`` names one bonus (one file each here); its own settings are
``reward.intrinsic.<bonus>.*`` and the shared ones (learning rate, training schedule,
normalisation) ``reward.intrinsic.*``. :class:`lfd.rewards.intrinsic.term.IntrinsicTerm` adapts
a bonus to the reward mix, which logs it as ``reward/intrinsic``.
"""

from __future__ import annotations

from lfd.errors import LfdError, one_of
from lfd.rewards.intrinsic.count import ENCODERS, SimHashCount
from lfd.rewards.intrinsic.disagreement import Disagreement
from lfd.rewards.intrinsic.episodic import EpisodicCuriosity
from lfd.rewards.intrinsic.icm import ICM
from lfd.rewards.intrinsic.rnd import RND
from lfd.rewards.intrinsic.term import IntrinsicTerm

VALUE_HEADS = ("shared", "separate")  # reward.intrinsic.value_head
BONUSES: dict[str, type] = {"rnd": RND, "icm": ICM, "disagreement": Disagreement, "count": SimHashCount,
                            "episodic": EpisodicCuriosity}


def check_bonus_config(cfg) -> None:
    """One-line errors for a bonus that cannot work here (before any env step)."""
    rcfg = cfg.reward
    if rcfg.bonus != "none" and rcfg.bonus not in BONUSES:
        raise one_of("reward.bonus", rcfg.bonus, ("none", *BONUSES))
    icfg = rcfg.intrinsic
    if icfg.value_head not in VALUE_HEADS:
        raise one_of("reward.intrinsic.value_head", icfg.value_head, VALUE_HEADS)
    if icfg.value_head == "separate" and rcfg.bonus != "none":
        from lfd.registry import lookup

        if lookup(cfg.algo.name).loop != "on_policy":
            raise LfdError(f"reward.intrinsic.value_head=separate is for on-policy algorithms (ppo, trpo, gail, "
                           f"...), not algo={cfg.algo.name}: its critic learns the summed reward (use shared)")
    if rcfg.bonus == "count" and icfg.count.encoder not in ENCODERS:
        raise one_of("reward.intrinsic.count.encoder", icfg.count.encoder, ENCODERS)
    if rcfg.bonus == "disagreement" and icfg.disagreement.members < 2:
        raise LfdError(f"reward.intrinsic.disagreement.members must be >= 2 (the bonus is the members' variance), "
                       f"got {icfg.disagreement.members}")
    if rcfg.bonus == "episodic":
        from lfd.registry import lookup

        ecfg = rcfg.intrinsic.episodic
        if lookup(cfg.algo.name).loop != "on_policy":
            raise LfdError(f"reward.bonus=episodic needs an on-policy algorithm (ppo, trpo, gail, ...), not "
                           f"algo={cfg.algo.name}: its bonus depends on the episodic memory at the visit, and "
                           "replayed transitions are scored later")
        if ecfg.negative_gap <= ecfg.reachable_steps:
            raise LfdError(f"reward.intrinsic.episodic.negative_gap ({ecfg.negative_gap}) must be greater than "
                           f"reachable_steps ({ecfg.reachable_steps})")
        if ecfg.trajectory_steps < cfg.algo.n_steps:
            raise LfdError(f"reward.intrinsic.episodic.trajectory_steps ({ecfg.trajectory_steps}) must be at least "
                           f"algo.n_steps ({cfg.algo.n_steps}): the ring holds the rollout's collection-time bonuses")


def separate_intrinsic_value(cfg) -> bool:
    """Whether the on-policy agent gets a value head of its own for the bonus (a bonus is in the reward)."""
    rcfg = cfg.reward
    return rcfg.intrinsic.value_head == "separate" and rcfg.bonus != "none" and rcfg.bonus_weight != 0.0


def build_intrinsic(cfg, spec, device) -> IntrinsicTerm | None:
    """The run's exploration term, or None (reward.bonus=none, or a weight of 0: then nothing changes)."""
    rcfg = cfg.reward
    if rcfg.bonus == "none" or rcfg.bonus_weight == 0.0:
        return None
    icfg = rcfg.intrinsic
    state_dim = spec.obs_dim - spec.goal_dim
    # act_dim: the action vector's width, or the number of discrete actions (rows hold their index)
    bonus = BONUSES[rcfg.bonus](getattr(icfg, rcfg.bonus), icfg, state_dim, spec.act_dim, spec.discrete, device,
                                cfg.seed)
    return IntrinsicTerm(bonus, icfg, cfg.env.num_envs, state_dim, device, cfg.seed)

