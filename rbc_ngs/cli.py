"""`rbc-ngs` command line: one sub-command per experiment.

A command that is not an experiment (``fit``, :mod:`rbc_ngs.inverse`) provides
``add_arguments``, ``run_from_arguments(args) -> dict`` and ``summary``. Each experiment of
:data:`rbc_ngs.registry.EXPERIMENTS` (the ``COMMANDS`` here) provides ``add_arguments(parser)`` (its option flags, destination = the
option key), ``Settings``, ``simulate(settings, *, stops=None, on_step=None, out=None,
progress=False, ...) -> Result`` and ``summary(result) -> str`` (a short human table of
``Result.to_dict()``). The CLI adds the common options:

- ``--config FILE.toml``: top-level keys are the experiment's option keys (the flag's destination:
  ``membrane_h = 0.5e-6`` for ``--membrane-h``, ``symmetric = false`` for ``--full``), the run keys
  ``out``, ``json``, ``progress`` (and ``overwrite`` for electrodeform and tweezers, ``resume`` for
  electrodeform and time-dependent tweezers runs), and the sections
  ``[electrical]``, ``[membrane]``, ``[cell]`` (:mod:`rbc_ngs.config`). File names in it are
  relative to the config file.
- ``--set KEY=VALUE`` / ``--set SECTION.KEY=VALUE`` (repeatable; the value is read as TOML, a bare
  word as a string).
- ``--json FILE``, ``--out DIR``, ``--no-progress`` (alias ``--quiet``; config ``progress = false``).

Precedence: defaults < config file < command-line flags < ``--set`` (later ``--set`` win).
Bad input (:class:`ValueError`, naming the config key) is one line on stderr with exit status 2;
so are output paths that cannot be written (``--out`` a file, under a file, or in a read-only or
forbidden folder; ``--json`` a folder, or in a missing, read-only or forbidden folder), checked
before any computation, and an unusable checkpoint on ``--resume``. A solver failing on valid
input (Newton, fixed point, mesh quality, CG, netgen meshing, or an NGSolve/netgen
``NgException``) is one line ``rbc-ngs: failed: ...`` with exit status 1, as is a ``--json``
that cannot be written after the run (the run's other outputs are kept); an interrupt (Ctrl-C,
SIGINT) one line ``rbc-ngs: interrupted ...`` (electrodeform: after which step or time, and whether
``--resume`` can continue; tweezers: how far it got, its converged steps written, and for a
time-dependent run that ``--resume`` can continue) with exit
status 130. ``rbc-ngs`` alone
prints this usage and the sub-commands on stderr and exits with status 2 (a usage error).
"""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from . import __version__
from . import config as configuration
from . import registry

COMMANDS = {name: (e.module_name, e.help) for name, e in registry.EXPERIMENTS.items()} | {
    "fit": ("rbc_ngs.inverse", "fit membrane/electric parameters to measured diameters")}


def _solver_failures() -> tuple:
    """The errors of a solver that fails on valid input (reported in one line, exit status 1):
    ours (RuntimeErrors) and netgen's/NGSolve's own (NgException, not a RuntimeError)."""
    from netgen.meshing import NgException

    from .coupling import FixedPointError, MeshQualityError
    from .electric.solver import LinearSolverError
    from .geometry import MeshingError
    from .mechanics.newton import ConvergenceError

    return (ConvergenceError, FixedPointError, MeshQualityError, LinearSolverError, MeshingError,
            NgException)


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message):  # one line on stderr, exit status 2 (argparse's own convention)
        self.exit(2, f"{self.prog}: error: {message}\n")


class _HelpFormatter(argparse.HelpFormatter):
    """Shows each option's default (kept in `shown_default`: the parsed defaults are suppressed so
    that only the flags given reach the configuration), except where it says nothing: None (unset,
    e.g. taken from a preset) and on/off flags."""

    def _get_help_string(self, action):
        shown = getattr(action, "shown_default", None)
        if shown is None or action.nargs == 0:
            return action.help
        if isinstance(shown, (list, tuple)):
            shown = " ".join(map(str, shown))
        return f"{action.help} (default: {shown})"


