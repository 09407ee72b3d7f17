"""`lfd train`'s command line, read once: Hydra's flags (checked, each with its value) and the overrides.

Hydra reads its flags with argparse, which reports a bad one under its whole usage text, and its
overrides only as one run of positional arguments (none may follow a flag's value). Reading the line
here first lets lfd check every flag in one line, hand Hydra the overrides first and the flags after,
and look at the overrides (resume=, demos=, hydra.run.dir=) without mistaking a flag's value for one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

# Hydra's flags (hydra._internal.utils.get_args_parser), by long name: (short name, the value it takes:
# None: none; "value": the next argument, or after '='; "optional": the next argument unless that is a flag)
HYDRA_FLAGS = {
    "--help": ("-h", None), "--hydra-help": (None, None), "--version": (None, None),
    "--cfg": ("-c", "value"), "--resolve": (None, None), "--package": ("-p", "value"),
    "--run": ("-r", None), "--multirun": ("-m", None), "--shell-completion": ("-sc", None),
    "--config-path": ("-cp", "value"), "--config-name": ("-cn", "value"), "--config-dir": ("-cd", "value"),
    "--experimental-rerun": (None, "value"), "--info": ("-i", "optional"),
}
LONG_NAME = {name: long for long, (short, _) in HYDRA_FLAGS.items() for name in (long, short) if name}
# Flags under which lfd's own check still composes the config from conf/ (and a -cd directory beside it; any
# other one, such as -cp, -cn or --info, changes what Hydra composes or does: lfd leaves it to Hydra)
COMPOSED_UNDER = {"--multirun", "--run", "--cfg", "--resolve", "--package", "--config-dir"}
CFG_CHOICES = ("job", "hydra", "all")  # what --cfg prints
INFO_CHOICES = ("all", "config", "defaults", "defaults-tree", "plugins", "searchpath")  # what --info prints


@dataclass
class TrainArgs:
    """``lfd train``'s arguments: the overrides in their order, and Hydra's flags as given (each as typed,
    its long name, and its value: a config directory made absolute)."""

    overrides: list[str] = field(default_factory=list)
    given: list[tuple[str, str, str | None]] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [long for _, long, _ in self.given]

    @property
    def flags(self) -> list[str]:
        """The flags by their long names, each followed by its value."""
        return [part for _, long, value in self.given for part in ([long] if value is None else [long, value])]

    @property
    def multirun(self) -> bool:
        return "--multirun" in self.names

    @property
    def help(self) -> bool:
        return "--help" in self.names

    @property
    def composable(self) -> bool:
        """Whether lfd can compose (and so check) the config itself before Hydra runs."""
        return set(self.names) <= COMPOSED_UNDER

    def argv(self) -> list[str]:
        """As Hydra's parser takes them: the overrides in one run, then the flags."""
        return self.overrides + self.flags


def parse_train_args(args: list[str]) -> TrainArgs:
    """``args`` split into overrides and Hydra's flags; a flag lfd or Hydra cannot take is one line
    (:class:`lfd.errors.LfdError`). A relative -cp/-cd is read from the working directory (Hydra would
    read it relative to cli/)."""
    from lfd.errors import LfdError

    parsed, i = TrainArgs(), 0
    while i < len(args):
        arg, i = args[i], i + 1
        if not arg.startswith("-"):
            parsed.overrides.append(arg)
            continue
        name, eq, value = arg.partition("=")
        long = LONG_NAME.get(name)
        if long is None:
            raise LfdError(f"lfd train has no flag '{name}' (Hydra's: {', '.join(HYDRA_FLAGS)}; lfd train --help)")
        takes = HYDRA_FLAGS[long][1]
        if takes is None and eq:
            raise LfdError(f"{name} takes no value, got '{arg}'")
        if not eq:
            value = None
            # its value is the next argument; for --info's optional one, unless that is the next flag
            if takes == "value" or (takes == "optional" and i < len(args) and not args[i].startswith("-")):
                value, i = (args[i], i + 1) if i < len(args) else (None, i)
        if takes is not None and not (takes == "optional" and value is None):
            value = _checked_value(name, long, value)
        parsed.given.append((name, long, value))
    _check_config_names(parsed)
    if parsed.multirun and "--cfg" in parsed.names:
        raise LfdError("-m and --cfg do not go together (Hydra's rule): --cfg prints one job's config, "
                       "so drop -m and give one value per key")
    return parsed


def _checked_value(name: str, long: str, value: str | None) -> str:
    from lfd.errors import LfdError

    if long in ("--config-path", "--config-dir", "--config-name"):
        if not value:
            raise LfdError(f"{name} takes a {'config name' if long == '--config-name' else 'directory'}")
        if long == "--config-name":
            return value
        path = Path(value).expanduser()
        if not path.is_dir():
            raise LfdError(f"{name} {value}: no such directory")
        return str(path.resolve())
    if long == "--info":
        if value not in INFO_CHOICES:
            raise LfdError(f"--info takes {'|'.join(INFO_CHOICES)} (or nothing), got '{value}'"
                           + (" (give overrides before --info)" if "=" in value else ""))
        return value
    if not value:
        raise LfdError(f"{name} takes a value" + (f": {'|'.join(CFG_CHOICES)}" if long == "--cfg" else ""))
    if long == "--cfg" and value not in CFG_CHOICES:
        raise LfdError(f"{name} takes {'|'.join(CFG_CHOICES)}, got '{value}'")
    return value


def _check_config_names(parsed: TrainArgs) -> None:
    """Each -cn must name a config in the primary directory (the last -cp, else conf/) or a -cd, or one
    registered in Hydra's ConfigStore: Hydra reports a missing one in a screenful."""
    from hydra.core.config_store import ConfigStore

    from cli.main import conf_dir
    from lfd.errors import LfdError

    primary = [value for _, long, value in parsed.given if long == "--config-path"][-1:] or [str(conf_dir())]
    dirs = [Path(d) for d in primary + [value for _, long, value in parsed.given if long == "--config-dir"]]
    for flag, long, name in parsed.given:
        if long != "--config-name":
            continue
        stem = name[:-5] if name.endswith(".yaml") else name
        if not any((d / f"{stem}.yaml").is_file() for d in dirs) and f"{stem}.yaml" not in ConfigStore.instance().repo:
            raise LfdError(f"{flag} {name}: no {stem}.yaml in {', '.join(str(d) for d in dirs)}")
