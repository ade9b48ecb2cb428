"""The study itself: the shipped study files, reading and checking a study (:func:`load`) and
its expansion into points (:func:`expand`), each named by its identity
(:func:`~rbc_ngs.study.points.point_hash`).
"""
from __future__ import annotations

import itertools
import tomllib
from pathlib import Path

from .. import registry
from .. import config as configuration
from .points import point_hash

STUDY_KEYS = ("experiment", "base", "grid", "points", "outputs", "description")


def shipped(name: str) -> Path:
    """Path of a shipped study, e.g. ``shipped("ellipsoid_spectrum")`` (``rbc_ngs/data/studies/``)."""
    path = Path(__file__).parents[1] / "data" / "studies" / f"{name}.toml"
    if not path.is_file():
        names = sorted(p.stem for p in path.parent.glob("*.toml"))
        raise ValueError(f"study {name!r} is not shipped; shipped: {', '.join(names)}")
    return path


def load(study) -> dict:
    """The study (mapping or TOML path) checked and normalised: ``experiment``, ``base`` and
    ``grid`` with dotted keys (flat), ``points`` (list of flat dicts), ``outputs`` (tuple)."""
    if isinstance(study, (str, Path)):
        try:
            with open(study, "rb") as f:
                study = tomllib.load(f)
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"study: cannot read {study}: {exc}") from None
    if not isinstance(study, dict):
        raise ValueError(f"study must be a mapping or a TOML file path, got {type(study).__name__}")
    unknown = sorted(set(study) - set(STUDY_KEYS))
    if unknown:
        raise ValueError(f"study: unknown key(s) {', '.join(unknown)}; accepted: "
                         f"{', '.join(STUDY_KEYS)}")
    try:
        e = registry.experiment(study.get("experiment"))
        base = configuration.flatten(study.get("base", {}))
        grid = configuration.flatten(study.get("grid", {}))
    except ValueError as exc:
        raise ValueError(f"study: {exc}") from None
    experiment = e.name
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"study: grid.{key} must be a non-empty list of values, got {values!r}")
        if len({configuration.identity(v) for v in values}) != len(values):
            raise ValueError(f"study: grid.{key} repeats a value: {values!r}")
    points = study.get("points", [])
    if not isinstance(points, list) or not all(isinstance(p, dict) for p in points):
        raise ValueError("study: points must be a list of tables ([[points]])")
    points = [configuration.flatten(p) for p in points]
    if points and any(set(p) != set(points[0]) for p in points):
        raise ValueError("study: every [[points]] table must set the same keys")
    sources = {"[base]": base, "[grid]": grid, "[[points]]": points[0] if points else {}}
    meant = {name: {_meaning(k, experiment) for k in keys} for name, keys in sources.items()}
    for a, b in (("[base]", "[grid]"), ("[base]", "[[points]]"), ("[grid]", "[[points]]")):
        if meant[a] & meant[b]:
            raise ValueError(f"study: {', '.join(sorted(meant[a] & meant[b]))} set both in {a} "
                             f"and {b}: give each key in one of them")
    outputs = study.get("outputs", e.defaults)
    if isinstance(outputs, str) or not all(isinstance(o, str) for o in outputs) or not outputs:
        raise ValueError(f"study: outputs must be a non-empty list of result names, got {outputs!r}")
    try:
        for name in outputs:
            e.output(name)
    except ValueError as exc:
        raise ValueError(f"study: {exc}") from None
    if e.step is not None and e.step in grid:
        raise ValueError(f"study: {e.step} is the load-step dimension of {experiment}, not a "
                         "grid key")
    sample = base | {k: v[0] for k, v in grid.items()} | (points[0] if points else {})
    try:  # the keys (values are checked per point: a bad value is a failed point)
        configuration.normalise(configuration.nest(sample), experiment)
    except ValueError as exc:
        raise ValueError(f"study: {exc}") from None
    return {"experiment": experiment, "base": base, "grid": grid, "points": points,
            "outputs": tuple(outputs), "description": study.get("description", "")}


def _meaning(key: str, experiment: str) -> str:
    """The dotted key that `key` means for `experiment` (an alias as its section key, by the
    configuration's own rule, :func:`rbc_ngs.config.normalise`)."""
    try:
        normalised = configuration.normalise({key: None}, experiment, check=False)
    except ValueError:  # an unknown key: load() reports it
        return key
    return next(iter(configuration.flatten(normalised)), key)


def expand(study: dict) -> list[dict]:
    """The points of a :func:`load`-ed study in grid order (last grid key fastest, then
    ``[[points]]``): each ``{"index": its multi-index, "coords": {key: value}, "config": nested
    configuration, "hash": its point hash}``. Two points with the same settings are a ValueError
    (before anything runs)."""
    keys = list(study["grid"])
    shape = [len(study["grid"][k]) for k in keys]
    extra = study["points"] or [{}]
    points, seen = [], {}
    for index in itertools.product(*(range(n) for n in shape)):
        for p, overrides in enumerate(extra):
            coords = {k: study["grid"][k][i] for k, i in zip(keys, index)} | overrides
            flat = study["base"] | coords
            point = {"index": index + ((p,) if study["points"] else ()), "coords": coords,
                     "config": configuration.nest(flat),
                     "hash": point_hash(study["experiment"], flat)}
            if point["hash"] in seen:
                raise ValueError(f"study: the points {seen[point['hash']]} and {coords} are the "
                                 "same settings")
            seen[point["hash"]] = coords
            points.append(point)
    return points