def build_parser() -> tuple[argparse.ArgumentParser, dict]:
    parser = _ArgumentParser(prog="rbc-ngs", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"rbc-ngs {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_ArgumentParser)
    subparsers = {}
    for name, (_, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text,
                           formatter_class=_HelpFormatter)
        p.add_argument("--config", metavar="FILE.toml",
                       help="TOML file of option values and [electrical]/[membrane]/[cell] "
                            "sections (flags and --set override it)")
        p.add_argument("--set", metavar="KEY=VALUE", action="append", dest="set",
                       help="set an option or SECTION.KEY (repeatable; overrides flags and "
                            "--config)")
        p.add_argument("--json", metavar="FILE", help="write every reported number to FILE (JSON)")
        p.add_argument("--out", metavar="DIR", help="write VTK/CSV/PNG output to DIR")
        p.add_argument("--no-progress", "--quiet", dest="progress", action="store_false",
                       help="no progress bar")
        subparsers[name] = p
    study = sub.add_parser("study", help="parameter study on Dask (rbc_ngs.study)",
                           description="parameter study on Dask (rbc_ngs.study)",
                           formatter_class=_HelpFormatter)  # main() hands it to rbc_ngs.study
    importlib.import_module("rbc_ngs.study").add_arguments(study)
    return parser, subparsers


def full_parser() -> argparse.ArgumentParser:
    """`rbc-ngs` with the options of every sub-command registered (imports every experiment
    module; `main` adds only the chosen one's). For the documentation."""
    parser, subparsers = build_parser()
    for name, p in subparsers.items():
        importlib.import_module(COMMANDS[name][0]).add_arguments(p)
    return parser


def _configuration(command: str, parser, args) -> tuple:
    """(Settings, run options) of the parsed `args`: config file < flags < --set
    (:func:`rbc_ngs.config.resolve`); the run options are the flags that are not options of the
    experiment (``out``, ``json``, ``progress``, ``resume``, ``overwrite``)."""
    given = dict(vars(args))
    given.pop("command")
    path, assignments = given.pop("config", None), given.pop("set", None) or []
    run_keys = ({a.dest for a in parser._actions}
                - set(configuration.option_keys(command)) - {"help", "config", "set"})
    settings, given_run = configuration.resolve(command, file=path, flags=given,
                                                sets=assignments, run_keys=run_keys)
    run = {"out": None, "json": None, "progress": True} | given_run
    for key in configuration.RUN_PATHS:
        if run[key] is not None and not isinstance(run[key], str):
            raise ValueError(f"{key} must be a file name, got {run[key]!r}")
    for key in run_keys - set(configuration.RUN_PATHS):
        if key in run and not isinstance(run[key], bool):
            raise ValueError(f"{key} must be true or false, got {run[key]!r}")
    return settings, run


def _check_outputs(run: dict) -> None:
    """The output paths of a run, checked before any computation (ValueError, one line). The
    folder of ``--json`` must exist, unless it is ``--out`` (which the run creates)."""
    from .io import check_output_file, check_output_folder

    out, report = run["out"], run["json"]
    if out is not None:
        check_output_folder(out, "--out")
    if report is not None:
        folder = Path(report).parent
        if not (out is not None and folder.resolve() == Path(out).resolve()
                and not folder.exists()):
            check_output_file(report, "--json")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["study"]:  # drives the experiments, with its own options (rbc_ngs.study)
        return importlib.import_module("rbc_ngs.study").main(argv[1:])
    parser, subparsers = build_parser()
    # Options of a sub-command are added only when it is chosen (its module imports ngsolve).
    command = next((a for a in argv if not a.startswith("-")), None)
    try:
        if command in subparsers:
            module = importlib.import_module(COMMANDS[command][0])
            module.add_arguments(subparsers[command])
            for action in subparsers[command]._actions:  # only the flags given are parsed
                if action.dest != "help":
                    action.shown_default, action.default = action.default, argparse.SUPPRESS
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(sys.stderr)
            return 2
        if hasattr(module, "run_from_arguments"):  # `fit`: it reads --config/--set itself
            run = {"out": getattr(args, "out", None), "json": getattr(args, "json", None)}
            _check_outputs(run)
            result = module.run_from_arguments(args)
        else:
            settings, run = _configuration(command, subparsers[command], args)
            _check_outputs(run)
            options = {k: v for k, v in run.items() if k != "json"}
            result = module.simulate(settings, **options).to_dict()
    except ValueError as exc:
        print(f"rbc-ngs: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # a run's note tells how far it got
        notes = getattr(exc, "__notes__", None)
        print(f"rbc-ngs: {notes[-1] if notes else 'interrupted'}", file=sys.stderr)
        return 130
    except Exception as exc:  # solver failures (_solver_failures); other ones are bugs
        if not isinstance(exc, _solver_failures()):
            raise
        message = " ".join(line.strip() for line in str(exc).splitlines())
        origin = "" if isinstance(exc, RuntimeError) else f"{type(exc).__name__}: "
        print(f"rbc-ngs: failed: {origin}{message}", file=sys.stderr)
        return 1
    print(module.summary(result))
    if run["json"]:
        from .io import write_json
        try:
            write_json(run["json"], result)
        except OSError as exc:  # e.g. a full disk, a folder removed during the run
            print(f"rbc-ngs: failed: cannot write --json {run['json']}: {exc.strerror or exc} "
                  "(the run's other outputs are kept)", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
