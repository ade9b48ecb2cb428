"""One point of a study: its identity (:func:`point_hash`), its output times
(:func:`time_stops`) and its run on a worker (:func:`run_point`). The study's per-process state
lives here: the lock that runs one point at a time in a process and the cache of the
experiments' default settings.
"""
from __future__ import annotations

import copy
import functools
import os
import sys
import threading
import time

import numpy as np

from .. import timelimit
from .. import config as configuration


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


def run_config(experiment: str, config: dict, stops=None) -> dict:
    """The default point runner: :func:`rbc_ngs.config.run` (the experiment's JSON result)."""
    return configuration.run(experiment, config, out=None, progress=False, stops=stops)


#: The output times per phase of a time-dependent point (:func:`time_stops`): the states between
#: them (the adaptive steps) stay in the point's record, study.nc and study.csv hold these.
TIME_POINTS = 16
_ONE_TASK = threading.Lock()  # one point at a time in a process: they share its mesh cache


#: Slots of ngcore's table of profiling timers (NgProfiler::SIZE).
NGSOLVE_TIMERS = 8192


def set_up_worker(threads: int) -> None:
    """A worker process's NGSolve: `threads` threads, and its table of profiling timers filled
    (once per process, :func:`_fill_timer_table`)."""
    import ngsolve

    ngsolve.SetNumThreads(int(threads))
    _fill_timer_table()


@functools.cache
def _fill_timer_table() -> None:
    """Every finite-element space takes profiling timers that are never freed, so a long-lived
    worker (a sample's fits, a study) would print ngcore's one-time "no more timer available
    (FESpace), reusing last one" into the run's output: the table is filled here with stderr
    closed. The timers only profile; the spaces built afterwards share one slot. (For those
    few milliseconds another thread's stderr is lost too.)"""
    import ngsolve

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            for _ in range(NGSOLVE_TIMERS):
                ngsolve.Timer("unused")
    finally:
        os.dup2(saved, 2)
        os.close(saved)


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
    from ..geometry import reuse_meshes

    with _ONE_TASK:
        set_up_worker(threads)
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
