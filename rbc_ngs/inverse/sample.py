"""A sample of cells: ``rbc-ngs fit electrodeform --data CELLS.csv --out DIR`` where CELLS.csv
has a ``cell`` column (:data:`CELL_COLUMN`: the rows of one cell are its reference row, at
voltage_V = 0, and its spectrum), every cell fitted as one Dask task (:func:`run_sample`).

- **Checks first.** The file is split by cell (``DIR/cells/<cell>.csv``, the cell ids made safe
  as file names by :func:`safe_name`) and every cell is read and checked as a single fit would
  be (:func:`~rbc_ngs.inverse.data.read_data`), and it must have a reference row and more
  observations than parameters — before any cluster starts; bad input is one ValueError naming
  the cell (the CLI's one line and exit status 2).
- **Tasks.** Each cell's fit is a task of the study engine
  (:func:`~rbc_ngs.study.points.run_point` on a :func:`~rbc_ngs.study.runner.local_cluster` of
  ``--workers`` processes, or on the running scheduler at ``--scheduler``, whose workers must
  import rbc_ngs and see DIR); a cell's own coupled runs
  are serial on its worker (the two levels do not share workers: ``--workers`` cells at a time,
  each on one core). A fit that raises is a failed cell, reported (``cells.csv``, the summary)
  while the others go on.
- **Resumable.** A finished cell's fit JSON (``DIR/cells/<cell>.json``, the single-cell fit's
  JSON, with its ``cell``, ``model``, ``identity`` and task seconds) is written as it
  completes; a run again with the same DIR skips every cell whose JSON has the same identity
  (its rows, parameters, bounds and configuration) and reruns failed ones; the full model's
  coupled runs are kept in ``DIR/caches/<cell>/`` (:class:`~rbc_ngs.inverse.cache.RunCache`),
  so an interrupted cell replays the runs it had made (not with ``--method sensitivities``,
  whose warm-started runs are not kept: an interrupted cell starts again).
- **The cell's own size** (:func:`~rbc_ngs.inverse.cli.size_cell`): ``--cell-size measured``
  by default for a sample, each model cell of radius half its mean zero-field diameter;
  ``--set cell.radius=…`` fixes one size for all.
- **Models** (``--model``): ``full``, the coupled model
  (:class:`~rbc_ngs.inverse.forwards.electrodeform.ElectrodeformForward`), with the simplified
  analysis (:mod:`~rbc_ngs.inverse.forwards.simplified_eds`, the ellipsoid of the cell's own
  size, the axial diameter) of the same cells side by side in ``DIR/simplified/``; or
  ``simplified`` alone, in DIR.

Outputs of each model's folder: ``cells/<cell>.json``, ``cells/<cell>/fit.png`` and ``fit.csv``
(data and fit), ``cells.csv`` (:func:`cells_table`: one row per cell), ``population.json``
(:func:`~rbc_ngs.inverse.population.from_fits`), ``figures/estimates.png`` (per-cell estimates
with their 95 % intervals against the population's mean) and ``figures/population.png`` (the
estimates' distributions and the fitted population densities).
"""
from __future__ import annotations

import contextlib
import copy
import csv
import hashlib
import io
import math
import re
import sys
import time
from pathlib import Path

from .. import __version__
from .. import config as configuration
from ..canonical import identity, plain
from .cli import MODELS, parse_bounds, fit_config, run_fit, size_cell, size_record
from .cli import run_from_arguments as run_one
from .data import read_data, read_table
from .optimiser import check_observations
from .parameters import make_parameters
from .report import summary as fit_summary

#: The column of a sample's cell ids.
CELL_COLUMN = "cell"
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")


def is_sample(path) -> bool:
    """Whether the CSV at `path` has a :data:`CELL_COLUMN` (its first line that is not a
    comment is the header)."""
    try:
        with open(path, newline="") as handle:
            for line in handle:
                if line.strip() and not line.lstrip().startswith("#"):
                    return CELL_COLUMN in [h.strip() for h in next(csv.reader([line]))]
    except OSError:
        return False  # read_data reports the file
    return False


