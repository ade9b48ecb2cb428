"""The configuration vocabulary of the three experiments, shared by the CLI, studies and fits.

A configuration is a mapping whose top-level keys are an experiment's option keys (the fields of
its ``Settings``, e.g. ``voltage_max``) plus the sections ``electrical``
(:class:`~rbc_ngs.params.ElectricalParameters`), ``membrane``
(:class:`~rbc_ngs.params.MembraneParameters`) and ``cell`` (:class:`~rbc_ngs.geometry.CellShape`),
whose keys are those classes' fields. A dotted key (``"electrical.sigma_medium" = 0.1``, quoted
in TOML) and a nested table (``[electrical]`` / ``sigma_medium = 0.1``) mean the same. The top-level
``frequency`` (ellipsoid, electrodeform) is an alias of ``electrical.frequency``. Values are SI.

    >>> from rbc_ngs import config
    >>> result = config.run("tweezers", {"force_max": 20e-12, "steps": 1,
    ...                                  "resolution": "coarse", "membrane.persistence_length": 20e-9})

This module imports no solver; :func:`make_settings` and :func:`run` import the experiment.
"""
from __future__ import annotations

import dataclasses
import importlib
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path

from .geometry import CellShape
from .params import ElectricalParameters, MembraneParameters

SECTIONS = ("electrical", "membrane", "cell")
EXPERIMENTS = ("ellipsoid", "tweezers", "electrodeform")
RUN_KEYS = ("out", "json", "progress", "resume")  # of a run, not of its Settings (CLI config only)
SECTION_CLASSES = {"electrical": ElectricalParameters, "membrane": MembraneParameters,
                   "cell": CellShape}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.+-]*\Z")


def section_keys(section: str) -> tuple[str, ...]:
    """The accepted keys of a section: the fields of its class."""
    return tuple(f.name for f in dataclasses.fields(SECTION_CLASSES[section]))


def experiment(name: str):
    """The module :mod:`rbc_ngs.experiments.<name>` (ValueError for an unknown name)."""
    if name not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {', '.join(EXPERIMENTS)}, got {name!r}")
    return importlib.import_module(f"rbc_ngs.experiments.{name}")


def option_keys(name: str) -> tuple[str, ...]:
    """The top-level option keys of experiment `name` (its Settings fields without sections)."""
    return tuple(f.name for f in dataclasses.fields(experiment(name).Settings)
                 if f.name not in SECTIONS)


def experiment_sections(name: str) -> tuple[str, ...]:
    """The sections experiment `name` uses."""
    return tuple(f.name for f in dataclasses.fields(experiment(name).Settings)
                 if f.name in SECTIONS)


def read_toml(path) -> dict:
    """The TOML file at `path` as a dict; ValueError naming the file if it cannot be read, is not
    UTF-8 text or is not valid TOML."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ValueError(f"config: cannot read {path}: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"config: {path} is not UTF-8 text (invalid byte at offset {exc.start})") \
            from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"config: {path} is not valid TOML: {exc}") from None


def parse_assignment(text: str) -> tuple[str, object]:
    """``"SECTION.KEY=VALUE"`` or ``"KEY=VALUE"`` → (key, value): the value read as a TOML value
    (number, boolean, string, array, inline table), a bare word (``coarse``) as a string."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    parts = key.split(".")
    if not sep or not raw or len(parts) > 2 or not all(_NAME.match(p) for p in parts):
        raise ValueError(f"--set {text!r}: expected KEY=VALUE or SECTION.KEY=VALUE")
    try:
        return key, tomllib.loads(f"value = {raw}")["value"]
    except tomllib.TOMLDecodeError:
        if _BARE_WORD.match(raw):
            return key, raw
        raise ValueError(f"--set {text!r}: {raw!r} is not a TOML value (a number, true/false, "
                         "a quoted string, an array) nor a bare word") from None


