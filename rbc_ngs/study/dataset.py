"""The results of a study: the point records as one xarray Dataset (:func:`assemble`), its CSV
table, the outputs ``study.nc``, ``study.csv`` and figures (:func:`write_outputs`, skipped when
:func:`outputs_current`), and :func:`crossovers` of an output along a coordinate.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import registry
from .. import config as configuration
from ..registry import COMPONENTS, STEP_QUANTITIES
from .points import time_stops


def _coordinate(values: list):
    """Grid values as a coordinate array: numbers or strings as they are, others (e.g. semi-axes
    triples) as their JSON text."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float)
    if all(isinstance(v, (str, bool)) for v in values):
        return np.asarray([str(v) for v in values], dtype=object)
    return np.asarray([json.dumps(v) for v in values], dtype=object)


def _attributes(key: str, experiment: str) -> dict:
    """CF attributes of a coordinate or variable: ``units`` and ``long_name`` (the registry's)."""
    q = registry.quantity(key, configuration.experiment(experiment).Settings)
    return {"units": q.unit, "long_name": q.label}


def _point_dataset(study: dict, point: dict, record: dict):
    """One point's record as a Dataset: length-1 dimensions for the grid keys (and ``point``),
    the outputs over the load steps (an experiment with a step key) and ``component`` (a
    vector); a failed point holds only its status, error and seconds."""
    import xarray as xr

    e = registry.experiment(study["experiment"])
    keys = list(study["grid"])
    dims = keys + (["point"] if study["points"] else [])
    coords = {k: (k, _coordinate([point["coords"][k]])) for k in keys}
    if study["points"]:
        coords["point"] = ("point", [point["index"][-1]])
        coords.update({k: ("point", _coordinate([point["coords"][k]]))
                       for k in study["points"][0]})
    ones = (1,) * len(dims)
    data = {"status": (dims, np.full(ones, record["status"], dtype=object)),
            "error": (dims, np.full(ones, record["error"], dtype=object)),
            "seconds": (dims, np.full(ones, float(record["seconds"])))}
    if record["status"] == "ok":
        result = record["result"]
        step = e.step_key(result)
        if step == "time_s":  # the states at the output times, the same for every point
            result = dict(result, steps=_at_times(result["steps"],
                                                  time_stops(e.name, record["config"])))
        if step is not None:
            coords[step] = (step, np.asarray([s[step] for s in result["steps"]], float))
        for name, value in registry.outputs(e.name, result, study["outputs"]).items():
            value = np.asarray(value, dtype=float)
            extra = ([step] if step is not None else []) + \
                (["component"] if e.output(name).vector else [])
            data[name] = (dims + extra, value.reshape(ones + value.shape))
        if any(e.output(n).vector for n in study["outputs"]):
            coords["component"] = ("component", np.asarray(COMPONENTS, dtype=object))
    return xr.Dataset(data, coords=coords)


def _at_times(steps: list, times) -> list:
    """The `steps` at the output `times` (all of them when there are none)."""
    if times is None:
        return steps
    return [s for s in steps if np.isclose(s["time_s"], times, rtol=1e-12, atol=0.0).any()]


def assemble(study: dict, points: list, records: list):
    """The xarray Dataset of a study's point records (see :mod:`rbc_ngs.study`): one Dataset per
    point combined by their coordinates (``xr.combine_by_coords``, outputs of a failed point and
    load steps a point did not reach as NaN), in the grid's order."""
    import xarray as xr

    e = registry.experiment(study["experiment"])
    parts = [_point_dataset(study, p, r) for p, r in zip(points, records)]
    present = {name for part in parts for name in study["outputs"] if name in part}
    dataset = xr.combine_by_coords(parts, data_vars="minimal", compat="no_conflicts",
                                   combine_attrs="drop", join="outer")
    order = {k: _coordinate(v) for k, v in study["grid"].items()}
    dataset = dataset.reindex(order)
    if study["points"]:
        dataset = dataset.sortby("point")
    for name in dataset.variables:
        if name in study["grid"] or name in study["outputs"] or name in STEP_QUANTITIES or \
                (study["points"] and name in study["points"][0]):
            dataset[name].attrs.update(_attributes(name, e.name))
    dataset["seconds"].attrs.update(units="s", long_name="wall time of the point")
    absent = [n for n in study["outputs"] if n not in present]
    point_dims = list(study["grid"]) + (["point"] if study["points"] else [])
    dataset = dataset.transpose(*point_dims, ...)
    dataset.attrs.update(experiment=e.name, description=study["description"],
                         base=json.dumps(configuration.nest(study["base"])),
                         failed=int((dataset["status"].values != "ok").sum()),
                         absent_outputs=", ".join(absent))
    return dataset


