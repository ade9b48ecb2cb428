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

With ``--cold``, instead: the whole command ``rbc-ngs study`` as a user runs it (a new process, a
LocalCluster started and closed, imports and meshing on the workers), 1 and 2 workers in
alternating order `--repeat` times, then a resume of the last 1-worker run; per run the wall time,
the phases the study records (cluster start, points, assembly) and the rest (process start,
imports, reading the records, writing study.nc, study.csv and the figures).

The spectrum: `--points` log-spaced frequencies 10 kHz–100 MHz, the paper's ellipsoid, σ_medium
0.05 S/m, `--resolution`. The cluster start (spawning and warming the workers) is reported
apart. Prints a Markdown table, appended with the command line to docs/validation/results/study.md
(`--write`).  Usage: python -m benchmarks.studies.study [--points 16] [--resolution coarse] [--write]
[--quick] [--out DIR]  (--quick: 4 points)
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

from benchmarks.common import Outputs, add_output_options
from rbc_ngs import study



def spectrum(points: int, resolution: str) -> dict:
    return {"experiment": "ellipsoid", "base": {"resolution": resolution},
            "grid": {"frequency": [float(f) for f in np.logspace(4, 8, points)]}}


def _import_heavy_modules() -> None:
    import ngsolve  # noqa: F401

    import rbc_ngs.experiments.ellipsoid  # noqa: F401


def warm_cluster(workers: int):
    from distributed import Client

    start = time.perf_counter()
    cluster = study.local_cluster(workers, 1)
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


PHASES = ("cluster_start_s", "points_s", "assemble_s")


def cold_command(spec: dict, folder: Path, workers: int) -> dict:
    """Wall time of ``rbc-ngs study`` in a new process, and the phases it recorded."""
    import subprocess

    import xarray as xr

    folder.mkdir(parents=True, exist_ok=True)
    toml = folder / "study.toml"
    grid = ", ".join(repr(f) for f in spec["grid"]["frequency"])
    toml.write_text(f'experiment = "ellipsoid"\n[base]\nresolution = '
                    f'"{spec["base"]["resolution"]}"\n[grid]\nfrequency = [{grid}]\n')
    written = folder / "out" / "study.nc"
    before = written.stat().st_mtime_ns if written.exists() else None
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rbc_ngs.cli", "study", str(toml), "--out",
                    str(folder / "out"), "--workers", str(workers), "--no-progress"],
                   check=True, capture_output=True)
    wall = time.perf_counter() - start
    with xr.open_dataset(written, engine="h5netcdf") as ds:
        phases = {k: float(ds.attrs.get(k, math.nan)) for k in PHASES}
        mean = float(np.nanmean(ds["seconds"].values))
    if written.stat().st_mtime_ns == before:  # a resume that found its outputs current: the
        phases = dict.fromkeys(PHASES, math.nan)  # recorded phases are the first run's
    rest = wall - sum(v for v in phases.values() if not math.isnan(v))  # process, imports, I/O
    return {"workers": workers, "wall": wall, "mean_point": mean, **phases, "rest": rest}


def cold(args, spec) -> str:
    """The --cold table (module docstring)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            for workers in ((1, 2) if k % 2 == 0 else (2, 1)):
                rows.append(cold_command(spec, Path(tmp) / f"{k}-{workers}", workers))
        resumed = cold_command(spec, Path(tmp) / f"{args.repeat - 1}-1", 1)
    lines = [f"`python -m benchmarks.studies.study --cold --points {args.points} --resolution "
             f"{args.resolution} --repeat {args.repeat}` ({time.strftime('%Y-%m-%d %H:%M')}, "
             f"load average before: {' / '.join(f'{x:.1f}' for x in os.getloadavg())})", "",
             "| run | workers | wall (s) | mean point (s) | cluster start | points | assemble "
             "| rest: process, imports, writing (s) |", "|---|---|---|---|---|---|---|---|"]
    for i, r in enumerate(rows + [resumed]):
        name = "resume of the last 1-worker run" if i == len(rows) else f"pair {i // 2 + 1}"
        lines.append(f"| {name} | {r['workers']} | {r['wall']:.1f} | {r['mean_point']:.2f} | "
                     + " | ".join("—" if math.isnan(r[k]) else f"{r[k]:.1f}"
                                  for k in (*PHASES, "rest")) + " |")
    ratios = [a["wall"] / b["wall"] for a, b in zip(
        [r for r in rows if r["workers"] == 1], [r for r in rows if r["workers"] == 2])]
    lines += ["", "- wall 1 worker / 2 workers per pair: "
              + ", ".join(f"{x:.2f}" for x in ratios)
              + f" (median {float(np.median(ratios)):.2f})",
              f"- resume: {resumed['wall']:.1f} s = "
              f"{100 * resumed['wall'] / [r for r in rows if r['workers'] == 1][-1]['wall']:.0f} %"
              " of the first run of that folder"]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=16)
    parser.add_argument("--resolution", default="coarse")
    parser.add_argument("--cold", action="store_true", help="the whole command, cold (docstring)")
    parser.add_argument("--repeat", type=int, default=3, help="pairs of the --cold runs")
    parser.add_argument("--write", action="store_true",
                        help="append to the results page study.md (or --out)")
    add_output_options(parser, "4 points, one pair of --cold runs")
    args = parser.parse_args(argv)
    if args.quick:
        args.points, args.repeat = 4, 1
    spec = spectrum(args.points, args.resolution)
    text = cold(args, spec) if args.cold else warm(args, spec)
    print(text)
    if args.write:
        with open(Outputs(__file__, args.out).page("study"), "a") as f:
            f.write("\n" + text + "\n")
    return 0


def warm(args, spec) -> str:
    """The table of the warm clusters (module docstring)."""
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
        f"`python -m benchmarks.studies.study --points {args.points} --resolution {args.resolution}` "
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
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
