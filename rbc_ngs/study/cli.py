"""The command line of a study: ``rbc-ngs study STUDY.toml --out DIR`` (:func:`main`), its options
and the printed :func:`summary`.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .runner import run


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

    # the description: the first line of the package's docstring (rbc_ngs.study)
    description = sys.modules[__package__].__doc__.splitlines()[0]
    parser = argparse.ArgumentParser(prog="rbc-ngs study", description=description)
    add_arguments(parser)
    args = parser.parse_args(argv)
    for name in ("workers", "threads_per_worker"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be ≥ 1, got {value}")
    if args.timeout is not None and not 0 < args.timeout < math.inf:
        parser.error(f"--timeout must be a positive number of seconds, got {args.timeout:g}")
    try:
        from ..io import check_output_folder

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
