"""A synthetic sample of cells anyone can rerun (issue 30): N cells drawn from stated population
distributions, each one's 34 kV/m spectrum made by a model with σ = 0.05 µm noise, the sample
fitted by ``rbc-ngs fit electrodeform --data CELLS.csv`` (a ``cell`` column) on 2 workers, and
the population estimates checked against the drawn truths.

    PYTHONPATH=. python -m benchmarks.fits.eds_sample [--cells 24] [--quick] [--external K]
        [--out DIR]

The population (:data:`POPULATION`, normal in SI): radius 3.9 ± 0.15 µm, ε_mem 4.5 ± 0.5
(C = ε₀ ε_mem/d, d = 4.5 nm), µ0 2.5 ± 0.2 µN/m, σ_cell 0.65 ± 0.08 S/m, seed :data:`SEED`;
each cell at the 13 frequencies of ``rbc_ngs/data/studies/eds_34kVm.toml``, 0.68 V over the 20 µm
gap, a zero-field reference row of diameter 2R, noise σ = 0.05 µm on every diameter (error
columns of 0.05 µm).

- Full run: the spectra by the full coupled model (coarse, ``coupling = newton``, ``steps = 2``,
  the cell's own radius; one coupled run per cell and frequency, as
  :class:`rbc_ngs.inverse.ElectrodeformForward` runs them at the truth; kept per cell in
  ``spectra/``, made on ``--workers`` processes), the sample fitted by the full model with
  ``--method sensitivities`` and the simplified analysis side by side (``--model full``).
- ``--quick``: the spectra by the simplified analysis itself (the ellipsoid of each cell's size,
  the axial diameter) and fitted by it (``--model simplified``): the whole path of the sample —
  splitting, tasks on a LocalCluster of 2 workers, per-cell fits, the population estimates, the
  outputs — in minutes, a check of the population statistics where the model is right.

Checked (the issue's acceptance): every fit converged; the mean of the drawn truths of each
parameter inside ``mean_ci95``, their sample SD inside ``sd_ci95``; the pooled fraction of the
per-cell, per-parameter 95 % intervals holding their truth (≥ 85 %); total wall time and the
per-cell median; lines on stderr that are not the fit's own (library noise); with
``--external K``, the first K cells' estimates on an external scheduler against the
LocalCluster's. Results: a section
of ``docs/validation/results/eds_fit.md``; the sample's ``cells.csv`` and ``population.json``
beside the script (``eds_sample_<mode>/``).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, Outputs, add_output_options, relative, write_results_section
from benchmarks.fits.eds_fit import (CLI_SETS, CONFIG, NOISE, NAMES, THICKNESS, VOLTAGE,
                                     frequencies, truth_runs)

#: Mean and SD (SI) of each drawn quantity; ε_mem is drawn and C = ε₀ ε_mem/d made of it.
POPULATION = {"radius": (3.9e-6, 0.15e-6), "membrane_permittivity": (4.5, 0.5),
              "shear_modulus": (2.5e-6, 0.2e-6), "sigma_cell": (0.65, 0.08)}
SEED = 30
GAP = 20e-6


def draw(cells: int, seed: int = SEED) -> list:
    """The cells' truths: radius, C, µ0, σ_cell (SI)."""
    from rbc_ngs.params import VACUUM_PERMITTIVITY

    rng = np.random.default_rng(seed)
    values = {k: rng.normal(m, s, cells) for k, (m, s) in POPULATION.items()}
    return [{"cell": f"cell-{i + 1:02d}", "radius": values["radius"][i],
             "membrane_capacitance": values["membrane_permittivity"][i] * VACUUM_PERMITTIVITY
             / THICKNESS, "shear_modulus": values["shear_modulus"][i],
             "sigma_cell": values["sigma_cell"][i]} for i in range(cells)]


