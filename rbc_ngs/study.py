"""Parameter studies: a grid of settings → one Dask task per point → an xarray Dataset (NetCDF, CSV).

A study (TOML file or the same nested mapping) names an ``experiment`` (``"ellipsoid"``,
``"tweezers"`` or ``"electrodeform"``), its ``[base]`` configuration (exactly what that
experiment's ``--config`` accepts: option keys, sections ``[base.electrical]``, ``[base.membrane]``,
``[base.cell]``), a ``[grid]`` of key → list of values whose Cartesian product is run (keys as in
``--set``: ``frequency``, ``electrical.sigma_medium``, ``cell.radius``, ``voltage_max``, written as a
nested table or quoted, both mean the same), optional ``[[points]]`` tables (an explicit list of
overrides, crossed with the grid along the dimension ``point``) and ``outputs``, the result names
collected (default: the experiment's ``defaults`` in :data:`rbc_ngs.registry.EXPERIMENTS`)::

    experiment = "ellipsoid"
    outputs = ["half_force_vector_N", "analytic_half_force_vector_N"]
    [base]
    resolution = "coarse"
    [grid]
    frequency = [1e5, 1e6, 1e7]
    electrical.sigma_medium = [0.01, 0.05]

Each point is exactly a configuration a single run accepts; it runs as one task on a worker, which
builds its own mesh (settings are sent, never NGSolve objects: an unpickled curved mesh can lose
its geometry) and keeps the last meshes of the process (:func:`rbc_ngs.geometry.reuse_meshes`), so
points differing only in electrical parameters or frequency mesh once per worker. As a point
completes its record is written atomically to ``OUT/points/<hash>.json`` (the hash of the
experiment and the point's configuration: inputs, status, error, seconds, the full result); a
re-run of the study skips every point whose record says ``ok`` (an interrupted study resumes),
failed points are run again. A failing point (bad input, solver failure, a lost worker) records
its error message and the study goes on. Results:

- ``OUT/study.nc`` (h5netcdf): one dimension per grid key (coordinate with a ``units`` attribute),
  ``point`` for ``[[points]]``, ``component`` (x, y, z) for vector outputs, ``force_N`` for the
  per-load-step outputs of tweezers and ``voltage_V`` of electrodeform (``time_s`` for a
  time-dependent ``[loading]``: the loading's fixed grid of :data:`TIME_POINTS` times per phase,
  at which every point's run stops, :func:`time_stops`); one variable per output (``units`` attribute), ``status``
  (``ok``/``failed``), ``error`` and ``seconds`` (the point's own wall time on its worker);
- ``OUT/study.csv``: one row per point (per point and load step for tweezers): the grid keys, the
  outputs (vectors as ``NAME_x``, ``NAME_y``, ``NAME_z``), ``status``, ``error``, ``seconds``;
- ``OUT/figures/NAME[_c]__vs__KEY[__KEY2].png``: each output against a 1-D grid, or against the
  first key of a 2-D grid with one line per value of the second (:func:`rbc_ngs.plot.plot_study`).

Command line: ``rbc-ngs study STUDY.toml --out DIR [--workers N] [--threads-per-worker T]
[--scheduler ADDRESS] [--timeout SECONDS]``; exit status 1 if a point failed (a point past
``--timeout`` fails: :mod:`rbc_ngs.timelimit`), 2 for a bad study file. Python:
:func:`run`. Shipped studies: ``rbc_ngs/data/studies/`` (:func:`shipped`).

Engine: Dask distributed. Without a client or scheduler address, a ``LocalCluster`` of `workers`
processes (default: the machine's cores) is started and closed; each worker runs one point at a
time (Dask thread pool of one) with `threads_per_worker` = T threads (default 1) for that point's
NGSolve, BLAS and numba work, and a point holds a per-process lock while it runs, so that two
points never share a process's mesh cache on any cluster; ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` and
``NUMBA_NUM_THREADS`` are set to T in each worker's environment before it starts (so before
numpy, numba or NGSolve are imported), and every task sets NGSolve's (ngcore's) thread count,
used by every TaskManager, to T (netgen's MeshingParameters offer no thread option in this
version). Keep workers × T ≤ cores.

HPC: any Dask cluster serves. With `dask-jobqueue <https://jobqueue.dask.org>`_ (SLURM, PBS, …)::

    from dask_jobqueue import SLURMCluster
    from distributed import Client
    cluster = SLURMCluster(cores=1, processes=1, memory="4GB", walltime="02:00:00",
                           job_script_prologue=["export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 "
                                                "MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1"])
    cluster.scale(jobs=32)
    rbc_ngs.study.run("study.toml", Client(cluster), out="results")

(``cores`` = T; the thread variables must be exported in the job script because those workers are
not started by this module), or with `dask-mpi <https://mpi.dask.org>`_ — rank 0 the scheduler,
rank 1 the client, the others workers: ``mpirun -np 34 dask-mpi --scheduler-file sched.json
--nthreads 1 &`` and ``rbc-ngs study study.toml --scheduler $(jq -r .address sched.json) --out
results`` (or ``dask_mpi.initialize()`` and ``Client()`` inside one ``mpirun``'d script).
``--scheduler ADDRESS`` submits to such a running scheduler and leaves it running. Workers need
rbc_ngs importable; OUT is written by the submitting process only.
"""
from __future__ import annotations

