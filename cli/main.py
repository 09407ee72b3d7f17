"""`lfd train | eval | demos | report | sweep`.

``lfd train`` hands its overrides and Hydra's flags to Hydra, so overrides, ``-m`` sweeps and ``--cfg job``
behave as Hydra documents, after reading them once (cli/train_args.py) and composing the config itself to
check it (``--help`` is lfd's own). Errors of lfd's own (:class:`lfd.errors.LfdError`) print
one line and exit with status 2; Hydra's composition errors exit with status 1 and name the key.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from cli.compose_errors import compose_error
from cli.train_args import TrainArgs, parse_train_args

USAGE = """usage: lfd <command> [args]

commands:
  train [overrides]            train (Hydra overrides: algo=td3 env=hopper seed=3 algo.batch_size=512)
                               -m for sweeps, --cfg job to print the config; --help [algo=X env=Y]:
                               the groups' options and what every key means (--hydra-help: Hydra's)
  eval <run_dir|checkpoint> [episodes=N deterministic=true video=false seed=S device=cpu out=DIR]
                               on the nominal env (wrapped as trained), or with
       [randomisation=none|dynamics|observation|action|visual|adr randomisation.<key>=<value>]
                               under that randomisation, drawn per episode from the evaluation seeds
       [robustness=<param>:<low>:<high>:<points>[,<param>:<low>:<high>:<points>] | robustness=packer]
                               a grid over 1-2 parameters (a label of env.dynamics, a model field such
                               as body_mass, a constant such as force_mag), or Packer et al. 2018's
                               Default/Random/Extreme rows: robustness[_packer].json, .md, .png;
                               contact=max|own: the friction parameters' contact rule (default: the run's)
  dynamics eval <run_dir|checkpoint> [horizon=1,5,20 episodes=5 seed=S actions=policy|random out=DIR]
                               a pets/mbpo run's learned model on held-out episodes: open-loop k-step
                               MSE (raw and per-dimension normalised) beside "no motion" (s_t+k = s_t)
  demos collect [overrides]    env=<env> expert=scripted|checkpoint|random episodes=N [dataset=<id>]
                               [video=true frames.width=64 frames.height=64]: a demo video for reward=video
                               [env.obs=pixels env.pixels.width=84 ...]: pixel demos for algo=bc from pixels
  demos info <dataset_id> [root=DIR]
  demos validate <dataset_id> env=<env> [episodes=5|N|all root=DIR]
  report <dir> [<dir> ...] [metric=eval/return x=step|wall_time out=DIR allow_running=false
                           group_by=KEY[,KEY...] last=1]
                               table, CSV, Markdown and learning curves over seeds (sweeps or any runs);
                               groups are labelled by the overrides that differ (algo=sac vs algo=td3)
  sweep status <dir>           done, failed, running, lost and missing jobs of a sweep (exit 1 if any failed)

examples:
  lfd train                                    # SAC+HER on FetchReach, about a minute on a CPU
  lfd train algo=td3 env=hopper trainer.total_steps=200000
  lfd train -m algo=sac_her,td3_her seed=0,1,2 hydra/launcher=joblib hydra.launcher.n_jobs=2
  lfd report runs/multirun/<stamp> metric=eval/success
  lfd train resume=runs/sac_her/fetch_reach/<stamp>
  lfd eval runs/sac_her/fetch_reach/<stamp> episodes=50
  lfd eval runs/td3/hopper/<stamp> robustness=density:0.5:1.5:5,friction:0.25:3:5 episodes=10