def safe_name(cell: str) -> str:
    """`cell` as a file name: itself if it is made of letters, digits, ``.``, ``_``, ``-`` and
    does not start with a dot; else those characters kept, the others ``_``, and 8 hex digits of
    its SHA-1 appended, so that two ids never share a file."""
    if cell and not _UNSAFE.search(cell) and not cell.startswith("."):
        return cell
    digest = hashlib.sha1(cell.encode()).hexdigest()[:8]
    return f"{_UNSAFE.sub('_', cell).lstrip('.') or 'cell'}-{digest}"


def split_cells(path) -> dict:
    """cell id → the CSV text of its rows (header without the cell column), in the order of
    their first row; ValueError for an empty id or a header without the column."""
    header, rows = read_table(path)
    column = header.index(CELL_COLUMN)
    cells: dict = {}
    for number, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise ValueError(f"data: {path}: row {number} has {len(row)} values for "
                             f"{len(header)} columns")
        cell = row[column].strip()
        if not cell:
            raise ValueError(f"data: {path}: row {number} has an empty {CELL_COLUMN}")
        cells.setdefault(cell, []).append([v for k, v in enumerate(row) if k != column])
    if not cells:
        raise ValueError(f"data: {path} has no rows")
    names = [h for k, h in enumerate(header) if k != column]
    return {cell: _csv_text(names, rows) for cell, rows in cells.items()}


def _csv_text(header, rows) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows([header, *rows])
    return buffer.getvalue()


def _folder(out: Path, model: str, models) -> Path:
    """Where `model`'s outputs go: DIR for the first of `models`, DIR/<model> for the other."""
    return out if model == models[0] else out / model


def prepare(path, out, parameters, *, bounds=None, config=None, models=("full", "simplified"),
            cell_size: str = "measured", method: str = "differences") -> list:
    """The task of every cell and model (a dict: ``cell``, ``safe``, ``model``, ``data`` (its
    CSV, written), ``parameters``, ``bounds``, ``config``, ``cell_size``, ``method``, ``cache``,
    ``identity``, ``json``), every cell checked first (module docstring). `method`: the full
    model's (:data:`~rbc_ngs.inverse.cli.METHODS`; ``sensitivities`` keeps no run cache)."""
    out = Path(out)
    base = configuration.normalise(dict(config or {}), "electrodeform")
    settings = configuration.make_settings("electrodeform", base)
    make_parameters("electrodeform", parameters, settings.membrane, settings.electrical, bounds)
    tasks, seen = [], {}
    for cell, text in split_cells(path).items():
        safe = safe_name(cell)
        if safe in seen:
            raise ValueError(f"data: cells {seen[safe]!r} and {cell!r} have one file name {safe!r}")
        seen[safe] = cell
        data = out / "cells" / f"{safe}.csv"
        data.parent.mkdir(parents=True, exist_ok=True)
        data.write_text(text)
        try:
            measurement = read_data(data, "electrodeform")
            if measurement.reference is None:
                raise ValueError("it has no reference row (voltage_V = 0), from which its "
                                 "diameters' changes and its size are taken")
            check_observations(measurement.observations.size, len(parameters))
            size_cell(measurement, copy.deepcopy(base), cell_size)
        except ValueError as exc:
            raise ValueError(f"data: cell {cell!r}: {str(exc).removeprefix('data: ')}") from None
        for model in models:
            folder = _folder(out, model, models)
            task = {"cell": cell, "safe": safe, "model": model, "data": str(data),
                    "parameters": list(parameters), "bounds": dict(bounds or {}),
                    "config": base, "cell_size": cell_size, "method": method,
                    "cache": (str(out / "caches" / safe)
                              if model == "full" and method == "differences" else None)}
            # the method is part of a fit's identity once it is not the first one there was
            keys = ("model", "parameters", "bounds", "config", "cell_size") + (
                ("method",) if method != "differences" and model == "full" else ())
            task["identity"] = identity(__version__, plain({k: task[k] for k in keys}), text)
            task["json"] = str(folder / "cells" / f"{safe}.json")
            tasks.append(task)
    return tasks