import contextlib
import copy
import functools
import itertools
import json
import math
import os
import threading
import time
import tomllib
import warnings
from pathlib import Path

import numpy as np

from . import __version__, registry, timelimit
from . import config as configuration
from .registry import COMPONENTS, STEP_QUANTITIES

STUDY_KEYS = ("experiment", "base", "grid", "points", "outputs", "description")


# ---------------------------------------------------------------------------------------------
# the study: reading, grid expansion, hashing
# ---------------------------------------------------------------------------------------------

def shipped(name: str) -> Path:
    """Path of a shipped study, e.g. ``shipped("ellipsoid_spectrum")`` (``rbc_ngs/data/studies/``)."""
    path = Path(__file__).parent / "data" / "studies" / f"{name}.toml"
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


def point_hash(experiment: str, config: dict) -> str:
    """A point's identity: the experiment and the fields of its validated ``Settings`` that
    differ from the defaults, in canonical dotted form (:func:`rbc_ngs.config.identity`), so that
    spellings of the same settings — an alias or its section key, nested or dotted keys, 2 or
    2.0, a default given or omitted — are one point, and a later version that adds a setting
    (at a default that keeps the earlier behaviour) keeps every point's identity. A
    configuration that does not validate (it will be a failed point) is identified by its
    canonical dotted form."""
    try:
        settings = configuration.make_settings(experiment, config)
    except ValueError:
        return configuration.identity(experiment, "invalid", configuration.flatten(config))
    flat, defaults = configuration.flatten(configuration.plain(settings)), _defaults(experiment)
    return configuration.identity(experiment, {k: v for k, v in flat.items()
                                               if k not in defaults or defaults[k] != v})


@functools.cache
def _defaults(experiment: str) -> dict:
    """The default ``Settings`` of `experiment` in canonical dotted form."""
    return configuration.flatten(configuration.plain(configuration.experiment(experiment).Settings()))


# ---------------------------------------------------------------------------------------------
# one point, on a worker
# ---------------------------------------------------------------------------------------------

def run_config(experiment: str, config: dict, stops=None) -> dict:
    """The default point runner: :func:`rbc_ngs.config.run` (the experiment's JSON result)."""
    return configuration.run(experiment, config, out=None, progress=False, stops=stops)


#: The output times per phase of a time-dependent point (:func:`time_stops`): the states between
#: them (the adaptive steps) stay in the point's record, study.nc and study.csv hold these.
TIME_POINTS = 16
_ONE_TASK = threading.Lock()  # one point at a time in a process: they share its mesh cache


def _limit_threads(threads: int) -> None:
    import ngsolve

    ngsolve.SetNumThreads(int(threads))


