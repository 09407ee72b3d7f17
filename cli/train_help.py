"""`lfd train --help [overrides]`: the groups a user picks and what every key of the chosen config means.

Hydra's own help lists every config group it can see, internal ones included (``schema/*`` and
``preset_algo``), and says nothing about the keys. The meanings are written once, as the comment
after (or the comment lines above) each field of the schemas in ``lfd/config.py``; they are read
from that source here, so the help cannot drift from the code.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import re
import shutil
import textwrap
import tokenize
import typing
from functools import lru_cache
from pathlib import Path

# The groups a user turns, in the order they matter; conf/ also holds internal groups (schema/*
# in the ConfigStore, preset_algo: the per-algo part of a preset), which are not choices.
GROUPS = ("algo", "env", "model", "reward", "randomisation", "dynamics", "logger", "expert", "preset")
SECTIONS = ("algo", "env", "trainer", "model", "reward", "logger", "demos", "expert", "randomisation", "dynamics")


@lru_cache(maxsize=None)
def _comments(module) -> dict[tuple[str, str], str]:
    """(class name, field name) -> its comment, for every dataclass field in ``module``'s source."""
    source = inspect.getsource(module)
    by_line: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            text = re.sub(r"^#\s*(type:\s*ignore\[[^\]]*\]\s*#?\s*)?", "", tok.string).strip()
            by_line[tok.start[0]] = text
    lines = source.splitlines()
    out = {}
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.ClassDef):
            continue
        for item in node.body:
            if not (isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name)):
                continue
            above = []  # whole-line comments directly above the field
            n = item.lineno - 1
            while n >= 1 and lines[n - 1].strip().startswith("#"):
                above.insert(0, by_line.get(n, ""))
                n -= 1
            after = by_line.get(item.end_lineno, "")  # the comment after the field, on its last line
            out[(node.name, item.target.id)] = " ".join(t for t in [*above, after] if t)
    return out


def meaning(schema: type, key: str) -> str:
    """The comment of ``key`` in ``schema`` or the nearest base class that declares it."""
    import lfd.config

    comments = _comments(lfd.config)
    for cls in schema.__mro__:
        if (cls.__name__, key) in comments:
            return comments[(cls.__name__, key)]
    return ""


def rows(cfg, schema: type, prefix: str) -> list[tuple[str, str, str]]:
    """(key, value in this config, meaning) for every field of ``schema``, nested schemas expanded."""
    from omegaconf import OmegaConf

    out = []
    for f in dataclasses.fields(schema):
        key = f"{prefix}.{f.name}" if prefix else f.name
        nested = f.default_factory if dataclasses.is_dataclass(f.default_factory) else None
        if nested is not None:
            out += rows(cfg, nested, key)
            continue
        try:
            value = OmegaConf.select(cfg, key, throw_on_missing=True)
            value = OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value
        except Exception:  # a value left unset (???) that a run must be given
            value = "???"
        text = "null" if value is None else str(value).lower() if isinstance(value, bool) else str(value)
        out.append((key, text.replace("'", ""), meaning(schema, f.name)))  # as written on the command line
    return out


def group_options(conf: Path, group: str) -> list[str]:
    return sorted(p.stem for p in (conf / group).glob("*.yaml"))


