"""Composition errors in lfd's words: Hydra's and omegaconf's multi-line reports of a bad override as one
line that names the key and, where lfd can tell, what was meant (a misspelt key, a key of another option
or group, a value for a key that holds keys, an unknown option in a list of options)."""

from __future__ import annotations


def one_line(exc: BaseException) -> str:
    """Hydra's composition errors, which span several lines, as one line with the key's name."""
    parts = []
    while exc is not None:
        text = " ".join(line.strip() for line in str(exc).splitlines()
                        if line.strip() and not line.strip().startswith(("provider=", "Config search path")))
        if text and text not in parts:
            parts.append(text)
        exc = exc.__cause__ or exc.__context__
    return "; ".join(parts[:2])  # deeper causes repeat omegaconf's internals ('$VALUE' templates)


def compose_error(exc: BaseException) -> str:
    """A composition error as one line, in lfd's words where it knows the mistake. Each hint reads the
    one-line text and answers None where it is not its case."""
    line = one_line(exc)
    return (_unknown_key_hint(line) or _group_value_hint(line) or _value_key_hint(line) or _missing_option_hint(line)
            or line)


def _missing_option_hint(line: str) -> str | None:
    """An unknown option inside a list of options (randomisation=[dynamics,nosuch]), with the valid ones:
    Hydra names it without them ("Could not load 'randomisation/nosuch'")."""
    import re

    from lfd.config import conf_dir

    match = re.search(r"Could not load '(\w+)/([^']+)'", line)
    folder = match and conf_dir() / match.group(1)
    if not (folder and folder.is_dir()):
        return None
    options = sorted(p.stem for p in folder.glob("*.yaml"))
    return f"{match.group(1)} has no option '{match.group(2)}'; options: {', '.join(options)}"


def _unknown_key_hint(line: str) -> str | None:
    """For an override of a key the chosen option does not declare, say which options declare it
    (e.g. reward.lam exists only under reward=mix), or the key it is most likely a misspelling of,
    instead of Hydra's advice to add it with '+'."""
    import re

    match = re.search(r"Key '(\w+)' not in '(\w+)'.*?full_key: ([\w.]+)", line)
    if not match:
        return None
    key, schema, full_key = match.groups()
    full_key = full_key.strip(".")
    if "." not in full_key:  # a key of no group
        if schema == "TrainConfig":  # perhaps one of lfd eval's options, given to lfd train
            from lfd.eval_run import EvalConfig

            if key in EvalConfig.__dataclass_fields__ and key != "path":
                return (f"unknown config key {key} for lfd train: {key} is an option of lfd eval "
                        f"(lfd eval <run dir> {key}=...)")
        close = _close_keys(schema, key)
        if not close and schema == "TrainConfig":  # a key of a group given without it: bonus -> reward.bonus
            close = _group_key_paths(key)
        hint = (f"did you mean {' or '.join(close)}?" if close else
                "`lfd train --cfg job` lists the valid keys" if schema == "TrainConfig" else "")
        owner = "no schema declares it" if schema == "TrainConfig" else f"{schema} does not declare it"
        return f"unknown config key {key}: {owner}" + (f"; {hint}" if hint else "")
    parent = full_key.rsplit(".", 1)[0]  # algo, or algo.replay for algo.replay.capacity
    if "." in parent:  # a key inside a group's sub-config: only its own schema's keys
        close = _close_keys(schema, key, parent)
        return (f"unknown config key {parent}.{key}: {schema} does not declare it"
                + (f"; did you mean {' or '.join(close)}?" if close else ""))
    group = parent
    options = _group_schemas().get(group, {})
    having = sorted(n for n, s in options.items() if key in s.__dataclass_fields__)
    where = f"; it belongs to {group}={'|'.join(having)}" if having else ""
    nested = _nested_key_paths(schema, key, group)
    if nested and not having:  # e.g. randomisation.noise_std: the key lives one level down
        where = f"; did you mean {' or '.join(nested)}?"
    elif not having and (close := _close_keys(schema, key, group)):  # a misspelling: trainer.total_stpes
        where = f"; did you mean {' or '.join(close)}?"
    elif not having and options:  # a misspelling of another option's key: reward.lamm -> reward.lam (reward=mix)
        fields = {n: s.__dataclass_fields__ for n, s in options.items()}
        close = _closest(key, sorted({f for fs in fields.values() for f in fs}), n=1)
        if close:
            owners = sorted(n for n, fs in fields.items() if close[0] in fs)
            listed = "|".join(owners[:4]) + (f"|... ({len(owners)} options)" if len(owners) > 4 else "")
            where = f"; did you mean {group}.{close[0]} (under {group}={listed})?"
    return f"unknown config key {group}.{key}: {schema} does not declare it{where}"