def run_point(experiment: str, config: dict, stops=None, *, runner=run_config, threads: int = 1,
              reuse: bool = True, timeout: float | None = None) -> dict:
    """One point (the task a worker runs): ``{"status": "ok" | "failed", "error": message,
    "seconds": the runner's wall time, "result": the JSON-ready result or None}``. Every
    exception becomes a failed point (``"TypeName: message"``). `stops`: the loads at which the
    caller wants states (a fit's measured ones), passed to the runner when given. Points run one
    at a time in a process (a lock), `threads` threads each: the per-process mesh cache and a
    mesh deformed by a coupled run are never shared by two running points, whatever the
    worker's thread count. `timeout`: the point's wall-time limit in seconds (None: none),
    checked at every shell Newton iteration and electric solve (:mod:`rbc_ngs.timelimit`); a point
    past it fails with ``TimeLimitExceeded`` and the worker goes on with the next one."""
    from .geometry import reuse_meshes

    with _ONE_TASK:
        _limit_threads(threads)
        reuse_meshes(4 if reuse else 0)
        start = time.perf_counter()
        try:
            extra = {} if stops is None else {"stops": stops}
            with timelimit.limit(timeout):
                result = configuration.plain(runner(experiment, copy.deepcopy(config), **extra))
            status, error = "ok", ""
        except Exception as exc:  # a failing point is reported, the study goes on
            message = " ".join(str(exc).split())
            result, status, error = None, "failed", f"{type(exc).__name__}: {message}"
        return {"status": status, "error": error, "seconds": time.perf_counter() - start,
                "result": result}


# ---------------------------------------------------------------------------------------------
# the engine
# ---------------------------------------------------------------------------------------------

def _read_record(path: Path, point: dict, experiment: str, outputs) -> dict | None:
    """The stored record of `point` if it finished ok, is the same point (the same identity)
    and holds every output of `outputs` (a record of an earlier version may lack a renamed one:
    then the point is run again), else None. A record of another package version is used with
    a warning."""
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(record, dict) or record.get("status") != "ok" or \
            record.get("experiment") != experiment:
        return None
    if point_hash(experiment, record.get("config", {})) != point["hash"] or \
            len(registry.outputs(experiment, record.get("result") or {}, outputs)) < len(outputs):
        return None
    if record.get("version") != __version__:
        warnings.warn(f"study: resuming {path.name}, a record of rbc_ngs "
                      f"{record.get('version', 'of unknown version')} (this is {__version__})",
                      stacklevel=3)
    return record


def local_cluster(workers, threads_per_worker):
    """A LocalCluster of `workers` processes, each running one task at a time with
    `threads_per_worker` threads for NGSolve, BLAS and numba: the thread variables of the
    numerical libraries set in each worker's environment before it starts (Dask's own thread
    pool has one thread, so that no two points share a process)."""
    import dask
    from distributed import LocalCluster

    threads = str(int(threads_per_worker))
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.update({name: threads for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                               "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")})
    with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
        return LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                            dashboard_address=None)