def render(conf: Path, cfg, choices: dict[str, str]) -> str:
    from lfd.config import DYNAMICS_SCHEMAS, REWARD_SCHEMAS, TrainConfig
    from lfd.registry import ALGORITHMS

    width = max(shutil.get_terminal_size((100, 24)).columns, 80)
    out = ["usage: lfd train [-m] [group=option ...] [key=value ...]",
           "",
           "  lfd train algo=td3 env=hopper seed=3 algo.batch_size=512   # one run",
           "  lfd train -m algo=sac,td3 seed=0,1,2                       # a sweep: one run per combination",
           "  lfd train --cfg job [overrides]                            # print the whole config a run uses",
           "  lfd train --help algo=ppo env=cartpole                     # this help, for that choice",
           "  lfd train --hydra-help                                     # Hydra's own flags",
           "",
           "config groups (pick one option of each; * marks the one in effect):"]
    for group in GROUPS:
        chosen = choices.get(group)
        options = [f"{o}*" if o == chosen else o for o in group_options(conf, group)]
        if group == "preset" and chosen is None:
            options.append("(none*)")
        lead = f"  {group:<15}"
        out += textwrap.wrap(" ".join(options), width, initial_indent=lead, subsequent_indent=" " * len(lead))
    # algo, reward and dynamics are typed Any in TrainConfig: their schema follows from the option chosen
    schemas = {**typing.get_type_hints(TrainConfig), "algo": ALGORITHMS[cfg.algo.name].schema,
               "reward": REWARD_SCHEMAS[cfg.reward.name], "dynamics": DYNAMICS_SCHEMAS[cfg.dynamics.name]}
    table = []
    for section in SECTIONS:
        schema = schemas[section]
        # a group's own `name` is its option, listed above
        table += [r for r in rows(cfg, schema, section) if not (r[0] == f"{section}.name" and section in GROUPS)]
    table += [r for r in rows(cfg, TrainConfig, "") if "." not in r[0] and r[0] not in SECTIONS]
    picked = " ".join(f"{g}={choices[g]}" for g in ("algo", "env", "reward", "dynamics") if g in choices)
    out += ["", f"keys for {picked} (set any with key=value; values shown are this choice's):"]
    return "\n".join(out + key_lines(table, width))


def key_lines(table: list[tuple[str, str, str]], width: int) -> list[str]:
    """(key, value, meaning) rows as aligned lines, each meaning wrapped to the terminal's ``width``."""
    key_w = min(max(len(k) for k, _, _ in table) + 2, 40)
    val_w = min(max(len(v) for _, v, _ in table) + 2, 16)
    out = []
    indent = " " * (2 + key_w + val_w)
    for key, value, text in table:
        lead = f"  {key:<{key_w}}{value:<{val_w}}" if len(value) < val_w else f"  {key:<{key_w}}{value}  "
        if len(lead) > len(indent) + 12:  # a long value (a dict, a list) on its own line, the meaning below
            out.append(lead.rstrip())
            lead = indent
        wrapped = textwrap.wrap(text, max(width - len(lead), 30)) or [""]
        out.append((lead + wrapped[0]).rstrip())
        out += [" " * len(lead) + line for line in wrapped[1:]]
    return out


def collect_help(cfg, usage: str) -> str:
    """``lfd demos collect --help [overrides]``: its usage, then every key of the composed ``cfg`` (a
    demos_collect config) with its value and meaning, as ``lfd train --help`` shows a run's."""
    from lfd.config import CollectConfig, EnvConfig, ExpertConfig, RandomisationConfig

    width = max(shutil.get_terminal_size((100, 24)).columns, 80)
    table = []  # env, expert and randomisation are MISSING or Any in CollectConfig: their schemas by name
    for section, schema in (("env", EnvConfig), ("expert", ExpertConfig), ("randomisation", RandomisationConfig)):
        table += rows(cfg, schema, section)
    skip = ("env", "expert", "randomisation")
    table += [r for r in rows(cfg, CollectConfig, "") if r[0].split(".")[0] not in skip]
    head = [usage, "", "keys (set any with key=value; values shown are these overrides'):"]
    return "\n".join(head + key_lines(table, width))


def train_help(conf: Path, overrides: list[str]) -> str:
    """The help text for ``lfd train --help <overrides>``: composes the config those overrides give."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from lfd.errors import LfdError

    try:
        with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
            cfg = compose(config_name="train", overrides=overrides, return_hydra_config=True)
    except Exception as exc:
        from cli.compose_errors import compose_error

        raise LfdError(compose_error(exc)) from None  # the same hints as lfd train's own check
    finally:
        GlobalHydra.instance().clear()
    choices = {k: v for k, v in cfg.hydra.runtime.choices.items() if k in GROUPS}
    from omegaconf import open_dict

    with open_dict(cfg):
        del cfg["hydra"]
    return render(conf, cfg, choices)
