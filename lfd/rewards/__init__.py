"""The ``reward`` group: what a policy learns from.

``task`` is the env's reward untouched (no RewardMix at all); ``imitation`` (lam = 1) and ``mix``
(lam in [0, 1]) add an adversary trained against the demos while the policy learns (GAIL's, AIRL's
or GCL's, as ``algo.adversary`` says); ``learned`` freezes the reward of a finished run and
retrains a fresh policy on it; ``video`` imitates one demo video, frames only (:mod:`lfd.rewards.video`:
a learned frame embedding and a checkpoint or dense reward, lam-mixed with the task's). Any of them can add an exploration bonus (``reward.bonus``,
:mod:`lfd.rewards.intrinsic`). The terms are summed in :mod:`lfd.rewards.mix`; the adversaries
live in :mod:`lfd.rewards.adversarial`.
"""

from __future__ import annotations

from pathlib import Path

from lfd.config import ImitationRewardConfig, LearnedRewardConfig, MixRewardConfig, VideoRewardConfig
from lfd.errors import LfdError, one_of
from lfd.rewards.adversarial import make_adversary
from lfd.rewards.adversarial.term import AdversarialTerm
from lfd.rewards.intrinsic import build_intrinsic, check_bonus_config
from lfd.rewards.mix import RewardMix

REWARDS = ("task", "imitation", "mix", "learned", "video")


def check_reward_config(cfg) -> None:
    """One-line errors for reward settings that cannot work (before any env step)."""
    rcfg = cfg.reward
    if rcfg.name not in REWARDS:
        raise one_of("reward", rcfg.name, REWARDS)
    check_bonus_config(cfg)
    if isinstance(rcfg, VideoRewardConfig):
        from lfd.rewards.video import check_video_config

        check_video_config(cfg)
    if isinstance(rcfg, ImitationRewardConfig) and not cfg.demos.dataset:
        raise LfdError(f"reward={rcfg.name} trains a discriminator against demonstrations: give demos=<dataset id> "
                       "(make one with `lfd demos collect`)")
    if isinstance(rcfg, LearnedRewardConfig) and not rcfg.path:
        raise LfdError("reward=learned needs reward.path=<a finished gail, airl or gcl run directory>")
    if isinstance(rcfg, ImitationRewardConfig) and rcfg.discriminator.reward_form not in ("gail", "log_d"):
        raise one_of("reward.discriminator.reward_form", rcfg.discriminator.reward_form, ("gail", "log_d"))


def build_reward(cfg, spec, demos, device) -> RewardMix | None:
    """The run's RewardMix, or None for the env's own reward (and no exploration bonus)."""
    mix = build_reward_form(cfg, spec, demos, device)
    intrinsic = build_intrinsic(cfg, spec, device)
    if intrinsic is None:
        return mix
    if mix is None:
        mix = RewardMix({}, {"task": 1.0}, False, device)
    mix.add_term("intrinsic", intrinsic, cfg.reward.bonus_weight, self_normalised=True)
    return mix


def build_reward_form(cfg, spec, demos, device) -> RewardMix | None:
    """The reward option's terms (task, imitation, mix, learned, video), before any exploration bonus."""
    rcfg, gamma = cfg.reward, cfg.algo.gamma
    if isinstance(rcfg, LearnedRewardConfig):
        return load_learned_reward(Path(rcfg.path), cfg, spec, device)
    if isinstance(rcfg, VideoRewardConfig):
        if rcfg.lam == 0.0:  # the task reward exactly: no video, no embedding
            return None
        from lfd.rewards.video import build_video_term

        term = build_video_term(cfg, spec, device)
        return RewardMix({"imitation": term}, {"task": 1.0 - rcfg.lam, "imitation": rcfg.lam}, rcfg.normalize, device)
    if not isinstance(rcfg, ImitationRewardConfig):
        return None
    adversary = make_adversary(cfg.algo.adversary, rcfg.discriminator, spec, device, gamma)
    term = AdversarialTerm(adversary, rcfg.discriminator, gamma, device, cfg.seed, demos.tensors(spec, device))
    lam = rcfg.lam if isinstance(rcfg, MixRewardConfig) else 1.0
    return RewardMix({"imitation": term}, {"task": 1.0 - lam, "imitation": lam}, rcfg.normalize, device)


def load_learned_reward(path: Path, cfg, spec, device) -> RewardMix:
    """The frozen reward of a finished (or checkpointed) GAIL/AIRL/GCL run, for reward=learned."""
    from lfd.config import from_saved
    from lfd.runs.checkpoint import load_checkpoint, resolve_checkpoint

    ckpt = resolve_checkpoint(path)
    state, meta, _ = load_checkpoint(ckpt)
    if "reward" not in state or "config" not in meta:
        raise LfdError(f"reward.path={path}: {ckpt} holds no learned reward (train one with algo=gail, airl or gcl)")
    source = from_saved(meta["config"], strict=False)
    if (meta.get("obs_dim"), meta.get("act_dim")) != (spec.obs_dim, spec.act_dim):
        raise LfdError(f"reward.path={path} was learned on {source.env.id} (obs {meta.get('obs_dim')}, actions "
                       f"{meta.get('act_dim')}); this env has obs {spec.obs_dim}, actions {spec.act_dim}")
    kind = source.algo.adversary
    adversary = make_adversary(kind, source.reward.discriminator, spec, device, source.algo.gamma)
    saved = state["reward"]
    # Runs saved before the reward package had one term's state under "term".
    saved_adversary = saved["terms"]["imitation"]["adversary"] if "terms" in saved else saved.get("term")
    try:
        adversary.load_state_dict(saved_adversary)
    except (RuntimeError, KeyError, TypeError) as exc:  # e.g. an AIRL reward saved before its nets took the absorbing indicator
        raise LfdError(f"reward.path={path}: the learned reward in {ckpt} does not fit this lfd's {kind} networks "
                       f"({str(exc).splitlines()[0][:120]}); retrain it") from None
    term = AdversarialTerm(adversary, source.reward.discriminator, cfg.algo.gamma, device, cfg.seed, None, learn=False)
    return RewardMix({"imitation": term}, {"imitation": 1.0}, False, device)
