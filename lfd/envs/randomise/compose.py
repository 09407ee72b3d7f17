"""A `randomisation` config from command-line words, outside Hydra (``lfd eval``).

``lfd eval`` is no Hydra app, yet ``randomisation=dynamics randomisation.params.body_mass=[0.5,1.5]``
should mean there what it means to ``lfd train``. So the options' YAML files
(``conf/randomisation/<option>.yaml``) are merged onto the :class:`~lfd.config.RandomisationConfig`
schema in the order given, then the dotted overrides, as Hydra composes a config group: a
misspelt key or a wrong type fails here, naming the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from omegaconf import OmegaConf

from lfd.errors import LfdError, one_of

PREFIX = "randomisation"


def is_randomisation_arg(arg: str) -> bool:
    """``randomisation=<option>`` or ``randomisation.<key>=<value>`` (a leading + or ++ allowed)."""
    key = arg.lstrip("+").split("=", 1)[0]
    return "=" in arg and (key == PREFIX or key.startswith(PREFIX + "."))


def split_args(args: list[str]) -> tuple[list[str], list[str]]:
    """(the options chosen, in order; the dotted overrides without their ``randomisation.`` prefix)."""
    options, overrides = [], []
    for arg in args:
        key, value = arg.lstrip("+").split("=", 1)
        if key == PREFIX:
            value = value.strip()
            listed = value.startswith("[") and value.endswith("]")  # randomisation=[dynamics,observation]
            options += [v.strip() for v in (value[1:-1] if listed else value).split(",") if v.strip()]
        else:
            overrides.append(f"{key[len(PREFIX) + 1:]}={value}")
    return options, overrides


def compose(args: list[str], conf: Path):
    """The RandomisationConfig the args describe (options merged in order, then the overrides)."""
    from lfd.config import RandomisationConfig

    options, overrides = split_args(args)
    available = sorted(p.stem for p in (conf / PREFIX).glob("*.yaml"))
    node = OmegaConf.structured(RandomisationConfig)
    try:
        for option in options:
            if option not in available:
                raise one_of("randomisation", option, available)
            node = OmegaConf.merge(node, OmegaConf.load(conf / PREFIX / f"{option}.yaml"))
        node = OmegaConf.merge(node, OmegaConf.from_dotlist(overrides))
        cfg = OmegaConf.to_object(node)
    except LfdError:
        raise
    except Exception as exc:  # omegaconf names the key; its first line is the message
        raise LfdError(f"randomisation: {str(exc).splitlines()[0]}") from None
    if cfg.params and not (cfg.dynamics or cfg.adr is not None):
        raise LfdError("randomisation.params only act with randomisation=dynamics (or adr): "
                       "e.g. randomisation=dynamics randomisation.params.body_mass=[0.5,1.5]")
    return cfg


def label(args: list[str]) -> Optional[str]:
    """A short name for file names: the options joined by '+', or 'randomised' for overrides alone."""
    options, _ = split_args(args)
    return "+".join(options) if options else ("randomised" if args else None)