def fit_cell(experiment: str, task: dict) -> dict:
    """One cell's fit (the runner of its task, :func:`~rbc_ngs.study.points.run_point`): the full model
    (:func:`~rbc_ngs.inverse.cli.run_fit`, its runs cached, serial) or the simplified analysis
    (:func:`~rbc_ngs.inverse.forwards.simplified_eds.fit_spectrum`, the ellipsoid of the cell's
    size); the fit's JSON with the cell's ``cell``, ``model`` and ``identity``."""
    from .forwards.simplified_eds import fit_spectrum

    if task["model"] == "full":
        result = run_fit(experiment, task["data"], task["parameters"], bounds=task["bounds"],
                         config=task["config"], cache=task["cache"], profile=False,
                         cell_size=task["cell_size"],
                         method=task["method"]).to_dict()
    else:
        base = configuration.normalise(task["config"], experiment)
        source = size_cell(read_data(task["data"], experiment), base, task["cell_size"])
        settings = configuration.make_settings(experiment, base)
        result = fit_spectrum(task["data"], settings.gap, task["parameters"], settings.membrane,
                              settings.electrical, semi_axes=settings.cell.half_extents,
                              bounds=task["bounds"])
        result["cell_size"] = size_record(settings.cell, source)
    return result | {k: task[k] for k in ("cell", "model", "identity")}


