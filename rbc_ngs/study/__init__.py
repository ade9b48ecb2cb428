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
  time-dependent ``[loading]``: the loading's fixed grid of :data:`~rbc_ngs.study.points.TIME_POINTS` times per phase,
  at which every point's run stops, :func:`~rbc_ngs.study.time_stops`); one variable per output (``units`` attribute), ``status``
  (``ok``/``failed``), ``error`` and ``seconds`` (the point's own wall time on its worker);
- ``OUT/study.csv``: one row per point (per point and load step for tweezers): the grid keys, the
  outputs (vectors as ``NAME_x``, ``NAME_y``, ``NAME_z``), ``status``, ``error``, ``seconds``;
- ``OUT/figures/NAME[_c]__vs__KEY[__KEY2].png``: each output against a 1-D grid, or against the
  first key of a 2-D grid with one line per value of the second (:func:`rbc_ngs.plot.plot_study`).

Command line: ``rbc-ngs study STUDY.toml --out DIR [--workers N] [--threads-per-worker T]
[--scheduler ADDRESS] [--timeout SECONDS]``; exit status 1 if a point failed (a point past
``--timeout`` fails: :mod:`rbc_ngs.timelimit`), 2 for a bad study file. Python:
:func:`~rbc_ngs.study.run`. Shipped studies: ``rbc_ngs/data/studies/`` (:func:`~rbc_ngs.study.shipped`).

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
from .cli import add_arguments, main, summary
from .dataset import assemble, crossovers, outputs_current, write_csv, write_outputs
from .definition import STUDY_KEYS, expand, load, shipped
from .points import TIME_POINTS, point_hash, run_config, run_point, time_stops
from .runner import local_cluster, run

__all__ = [
    "STUDY_KEYS", "expand", "load", "shipped",
    "TIME_POINTS", "point_hash", "run_config", "run_point", "time_stops",
    "local_cluster", "run",
    "assemble", "crossovers", "outputs_current", "write_csv", "write_outputs",
    "add_arguments", "main", "summary",
]
