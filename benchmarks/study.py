"""The study engine (rbc_ngs.study) on the ellipsoid spectrum, measured in one run.

1. 1 worker, then 2 workers (LocalCluster processes, 1 thread each, started and warmed up —
   rbc_ngs and NGSolve imported — before the clock starts): speed-up of the study's wall time;
2. the engine's overhead of each, (total − Σ point seconds / workers) / total, where a point's
   seconds are its runner's wall time on the worker;
3. mesh reuse: the mean point time of the 2-worker run with and without
   :func:`rbc_ngs.geometry.reuse_meshes` (the spectrum's points share one mesh);
4. resume: the 2-worker study run again on its finished output directory, against its first run
   (identical results checked).

Overhead includes writing study.nc, study.csv and the figures (timed again apart: the column
"writing"); the overhead of a resumed run is not defined (its point seconds are the first run's).

The spectrum: `--points` log-spaced frequencies 10 kHz–100 MHz, the paper's ellipsoid, σ_medium
0.05 S/m, `--resolution`. The cluster start (spawning and warming the workers) is reported
apart. Prints a Markdown table, appended with the command line to benchmarks/RESULTS_study.md
(`--write`).  Usage: python benchmarks/study.py [--points 16] [--resolution coarse] [--write]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rbc_ngs import study

ROOT = Path(__file__).resolve().parent.parent


def spectrum(points: int, resolution: str) -> dict:
    return {"experiment": "ellipsoid", "base": {"resolution": resolution},
            "grid": {"frequency": [float(f) for f in np.logspace(4, 8, points)]}}


def _import_heavy_modules() -> None:
    import ngsolve  # noqa: F401

    import rbc_ngs.experiments.ellipsoid  # noqa: F401


def warm_cluster(workers: int):
    from distributed import Client

    start = time.perf_counter()
    cluster = study._cluster(workers, 1)
    client = Client(cluster)
    client.run(_import_heavy_modules)
    return cluster, client, time.perf_counter() - start


def timed(spec, client, out, workers, **kwargs):
    start = time.perf_counter()
    ds = study.run(spec, client, out=out, **kwargs)
    total = time.perf_counter() - start
    seconds = float(np.nansum(ds["seconds"].values))
    fresh = ds.attrs["skipped"] == 0  # a resumed run's seconds are the first run's
    row = {"workers": workers, "total": total, "sum_points": seconds,
           "mean_point": seconds / ds["seconds"].size,
           "overhead": (total - seconds / workers) / total if fresh else math.nan,
           "failed": ds.attrs["failed"], "skipped": ds.attrs["skipped"]}
    start = time.perf_counter()
    study.write_outputs(ds, Path(out) / "again")
    row["outputs"] = time.perf_counter() - start
    return ds, row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=16)
    parser.add_argument("--resolution", default="coarse")
    parser.add_argument("--write", action="store_true", help="append to RESULTS_study.md")
    args = parser.parse_args(argv)
    spec = spectrum(args.points, args.resolution)
    rows, starts = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for workers in (1, 2):
            cluster, client, starts[workers] = warm_cluster(workers)
            with cluster, client:
                first, rows[f"{workers} worker(s)"] = timed(spec, client, tmp / f"w{workers}",
                                                           workers)
                if workers == 2:
                    _, rows["2 workers, no mesh reuse"] = timed(
                        spec, client, tmp / "noreuse", 2, reuse_meshes=False)
                    again, rows["2 workers, resumed"] = timed(spec, client, tmp / "w2", 2)
                    identical = first.drop_attrs().identical(again.drop_attrs())
    one, two = rows["1 worker(s)"], rows["2 worker(s)"]
    reuse, fresh = two["mean_point"], rows["2 workers, no mesh reuse"]["mean_point"]
    resumed = rows["2 workers, resumed"]
    lines = [
        f"`python benchmarks/study.py --points {args.points} --resolution {args.resolution}` "
        f"({time.strftime('%Y-%m-%d %H:%M')}, load average before: "
        f"{' / '.join(f'{x:.1f}' for x in os.getloadavg())})",
        "",
        "| run | workers | total (s) | Σ point s | mean point s | overhead | of which: writing "
        "nc/csv/figures (s) | failed | resumed |",
        "|---|---|---|---|---|---|---|---|---|",
        *[f"| {name} | {r['workers']} | {r['total']:.1f} | {r['sum_points']:.1f} | "
          f"{r['mean_point']:.2f} | {100 * r['overhead']:.1f} % | {r['outputs']:.1f} | "
          f"{r['failed']} | {r['skipped']} |" for name, r in rows.items()],
        "",
        f"- speed-up 2 vs 1 worker: {one['total'] / two['total']:.2f}× (cluster start, "
        f"not included: {starts[1]:.1f} s for 1 worker, {starts[2]:.1f} s for 2)",
        f"- mesh reuse: {reuse:.2f} s per point with, {fresh:.2f} s without "
        f"({100 * (1 - reuse / fresh):.0f} % saved)",
        f"- resume: {resumed['total']:.2f} s = {100 * resumed['total'] / two['total']:.1f} % of "
        f"the first run; results identical: {identical}",
    ]
    text = "\n".join(lines)
    print(text)
    if args.write:
        with open(ROOT / "benchmarks" / "RESULTS_study.md", "a") as f:
            f.write("\n" + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
