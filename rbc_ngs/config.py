"""The configuration vocabulary of the three experiments, shared by the CLI, studies and fits.

A configuration is a mapping whose top-level keys are an experiment's option keys (the fields of
its ``Settings``, e.g. ``voltage_max``) plus the sections ``electrical``
(:class:`~rbc_ngs.params.ElectricalParameters`), ``membrane``
(:class:`~rbc_ngs.params.MembraneParameters`) and ``cell`` (:class:`~rbc_ngs.geometry.CellShape`),
whose keys are those classes' fields. A dotted key (``"electrical.sigma_medium" = 0.1``, quoted
in TOML) and a nested table (``[electrical]`` / ``sigma_medium = 0.1``) mean the same
(:func:`flatten`, :func:`nest`). The top-level ``frequency`` (ellipsoid, electrodeform) is an alias
of ``electrical.frequency`` (:data:`ALIASES`, resolved by :func:`normalise` within each source).
Values are SI.

Every consumer resolves its settings the same way (:func:`resolve`): defaults < config file <
flags < ``--set`` assignments (later ones win), each source normalised on its own. The canonical
form of settings (:func:`plain`, :func:`identity`) is what the study's point hash, the checkpoint
of a run and JSON output use.

    >>> from rbc_ngs import config
    >>> result = config.run("tweezers", {"force_max": 20e-12, "steps": 1,
    ...                                  "resolution": "coarse", "membrane.persistence_length": 20e-9})

This module imports no solver; :func:`make_settings`, :func:`resolve` and :func:`run` import the
experiment.
"""
from __future__ import annotations

import dataclasses
import json
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path


from . import registry
from .canonical import identity, plain  # re-exported: the canonical form lives on floor 1
from .geometry import CellShape

SECTIONS = tuple(registry.SECTIONS)
RUN_KEYS = ("out", "json", "progress", "resume", "overwrite")  # of a run, not of its Settings (CLI config only)
RUN_PATHS = ("out", "json")  # run keys that name files (relative to a config file)
#: Top-level keys that mean a section key: alias → (section, key).
ALIASES = {"frequency": ("electrical", "frequency")}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.+-]*\Z")


def section_keys(section: str) -> tuple[str, ...]:
    """The accepted keys of a section: the fields of its class."""
    return tuple(f.name for f in dataclasses.fields(registry.SECTIONS[section]))


def experiment(name: str):
    """The module of the registered experiment `name` (ValueError for an unknown name)."""
    return registry.experiment(name).module()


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


def normalise(config: Mapping, experiment_name: str | None = None, *, check: bool = True) -> dict:
    """`config` in canonical nested form: top-level options and one dict per section.

    Dotted keys are split into their section; an alias (:data:`ALIASES`) becomes its section key
    (both spellings given and different: ValueError); an unknown section or section key is a
    ValueError naming the dotted key and listing the accepted ones, as is a key given twice. With
    `experiment_name`, an alias is resolved only if the experiment has its section and (unless
    `check` is False: a source that also holds run keys) the top-level keys and the sections are
    checked against that experiment.
    """
    if not isinstance(config, Mapping):
        raise ValueError(f"a configuration must be a mapping of keys to values, got {config!r}")
    out: dict = {}
    for key, value in config.items():
        if not isinstance(key, str):
            raise ValueError(f"configuration keys must be strings, got {key!r}")
        if "." in key:
            section, _, name = key.partition(".")
            _put(out, section, name, value, key)
        elif key in SECTIONS:
            if not isinstance(value, Mapping):
                raise ValueError(f"{key} must be a table of {', '.join(section_keys(key))}, "
                                 f"got {value!r}")
            out.setdefault(key, {})
            for name, v in value.items():
                _put(out, key, name, v, f"{key}.{name}")
        else:
            if key in out:
                raise ValueError(f"{key} is given twice")
            out[key] = value
    sections = SECTIONS if experiment_name is None else experiment_sections(experiment_name)
    _resolve_aliases(out, sections)
    if experiment_name is not None and check:
        _check_keys(out, experiment_name, sections)
    return out


def _put(out: dict, section: str, key: str, value, spelling: str) -> None:
    """``out[section][key] = value``, the section and key checked (`spelling`: as given)."""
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


def _resolve_aliases(out: dict, sections) -> None:
    """Each alias of :data:`ALIASES` in `out` moved to its section key (if that section is one of
    `sections`); both given and different: ValueError."""
    for alias, (section, name) in ALIASES.items():
        if alias in out and section in sections:
            value = out.pop(alias)
            table = out.setdefault(section, {})
            if table.get(name, value) != value:
                raise ValueError(f"{alias} = {value!r} and {section}.{name} = {table[name]!r} "
                                 f"differ ({alias} is an alias of {section}.{name}): give one of "
                                 "them")
            table[name] = value