def write_csv(dataset, path) -> None:
    """``study.csv``: one row per point (and load step): grid keys, outputs (vectors as NAME_x,
    NAME_y, NAME_z), status, error, seconds (``Dataset.to_dataframe``)."""
    flat = dataset.copy()
    outputs = [n for n in dataset.data_vars if n not in ("status", "error", "seconds")]
    columns = []
    for name in outputs:
        if "component" in dataset[name].dims:
            for c in COMPONENTS:
                flat[f"{name}_{c}"] = dataset[name].sel(component=c, drop=True)
                columns.append(f"{name}_{c}")
            flat = flat.drop_vars(name)
        else:
            columns.append(name)
    if "component" in flat.dims:
        flat = flat.drop_dims("component")
    table = flat.to_dataframe().reset_index()
    keys = [d for d in dataset["status"].dims if d != "point"] + \
        [c for c in dataset.coords if dataset.coords[c].dims == ("point",) and c != "point"] + \
        [d for d in STEP_QUANTITIES if d in dataset.dims]
    table[keys + columns + ["status", "error", "seconds"]].to_csv(path, index=False, na_rep="nan")


def outputs_current(dataset, out) -> bool:
    """Whether `out` already holds the outputs of `dataset`: ``study.nc`` with the same data
    (values, coordinates and their attributes; the Dataset's own attributes, the timings of the
    run that wrote it, aside), ``study.csv`` and every figure (:func:`rbc_ngs.plot.study_figures`)
    — then a resume that ran no point rewrites nothing."""
    import xarray as xr

    from ..plot import study_figures

    out = Path(out)
    needed = [out / "study.nc", out / "study.csv"] + \
        [out / "figures" / figure[0] for figure in study_figures(dataset)]
    if not all(path.exists() for path in needed):
        return False
    try:
        with xr.open_dataset(needed[0], engine="h5netcdf") as stored:
            return stored.drop_attrs(deep=False).identical(dataset.drop_attrs(deep=False))
    except (OSError, ValueError):  # unreadable: written anew
        return False


def write_outputs(dataset, out) -> dict:
    """``study.nc``, ``study.csv`` and the figures in `out`; returns their paths."""
    from ..plot import plot_study

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"netcdf": out / "study.nc", "csv": out / "study.csv"}
    tmp = out / ".study.nc.tmp"
    dataset.to_netcdf(tmp, engine="h5netcdf", invalid_netcdf=False)
    tmp.replace(paths["netcdf"])
    write_csv(dataset, paths["csv"])
    paths["figures"] = plot_study(dataset, out / "figures")
    return paths


def crossovers(values, coordinate, log: bool = True) -> np.ndarray:
    """Where `values` (1-D, along the increasing `coordinate`) changes sign, by linear
    interpolation in log(coordinate) (or the coordinate itself, `log` False)."""
    y = np.asarray(values, dtype=float)
    x = np.log(coordinate) if log else np.asarray(coordinate, dtype=float)
    found = []
    for k in np.flatnonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0):
        t = y[k] / (y[k] - y[k + 1])
        found.append(x[k] + t * (x[k + 1] - x[k]))
    found = np.asarray(found)
    return np.exp(found) if log else found