"""


def command_usage(command: str) -> str:
    """USAGE cut to one command (``eval``, ``demos``, ``demos collect``...): its lines, then the examples
    that use it, so ``lfd <command> --help`` answers about that command."""
    lines = USAGE.splitlines()
    start, end = lines.index("commands:") + 1, lines.index("examples:")
    entries: list[list[str]] = []
    for line in lines[start:end]:  # an entry starts two spaces in; its continuation lines further in
        if line.startswith("  ") and not line.startswith("   "):
            entries.append([line])
        elif entries and line.strip():
            entries[-1].append(line)
    mine = [line for e in entries if (e[0].strip() + " ").startswith(command + " ") for line in e]
    examples = [line for line in lines[end + 1:] if line.strip().startswith(f"lfd {command} ")]
    out = [f"lfd {command} (lfd --help lists every command):", "", *mine]
    return "\n".join(out + (["", "examples:", *examples] if examples else []))


EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130


def conf_dir() -> Path:
    """conf/ beside cli/ in a checkout (and editable installs); lfd/conf inside an installed wheel."""
    from lfd.config import conf_dir as lfd_conf_dir

    return lfd_conf_dir()


def exit_code(exc: Exception) -> int:
    """130 for a run stopped by Ctrl-C (it saved a checkpoint), 2 for every other lfd error."""
    return EXIT_INTERRUPTED if type(exc).__name__ == "Interrupted" else EXIT_USER_ERROR


def fail(message: str, code: int = EXIT_USER_ERROR) -> int:
    print(f"error: {message}", file=sys.stderr)
    return code


def console_out():
    """rich's console for lfd's tables. Where stdout is no terminal (a log file, a pipe, CI) rich
    would wrap tables at 80 columns, cutting headers and run names: 120 there."""
    from rich.console import Console

    return Console() if sys.stdout.isatty() else Console(width=120)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0
    if argv[0] in ("-V", "--version"):
        import lfd

        print(f"lfd {lfd.__version__}")
        return 0
    command, args = argv[0], argv[1:]
    from lfd.errors import LfdError

    try:
        if command == "train":
            return train_command(args)
        if command == "eval":
            return eval_command(args)
        if command == "demos":
            return demos_command(args)
        if command == "dynamics":
            return dynamics_command(args)
        if command == "report":
            return report_command(args)
        if command == "sweep":
            return sweep_command(args)
        return fail(f"unknown command '{command}'; valid: train, eval, dynamics, demos, report, sweep (lfd --help)")
    except LfdError as exc:
        return fail(str(exc), exit_code(exc))
    except KeyboardInterrupt:
        return fail("interrupted; the last complete checkpoint and all metrics up to it are kept",
                    EXIT_INTERRUPTED)
    except SystemExit as exc:  # Hydra exits for --help, --cfg and its own errors
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)


# ----------------------------------------------------------------------------------------- train
def _train_task(cfg):
    """Hydra's task function: one job (a single run, or one job of a sweep). Returns the final
    evaluation's ``trainer.objective`` (what the Optuna sweeper maximises); None for a failed job."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from lfd.errors import LfdError
    from lfd.train import train

    from lfd.runs.run_dir import discard_unstarted, record_failure

    from lfd.runs import progress

    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN  # (train() sets each job's thread count, whatever its process)
    # A job's progress lines carry its run directory's name (<n>-<algo>-<env>-s<seed>): parallel jobs
    # interleave their lines on one terminal. Set per job (launchers may run several in one process).
    progress.JOB_TAG = Path(hc.runtime.output_dir).name if multirun else None
    try:
        result = train(cfg, Path(hc.runtime.output_dir), list(hc.overrides.task))
        objective = result["success_rate"] if cfg.trainer.objective == "success" else result["return_mean"]
        return float("nan") if objective is None else float(objective)
    except LfdError as exc:
        if multirun and not cfg.resume:  # a sweep records every job, failed ones included
            record_failure(Path(hc.runtime.output_dir), str(exc))
        elif not cfg.resume:  # a run refused before it started leaves no directory behind; one that
            discard_unstarted(Path(hc.runtime.output_dir), Path(cfg.runs_root))  # started has recorded its failure
        if multirun:  # a failed job is recorded in its run.json, and the sweep goes on
            print(f"error: job {hc.job.num} ({hc.job.override_dirname}): {exc}", file=sys.stderr)
            return
        # SystemExit passes through Hydra's own reporting, which would print a traceback.
        raise SystemExit(fail(str(exc), exit_code(exc))) from None
    except Exception as exc:  # a bug: in a sweep, the job is marked failed and the others go on
        if not multirun:
            raise
        record_failure(Path(hc.runtime.output_dir), f"{type(exc).__name__}: {exc}")
        print(f"error: job {hc.job.num} ({hc.job.override_dirname}) crashed: {type(exc).__name__}: {exc}",
              file=sys.stderr)