def _group_schemas() -> dict[str, dict[str, type]]:
    """The groups whose options have schemas of their own: group -> option -> dataclass."""
    from lfd.config import DYNAMICS_SCHEMAS, REWARD_SCHEMAS
    from lfd.registry import ALGORITHMS

    return {"algo": {n: e.schema for n, e in ALGORITHMS.items()}, "reward": dict(REWARD_SCHEMAS),
            "dynamics": dict(DYNAMICS_SCHEMAS)}


def _group_key_paths(key: str) -> list[str]:
    """Where a top-level ``key`` is declared one level down: total_steps -> trainer.total_steps,
    bonus -> reward.bonus, lam -> reward.lam (under reward=mix|video)."""
    paths = [p.lstrip(".") for p in _nested_key_paths("TrainConfig", key, "")]
    for group, options in _group_schemas().items():
        owners = sorted(n for n, schema in options.items() if key in schema.__dataclass_fields__)
        if owners and len(owners) <= 4 and len(owners) < len(options):  # a few options' key: name them
            paths.append(f"{group}.{key} (under {group}={'|'.join(owners)})")
        elif owners:
            paths.append(f"{group}.{key}")
    return paths


def _group_value_hint(line: str) -> str | None:
    """For a value given to a key that holds a group of keys (logger.wandb=true, trainer=5), name the keys
    inside it, instead of omegaconf's 'bool is not a subclass of WandbConfig'."""
    import dataclasses
    import re

    match = re.search(r"override ([\w.]+)=(\S*); Invalid type assigned: \w+ is not a subclass of (\w+)", line)
    cls = match and _schema_class(match.group(3))
    if not cls:
        return None
    key, value = match.group(1), match.group(2)
    names = [f.name for f in dataclasses.fields(cls)]
    return (f"{key} holds keys ({', '.join(names)}), not a value: set one of them, e.g. "
            f"{key}.{names[0]}=..., rather than {key}={value}")


def _value_key_hint(line: str) -> str | None:
    """For a key set inside a key that takes one value (randomisation.dynamics.body_mass=[2,1], where
    randomisation.dynamics is a bool), say so and name the keys beside it that take named entries,
    instead of omegaconf's "Value '{}' is not a valid bool"."""
    import dataclasses
    import re
    import typing

    match = re.search(r"override ([\w.]+)=(\S*); .*'\{\}'.*?full_key: ([\w.]+) .*?object_type=(\w+)", line)
    if not match or not match.group(1).startswith(match.group(3) + "."):
        return None
    key, value, full_key, schema = match.groups()
    prefix = full_key.rsplit(".", 1)[0] + "." if "." in full_key else ""  # the schema's own path: randomisation.
    cls, entries = _schema_class(schema), []
    if cls is not None:
        hints = typing.get_type_hints(cls)
        entries = [f"{prefix}{f.name}.<name>" for f in dataclasses.fields(cls) if typing.get_origin(hints[f.name]) is dict]
    return (f"{full_key} takes one value, not keys under it: {key}={value} has nowhere to go"
            + (f" (keys here that take named entries: {', '.join(entries)})" if entries else ""))


def _close_keys(schema: str, key: str, group: str = "") -> list[str]:
    """The keys of the lfd.config dataclass named ``schema`` spelt most like ``key`` (at most two),
    each as ``group.key``; empty where none is close or ``schema`` is not one of lfd.config's dataclasses."""
    import dataclasses

    cls = _schema_class(schema)
    if cls is None:
        return []
    names = [f.name for f in dataclasses.fields(cls)]
    return [f"{group}.{name}" if group else name for name in _closest(key, names, n=2)]


def _schema_class(schema: str):
    """The lfd.config dataclass named ``schema``, or None where lfd.config has no dataclass of that name."""
    import dataclasses

    import lfd.config

    cls = getattr(lfd.config, schema, None)
    return cls if dataclasses.is_dataclass(cls) else None


def _closest(key: str, names: list[str], n: int) -> list[str]:
    """The ``n`` names spelt most like ``key`` that are close enough to be a misspelling of it (difflib)."""
    import difflib

    return difflib.get_close_matches(key, names, n=n, cutoff=0.75)


def _nested_key_paths(schema: str, key: str, group: str) -> list[str]:
    """Where ``key`` is declared one level inside the schema named ``schema`` (a dataclass of lfd.config):
    randomisation.noise_std -> randomisation.observation.noise_std, algo.capacity -> algo.replay.capacity."""
    import dataclasses
    import typing

    cls = _schema_class(schema)
    if cls is None:
        return []
    hints = typing.get_type_hints(cls)
    paths = []
    for f in dataclasses.fields(cls):
        for inner in (hints[f.name], *typing.get_args(hints[f.name])):  # Optional[X] holds X
            if dataclasses.is_dataclass(inner) and key in {g.name for g in dataclasses.fields(inner)}:
                paths.append(f"{group}.{f.name}.{key}")
                break
    return paths