def simplified_spectrum(truth: dict, f) -> dict:
    """The simplified analysis' axial diameters (m) at the frequencies `f` (quick mode)."""
    from rbc_ngs.geometry import CellShape
    from rbc_ngs.inverse.forwards.simplified_eds import diameter_changes
    from rbc_ngs.params import ElectricalParameters

    electrical = ElectricalParameters(membrane_capacitance=truth["membrane_capacitance"],
                                      sigma_cell=truth["sigma_cell"])
    change = diameter_changes(f, np.full(f.size, VOLTAGE), truth["shear_modulus"], electrical,
                              GAP, CellShape(radius=truth["radius"]).half_extents)
    return {"axial": 2 * truth["radius"] + change["axial"]}


def full_spectrum(truth: dict, f) -> dict:
    """The full coupled model's axial and transverse diameters (m) at the frequencies `f`
    (those of :func:`~benchmarks.fits.eds_fit.frequencies`)."""
    runs = truth_runs(truth, dict(CONFIG, cell={"radius": truth["radius"]}))
    steps = [next(s for s in r["steps"] if np.isclose(s["voltage_V"], VOLTAGE)) for r in runs]
    reference = runs[0]["reference_diameters_m"]
    return {"axial": np.array([s["axial_m"] for s in steps]),
            "transverse": np.array([s["transverse_m"] for s in steps]),
            "reference": {"axial": reference[0], "transverse": reference[1]}}


def spectra(truths: list, quick: bool, folder, workers: int) -> list:
    """Each cell's noise-free spectrum: the simplified model's, or the full model's kept in
    `folder` (``spectra/<cell>.json``, made on `workers` processes; a stopped run resumes)."""
    f = frequencies()
    if quick:
        return [simplified_spectrum(truth, f) for truth in truths]
    from concurrent.futures import ProcessPoolExecutor

    from rbc_ngs.io import write_json

    paths = [folder / "spectra" / f"{t['cell']}.json" for t in truths]
    todo = [k for k, p in enumerate(paths) if not p.exists()]
    with ProcessPoolExecutor(workers) as pool:
        for k, spectrum in zip(todo, pool.map(full_spectrum, [truths[k] for k in todo],
                                              [f] * len(todo))):
            write_json(paths[k], spectrum)
            print(f"spectrum of {truths[k]['cell']} made", file=sys.stderr, flush=True)
    out = []
    for p in paths:
        stored = json.loads(p.read_text())
        out.append({k: np.asarray(v) if k != "reference" else v for k, v in stored.items()})
    return out


def write_sample(path, truths: list, quick: bool, made: list) -> None:
    """The sample CSV: per cell its reference row (2R measured with noise, or the model's own
    reference diameters) and its spectrum `made` (:func:`spectra`), noisy."""
    f = frequencies()
    rng = np.random.default_rng(SEED + 1)
    names = ["axial"] if quick else ["axial", "transverse"]
    header = ["cell", "frequency_Hz", "voltage_V"] + [c for n in names for c in
                                                      (f"{n}_um", f"{n}_err_um")]
    rows = []
    for truth, spectrum in zip(truths, made):
        reference = spectrum.get("reference", {n: 2 * truth["radius"] for n in names})
        for fk, v, values in [(f[0], 0.0, {n: reference[n] for n in names})] + [
                (fk, VOLTAGE, {n: spectrum[n][k] for n in names}) for k, fk in enumerate(f)]:
            rows.append([truth["cell"], f"{fk:.6g}", f"{v:g}"] + [
                x for n in names for x in (f"{(values[n] + rng.normal(0, NOISE)) * 1e6:.6f}",
                                           f"{NOISE * 1e6:g}")])
    with open(path, "w", newline="") as handle:
        handle.write(f"# Synthetic sample (benchmarks/fits/eds_sample.py): {len(truths)} cells "
                     f"from {POPULATION}, seed {SEED}; {'simplified' if quick else 'full'} model, "
                     f"noise σ = {NOISE * 1e6:g} µm\n")
        csv.writer(handle, lineterminator="\n").writerows([header, *rows])


