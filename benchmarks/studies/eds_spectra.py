"""The shipped electro-deformation spectra: run them (``--run``) and report their convergence,
cost and crossovers.

Studies (rbc_ngs/data/studies/): ``eds.toml`` (2.5 V, 13 frequencies 100 kHz–15 MHz; also at
medium, ``eds_medium``),
``eds_34kVm.toml`` (34 kV/m = 0.68 V, the same frequencies × three medium conductivities) and
``assay.toml`` (voltage × medium conductivity at 500 kHz), all at coarse with the coupled Newton
solve. Each is run by ``rbc-ngs study FILE --out benchmarks/studies/study_runs/NAME --workers 1`` (with
``--run``; an existing folder is resumed). Reported per study: the points that converged, the
slowest point against the one nearest 500 kHz, the mean coupled iterations (Newton corrections)
per potential step over the study, and, per medium, the first crossover of the signed half-cell
force (interpolated in log f, ``rbc_ngs.study.crossovers``) against the single-shell estimate
f_c = √2 σ_medium / (2π r C_m), r the cell radius (eq. 58's R) — the sphere's first crossover.

Usage: python -m benchmarks.studies.eds_spectra [--run] [--quick] [--out DIR]

Writes docs/validation/results/eds.md (or DIR/eds.md; with ``--run`` the runs go to
DIR/study_runs/). ``--quick``: runs a study of two frequencies at one medium (the 34 kV/m base)
into DIR and reports it alone (a smoke run).
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT as REPOSITORY
from benchmarks.common import Outputs, add_output_options

ROOT = Path(__file__).resolve().parent
RUNS = ROOT / "study_runs"  # where the studies are (run): main sets it (--out)
SHIPPED = REPOSITORY / "rbc_ngs" / "data" / "studies"
# name → (shipped study, its resolution here): eds_medium is eds.toml at medium
STUDIES = {"eds": ("eds", "coarse"), "eds_medium": ("eds", "medium"),
           "eds_34kVm": ("eds_34kVm", "coarse"), "assay": ("assay", "coarse")}
#: --quick: the grid that replaces that of eds_34kVm.toml
QUICK_GRID = "[grid]\nfrequency = [5e5, 2e6]\nelectrical.sigma_medium = [0.05]\n"


def run(name: str, quick: bool = False) -> None:
    source, resolution = STUDIES[name]
    text = (SHIPPED / f"{source}.toml").read_text()
    if quick:
        text = text.split("[grid]")[0] + QUICK_GRID
    with tempfile.TemporaryDirectory() as folder:
        study = Path(folder) / f"{name}.toml"
        study.write_text(text.replace('resolution = "coarse"', f'resolution = "{resolution}"'))
        subprocess.run([sys.executable, "-m", "rbc_ngs.cli", "study", str(study), "--out",
                        str(RUNS / name), "--workers", "1", "--no-progress"],
                       check=False)


def records(name: str) -> list:
    return [json.loads(p.read_text())
            for p in sorted((RUNS / name / "points").glob("*.json"))]


def cost_lines(name: str, points: list) -> list:
    ok = [r for r in points if r["status"] == "ok"]
    lines = [f"- `{name}`: {len(ok)} of {len(points)} points converged"]
    lines += [f"  - failed {r['coords']}: {r['error'][:600]}" for r in points
              if r["status"] != "ok"]
    if not ok:
        return lines
    iterations = [s["fixed_point_iterations"] for r in ok for s in r["result"]["steps"]]
    slowest = max(ok, key=lambda r: r["seconds"])
    line = (f"  - mean coupled iterations per potential step {np.mean(iterations):.2f} "
            f"({len(iterations)} steps); slowest point {slowest['seconds']:.1f} s "
            f"({slowest['coords']})")
    if "frequency" in slowest["coords"]:  # against the point nearest 500 kHz of its medium
        alike = [r for r in ok if {k: v for k, v in r["coords"].items() if k != "frequency"}
                 == {k: v for k, v in slowest["coords"].items() if k != "frequency"}]
        reference = min(alike, key=lambda r: abs(math.log(r["coords"]["frequency"] / 5e5)))
        line += (f", the point nearest 500 kHz {reference['seconds']:.1f} s "
                 f"({reference['coords']}): ratio {slowest['seconds'] / reference['seconds']:.2f}")
    lines.append(line)
    stability = [s["coupled_stability"] for r in ok for s in r["result"]["steps"]
                 if s.get("coupled_stability") is not None]
    if stability:
        lines.append(f"  - coupled stability (smallest Re λ(I − K⁻¹L) of each step's last "
                     f"correction): min {min(stability):.3g}, "
                     f"{sum(v < 0 for v in stability)} of {len(stability)} below zero")
    return lines


def crossover_lines(name: str) -> list:
    import xarray as xr

    from rbc_ngs import study
    from rbc_ngs.geometry import CellShape
    from rbc_ngs.params import ElectricalParameters

    path = RUNS / name / "study.nc"
    if not path.exists():
        return []
    ds = xr.open_dataset(path, engine="h5netcdf")
    if "frequency" not in ds.dims:
        return []
    f = ds["frequency"].values
    media = ds["electrical.sigma_medium"].values if "electrical.sigma_medium" in ds.dims else [None]
    lines = ["", f"| {name}: σ_medium (S/m) | first crossover of F½,x, FEM (kHz) | "
                 "single-shell estimate (kHz) | deformation index at the lowest / highest "
                 "frequency |", "|---|---|---|---|"]
    radius = CellShape().radius
    for sigma in media:
        point = {} if sigma is None else {"electrical.sigma_medium": sigma}
        force = ds["half_force_x_N"].sel(point).values
        done = np.isfinite(force)  # a failed point is left out, its neighbours joined
        fem = study.crossovers(force[done], f[done])
        sigma_m = ElectricalParameters().sigma_medium if sigma is None else float(sigma)
        estimate = math.sqrt(2) * sigma_m / (2 * math.pi * radius *
                                             ElectricalParameters().membrane_capacitance)
        index = ds["deformation_index"].sel(point).values
        lines.append(f"| {sigma_m:g} | {', '.join(f'{c / 1e3:.0f}' for c in fem) or 'none'} | "
                     f"{estimate / 1e3:.0f} | {index[0]:+.4f} / {index[-1]:+.4f} |")
    return lines


def main(argv=None) -> None:
    global RUNS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", action="store_true", help="run (or resume) the studies first")
    add_output_options(parser, "a study of two frequencies at one medium, run and reported")
    args = parser.parse_args(argv)
    out = Outputs(__file__, args.out)
    if args.run or args.quick:
        RUNS = out.data("study_runs")
    studies = {"eds_34kVm": STUDIES["eds_34kVm"]} if args.quick else STUDIES
    lines = ["# Electro-deformation spectra (benchmarks/studies/eds_spectra.py)", "",
             "`python -m benchmarks.studies.eds_spectra --run` (coarse, coupled Newton, one worker)", ""]
    for name in studies:
        if args.run or args.quick:
            run(name, args.quick)
        points = records(name)
        if points:
            lines += cost_lines(name, points) + crossover_lines(name) + [""]
    text = "\n".join(lines)
    print(text)
    out.page("eds").write_text(text + "\n")


if __name__ == "__main__":
    main()