def run(study, client=None, *, out=None, workers: int | None = None, threads_per_worker: int = 1,
        scheduler: str | None = None, progress: bool = False, reuse_meshes: bool = True,
        runner=None, timeout: float | None = None):
    """Run a study (mapping or TOML path, see the module docstring); returns the xarray Dataset.

    `client`: a ``distributed.Client`` to submit to; else `scheduler` (an address, e.g.
    ``tcp://host:8786``) is connected to, else a LocalCluster of `workers` (default: the cores)
    processes × `threads_per_worker` is started for this call. `out`: directory of the point
    records (resume), ``study.nc``, ``study.csv`` and figures; None keeps nothing on disk.
    `progress`: a progress bar with ETA on stderr. `reuse_meshes`: False meshes every point anew
    (for measuring). `runner(experiment, config) -> result dict` replaces :func:`run_config`
    (tests; it must be importable on the workers). `timeout`: each point's wall-time limit in
    seconds (:func:`run_point`; a timed-out point is a failed one, run again on a resume). The
    Dataset's ``attrs`` hold ``failed`` (the number of failed points), ``skipped`` (points
    resumed from `out`), ``wall_time_s`` (of this call up to the Dataset, before the outputs are
    written) and where the seconds went: ``prepare_s`` (reading the study and the records, the
    points' identities), ``cluster_start_s``, ``points_s``, ``cluster_close_s``, ``assemble_s``
    and, with `out`, ``writing_s`` (study.nc, study.csv, figures) and ``outputs_unchanged`` (1
    when no point ran and `out` held these outputs already, :func:`outputs_current`: nothing was
    rewritten).
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    study = load(study)
    points = expand(study)
    out = None if out is None else Path(out)
    records = _stored_records(study, points, out)
    todo = [i for i, r in enumerate(records) if r is None]
    skipped = len(points) - len(todo)
    phases = {"prepare_s": time.perf_counter() - start}  # where the seconds go
    with contextlib.ExitStack() as owned:  # what this call starts, it closes
        t0 = time.perf_counter()
        if todo and client is None:
            client = owned.enter_context(_client(scheduler, workers, threads_per_worker))
        phases["cluster_start_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        with tqdm(total=len(points), initial=skipped, desc="study points", unit="point",
                  disable=not progress) as bar:
            _collect(client, study, points, todo, records, out, bar,
                     runner=runner or run_config, threads=threads_per_worker,
                     reuse=reuse_meshes, timeout=timeout)
        phases["points_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
    phases["cluster_close_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dataset = assemble(study, points, records)
    phases["assemble_s"] = time.perf_counter() - t0
    dataset.attrs.update(skipped=skipped, wall_time_s=time.perf_counter() - start, **phases)
    if out is not None:
        t0 = time.perf_counter()
        unchanged = not todo and outputs_current(dataset, out)
        if not unchanged:
            write_outputs(dataset, out)
        dataset.attrs.update(writing_s=time.perf_counter() - t0, outputs_unchanged=int(unchanged))
    return dataset


def _stored_records(study: dict, points: list, out: Path | None) -> list:
    """The finished record of each point found in `out` (None where it must run). A record
    filed under another name (written before points were identified by their settings, or by
    an earlier form of the identity) is renamed to its point's identity, computed from its
    ``config``, first, so that such a folder resumes too."""
    if out is None:
        return [None] * len(points)
    folder = out / "points"
    folder.mkdir(parents=True, exist_ok=True)
    wanted = {p["hash"] for p in points}
    for path in folder.glob("*.json"):
        if path.stem in wanted:
            continue
        try:
            record = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(record, dict) and record.get("experiment") == study["experiment"]:
            identity = point_hash(study["experiment"], record.get("config", {}))
            if identity in wanted and not (folder / f"{identity}.json").exists():
                path.rename(folder / f"{identity}.json")
    return [_read_record(folder / f"{p['hash']}.json", p, study["experiment"], study["outputs"])
            for p in points]


@contextlib.contextmanager
def _client(scheduler, workers, threads_per_worker):
    """A client of the scheduler at `scheduler`, else of a LocalCluster started (and closed) here."""
    from distributed import Client

    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    with local_cluster(workers or os.cpu_count() or 1, threads_per_worker) as cluster, \
            Client(cluster) as client:
        yield client


def _collect(client, study, points, todo, records, out, bar, **options) -> None:
    """Run the points `todo` as tasks on `client`; each finished point's record (a lost task is a
    failed point) is written to `out` as it completes and put into `records`."""
    if not todo:  # a full resume: not even Dask is imported
        return
    from distributed import as_completed

    from .io import write_json

    e = study["experiment"]
    futures = {client.submit(run_point, e, points[i]["config"], time_stops(e, points[i]["config"]),
                             **options, key=f"point-{points[i]['hash']}", pure=False): i
               for i in todo}
    for future in as_completed(futures):
        i = futures[future]
        try:
            outcome = future.result()
        except Exception as exc:  # the task itself was lost (e.g. its worker died)
            outcome = {"status": "failed", "error": f"{type(exc).__name__}: {exc}",
                       "seconds": math.nan, "result": None}
        record = {"experiment": study["experiment"], "identity": points[i]["hash"],
                  "version": __version__, "coords": points[i]["coords"],
                  "config": points[i]["config"], **outcome}
        if out is not None:
            write_json(out / "points" / f"{points[i]['hash']}.json", record)
        records[i] = record
        bar.update()
        future.release()


# ---------------------------------------------------------------------------------------------
# results: Dataset, CSV
# ---------------------------------------------------------------------------------------------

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


def time_stops(experiment: str, config: dict) -> np.ndarray | None:
    """The output times (s) of a time-dependent point: its loading's fixed grid of
    :data:`TIME_POINTS` per phase (:meth:`rbc_ngs.loading.Loading.grid`), at which the run stops;
    None for a static point or one that does not validate."""
    try:
        settings = configuration.make_settings(experiment, config)
    except ValueError:
        return None
    loading = getattr(settings, "loading", None)
    return loading.grid(TIME_POINTS) if loading is not None and loading.time_dependent else None


def _at_times(steps: list, times) -> list:
    """The `steps` at the output `times` (all of them when there are none)."""
    if times is None:
        return steps
    return [s for s in steps if np.isclose(s["time_s"], times, rtol=1e-12, atol=0.0).any()]


def assemble(study: dict, points: list, records: list):
    """The xarray Dataset of a study's point records (see the module docstring): one Dataset per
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

    from .plot import study_figures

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
    from .plot import plot_study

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


