"""The algorithm registry: every ``conf/algo/<name>.yaml`` has an entry here (a test checks both ways).

An entry names the update (one class per file in ``lfd/algos``), its config schema (in
``lfd/config.py``) and the loop family that drives it (``lfd/loops``, built in ``lfd/train.py``'s
LOOP_BUILDERS). Variants such as ``sac_her`` share an update and a schema and differ only in their
YAML (here: the sampler); adversarial imitation (gail, airl, gcl) is a policy learner plus
``algo.adversary`` and the reward group (``lfd/rewards``). Planners (lqr, ilqr) are no updates:
their entry names the controller (``lfd/algos/lqr.py``, ``ilqr.py``), built on the model the
``dynamics`` group names, and the planning loop; pets learns its model (dynamics=ensemble|mlp) in
that loop. mbpo is SAC in the off-policy loop with a learned ensemble beside the replay (its own loop
family, ``mbpo``: lfd/loops/mbpo.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from lfd.algos.bc import BC
from lfd.algos.bc_rnn import BCRNN
from lfd.algos.bootstrapped_dqn import BootstrappedDQN
from lfd.algos.ddpg import DDPG
from lfd.algos.ddpgfd import DDPGfD
from lfd.algos.dqfd import DQfD
from lfd.algos.dqn import DQN
from lfd.algos.hbc import HBC
from lfd.algos.ilqr import ILQR
from lfd.algos.lqr import LQR
from lfd.algos.pets import PETS
from lfd.algos.ppo import PPO
from lfd.algos.sac import SAC
from lfd.algos.td3 import TD3
from lfd.algos.trpo import TRPO
from lfd.config import (BCConfig, BCRNNConfig, BootstrappedDQNConfig, DAggerConfig, DDPGConfig, DDPGfDConfig,
                        DQfDConfig, DQNConfig, HBCConfig, ILQRConfig, LQRConfig, MBPOConfig, PETSConfig, PPOConfig, SACConfig, TD3Config, TRPOConfig)
from lfd.errors import one_of


@dataclass(frozen=True)
class AlgoEntry:
    agent: type  # the update (or, for the planning loop, the planner)
    schema: type  # its config dataclass
    loop: str  # which loop in lfd/loops drives it
    actions: str  # continuous | discrete | any


# The loops that step envs and count env steps (resumable); planning acts by planning on a model.
ENV_LOOPS = ("off_policy", "on_policy", "planning", "mbpo")

ALGORITHMS: dict[str, AlgoEntry] = {
    "ppo": AlgoEntry(PPO, PPOConfig, "on_policy", "any"),
    "trpo": AlgoEntry(TRPO, TRPOConfig, "on_policy", "any"),
    "gail": AlgoEntry(PPO, PPOConfig, "on_policy", "any"),  # PPO on reward=imitation (GAIL's discriminator)
    "gail_trpo": AlgoEntry(TRPO, TRPOConfig, "on_policy", "any"),  # the original GAIL: TRPO policy steps
    "airl": AlgoEntry(PPO, PPOConfig, "on_policy", "any"),  # PPO on AIRL's discriminator
    "gcl": AlgoEntry(PPO, PPOConfig, "on_policy", "any"),  # PPO on guided cost learning's -cost
    "gail_sac": AlgoEntry(SAC, SACConfig, "off_policy", "continuous"),  # off-policy adversarial imitation (DAC-style)
    "sac": AlgoEntry(SAC, SACConfig, "off_policy", "continuous"),
    "sac_her": AlgoEntry(SAC, SACConfig, "off_policy", "continuous"),
    "td3": AlgoEntry(TD3, TD3Config, "off_policy", "continuous"),
    "td3_her": AlgoEntry(TD3, TD3Config, "off_policy", "continuous"),
    "ddpg": AlgoEntry(DDPG, DDPGConfig, "off_policy", "continuous"),
    "ddpg_her": AlgoEntry(DDPG, DDPGConfig, "off_policy", "continuous"),
    "sac_her_demos": AlgoEntry(SAC, SACConfig, "off_policy", "continuous"),
    "td3_her_demos": AlgoEntry(TD3, TD3Config, "off_policy", "continuous"),
    "ddpg_her_demos": AlgoEntry(DDPG, DDPGConfig, "off_policy", "continuous"),
    "ddpgfd": AlgoEntry(DDPGfD, DDPGfDConfig, "off_policy", "continuous"),
    "dqn": AlgoEntry(DQN, DQNConfig, "off_policy", "discrete"),
    "dqfd": AlgoEntry(DQfD, DQfDConfig, "off_policy", "discrete"),
    # K heads, one sampled per episode (the loop reports episode ends: agent.episodes_ended)
    "bootstrapped_dqn": AlgoEntry(BootstrappedDQN, BootstrappedDQNConfig, "off_policy", "discrete"),
    "bc": AlgoEntry(BC, BCConfig, "offline", "any"),
    "bc_rnn": AlgoEntry(BCRNN, BCRNNConfig, "offline", "continuous"),
    # a cVAE subgoal proposer over a goal-conditioned BC policy (lfd/algos/hbc.py)
    "hbc": AlgoEntry(HBC, HBCConfig, "offline", "continuous"),
    "dagger": AlgoEntry(BC, DAggerConfig, "dagger", "any"),
    "lqr": AlgoEntry(LQR, LQRConfig, "planning", "continuous"),  # known dynamics: dynamics=true
    "ilqr": AlgoEntry(ILQR, ILQRConfig, "planning", "continuous"),
    "pets": AlgoEntry(PETS, PETSConfig, "planning", "continuous"),  # a learned model: dynamics=ensemble|mlp
    # SAC on a learned ensemble's rollouts (dynamics=ensemble): the off-policy loop with a model (lfd/loops/mbpo.py)
    "mbpo": AlgoEntry(SAC, MBPOConfig, "mbpo", "continuous"),
}


def lookup(name: str) -> AlgoEntry:
    if name not in ALGORITHMS:
        raise one_of("algo", name, ALGORITHMS)
    return ALGORITHMS[name]
