"""The engine of a study: :func:`run` — the stored point records of an earlier run resumed
(``_stored_records``), the other points submitted as Dask tasks (``_collect``, on a
:func:`local_cluster` or a given client or scheduler), the Dataset assembled and written.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import time
import warnings
from pathlib import Path

from .. import __version__, registry
from .dataset import assemble, outputs_current, write_outputs
from .definition import expand, load
from .points import point_hash, run_config, run_point, time_stops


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
        # the scheduler's HTTP server on a free port: the default 8787 of another cluster on the
        # machine made distributed warn on stderr (library noise in a fit's output)
        return LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                            dashboard_address=":0")


def run(study, client=None, *, out=None, workers: int | None = None, threads_per_worker: int = 1,
        scheduler: str | None = None, progress: bool = False, reuse_meshes: bool = True,
        runner=None, timeout: float | None = None):
    """Run a study (mapping or TOML path, see :mod:`rbc_ngs.study`); returns the xarray Dataset.

    `client`: a ``distributed.Client`` to submit to; else `scheduler` (an address, e.g.
    ``tcp://host:8786``) is connected to, else a LocalCluster of `workers` (default: the cores)
    processes × `threads_per_worker` is started for this call. `out`: directory of the point
    records (resume), ``study.nc``, ``study.csv`` and figures; None keeps nothing on disk.
    `progress`: a progress bar with ETA on stderr. `reuse_meshes`: False meshes every point anew
    (for measuring). `runner(experiment, config) -> result dict` replaces
    :func:`~rbc_ngs.study.points.run_config` (tests; it must be importable on the workers).
    `timeout`: each point's wall-time limit in seconds (:func:`~rbc_ngs.study.points.run_point`;
    a timed-out point is a failed one, run again on a resume). The Dataset's ``attrs`` hold
    ``failed`` (the number of failed points), ``skipped`` (points resumed from `out`),
    ``wall_time_s`` (of this call up to the Dataset, before the outputs are written) and where
    the seconds went: ``prepare_s`` (reading the study and the records, the points' identities),
    ``cluster_start_s``, ``points_s``, ``cluster_close_s``, ``assemble_s`` and, with `out`,
    ``writing_s`` (study.nc, study.csv, figures) and ``outputs_unchanged`` (1 when no point ran
    and `out` held these outputs already, :func:`~rbc_ngs.study.dataset.outputs_current`:
    nothing was rewritten).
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

    from ..io import write_json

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
