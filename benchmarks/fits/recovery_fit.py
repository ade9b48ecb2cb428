"""Recovery fit of the membrane viscosity (issue 20): ``rbc-ngs fit tweezers --data RECOVERY.csv
--parameters shear_viscosity`` on synthetic recovery curves. Writes benchmarks/fits/recovery_fit.json
and its section of docs/validation/results/dynamics.md (the other sections are kept).

The cell: `rbc-ngs tweezers` at coarse resolution (Table 3 network, µ0 = 6.254 µN/m), held at
100 pN for 1 s, released for 1 s (BDF2); the truth η_s = 0.2 s · µ0 (t_c = η_s/µ0 = 0.2 s, inside
Hochmuth & Hampel's 0.1–0.3 s; the curve's measured 1/e time is reported beside it). The data:
the unloaded cell at t = 0 (the reference row), the cell at the release (t = 1 s) and 10 times
geometric from 10 ms to 1 s after the release, axial and transverse diameters. Every run, the
data's and the fit's, steps on the same fixed grid (:class:`rbc_ngs.inverse.RecoveryForward`).

- ``truth``: the truth's run; ``noise-free``, ``noisy``: noise-free data without error columns
  (σ estimated), then the same with Gaussian noise σ = 0.05 µm on every diameter (the
  reference row's too; seed 0) and error columns; each from the start η_s = 0.5 µN s/m
  (Hochmuth & Hampel's order of magnitude). No misfit profile.
- ``coverage``: replicates of the noisy fit with the forward map linearised around the truth
  (``Linearised`` of benchmarks/fits/inverse_coverage.py: one run and its finite-difference Jacobian;
  a full refit costs ≈ 10 time-dependent runs), each fitted by ``inverse.fit``; the fraction of
  95 % intervals holding the truth; the real map against the linear one at ±3 se, in σ.
- ``grid``: the truth's curve on the fit's grid against one on a grid with twice the times per
  phase, at the measured times: the time-discretisation error of the fit's forward model
  against σ.

Single-threaded (as benchmarks/dynamics/dynamics.py).

    .venv/bin/python -m benchmarks.fits.recovery_fit [--parts truth noise-free noisy coverage grid]
        [--from-json] [--quick] [--out DIR]

``--quick``: on a coarser membrane (1 µm, contact diameter 2.5 µm), the truth and the
noise-free fit from 1.05 × the truth (a smoke run; the coverage's Linearised is that of
benchmarks/fits/inverse_coverage.py, whose --quick runs it).
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

for _name in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

from benchmarks.common import (Linearised, Outputs, add_output_options, relative,  # noqa: E402
                               write_results_section)
from rbc_ngs import config, inverse  # noqa: E402
from rbc_ngs.experiments import tweezers  # noqa: E402
from rbc_ngs.geometry import diameters  # noqa: E402
from rbc_ngs.io import write_json  # noqa: E402
from rbc_ngs.mechanics.constitutive import small_strain_moduli  # noqa: E402
from rbc_ngs.params import MembraneParameters  # noqa: E402

HERE = Path(__file__).resolve().parent

SETUP = {"resolution": "coarse", "force_max": 100e-12, "loading.kind": "step",
         "loading.hold_s": 1.0, "loading.release_s": 1.0}
MU0 = small_strain_moduli(MembraneParameters())["shear_modulus"]
TC = 0.2
TRUTH = TC * MU0
START = 0.5e-6
SIGMA = 0.05e-6
SEED = 0
TIMES = np.concatenate([[0.0, 1.0], 1.0 + np.geomspace(0.01, 1.0, 10)])
NAMES = ("axial", "transverse")
JSON = HERE / "recovery_fit.json"
DATA = HERE / "recovery_fit_data"
#: --quick: the parts, the start of the fit (× the truth) and the settings over SETUP
QUICK = {"parts": ["truth", "noise-free"], "start": 1.05,
         "setup": {"maxh": 1.0e-6, "contact_diameter": 2.5e-6}}
HEADING = "## Recovery fit of η_s"


def _settings(eta):
    return config.make_settings("tweezers", {**SETUP, "membrane.shear_viscosity": eta})


def truth_curve(points: int = inverse.GRID_POINTS) -> tuple[np.ndarray, dict]:
    """(diameters (rows, 2) m at TIMES, the run's numbers) of the truth on a fixed grid of
    `points` times per phase (the fit's by default)."""
    settings = _settings(TRUTH)
    t0 = time.perf_counter()
    solution = tweezers.simulate(settings, stops=TIMES, grid=settings.loading.grid(points))
    X = solution.surface.vertices
    d = np.array([diameters(X + s.u, (1, 0, 0), (0, 0, 1))[:2] for s in solution.states_at(TIMES)])
    data = solution.to_dict()
    return d, {"seconds": time.perf_counter() - t0, "time_steps": data["time_steps"],
               "newton_iterations": data["newton_iterations"],
               "recovery_time_s": data.get("recovery_time_s")}


def write_data(path: Path, d: np.ndarray, noise: float, errors: bool) -> Path:
    """The recovery CSV: time_s and the diameters (µm, 12 decimals), with noise of σ `noise`
    (seed SEED) on every diameter, and error columns σ = `noise` if `errors`."""
    e = noise * np.random.default_rng(SEED).standard_normal(d.shape)
    head = ",".join(f"{n}_um" + (f",{n}_err_um" if errors else "") for n in NAMES)
    lines = ["# synthetic recovery (benchmarks/fits/recovery_fit.py)", "time_s," + head]
    for t, row in zip(TIMES, d + e):
        lines.append(f"{t:.12g}," + ",".join(f"{v * 1e6:.12f}" + (f",{noise * 1e6:g}" if errors
                                                                   else "") for v in row))
    path.write_text("\n".join(lines) + "\n")
    return path


def _fit(path: Path) -> dict:
    r = inverse.run_fit("tweezers", path, ["shear_viscosity"], profile=False,
                        config={**SETUP, "membrane.shear_viscosity": START}).to_dict()
    keys = ("estimates", "standard_errors", "confidence_intervals_95", "convergence", "chi2",
            "degrees_of_freedom", "reduced_chi2", "p_value", "sigma_estimate_m",
            "forward_solves", "wall_time_s", "converged")
    return {k: r[k] for k in keys}


def truth_part() -> dict:
    """The truth's curve on the fit's grid (the data of both fits)."""
    d, run = truth_curve()
    return run | {"curve_m": d.tolist()}


def fit_part(case: str, results: dict) -> dict:
    """The fit of the `case` data ("noise-free" or "noisy") made from the truth's curve."""
    noise, errors = (0.0, False) if case == "noise-free" else (SIGMA, True)
    folder = DATA
    folder.mkdir(exist_ok=True)
    path = write_data(folder / f"recovery_{case}.csv", np.array(results["truth"]["curve_m"]),
                      noise, errors)
    out = _fit(path) | {"data": relative(path)}
    print(case, out["estimates"], out["confidence_intervals_95"], out["wall_time_s"], flush=True)
    return out


def coverage_part(replicates: int = 1000) -> dict:
    """Coverage of the noisy fit's 95 % interval with the linearised forward map (module
    docstring)."""
    rows = TIMES.size - 1
    template = inverse.Measurement("tweezers", TIMES[1:], None, {n: np.zeros(rows) for n in NAMES},
                                   None, {n: 0.0 for n in NAMES}, None, 1, True)
    settings = _settings(TRUTH)
    true_pars = inverse.make_parameters("tweezers", ["shear_viscosity"], settings.membrane,
                                        inverse.ElectricalParameters())
    x_true = np.array([np.log(TRUTH)])
    t0 = time.perf_counter()
    forward = inverse.RecoveryForward(template, true_pars, settings)
    lin = Linearised(forward, x_true)
    pars = inverse.make_parameters("tweezers", ["shear_viscosity"], _settings(START).membrane,
                                   inverse.ElectricalParameters())
    rng = np.random.default_rng(SEED)
    hits, ses = 0, []
    for _ in range(replicates):
        e = SIGMA * rng.standard_normal((len(NAMES), rows + 1))   # column 0: the reference row
        obs = lin.d.reshape(len(NAMES), rows) + e[:, 1:] - e[:, :1]
        m = inverse.Measurement("tweezers", TIMES[1:], None, dict(zip(NAMES, obs)),
                                {n: np.full(rows, SIGMA) for n in NAMES}, {n: 0.0 for n in NAMES},
                                {n: SIGMA for n in NAMES}, 1, True)
        r = inverse.fit(lin, m, pars, profile=False).to_dict()
        assert r["converged"], r["convergence"]
        lo, hi = r["confidence_intervals_95"]["shear_viscosity"]
        hits += lo <= TRUTH <= hi
        ses.append(r["standard_errors"]["shear_viscosity"] / TRUTH)
    whitened = inverse.Whitened(m)
    Jw = whitened.jacobian(lin.J)
    se = float(np.sqrt(1.0 / (Jw[:, 0] @ Jw[:, 0])))
    worst = max(float(np.abs(forward.predict(x_true + s * se) - lin.predict(x_true + s * se))
                      .max() / SIGMA) for s in (-3.0, 3.0))
    half = 1.96 * np.sqrt(0.95 * 0.05 / replicates)
    return {"replicates": replicates, "coverage": hits / replicates,
            "median_relative_se": float(np.median(ses)), "se_log_eta": se,
            "max_deviation_in_sigma_at_3se": worst,
            "binomial_range_of_exact_coverage": [0.95 - half, 0.95 + half],
            "seconds": time.perf_counter() - t0}


def grid_part(results: dict) -> dict:
    """The fit's grid against one with twice the times per phase (module docstring)."""
    fixed = np.array(results["truth"]["curve_m"])
    fine, run_fine = truth_curve(2 * inverse.GRID_POINTS)
    return {"fine": run_fine, "points": inverse.GRID_POINTS,
            "max_difference_m": float(np.abs(fixed - fine).max()),
            "max_difference_in_sigma": float(np.abs(fixed - fine).max() / SIGMA)}


def _interval(r: dict) -> str:
    lo, hi = r["confidence_intervals_95"]["shear_viscosity"]
    return f"[{lo * 1e6:.4f}, {hi * 1e6:.4f}]"


def fit_lines(r: dict) -> list[str]:
    run = r["truth"]
    lines = [f"Truth η_s = 0.2 s · µ0 = {TRUTH * 1e6:.4f} µN s/m (µ0 = {MU0 * 1e6:.3f} µN/m); "
             f"the synthetic curve's measured 1/e recovery time is "
             f"{run['recovery_time_s']:.4f} s (log-linear between the grid's states); its run: "
             f"{run['time_steps']} time steps, {run['newton_iterations']} Newton iterations, "
             f"{run['seconds']:.0f} s. Start η_s = {START * 1e6:g} µN s/m.", "",
             "| data | η̂_s (µN s/m) | relative error | se (µN s/m) | 95 % interval (µN s/m) | "
             "truth inside | χ² / dof | stopped by | forward runs | wall time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for case in ("noise-free", "noisy"):
        if case not in r:
            continue
        f = r[case]
        eta = f["estimates"]["shear_viscosity"]
        lo, hi = f["confidence_intervals_95"]["shear_viscosity"]
        lines.append(f"| {case} | {eta * 1e6:.6f} | {eta / TRUTH - 1:+.2e} | "
                     f"{f['standard_errors']['shear_viscosity'] * 1e6:.3g} | {_interval(f)} | "
                     f"{lo <= TRUTH <= hi} | {f['chi2']:.3g} / {f['degrees_of_freedom']} | "
                     f"{f['convergence']['criterion'].split(':')[0]} | {f['forward_solves']} | "
                     f"{f['wall_time_s']:.0f} |")
    if "noisy" not in r:
        return lines
    noisy = r["noisy"]["estimates"]["shear_viscosity"]
    lines += ["", f"Noise: σ = {SIGMA * 1e6:g} µm on every diameter, the reference row's included "
              f"(seed {SEED}), with error columns; the noise-free data have none (σ estimated from "
              "the residuals). Data: `" + r["noisy"]["data"] + "` and its noise-free sibling.", "",
              f"Against Hochmuth & Hampel: the noisy fit gives η̂_s = {noisy * 1e6:.3f} µN s/m, "
              f"η̂_s/µ0 = {noisy / MU0:.3f} s. Their order of magnitude is 0.5 µN s/m at "
              f"µ ≈ 4 µN/m (η/µ ≈ 0.13 s): this estimate is {noisy / 0.5e-6:.1f} times their η, "
              f"of which a factor {MU0 / 4e-6:.2f} is the stiffer network of Table 3 (µ0 against "
              f"their µ) and {noisy / MU0 / 0.125:.2f} the slower recovery the truth was chosen "
              "to have (0.2 s against 0.125 s); the same order of magnitude, not a measurement of "
              "theirs. Reading the viscosity off the curve as Hochmuth & Hampel did, "
              f"η = µ0 t_1/e, would give {MU0 * run['recovery_time_s'] * 1e6:.3f} µN s/m "
              f"({MU0 * run['recovery_time_s'] / TRUTH - 1:+.0%} against the truth): the whole "
              "cell recovers more slowly than η_s/µ0 (the ratio of docs/validation/results/dynamics.md's "
              "Hochmuth table)."]
    return lines


def coverage_lines(r: dict) -> list[str]:
    lo, hi = r["binomial_range_of_exact_coverage"]
    return [f"Coverage (forward map linearised around the truth η_s = {TRUTH * 1e6:.4f} µN s/m, "
            f"{r['replicates']} replicates of noisy data, σ = {SIGMA * 1e6:g} µm on every "
            f"diameter and the reference row, σ given; seed {SEED}; each fitted from η_s = "
            f"{START * 1e6:g} µN s/m): {r['coverage']:.3f} of the 95 % intervals hold the truth "
            f"(exact intervals: {lo:.3f}–{hi:.3f}); median se/η_s {r['median_relative_se']:.3%}. "
            f"The real map differs from the linear one by at most "
            f"{r['max_deviation_in_sigma_at_3se']:.3f} σ at ±3 se. {r['seconds']:.0f} s."]


def grid_lines(r: dict) -> list[str]:
    f = r["fine"]
    return [f"Time discretisation: the truth on the fit's grid ({r['points']} times per phase) "
            f"against a grid of {2 * r['points']} per phase ({f['time_steps']} steps, "
            f"{f['seconds']:.0f} s), at the measured times: largest difference "
            f"{r['max_difference_m'] * 1e9:.2f} nm = {r['max_difference_in_sigma']:.3f} σ (for "
            "BDF2, second order, about 3/4 of the fit grid's own error)."]


PARTS = {"truth": lambda r: truth_part(), "noise-free": lambda r: fit_part("noise-free", r),
         "noisy": lambda r: fit_part("noisy", r), "coverage": lambda r: coverage_part(),
         "grid": grid_part}


def section(results: dict) -> list[str]:
    lines = [f"{HEADING}: tweezers, coarse, 100 pN held 1 s, released 1 s, t_c = 0.2 s", "",
             "Made by `.venv/bin/python -m benchmarks.fits.recovery_fit` (single-threaded; "
             "see its docstring; wall times on a 2-core machine shared with two other jobs); "
             "`--from-json` rewrites this section from `benchmarks/fits/recovery_fit.json`. Each fit is "
             "`rbc-ngs fit tweezers --data RECOVERY.csv --parameters shear_viscosity --resolution "
             "coarse --set force_max=1e-10 --set loading.kind=step --set loading.hold_s=1 --set "
             "loading.release_s=1 --set membrane.shear_viscosity=5e-7` without the misfit profile.",
             ""]
    missing = [name for name in PARTS if name not in results]
    if missing:
        lines += [f"Not run yet: {', '.join(missing)} (`--parts {' '.join(missing)}`).", ""]
    for name, to_lines in (("truth", fit_lines), ("coverage", coverage_lines),
                           ("grid", grid_lines)):
        if name in results:
            lines += to_lines(results) if name == "truth" else to_lines(results[name])
            lines.append("")
    return lines


def _quick(out: Outputs) -> None:
    """The smoke run's outputs under `out`, on a coarser mesh, a shorter fit."""
    global JSON, DATA, START
    JSON, DATA, START = out.data(JSON.name), out.data(DATA.name), QUICK["start"] * TRUTH
    SETUP.update(QUICK["setup"])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", default=list(PARTS), choices=list(PARTS))
    parser.add_argument("--from-json", action="store_true",
                        help="rewrite the section from benchmarks/fits/recovery_fit.json")
    add_output_options(parser, "on a 1 µm membrane mesh: the truth and the noise-free fit "
                               "from 1.05 × the truth")
    args = parser.parse_args(argv)
    global JSON, DATA
    out = Outputs(__file__, args.out)
    if args.quick:
        _quick(out)
        args.parts = QUICK["parts"]
    elif not args.from_json:
        JSON, DATA = out.data(JSON.name), out.data(DATA.name)
    if not args.from_json:  # the file read again before each write: parts may run side by side
        for name in args.parts:
            part = PARTS[name](json.loads(JSON.read_text()) if JSON.exists() else {})
            write_json(JSON, (json.loads(JSON.read_text()) if JSON.exists() else {}) | {name: part})
    results = json.loads(JSON.read_text()) if JSON.exists() else {}
    write_results_section(out.page("dynamics"), section(results))
    print("\n".join(section(results)))


if __name__ == "__main__":
    main()