def normalise(config: Mapping, experiment_name: str | None = None) -> dict:
    """`config` in canonical nested form: top-level options and one dict per section.

    Dotted keys are split into their section; an unknown section or section key is a ValueError
    naming the dotted key and listing the accepted ones, as is a key given twice. With
    `experiment_name`, the top-level keys and the sections are checked against that experiment.
    """
    if not isinstance(config, Mapping):
        raise ValueError(f"a configuration must be a mapping of keys to values, got {config!r}")
    out: dict = {}

    def put(section, key, value, spelling):
        if section not in SECTIONS:
            raise ValueError(f"unknown section {section!r} (in {spelling!r}); accepted sections: "
                             f"{', '.join(SECTIONS)}")
        if key not in section_keys(section):
            raise ValueError(f"unknown key {section}.{key}; accepted: "
                             + ", ".join(f"{section}.{k}" for k in section_keys(section)))
        table = out.setdefault(section, {})
        if key in table:
            raise ValueError(f"{section}.{key} is given twice")
        table[key] = value

    for key, value in config.items():
        if not isinstance(key, str):
            raise ValueError(f"configuration keys must be strings, got {key!r}")
        if "." in key:
            section, _, name = key.partition(".")
            put(section, name, value, key)
        elif key in SECTIONS:
            if not isinstance(value, Mapping):
                raise ValueError(f"{key} must be a table of {', '.join(section_keys(key))}, "
                                 f"got {value!r}")
            out.setdefault(key, {})
            for name, v in value.items():
                put(key, name, v, f"{key}.{name}")
        else:
            if key in out:
                raise ValueError(f"{key} is given twice")
            out[key] = value
    if experiment_name is not None:
        options, sections = option_keys(experiment_name), experiment_sections(experiment_name)
        for key in out:
            if key in SECTIONS and key not in sections:
                raise ValueError(f"section [{key}] is not used by {experiment_name}; its sections: "
                                 f"{', '.join(sections) or 'none'}")
            if key in RUN_KEYS:
                raise ValueError(f"{key} is an option of the run, not of the settings: pass it to "
                                 "run() or simulate() (a config file of the CLI accepts it)")
            if key not in SECTIONS and key not in options:
                raise ValueError(f"unknown key {key} for {experiment_name}; accepted: "
                                 f"{', '.join(options)}; sections: {', '.join(sections)}")
    return out


def _in_section(section: str, exc: ValueError) -> ValueError:
    """`exc` of a section class, its field named as the dotted key."""
    message = str(exc)
    name = message.split(" ", 1)[0]
    if name in section_keys(section):
        return ValueError(f"{section}.{message}")
    return ValueError(f"{section}: {message}")


def make_settings(experiment_name: str, config: Mapping):
    """The validated ``Settings`` of `experiment_name` (``"ellipsoid"``, ``"tweezers"``,
    ``"electrodeform"``) from a configuration (see the module docstring); missing keys keep their
    defaults. Every error is a ValueError naming the (dotted) key and what is accepted."""
    module = experiment(experiment_name)
    cfg = normalise(config, experiment_name)
    options = {k: v for k, v in cfg.items() if k not in SECTIONS}
    if "frequency" in options:  # an alias of electrical.frequency
        electrical = cfg.setdefault("electrical", {})
        if "frequency" in electrical and electrical["frequency"] != options["frequency"]:
            raise ValueError(f"frequency = {options['frequency']!r} and electrical.frequency = "
                             f"{electrical['frequency']!r} differ (frequency is an alias of "
                             "electrical.frequency): give one of them")
        electrical["frequency"] = options.pop("frequency")
    defaults = module.Settings()
    for section in SECTIONS:
        if section not in cfg:
            continue
        try:
            if section == "cell":  # a shape's size keys exclude the others': no defaults mixed in
                options[section] = CellShape(**cfg[section])
            else:
                options[section] = dataclasses.replace(getattr(defaults, section), **cfg[section])
        except ValueError as exc:
            raise _in_section(section, exc) from None
    return module.Settings(**options)


def echo(settings) -> dict:
    """The inputs of a run as its JSON reports them: ``inputs`` (the options, keys with their unit
    suffix from ``Settings.UNITS``, e.g. ``voltage_max_V``) and each section (its fields, SI)."""
    units = getattr(type(settings), "UNITS", {})
    out = {"inputs": {}}
    for f in dataclasses.fields(settings):
        value = getattr(settings, f.name)
        if f.name in SECTIONS:
            out[f.name] = dataclasses.asdict(value)
        else:
            unit = units.get(f.name)
            out["inputs"][f"{f.name}_{unit}" if unit else f.name] = value
    return out


def run(experiment_name: str, config: Mapping, out=None, progress: bool = False) -> dict:
    """``simulate(make_settings(experiment_name, config), out=out, progress=progress).to_dict()``:
    every reported number of the run (the JSON of ``rbc-ngs <experiment> --json``)."""
    settings = make_settings(experiment_name, config)
    return experiment(experiment_name).simulate(settings, out=out, progress=progress).to_dict()
