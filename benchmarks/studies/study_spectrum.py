"""The shipped ellipsoid spectrum (rbc_ngs/data/studies/ellipsoid_spectrum.toml) against Appendix B.

Reads DIR/study.nc of ``rbc-ngs study rbc_ngs/data/studies/ellipsoid_spectrum.toml --out DIR``
(``--run``: runs it first, one worker) and prints, per medium conductivity: the largest relative difference of the FEM half force from the
Appendix B one (over every frequency, and over those where |F| > 1 % of its largest value: at the
crossover the force vanishes and a relative difference says nothing), and the first crossover
frequency — interpolated in log f on the grid for the FEM and for the Appendix B forces, the exact
root of the Appendix B force, and the single-shell (sphere) estimate √2 σ_medium / (2π r C) with r
the semi-axis along the field.  Usage: python -m benchmarks.studies.study_spectrum [DIR] [--run]
[--quick] [--out DIR2] (DIR default: study_runs/ellipsoid_spectrum beside this file, or under
DIR2; prints. ``--quick``: runs four frequencies around the first crossover at σ_medium
0.05 S/m, at ``coarse``, and reads them: a smoke run)
"""
from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr
from scipy.optimize import brentq

from benchmarks.common import ROOT, Outputs, add_output_options
from rbc_ngs import study
from rbc_ngs.electric.analytic import CoatedEllipsoid
from rbc_ngs.experiments.ellipsoid import PAPER_FIELD, PAPER_SEMI_AXES
from rbc_ngs.params import ElectricalParameters


SHIPPED = ROOT / "rbc_ngs" / "data" / "studies" / "ellipsoid_spectrum.toml"
#: --quick: the study's base and grid
QUICK = ('[base]\nresolution = "coarse"\n\n[grid]\nfrequency = [3.162e4, 4.217e4, 5.623e4, '
         '7.499e4]\nelectrical.sigma_medium = [0.05]\n')


def run(directory: Path, quick: bool) -> None:
    """``rbc-ngs study`` of the shipped spectrum (with `quick`, its small version) into
    `directory` (an existing one is resumed)."""
    text = SHIPPED.read_text()
    if quick:
        text = text.split("[base]")[0] + QUICK
    with tempfile.TemporaryDirectory() as folder:
        spec = Path(folder) / SHIPPED.name
        spec.write_text(text)
        subprocess.run([sys.executable, "-m", "rbc_ngs.cli", "study", str(spec), "--out",
                        str(directory), "--workers", "1", "--no-progress"], check=True)


def analytic_force(log_f: float, sigma: float) -> float:
    params = ElectricalParameters(frequency=10**log_f, sigma_medium=sigma,
                                  electrode_capacitance=math.inf)
    return CoatedEllipsoid(PAPER_SEMI_AXES, PAPER_FIELD, params).half_force()[0]


def main(directory: str) -> int:
    ds = xr.open_dataset(f"{directory}/study.nc", engine="h5netcdf")
    f = ds["frequency"].values
    C = ElectricalParameters().membrane_capacitance
    print(f"{int((ds['status'] == 'ok').sum())} of {ds['status'].size} points ok\n")
    print("| σ_medium (S/m) | max rel. diff. (all f) | max rel. diff. (|F| > 1 % max) | "
          "crossover FEM (kHz) | App. B on grid (kHz) | App. B exact (kHz) | "
          "√2σ/(2π a C) (kHz) | FEM / exact |")
    print("|---|---|---|---|---|---|---|---|")
    for sigma in ds["electrical.sigma_medium"].values:
        point = {"electrical.sigma_medium": sigma, "component": "x"}
        fem = ds["half_force_vector_N"].sel(point).values
        exact = ds["analytic_half_force_vector_N"].sel(point).values
        relative = np.abs(fem / exact - 1.0)
        large = np.abs(exact) > 0.01 * np.abs(exact).max()
        c_fem = study.crossovers(fem, f)[0]
        c_grid = study.crossovers(exact, f)[0]
        c_exact = 10 ** brentq(analytic_force, math.log10(c_grid) - 0.25,
                               math.log10(c_grid) + 0.25, args=(sigma,), xtol=1e-10)
        estimate = math.sqrt(2) * sigma / (2 * math.pi * PAPER_SEMI_AXES[0] * C)
        print(f"| {sigma} | {relative.max():.2e} | {relative[large].max():.2e} | "
              f"{c_fem / 1e3:.2f} | {c_grid / 1e3:.2f} | {c_exact / 1e3:.2f} | "
              f"{estimate / 1e3:.1f} | {c_fem / c_exact:.4f} |")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", nargs="?", type=Path, help="the study's output folder")
    parser.add_argument("--run", action="store_true", help="run (or resume) the study first")
    add_output_options(parser, "four frequencies around the first crossover, one medium, coarse")
    args = parser.parse_args()
    folder = args.directory or Outputs(__file__, args.out).data("study_runs/ellipsoid_spectrum")
    if args.run or args.quick:
        run(folder, args.quick)
    sys.exit(main(str(folder)))
