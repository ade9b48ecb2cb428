"""`rbc-ngs` command line: one sub-command per experiment.

Each experiment module in :mod:`rbc_ngs.experiments` registered in ``COMMANDS`` provides
``add_arguments(parser)``, ``run(args) -> dict`` (every reported number, SI units) and
``summary(result) -> str`` (a short human table). The CLI adds the common options ``--config``
(TOML file whose keys are the options' argparse destination names: mostly the option name with
underscores, ``membrane_h = 0.5e-6`` for ``--membrane-h``, but a flag's destination may differ,
e.g. ``symmetric = false`` for ``--full``, ``progress = false`` for ``--no-progress``),
``--json FILE`` and ``--out DIR``. It turns a :class:`ValueError` (bad input) into one line on
stderr with exit status 2, and a solver failing on valid input (Newton, fixed point, mesh quality,
CG) into one line ``rbc-ngs: failed: ...`` with exit status 1.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import tomllib
from pathlib import Path

COMMANDS = {
    "ellipsoid": ("rbc_ngs.experiments.ellipsoid", "coated ellipsoid in a uniform field (paper §5.1)"),
    "tweezers": ("rbc_ngs.experiments.tweezers", "optical-tweezers stretching of a RBC (paper §5.2)"),
    "electrodeform": ("rbc_ngs.experiments.electrodeform",
                      "electro-deformation of a RBC between two electrodes (paper §5.3)"),
    "fit": ("rbc_ngs.inverse", "fit membrane/electric parameters to measured diameters"),
}


def _solver_failures() -> tuple:
    """The errors of a solver that fails on valid input (reported in one line, exit status 1)."""
    from .coupling import FixedPointError, MeshQualityError
    from .electric.solver import LinearSolverError
    from .mechanics.newton import ConvergenceError

    return ConvergenceError, FixedPointError, MeshQualityError, LinearSolverError


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message):  # one line on stderr, exit status 2 (argparse's own convention)
        self.exit(2, f"{self.prog}: error: {message}\n")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except where it says nothing: None (unset, e.g. taken from a
    preset) and on/off flags (whose destination's default is the state without the flag)."""

    def _get_help_string(self, action):
        if action.default is None or action.nargs == 0:
            return action.help
        return super()._get_help_string(action)


def _describe(action: argparse.Action) -> str:
    """What a config value for `action` must be, in words (for error messages)."""
    if action.choices is not None:
        what = "one of " + ", ".join(map(str, action.choices))
    else:
        what = {int: "an integer", float: "a number", str: "a string"}.get(
            action.type, getattr(action.type, "__name__", "a string"))
    if action.nargs is None:
        return what
    count = f"{action.nargs} " if isinstance(action.nargs, int) else ""
    return f"a list of {count}values, each {what}"


def _flatten(value) -> list:
    return [x for v in value for x in _flatten(v)] if isinstance(value, list) else [value]


def _check_config_value(action: argparse.Action, key: str, value, path: str):
    """`value` of config `key` as argparse would store it from the command line (its `type`
    applied to the value's text, element-wise for `nargs` options; `choices` checked), or
    ValueError naming the key and the accepted values."""
    def bad():
        return ValueError(f"config: {key} = {value!r} in {path}: must be {_describe(action)}")

    if action.nargs == 0:  # a flag (store_true/store_false/store_const): true or false
        if not isinstance(value, bool):
            raise ValueError(f"config: {key} = {value!r} in {path}: must be true or false")
        return value

    def convert(item):
        if action.type is None:  # argparse stores the text itself
            if not isinstance(item, str):
                raise bad()
        elif isinstance(item, (bool, list, dict)):
            raise bad()
        else:
            try:
                item = action.type(str(item))
            except (TypeError, ValueError, argparse.ArgumentTypeError):
                raise bad() from None
        if action.choices is not None and item not in action.choices:
            raise bad()
        return item

    if action.nargs is None:
        return convert(value)
    if not isinstance(value, list):  # a nested list (e.g. a 3×3 matrix) is read row by row
        raise bad()
    items = _flatten(value)
    if isinstance(action.nargs, int) and len(items) != action.nargs \
            or action.nargs == "+" and not items:
        raise bad()
    return [convert(item) for item in items]


def _load_config(parser: argparse.ArgumentParser, path: str | None) -> None:
    """Use the TOML file's values as defaults of `parser` (command-line flags still win).

    Each value is checked as argparse checks a command-line value (its option's `choices` and
    `type`); a bad value or an unknown key raises ValueError naming it and what is accepted.
    """
    if path is None:
        return
    try:
        with open(path, "rb") as f:
            config = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"config: cannot read {path}: {exc}") from None
    actions = {a.dest: a for a in parser._actions if a.dest not in ("help", "config")}
    unknown = sorted(set(config) - set(actions))
    if unknown:
        raise ValueError(f"config: unknown key(s) {', '.join(unknown)} in {path}; "
                         f"accepted: {', '.join(sorted(actions))}")
    parser.set_defaults(**{key: _check_config_value(actions[key], key, value, path)
                           for key, value in config.items()})


def build_parser() -> tuple[argparse.ArgumentParser, dict]:
    parser = _ArgumentParser(prog="rbc-ngs", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_ArgumentParser)
    subparsers = {}
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text,
                           formatter_class=_HelpFormatter)
        p.add_argument("--config", metavar="FILE.toml", help="TOML file of option values")
        p.add_argument("--json", metavar="FILE", help="write every reported number to FILE (JSON)")
        p.add_argument("--out", metavar="DIR", help="write VTK/CSV/PNG output to DIR")
        p.set_defaults(_module=module_name)
        subparsers[name] = p
    return parser, subparsers


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser, subparsers = build_parser()
    # Options of a sub-command are added only when it is chosen (its module imports ngsolve).
    command = next((a for a in argv if not a.startswith("-")), None)
    try:
        if command in subparsers:
            module = importlib.import_module(COMMANDS[command][0])
            module.add_arguments(subparsers[command])
            pre, _ = subparsers[command].parse_known_args(argv[argv.index(command) + 1:])
            if not getattr(module, "OWN_CONFIG", False):  # else run() reads the experiment's config
                _load_config(subparsers[command], pre.config)
        args = parser.parse_args(argv)
        module = importlib.import_module(args._module)
        if args.out:
            Path(args.out).mkdir(parents=True, exist_ok=True)
        result = module.run(args)
    except ValueError as exc:
        print(f"rbc-ngs: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # all solver failures are RuntimeErrors; other ones are bugs
        if not isinstance(exc, _solver_failures()):
            raise
        message = " ".join(str(exc).splitlines())
        print(f"rbc-ngs: failed: {message}", file=sys.stderr)
        return 1
    print(module.summary(result))
    if args.json:
        from .io import write_json
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