def _sweep_jobs(overrides: list[str]) -> list[list[str]] | None:
    """Override lists that between them hold every value a sweep gives each key: its first job (each
    sweep's first value), then for each other value that job with only that one changed. Linear in the
    values, not their product; each job is checked again when it runs. None for sweeps Hydra expands
    itself (glob, interval)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
        values = [list(o.sweep_string_iterator()) if o.is_sweep_override() else None for o in parsed]
    except Exception:  # glob(...) or interval(...) sweeps, or syntax Hydra reports itself
        return None
    one = lambda o, v: f"{o.get_key_element()}={v}"  # noqa: E731
    first = [arg if v is None else one(o, v[0]) for arg, o, v in zip(overrides, parsed, values)]
    jobs = [first]
    for i, (o, v) in enumerate(zip(parsed, values)):
        for value in (v or [])[1:]:
            jobs.append(first[:i] + [one(o, value)] + first[i + 1:])
    return jobs


def check_overrides(args: list[str] | TrainArgs):
    """Compose once before Hydra runs, so a bad option or key is one line, not a report; returns
    the composed config (None for sweeps (-m) and --cfg, which compose job by job or print: they are
    checked all the same, a sweep at every value it gives each key; and None under Hydra's flags that
    change what it composes, such as -cp, which are left to Hydra). A -cd directory of the user's
    options is searched as Hydra searches it, so a bad file there is one line too.
    """
    parsed = args if isinstance(args, TrainArgs) else parse_train_args(args)
    if not parsed.composable:
        return None
    jobs = _sweep_jobs(parsed.overrides) if parsed.multirun else [parsed.overrides]
    if jobs is None:
        return None
    extra_dir = next((value for _, long, value in parsed.given if long == "--config-dir"), None)
    for job in jobs:
        cfg = _checked(job, parsed.overrides, extra_dir)
    return None if parsed.flags else cfg


def _checked(args: list[str], given: list[str], extra_dir: str | None = None):
    """One job's overrides composed and checked (``given``: all the command line's overrides; ``extra_dir``:
    a -cd directory, searched after lfd's conf/ as Hydra searches it)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from lfd.errors import LfdError

    overrides = [a for a in args if not a.startswith(("hydra.", "hydra/"))]
    if extra_dir is not None:
        overrides.append(f"hydra.searchpath=[file://{extra_dir}]")
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            _check_hydra_groups(args)
            cfg = compose(config_name="train", overrides=overrides)
    except LfdError:
        raise
    except Exception as exc:
        raise LfdError(compose_error(exc)) from None
    finally:
        GlobalHydra.instance().clear()
    if not any(a.startswith("resume=") for a in given):  # a resumed run's own config.yaml decides
        from lfd.config import typed

        # Unknown keys (also +key=...), values left unset (???) and values out of range: one line.
        typed(cfg)
        _check_writable(Path(cfg.runs_root))
    return cfg


def _check_hydra_groups(args: list[str]) -> None:
    """Hydra's own groups (hydra/launcher=..., hydra/sweeper=...) chosen on the command line must exist:
    Hydra reports a missing one in a dozen lines, after the sweep has begun. Their keys (hydra.launcher.*)
    are left to Hydra. Runs inside initialize_config_dir, whose search path has the installed plugins."""
    from hydra.core.global_hydra import GlobalHydra

    from lfd.errors import LfdError

    loader = GlobalHydra.instance().config_loader()
    for arg in args:
        group, eq, option = arg.lstrip("+~").partition("=")
        if not (group.startswith("hydra/") and eq):
            continue
        options = loader.get_group_options(group)
        if not options:
            raise LfdError(f"no config group {group} (Hydra's groups: "
                           f"{', '.join('hydra/' + g for g in loader.list_groups('hydra'))})")
        if option not in options:
            raise LfdError(f"{group} has no option '{option}'; options: {', '.join(options)}"
                           + (" (pip install -e \".[ray]\" adds ray)" if group == "hydra/launcher" and "ray" not in options
                              else ""))


