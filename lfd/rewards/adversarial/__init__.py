"""Adversarial imitation: a learned reward trained against demonstrations while the policy learns.

- ``inputs.py``: what every adversary shares (input features, classifier, absorbing state, losses)
- ``gail.py``: GAIL's discriminator D(s, a) (Ho & Ermon 2016)
- ``airl.py``: AIRL's f = g + gamma h(s') - h(s) (Fu et al. 2018)
- ``gcl.py``: guided cost learning's cost c(s, a) (Finn et al. 2016)
- ``term.py``: :class:`AdversarialTerm`, the reward term that schedules an adversary's updates and
  scores transitions with it (the ``imitation`` term of :class:`lfd.rewards.mix.RewardMix`)

An algorithm such as ``algo=gail`` is a policy learner (PPO, TRPO, SAC) plus ``algo.adversary``
and ``reward=imitation`` (or ``mix``); see ``conf/algo/gail*.yaml``, ``airl.yaml``, ``gcl.yaml``.
"""

from __future__ import annotations

from lfd.errors import one_of

ADVERSARIES = ("gail", "airl", "gcl")


def make_adversary(kind: str, dcfg, spec, device, gamma: float):
    """The adversary ``algo.adversary`` names, built for this env's inputs."""
    from lfd.rewards.adversarial.airl import AIRLDiscriminator
    from lfd.rewards.adversarial.gail import GAILDiscriminator
    from lfd.rewards.adversarial.gcl import GCLCost

    if kind not in ADVERSARIES:
        raise one_of("algo.adversary", kind, ADVERSARIES)
    return {"gail": GAILDiscriminator, "airl": AIRLDiscriminator, "gcl": GCLCost}[kind](dcfg, spec, device, gamma)