def fit_sample(data, out, quick: bool, workers: int = 2, scheduler: str | None = None) -> tuple:
    """``rbc-ngs fit electrodeform`` of the sample on `workers` processes (or on the running
    Dask `scheduler`): (seconds, stdout, the stderr lines that are not the fit's own)."""
    command = [sys.executable, "-m", "rbc_ngs.cli", "fit", "electrodeform", "--data",
               relative(data), "--parameters", *NAMES, *CLI_SETS,
               *(["--scheduler", scheduler] if scheduler else ["--workers", str(workers)]),
               "--model", "simplified" if quick else "full", "--out", relative(out)]
    if not quick:   # the full model by warm starts and sensitivities (eds_fit_sensitivities)
        command += ["--method", "sensitivities"]
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"fit failed ({done.returncode}): {done.stderr.strip()[-2000:]}")
    noise = [line for line in done.stderr.splitlines()
             if line.strip() and not line.startswith(("fit:", "rbc-ngs:"))]
    return seconds, done.stdout, noise


def _estimates(out) -> dict:
    return {p.stem: json.loads(p.read_text())["estimates"]
            for p in sorted((out / "cells").glob("*.json"))}


def external_check(data, folder, cells: int, quick: bool, workers: int) -> dict:
    """The first `cells` cells of the sample `data` fitted again on an external Dask scheduler
    with separately started workers (``dask scheduler``, ``dask worker``; one thread each, as
    the LocalCluster's), their per-cell estimates against those of the LocalCluster fit in
    ``folder/fit``: the largest relative difference."""
    import os

    lines = data.read_text().splitlines(keepends=True)
    chosen = sorted({line.split(",")[0] for line in lines[2:]})[:cells]
    subset = folder / "external" / "cells_data.csv"
    subset.parent.mkdir(parents=True, exist_ok=True)
    subset.write_text("".join(lines[:2] + [line for line in lines[2:]
                                           if line.split(",")[0] in chosen]))
    env = dict(os.environ, PYTHONPATH=str(ROOT), **{name: "1" for name in (
        "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_NUM_THREADS")})
    dask = [str(Path(sys.executable).parent / "dask")]
    file = folder / "external" / "scheduler.json"
    file.unlink(missing_ok=True)
    quiet = dict(env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    processes = [subprocess.Popen(dask + ["scheduler", "--scheduler-file", str(file), "--port",
                                          "0", "--no-dashboard"], **quiet)]
    try:
        while not file.exists():
            time.sleep(0.2)
        address = json.loads(file.read_text())["address"]
        processes.append(subprocess.Popen(dask + ["worker", address, "--nworkers", str(workers),
                                                  "--nthreads", "1", "--no-dashboard"], **quiet))
        seconds, _, noise = fit_sample(subset, folder / "external" / "fit", quick,
                                       scheduler=address)
    finally:
        for process in reversed(processes):
            process.terminate()
            process.wait(timeout=60)
    local, external = _estimates(folder / "fit"), _estimates(folder / "external" / "fit")
    difference = max(abs(external[c][n] / local[c][n] - 1) for c in external for n in NAMES)
    return {"cells": sorted(external), "seconds": seconds, "largest_relative_difference":
            difference, "noise": noise}


def check(truths: list, folder) -> dict:
    """The acceptance numbers of the sample in `folder` (a model's cells.csv, population.json)."""
    population = json.loads((folder / "population.json").read_text())
    with open(folder / "cells.csv", newline="") as handle:
        rows = {r["cell"]: r for r in csv.DictReader(handle)}
    out = {"n_cells": population["n_cells"], "n_failed": population["n_failed"],
           "converged": sum(r["converged"] == "True" for r in rows.values()), "parameters": {}}
    held = []
    for name in NAMES:
        values = np.array([t[name] for t in truths])
        mean, sd = float(values.mean()), float(values.std(ddof=1))
        lo, hi = population["mean_ci95"][name]
        slo, shi = population["sd_ci95"][name]
        out["parameters"][name] = {
            "truth_mean": mean, "mean": population["mean"][name], "mean_ci95": [lo, hi],
            "mean_inside": lo <= mean <= hi, "truth_sd": sd, "sd": population["sd"][name],
            "sd_ci95": [slo, shi], "sd_inside": slo <= sd <= shi}
        for t in truths:
            r = rows[t["cell"]]
            if r["status"] == "ok":
                held.append(float(r[f"{name}_ci95_lo"]) <= t[name] <= float(r[f"{name}_ci95_hi"]))
    seconds = sorted(float(r["task_wall_s"]) for r in rows.values() if r["status"] == "ok")
    out["pooled_cell_coverage"] = float(np.mean(held))
    out["median_cell_s"] = seconds[len(seconds) // 2]
    return out


def report(result: dict) -> list:
    mode = "quick (simplified model makes and fits the spectra)" if result["quick"] else \
        "full (the coupled model makes the spectra and fits them)"
    c = result["check"]
    lines = ["## A synthetic sample of cells", "",
             f"`python -m benchmarks.fits.eds_sample --cells {result['cells']}"
             + (" --quick" if result["quick"] else "") + f"`, {mode}: {result['cells']} cells "
             f"from {POPULATION} (SI, normal; seed {SEED}), 13 frequencies at 0.68 V, σ = 0.05 µm, "
             f"fitted on {result['workers']} worker(s) in {result['seconds']:.0f} s (process wall time; median "
             f"{c['median_cell_s']:.1f} s a cell); {c['converged']} of {result['cells']} fits "
             f"converged, {c['n_failed']} failed; pooled per-cell 95 % intervals holding their "
             f"truth: {c['pooled_cell_coverage']:.1%}; lines of library output on stderr: "
             f"{len(result['noise'])}.", "",
             "| parameter | mean of the truths | population mean [95 %] | inside | SD of the truths "
             "| population SD [95 %] | inside |", "|---|---|---|---|---|---|---|"]
    for name, p in c["parameters"].items():
        lines.append(f"| {name} | {p['truth_mean']:.4g} | {p['mean']:.4g} [{p['mean_ci95'][0]:.4g}, "
                     f"{p['mean_ci95'][1]:.4g}] | {'yes' if p['mean_inside'] else '**no**'} | "
                     f"{p['truth_sd']:.3g} | {p['sd']:.3g} [{p['sd_ci95'][0]:.3g}, "
                     f"{p['sd_ci95'][1]:.3g}] | {'yes' if p['sd_inside'] else '**no**'} |")
    if "external" in result:
        e = result["external"]
        lines += ["", f"`--external {len(e['cells'])}`: the cells {', '.join(e['cells'])} fitted "
                  f"again on an external scheduler (`dask scheduler`, `dask worker --nworkers "
                  f"{result['workers']} --nthreads 1`) in {e['seconds']:.0f} s: largest relative "
                  f"difference of a per-cell estimate from the LocalCluster's "
                  f"{e['largest_relative_difference']:.1e}; lines of library output on stderr: "
                  f"{len(e['noise'])}."]
    return lines + [""]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=24)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--external", type=int, default=0, metavar="K",
                        help="then fit the first K cells again on an external Dask scheduler")
    add_output_options(parser, "the simplified model makes and fits the spectra")
    args = parser.parse_args(argv)
    outputs = Outputs(__file__, args.out)
    folder = outputs.data(f"eds_sample_{'quick' if args.quick else 'full'}")
    folder.mkdir(parents=True, exist_ok=True)
    truths = draw(args.cells)
    data = folder / "cells_data.csv"
    if not data.exists():
        write_sample(data, truths, args.quick, spectra(truths, args.quick, folder, args.workers))
    seconds, stdout, noise = fit_sample(data, folder / "fit", args.quick, args.workers)
    print(stdout)
    result = {"cells": args.cells, "quick": args.quick, "workers": args.workers,
              "seconds": seconds, "noise": noise,
              "truths": truths, "check": check(truths, folder / "fit")}
    if args.external:
        result["external"] = external_check(data, folder, args.external, args.quick,
                                            args.workers)
    (folder / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = report(result)
    print("\n".join(lines))
    write_results_section(outputs.page("eds_fit"), lines)
    if not all(math.isfinite(p["mean"]) for p in result["check"]["parameters"].values()):
        raise SystemExit("population estimates are not finite")


if __name__ == "__main__":
    main()