# ---------------------------------------------------------------------------------------------
# CLI: `rbc-ngs study STUDY.toml --out DIR`
# ---------------------------------------------------------------------------------------------

def add_arguments(parser) -> None:
    parser.add_argument("study", metavar="STUDY.toml", help="the study file")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="directory of the point records, study.nc, study.csv, figures")
    parser.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes "
                        "(default: the machine's cores)")
    parser.add_argument("--threads-per-worker", type=int, default=1, metavar="T",
                        help="threads of each point's NGSolve, BLAS and numba work (one point "
                             "at a time per worker process)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="submit to this running Dask scheduler instead of a LocalCluster")
    parser.add_argument("--timeout", type=float, metavar="SECONDS",
                        help="wall-time limit of each point (checked at every Newton iteration "
                             "and electric solve): a point past it fails, the study goes on")
    parser.add_argument("--no-progress", "--quiet", dest="progress", action="store_false",
                        help="no progress bar")


def main(argv: list[str]) -> int:
    """``rbc-ngs study``: run the study, print a summary; 1 if a point failed, 2 on bad input."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="rbc-ngs study", description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    for name in ("workers", "threads_per_worker"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be ≥ 1, got {value}")
    if args.timeout is not None and not 0 < args.timeout < math.inf:
        parser.error(f"--timeout must be a positive number of seconds, got {args.timeout:g}")
    try:
        from .io import check_output_folder

        check_output_folder(args.out, "--out")  # before any computation
        dataset = run(args.study, out=args.out, workers=args.workers,
                      threads_per_worker=args.threads_per_worker, scheduler=args.scheduler,
                      progress=args.progress, timeout=args.timeout)
    except ValueError as exc:
        print(f"rbc-ngs: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. a full disk: the finished points' records are kept
        print(f"rbc-ngs: failed: cannot write to {args.out}: {exc.strerror or exc} (the "
              "finished points' records are kept; run the study again to resume)",
              file=sys.stderr)
        return 1
    print(summary(dataset, args.out))
    return 1 if dataset.attrs["failed"] else 0


def summary(dataset, out) -> str:
    status = dataset["status"].values.ravel()
    lines = [f"study ({dataset.attrs['experiment']}): {status.size} points, "
             f"{int((status == 'ok').sum())} ok, {dataset.attrs['failed']} failed, "
             f"{dataset.attrs['skipped']} resumed; {dataset.attrs['wall_time_s']:.1f} s; "
             f"results in {Path(out) / 'study.nc'}, {Path(out) / 'study.csv'}"
             + (" (unchanged)" if dataset.attrs.get("outputs_unchanged") else ""),
             "  seconds: " + ", ".join(
                 f"{name[:-2].replace('_', ' ')} {dataset.attrs[name]:.1f}" for name in
                 ("prepare_s", "cluster_start_s", "points_s", "cluster_close_s", "assemble_s",
                  "writing_s") if name in dataset.attrs)]
    if dataset.attrs["absent_outputs"]:
        lines.append(f"  not in any result: {dataset.attrs['absent_outputs']}")
    errors = dataset["error"].values.ravel()
    for k in np.flatnonzero(status != "ok")[:10]:
        where = np.unravel_index(k, dataset["status"].shape)
        point = ", ".join(f"{d}={dataset[d].values[i]}" for d, i in
                          zip(dataset["status"].dims, where) if d in dataset.coords)
        lines.append(f"  failed: {point}: {errors[k]}")
    return "\n".join(lines)