def _check_writable(root: Path, key: str = "runs_root") -> None:
    from lfd.errors import LfdError

    try:
        root.mkdir(parents=True, exist_ok=True)
        probe = root / f".lfd-write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise LfdError(f"{key}={root} is not writable ({exc.strerror}); set {key}= to a writable "
                       "directory") from None


def _check_run_dirs(args: list[str]) -> None:
    """A resumed run's directory (or hydra.run.dir=) must be writable before Hydra opens its log
    there: Hydra's own failure is a traceback, and a resume would otherwise fail after its setup."""
    from lfd.errors import LfdError

    for arg in args:
        if not arg.startswith("hydra.run.dir=") or "${" in arg:
            continue
        try:
            _check_writable(Path(arg.split("=", 1)[1]), "hydra.run.dir")
        except LfdError as exc:
            resumed = [a.split("=", 1)[1] for a in args if a.startswith("resume=")]
            if not resumed:
                raise
            reason = str(exc).split(" is not writable ", 1)[-1].split(";")[0]
            raise LfdError(f"resume={resumed[-1]} is not writable {reason}; a resumed run writes into its own "
                           "directory (copy it somewhere writable)") from None


def _saved_choices(run_dir: Path, args: list[str]) -> list[str]:
    """``algo=<the run's>`` etc. for the groups the command line does not choose itself."""
    import yaml

    try:
        saved = yaml.safe_load((run_dir / "config.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        return []  # resume reports the unreadable config itself
    chosen = {a.split("=", 1)[0] for a in args if "=" in a}
    out = []
    for group in ("algo", "env", "model", "reward", "dynamics"):
        name = (saved.get(group) or {}).get("name")
        name = str(name).lower() if isinstance(name, bool) else name
        if group not in chosen and name and (conf_dir() / group / f"{name}.yaml").is_file():
            out.append(f"{group}={name}")
    return out


OPEN_DICTS = ("randomisation.params.", "randomisation.visual.", "env.dynamics.", "env.kwargs.")
# Group options whose names YAML and Hydra's override grammar read as booleans (dynamics=true)
BOOLEAN_NAMED_OPTIONS = {"dynamics": ("true",)}


def quote_boolean_options(args: list[str]) -> list[str]:
    """``dynamics=true`` as Hydra needs it, ``dynamics='true'``: unquoted it is a bool, which Hydra
    refuses as a group's option (also within a sweep's list, dynamics=true,none)."""
    out = []
    for arg in args:
        key, sep, value = arg.partition("=")
        names = BOOLEAN_NAMED_OPTIONS.get(key.lstrip("~+"))
        if sep and names:
            value = ",".join(f"'{v}'" if v in names else v for v in value.split(","))
        out.append(f"{key}{sep}{value}")
    return out


def open_dict_overrides(args: list[str]) -> list[str]:
    """Entries of the free-form dicts (a parameter to randomise, a gymnasium kwarg) need no '+': a new
    label is as ordinary as changing an existing one ('++' sets it either way)."""
    return [f"++{a}" if a.startswith(OPEN_DICTS) and "=" in a else a for a in args]


def train_command(args: list[str]) -> int:
    import hydra
    from omegaconf import OmegaConf

    from lfd.config import register_schemas
    from lfd.envs.make import slug
    from lfd.errors import LfdError

    register_schemas()
    if not OmegaConf.has_resolver("slug"):
        OmegaConf.register_new_resolver("slug", slug)
    parsed = parse_train_args(args)
    overrides = quote_boolean_options(parsed.overrides)
    if parsed.help:  # lfd's help; --hydra-help still reaches Hydra's
        from cli.train_help import train_help

        print(train_help(conf_dir(), [o for o in overrides if not o.startswith(("hydra.", "hydra/"))]))
        return 0
    resume = [o.split("=", 1)[1] for o in overrides if o.startswith("resume=")]
    if resume:
        from lfd.runs.run_dir import is_run_dir

        run_dir = Path(resume[-1])
        if not is_run_dir(run_dir):
            raise LfdError(f"resume={run_dir} is not an lfd run directory (no config.yaml and run.json)")
        # Continue in the same directory; Hydra's record of the first composition stays as it was.
        # Compose with the run's own group choices, so that an override of one of its keys is judged
        # against its schema (a PPO run's algo.n_steps), not the default algo's.
        overrides = (quote_boolean_options(_saved_choices(run_dir, overrides)) + overrides
                     + [f"hydra.run.dir={run_dir}", "hydra.output_subdir=null"])
    # `demos=<dataset id>` is shorthand for demos.dataset=<id> (ids contain '/', so demos is no group).
    overrides = [f"demos.dataset={o.split('=', 1)[1]}" if o.startswith("demos=") else o for o in overrides]
    parsed.overrides = open_dict_overrides(overrides)
    composed = check_overrides(parsed)
    _check_run_dirs(parsed.overrides)
    if composed is not None and not resume and not any(o.startswith("hydra.run.dir=") for o in parsed.overrides):
        # The directory is taken here, atomically: two runs started in the same second (same algo,
        # env and seed) would otherwise share Hydra's <stamp>-s<seed> directory and overwrite each other.
        import time

        from lfd.runs.run_dir import claim_run_dir

        parent = Path(composed.runs_root) / str(composed.algo.name) / str(composed.env.name)
        parsed.overrides.append(f"hydra.run.dir={claim_run_dir(parent, time.strftime('%Y%m%d-%H%M%S'), composed.seed)}")
    sweep_dir = None
    if parsed.multirun:  # a known sweep directory, so its jobs can be counted afterwards, whatever the launcher
        given = [o.split("=", 1)[1] for o in parsed.overrides if o.startswith("hydra.sweep.dir=")]
        root = next((o.split("=", 1)[1] for o in reversed(parsed.overrides) if o.startswith("runs_root=")), "runs")
        import time

        sweep_dir = Path(given[-1]) if given else Path(root) / "multirun" / time.strftime("%Y%m%d-%H%M%S")
        if not given:
            parsed.overrides.append(f"hydra.sweep.dir={sweep_dir}")
        # Said first, so the jobs' directories can be watched (or `lfd sweep status`-ed) while they run.
        print(f"sweep {sweep_dir}: one run directory per job (lfd sweep status {sweep_dir})",
              file=sys.stderr, flush=True)
    sys.argv = ["lfd train", *parsed.argv()]
    os.environ.setdefault("HYDRA_FULL_ERROR", "0")
    hydra.main(config_path=str(conf_dir()), config_name="train", version_base="1.3")(_train_task)()
    if sweep_dir is not None:
        return _sweep_summary(sweep_dir)
    return 0


def _sweep_summary(sweep_dir: Path) -> int:
    """After a sweep: one line of job counts; a non-zero exit if any job failed or went missing."""
    from lfd.report.report import sweep_status

    jobs = sweep_status([sweep_dir])
    counts = ", ".join(f"{len(v)} {k}" for k, v in sorted(jobs.items()))
    print(f"sweep {sweep_dir}: {counts}", file=sys.stderr)
    bad = {k: v for k, v in jobs.items() if k != "done"}
    if bad:
        return fail(f"sweep {sweep_dir}: " + "; ".join(f"{k}: {', '.join(v)}" for k, v in bad.items())
                    + f" (lfd sweep status {sweep_dir})")
    return 0


# ----------------------------------------------------------------------------------------- demos
def _compose(config_name: str, overrides: list[str]):
    """Hydra's compose API (no run directory, no logging setup), with errors as one line."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from lfd.config import register_schemas
    from lfd.errors import LfdError

    register_schemas()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            return compose(config_name=config_name, overrides=overrides)
    except Exception as exc:
        raise LfdError(compose_error(exc)) from None
    finally:
        GlobalHydra.instance().clear()


def demos_command(args: list[str]) -> int:
    from lfd.errors import LfdError

    console = console_out()
    if not args or args[0] in ("-h", "--help"):
        print(command_usage("demos"))
        return 0
    verb, rest = args[0], args[1:]
    if any(a in ("-h", "--help") for a in rest):
        if verb == "collect":  # its usage, and every key of the config these overrides compose
            from cli.train_help import collect_help

            overrides = [a for a in rest if a not in ("-h", "--help")]
            print(collect_help(_compose("demos_collect", open_dict_overrides(overrides)), command_usage("demos collect")))
        else:
            print(command_usage(f"demos {verb}" if verb in ("info", "validate") else "demos"))
        return 0
    positional = [a for a in rest if "=" not in a]
    options = dict(a.split("=", 1) for a in rest if "=" in a)
    if verb == "collect":
        from omegaconf import OmegaConf
        from rich.progress import Progress

        from lfd.config import check_ranges
        from lfd.demos_cmd import collect_command

        cfg = _compose("demos_collect", open_dict_overrides(rest))
        try:  # typed once, as lfd train's config is (a ??? left unset is one line)
            cfg = OmegaConf.to_object(cfg)
        except Exception as exc:
            raise LfdError(f"{getattr(exc, 'full_key', '?')}: {str(exc).splitlines()[0]}") from None
        check_ranges(cfg)  # episodes=0, seed=-1: one line before any env is made
        with Progress(console=console, transient=True, disable=not console.is_terminal) as bar:
            task = bar.add_task(f"collect {cfg.env.name}", total=cfg.episodes)
            summary = collect_command(cfg, progress=lambda s: bar.update(task, completed=s.episodes))
        _print_summary(console, f"collected {summary['dataset_id']}", summary)
        return 0
    if verb in ("info", "validate"):
        if len(positional) != 1:
            raise LfdError(f"lfd demos {verb} takes one dataset id, e.g. fetch_reach/scripted-v0")
        unknown = set(options) - ({"root"} if verb == "info" else {"root", "env", "episodes"})
        if unknown:
            raise LfdError(f"lfd demos {verb}: unknown option(s) {', '.join(sorted(unknown))}")
        if verb == "info":
            from lfd.demos_cmd import info_command

            _print_summary(console, positional[0], info_command(positional[0], options.get("root")))
            return 0
        from lfd.demos_cmd import validate_command

        if "env" not in options:
            raise LfdError("lfd demos validate needs env=<env>, e.g. env=fetch_reach")
        episodes = options.get("episodes", "5")
        if episodes != "all" and not (episodes.isdigit() and int(episodes) >= 1):
            raise LfdError(f"episodes must be a number >= 1 or all, got '{episodes}'")
        env_cfg = _compose("demos_collect", [f"env={options['env']}"]).env
        result = validate_command(positional[0], env_cfg, options.get("root"),
                                  None if episodes == "all" else int(episodes))
        _print_summary(console, f"validate {positional[0]}", result)
        replayed, total = result["replayed_episodes"], result["dataset_episodes"]
        console.print(f"replayed {replayed} of the dataset's {total} episodes"
                      + (" (episodes=all replays every one)" if replayed < total and result["sim_states"] else ""))
        if not result["valid"]:
            reason = ("it records no simulator states" if not result["sim_states"] else
                      f"replaying recorded states misses by {result['max_replay_error']:.2g}")
            raise LfdError(f"dataset {positional[0]} matches {env_cfg.id}'s spaces, but {reason}")
        return 0
    raise LfdError(f"unknown demos command '{verb}'; valid: collect, info, validate")


def _is_path(key: str, value) -> bool:
    return isinstance(value, Path) or (isinstance(value, str) and (
        key == "path" or key.endswith(("_path", "_dir")) or value.startswith(os.sep)))


def _print_summary(console, title: str, summary: dict) -> None:
    """A key/value table; paths go below it, whole, on their own lines: a table cell at 80 columns
    cuts or folds a long path, which then cannot be copied."""
    from rich.table import Table

    table = Table(title=title, show_header=False)
    paths = {k: v for k, v in summary.items() if _is_path(k, v)}
    for key, value in summary.items():
        if key not in paths:
            table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)
    for key, value in paths.items():
        console.print(f"{key}: {value}", soft_wrap=True, markup=False, highlight=False)


# ------------------------------------------------------------------------------------------ eval
def eval_command(args: list[str]) -> int:
    if any(a in ("-h", "--help") for a in args):
        print(command_usage("eval"))
        return 0
    from lfd.eval_run import evaluate_checkpoint, parse_eval_args

    ecfg = parse_eval_args(args)
    result = evaluate_checkpoint(ecfg, args, progress=lambda line: print(line, file=sys.stderr, flush=True))
    if ecfg.robustness is not None:
        return print_robustness(result)
    from rich.table import Table

    under = result["randomisation"]["label"]
    table = Table(title=f"lfd eval: {result['algo']} on {result['env_id']} (step {result['step']})"
                  + (f" under randomisation {under}" if under else ""))
    for column in ("episodes", "return mean", "return std", "success rate", "episode length"):
        table.add_column(column, justify="right")
    success = "-" if result["success_rate"] is None else f"{result['success_rate']:.2f}"
    table.add_row(str(result["episodes"]), f"{result['return_mean']:.3f}", f"{result['return_std']:.3f}",
                  success, f"{result['length_mean']:.1f}")
    console = console_out()
    console.print(table)
    # a new file per evaluation (earlier ones are kept); soft_wrap keeps each path on one line
    console.print(f"wrote {result['eval_json']}" + (f" and {result['video']}" if "video" in result else ""),
                  soft_wrap=True, markup=False, highlight=False)
    return 0


def dynamics_command(args: list[str]) -> int:
    from lfd.errors import LfdError

    if not args or any(a in ("-h", "--help") for a in args):
        print(command_usage("dynamics eval"))
        return 0
    if args[0] != "eval":
        raise LfdError(f"unknown dynamics command '{args[0]}'; valid: eval (lfd dynamics eval <run_dir> horizon=1,5,20)")
    from rich.table import Table

    from lfd.dynamics_eval import evaluate_dynamics, parse_args

    result = evaluate_dynamics(parse_args(args[1:]), progress=lambda line: print(line, file=sys.stderr, flush=True))
    table = Table(title=f"lfd dynamics eval: {result['algo']}'s {result['dynamics']} model of {result['env_id']} "
                        f"(step {result['step']}), {result['transitions']} held-out transitions, "
                        f"{result['actions']} actions")
    for column in ("k", "windows", "model MSE (normalised)", "no motion (normalised)", "model MSE (raw)",
                   "no motion (raw)"):
        table.add_column(column, justify="right")
    for k, row in result["horizons"].items():
        if not row["windows"]:
            table.add_row(k, "0", "-", "-", "-", "-")
            continue
        model, still = row["model"], row["no_motion"]
        table.add_row(k, str(row["windows"]), f"{model['normalised']:.4g}", f"{still['normalised']:.4g}",
                      f"{model['raw']:.4g}", f"{still['raw']:.4g}")
    console = console_out()
    console.print(table)
    short = [k for k, row in result["horizons"].items() if not row["windows"]]
    if short:
        console.print(f"note: no held-out episode had {', '.join(short)} steps after any state (raise episodes=)",
                      soft_wrap=True, markup=False, highlight=False)
    console.print(f"wrote {result['json']}", soft_wrap=True, markup=False, highlight=False)
    return 0


def print_robustness(record: dict) -> int:
    """The study's table (the Markdown file holds the same), then the files it wrote."""
    from rich.table import Table

    title, header, rows = record["table"]
    table = Table(title=title)
    for i, column in enumerate(header):
        table.add_column(column, justify="left" if i == 0 else "right")
    for row in rows:
        table.add_row(*row)
    console = console_out()
    console.print(table)
    files = record["files"]
    for key in ("json", "md", "png"):
        if key in files:
            console.print(f"wrote {files[key]}", soft_wrap=True, markup=False, highlight=False)
    return 0


# ---------------------------------------------------------------------------------- report, sweep
def report_command(args: list[str]) -> int:
    if not args or any(a in ("-h", "--help") for a in args):
        print(command_usage("report"))
        return 0
    from rich.table import Table

    from lfd.errors import LfdError
    from lfd.report.report import build_report, provenance, write_report

    paths = [Path(a) for a in args if "=" not in a]
    options = dict(a.split("=", 1) for a in args if "=" in a)
    valid = ("metric", "x", "out", "allow_running", "group_by", "last")
    unknown = set(options) - set(valid)
    if unknown:
        raise LfdError(f"lfd report: unknown option(s) {', '.join(sorted(unknown))}; valid: {', '.join(valid)}")
    if not paths:
        raise LfdError("lfd report needs at least one directory of runs")
    group_by = [k.strip() for k in options.get("group_by", "").split(",") if k.strip()]
    if "group_by" in options and not group_by:
        raise LfdError("group_by= needs at least one key, e.g. group_by=algo or group_by=algo.name,reward.lam")
    try:
        last = int(options.get("last", 1))
    except ValueError:
        raise LfdError(f"last= must be a whole number (evaluations averaged per run), got '{options['last']}'") from None
    allow_running = options.get("allow_running", "false").lower()
    if allow_running not in ("true", "false", "1", "0", "yes", "no"):  # 'maybe' was read as false
        raise LfdError(f"allow_running= takes true or false, got '{options['allow_running']}'")
    report = build_report(paths, options.get("metric", "eval/return"), options.get("x", "step"),
                          allow_running in ("true", "1", "yes"), group_by or None, last)
    out = Path(options["out"]) if "out" in options else (paths[0] / "report" if len(paths) == 1 else Path("lfd-report"))
    report.update(provenance(["lfd", "report", *args]))  # report.json says how to make it again
    written = write_report(report, out)
    scored = "last evaluation" if last == 1 else f"mean of last {last} evaluations"
    table = Table(title=f"final {report['metric']} ({scored}) over seeds (IQM with 95% bootstrap interval)")
    # a long label wraps (at spaces where it can) rather than being cut off: it tells the rows apart
    table.add_column("group", justify="left", overflow="fold")
    for column in ("runs", "mean", "std", "IQM", "95% CI", "normalised", "step"):
        table.add_column(column, justify="right")
    for r in report["rows"]:
        norm = "-" if r["iqm_normalised"] is None else f"{r['iqm_normalised']:.3f}"
        table.add_row(r["group"], str(r["runs"]), f"{r['mean']:.4g}", f"{r['std']:.3g}", f"{r['iqm']:.4g}",
                      f"[{r['iqm_ci_low']:.4g}, {r['iqm_ci_high']:.4g}]", norm, str(r["final_step"]))
    console = console_out()
    console.print(table)
    # soft_wrap: notes and paths are printed whole (the terminal wraps them), never cut or folded
    # at the console's width, so a path can be copied from the output
    for note in report["notes"]:
        console.print(f"note: {note}", soft_wrap=True, markup=False, highlight=False)
    console.print("wrote " + ", ".join(str(p) for p in written), soft_wrap=True, markup=False, highlight=False)
    return 0


def sweep_command(args: list[str]) -> int:
    from lfd.errors import LfdError
    from lfd.report.report import sweep_status

    if any(a in ("-h", "--help") for a in args):
        print(command_usage("sweep"))
        return 0
    if len(args) != 2 or args[0] != "status":
        raise LfdError("usage: lfd sweep status <sweep dir>")
    jobs = sweep_status([Path(args[1])])
    console = console_out()
    for status in sorted(jobs):
        console.print(f"{status:12s} {len(jobs[status]):3d}  " + " ".join(jobs[status]))
    return 1 if any(k in jobs for k in ("failed", "lost", "missing")) else 0


def entry() -> None:
    sys.exit(main())


if __name__ == "__main__":
    entry()