def _finished(task: dict) -> dict | None:
    """The stored fit JSON of `task` if it has the task's identity (a resume skips it)."""
    import json

    try:
        result = json.loads(Path(task["json"]).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return result if isinstance(result, dict) and result.get("identity") == task["identity"] \
        else None


@contextlib.contextmanager
def _client(client, scheduler, workers):
    """`client`, else a client of the scheduler at `scheduler`, else of a LocalCluster of
    `workers` processes (one thread each) started and closed here."""
    if client is not None:
        yield client
        return
    from distributed import Client

    from ..study import local_cluster

    if scheduler is not None:
        with Client(scheduler) as connected:
            yield connected
        return
    with local_cluster(workers or 1, 1) as cluster, Client(cluster) as connected:
        yield connected


def _collect(client, tasks, records: dict, progress: bool) -> None:
    """Run `tasks` on `client`; each finished cell's fit JSON is written as it completes
    (failed: its error in the record) and put into `records` (task index → record)."""
    from distributed import as_completed

    from ..io import write_json
    from ..study import run_point

    futures = {client.submit(run_point, "electrodeform", task, runner=fit_cell, pure=False,
                             key=f"fit-{task['model']}-{task['safe']}-{task['identity'][:12]}"):
               i for i, task in tasks.items()}
    for done, future in enumerate(as_completed(futures), start=1):
        i, task = futures[future], tasks[futures[future]]
        try:
            record = future.result()
        except Exception as exc:  # the task itself was lost (e.g. its worker died)
            record = {"status": "failed", "error": f"{type(exc).__name__}: {exc}",
                      "seconds": math.nan, "result": None}
        if record["status"] == "ok":
            record["result"]["task_seconds"] = record["seconds"]
            write_json(task["json"], record["result"])
        records[i] = record
        if progress:
            print(f"fit: cell {task['cell']} ({task['model']}) {record['status']} in "
                  f"{record['seconds']:.1f} s ({done}/{len(tasks)})", file=sys.stderr, flush=True)
        future.release()


def run_sample(path, parameters, *, out, bounds=None, config=None, model: str = "full",
               cell_size: str = "measured", client=None, workers: int | None = None,
               scheduler: str | None = None, progress: bool = False,
               figures: bool = True, method: str = "differences") -> dict:
    """Fit every cell of the sample CSV `path` (module docstring) and estimate the population:
    the outputs in `out`; returns the sample's result (``kind`` ``"sample"``, per model its
    ``population`` and ``cells`` table, the counts and the wall time). `model`: ``full`` (with
    the simplified analysis side by side) or ``simplified``; `client`, `scheduler`, `workers`:
    where the tasks run (:func:`_client`); `figures`: False writes the tables and JSON only;
    `method`: the full model's (:func:`prepare`)."""
    from .population import from_fits

    if model not in MODELS:
        raise ValueError(f"--model must be one of {', '.join(MODELS)}, got {model!r}")
    start = time.perf_counter()
    models = MODELS if model == "full" else ("simplified",)
    out = Path(out)
    tasks = prepare(path, out, parameters, bounds=bounds, config=config, models=models,
                    cell_size=cell_size, method=method)
    records = {}
    for i, task in enumerate(tasks):
        result = _finished(task)
        if result is not None:
            records[i] = {"status": "ok", "error": "", "seconds": result.get("task_seconds"),
                          "result": result, "resumed": True}
    todo = {i: t for i, t in enumerate(tasks) if i not in records}
    try:
        if todo:
            with _client(client, scheduler, workers) as connected:
                _collect(connected, todo, records, progress)
    except KeyboardInterrupt as exc:
        done = sum(r["status"] == "ok" for r in records.values())
        exc.add_note(f"interrupted: {done} of {len(tasks)} cell fits finished, kept in "
                     f"{out / 'cells'}; run again with the same --out to resume")
        raise
    outcome = {"kind": "sample", "out": str(out), "parameters": list(parameters),
               "models": {}, "resumed": len(tasks) - len(todo)}
    for m in models:
        chosen = [(t, records[i]) for i, t in enumerate(tasks) if t["model"] == m]
        rows = cells_table(chosen, parameters)
        fits = [r["result"] if r["status"] == "ok" else None for _, r in chosen]
        population = from_fits(fits, parameters) | {"model": m, "cells": [t["cell"] for t, _ in
                                                                         chosen]}
        write_sample(_folder(out, m, models), rows, population, chosen, figures)
        outcome["models"][m] = {"population": population, "cells": rows}
    outcome["wall_time_s"] = time.perf_counter() - start
    return outcome


def _cell_row(task: dict, record: dict, parameters) -> dict:
    """The row of cells.csv of one cell's `record` (module docstring)."""
    result = record["result"] if record["status"] == "ok" else None
    row = {"cell": task["cell"], "status": record["status"], "error": record["error"],
           "model": task["model"]}
    for name in parameters:
        est = None if result is None else result["estimates"][name]
        se = None if result is None else result["standard_errors"][name]
        ci = None if result is None else result["confidence_intervals_95"][name]
        row |= {name: est, f"{name}_se": se, f"{name}_ci95_lo": None if ci is None else ci[0],
                f"{name}_ci95_hi": None if ci is None else ci[1]}
    keys = ("chi2", "reduced_chi2", "p_value", "converged")
    row |= {k: None if result is None else result[k] for k in keys}
    row |= {"criterion": None if result is None else result["convergence"]["criterion"],
            "method": None if result is None else result["jacobian"],
            "runs": None if result is None else result["forward_solves"],
            "runs_from_cache": None if result is None else result["forward_runs_from_cache"],
            "fit_wall_s": None if result is None else result["wall_time_s"],
            "task_wall_s": record["seconds"],
            "radius_m": None if result is None else result["cell_size"]["radius_m"]}
    return row


def cells_table(chosen, parameters) -> list:
    """One row per cell (``cells.csv``) of the (task, record) pairs `chosen`: its estimates,
    standard errors and 95 % intervals (SI), χ², reduced χ², p-value, convergence, status and
    error, the Jacobian's method, the coupled runs (made, from the cache), the fit's and the
    task's wall time, the model cell's radius."""
    return [_cell_row(task, record, parameters) for task, record in chosen]


def write_sample(folder: Path, rows: list, population: dict, chosen,
                 figures: bool = True) -> None:
    """``cells.csv``, ``population.json`` and (`figures`) each cell's ``fit.png``/``fit.csv``
    and the figures of one model's sample in `folder`."""
    from ..io import write_json
    from ..plot import plot_sample_estimates, plot_sample_population
    from .report import write_outputs

    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "cells.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows([{k: "" if v is None else v for k, v in row.items()} for row in rows])
    write_json(folder / "population.json", population)
    if not figures:
        return
    for task, record in chosen:
        if record["status"] == "ok" and not record.get("resumed"):
            write_outputs(record["result"], folder / "cells" / task["safe"])
    (folder / "figures").mkdir(exist_ok=True)
    plot_sample_estimates(rows, population, folder / "figures" / "estimates.png")
    plot_sample_population(rows, population, folder / "figures" / "population.png")


def sample_summary(result: dict) -> str:
    """The printed summary of a sample (:func:`run_sample`): per model the cells fitted and
    failed, the wall times, the population's mean and SD with their intervals; the simplified
    analysis' population mean relative to the full model's."""
    lines = [f"fit of a sample ({result['out']}): {result['wall_time_s']:.1f} s, "
             f"{result['resumed']} cell fits resumed"]
    for model, part in result["models"].items():
        pop, rows = part["population"], part["cells"]
        seconds = sorted(r["task_wall_s"] for r in rows if r["status"] == "ok"
                         and r["task_wall_s"] is not None)
        median = f", median {seconds[len(seconds) // 2]:.1f} s a cell" if seconds else ""
        lines.append(f"  {model} model: {pop['n_cells']} cells in the population, "
                     f"{pop['n_failed']} failed or unconverged{median}")
        lines += [f"    failed: {r['cell']}: {r['error'] or 'not converged'}" for r in rows
                  if r["status"] != "ok" or not r["converged"]][:10]
        if "mean" not in pop:
            lines.append(f"    {pop['note']}")
            continue
        for name in pop["mean"]:
            lo, hi = pop["mean_ci95"][name]
            slo, shi = pop["sd_ci95"][name]
            lines.append(f"    {name:22s} mean {pop['mean'][name]:.4g} [{lo:.4g}, {hi:.4g}]  "
                         f"SD {pop['sd'][name]:.3g} [{slo:.3g}, {shi:.3g}]")
    full, simple = (result["models"].get(m, {}).get("population", {}) for m in MODELS)
    if "mean" in full and "mean" in simple:
        lines.append("  simplified / full population mean − 1: " + ", ".join(
            f"{n} {simple['mean'][n] / full['mean'][n] - 1:+.1%}" for n in full["mean"]
            if n in simple["mean"]))
    return "\n".join(lines)


def run_from_arguments(args) -> dict:
    """``rbc-ngs fit``: a sample of cells (data with a :data:`CELL_COLUMN`) by
    :func:`run_sample`, else one cell's fit (:func:`rbc_ngs.inverse.cli.run_from_arguments`)."""
    if not is_sample(args.data):
        return run_one(args)
    if args.experiment != "electrodeform":
        raise ValueError(f"data: a {CELL_COLUMN!r} column (a sample of cells) is read by "
                         "electrodeform fits")
    config, workers = fit_config(args)
    if getattr(args, "out", None) is None:
        raise ValueError(f"--out DIR is needed for a sample of cells (a {CELL_COLUMN!r} column): "
                         "the cells' fits, cells.csv and population.json go there")
    if getattr(args, "cache", None) is not None:
        raise ValueError("--cache: a sample keeps each cell's runs in OUT/caches/<cell>")
    if workers is not None and getattr(args, "scheduler", None) is not None:
        raise ValueError("give --workers (a LocalCluster) or --scheduler, not both")
    return run_sample(args.data, args.parameters, out=args.out,
                      bounds=parse_bounds(getattr(args, "bounds", None)), config=config,
                      model=getattr(args, "model", None) or "full",
                      cell_size=getattr(args, "cell_size", None) or "measured",
                      workers=workers, scheduler=getattr(args, "scheduler", None),
                      progress=getattr(args, "progress", True),
                      method=getattr(args, "method", None) or "differences")


def summary(result: dict) -> str:
    """The printed summary of ``rbc-ngs fit``: of a sample of cells (:func:`sample_summary`)
    or of one fit (``rbc_ngs.inverse.report.summary``)."""
    return sample_summary(result) if result.get("kind") == "sample" else fit_summary(result)