def _check_keys(out: dict, experiment_name: str, sections) -> None:
    """The top-level keys and sections of `out` are those of the experiment."""
    options = option_keys(experiment_name)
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
    """The inputs of a run as its JSON reports them: ``inputs`` (the options, keys with the unit
    suffix their field declares, :func:`rbc_ngs.units.option`, e.g. ``voltage_max_V``) and each
    section (its fields, SI)."""
    out = {"inputs": {}}
    for f in dataclasses.fields(settings):
        value = getattr(settings, f.name)
        if f.name in SECTIONS:
            out[f.name] = dataclasses.asdict(value)
        else:
            suffix = f.metadata["quantity"].suffix if "quantity" in f.metadata else ""
            out["inputs"][f"{f.name}_{suffix}" if suffix else f.name] = value
    return out


def resume_inputs(settings) -> dict:
    """What a checkpoint records of `settings` and a resumed run must match: :func:`echo` as one
    plain-JSON table, the options under their unit-suffixed keys and the sections' fields as
    dotted keys (``electrical.sigma_cell``)."""
    table = json.loads(json.dumps(plain(echo(settings))))
    flat = table.pop("inputs")
    for section, values in table.items():
        flat.update({f"{section}.{k}": v for k, v in values.items()})
    return flat


def flatten(table: Mapping, prefix: str = "") -> dict:
    """Nested tables → dotted keys (``{"electrical": {"sigma_medium": v}}`` →
    ``{"electrical.sigma_medium": v}``); a key reached twice is a ValueError."""
    flat = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping):
            for k, v in flatten(value, dotted + ".").items():
                if k in flat:
                    raise ValueError(f"key {k} given twice")
                flat[k] = v
        elif dotted in flat:
            raise ValueError(f"key {dotted} given twice")
        else:
            flat[dotted] = value
    return flat


def nest(flat: Mapping) -> dict:
    """Dotted keys → nested tables (the inverse of :func:`flatten`)."""
    nested: dict = {}
    for key, value in flat.items():
        *sections, last = key.split(".")
        table = nested
        for section in sections:
            table = table.setdefault(section, {})
        table[last] = value
    return nested


def _layer(experiment_name: str, source: Mapping, base: Path | None = None,
           paths: tuple = ()) -> dict:
    """One source normalised, its file names (`paths`) relative to the folder `base`."""
    layer = normalise(source, experiment_name, check=False)
    if base is not None:
        for key in paths:
            if isinstance(layer.get(key), str):
                layer[key] = str(base / layer[key])
    return layer


def layered(experiment_name: str, *, file=None, flags: Mapping | None = None,
            sets=()) -> dict:
    """The configuration of `experiment_name` from its sources, in precedence order: the config
    `file` (TOML path; file names in it relative to it) < `flags` (a mapping) < `sets`
    (``"KEY=VALUE"`` texts, later ones win). Each source is normalised on its own (so that a later
    source overrides either spelling of an alias), then merged section by section."""
    paths = (*RUN_PATHS, *getattr(experiment(experiment_name).Settings, "PATHS", ()))
    layers = []
    if file is not None:
        layers.append(_layer(experiment_name, read_toml(file), Path(file).parent, paths))
    layers.append(_layer(experiment_name, flags or {}))
    layers += [_layer(experiment_name, dict([parse_assignment(text)])) for text in sets]
    merged: dict = {}
    for layer in layers:
        for key, value in layer.items():
            if key in SECTIONS:
                merged.setdefault(key, {}).update(value)
            else:
                merged[key] = value
    return merged


def resolve(experiment_name: str, *, file=None, flags: Mapping | None = None, sets=(),
            run_keys=RUN_KEYS) -> tuple:
    """(validated ``Settings``, run options) of `experiment_name` from its sources
    (:func:`layered`): the run keys (`run_keys`: output paths, progress, …) are split off, the
    rest is the experiment's configuration (:func:`make_settings`)."""
    merged = layered(experiment_name, file=file, flags=flags, sets=sets)
    run = {key: merged.pop(key) for key in run_keys if key in merged}
    return make_settings(experiment_name, merged), run


def run(experiment_name: str, config: Mapping, out=None, progress: bool = False,
        stops=None) -> dict:
    """``simulate(make_settings(experiment_name, config), stops=stops, out=out,
    progress=progress).to_dict()``: every reported number of the run (the JSON of
    ``rbc-ngs <experiment> --json``)."""
    settings = make_settings(experiment_name, config)
    return experiment(experiment_name).simulate(settings, stops=stops, out=out,
                                                progress=progress).to_dict()
