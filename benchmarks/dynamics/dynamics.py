"""Viscoelastic membrane (issue 20): the exact creep check, the order of the time schemes, and the
Hochmuth-type recovery of a tweezers-stretched cell. Writes the sections of the parts run in
docs/validation/results/dynamics.md (the rest of the page kept) and benchmarks/dynamics_<part>.json.

- ``patch``: the flat patch in uniform shear (rbc_ngs.mechanics.planar), Table 3 law, eta_s = 0.5
  uN s/m (t_c = eta_s/mu0 = 0.080 s), shear strain 1e-3: t_c fitted to creep and recovery
  (backward Euler at time_tolerance 1e-5, BDF2 at 1e-4), the largest deviation from the
  exponential; constant steps t_c/10 .. t_c/160 and the log-log slope of the differences between
  successive halvings; eta_s = 0 against static solves; 200 t_c of creep against the static state;
  the smallest dissipation of a step.
- ``hochmuth``: `rbc-ngs tweezers` at coarse resolution, held at 100 pN for 1 s (12 t_c), released
  for 1 s (BDF2, time_tolerance 1e-3): the 1/e recovery time of the deformation index against
  eta_s/mu0, the recovery curve against exp(-t/t_c), the cost; and the same at twice the
  viscosity (the recovery time must double: eta_s enters only as eta_s/dt, there is no other time).

Single-threaded (NGSolve, numba, BLAS): on a shared 2-core machine every parallel region of two
threads waits for a descheduled thread, which costs far more than the parallelism gains.

    .venv/bin/python -m benchmarks.dynamics.dynamics [--parts patch hochmuth] [--from-json]
        [--quick] [--out DIR]

``--quick``: the patch's order study on three step sizes; the recovery at one viscosity, at
time_tolerance 1e-2, the static path in two steps (a smoke run).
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

from benchmarks.common import Outputs, add_output_options, write_results_section  # noqa: E402
from rbc_ngs import config  # noqa: E402
from rbc_ngs.io import write_json  # noqa: E402
from rbc_ngs.mechanics.constitutive import small_strain_moduli  # noqa: E402
from rbc_ngs.mechanics.dynamics import TimeOptions, integrate  # noqa: E402
from rbc_ngs.mechanics.newton import NewtonOptions, solve_load_steps  # noqa: E402
from rbc_ngs.mechanics.planar import DenseSolver, shear_patch, shear_strain  # noqa: E402
from rbc_ngs.mechanics.viscosity import MembraneDissipation  # noqa: E402
from rbc_ngs.params import MembraneParameters  # noqa: E402

HERE = Path(__file__).parent
ETA = 0.5e-6
MU = small_strain_moduli(MembraneParameters())["shear_modulus"]
TC = ETA / MU
STRAIN = 1e-3
TIGHT = NewtonOptions(residual_tol=1e-10)


def _patch_run(envelope, breakpoints, eta=ETA, stops=(), **options):
    model, load, constraints = shear_patch(1e-6, STRAIN * MU)
    dissipation = MembraneDissipation(model.vertices, model.triangles, eta,
                                      factorisation=DenseSolver())
    path = integrate(model, dissipation, load, envelope, breakpoints, constraints,
                     TimeOptions(**{"first_step": 1e-3 * TC, "newton": TIGHT, **options}),
                     stops=stops)
    t = np.array([s.time for s in path.steps])
    gamma = np.array([shear_strain(dissipation.strain(s.u)).mean() for s in path.steps]) / STRAIN
    return path, t, gamma, (model, load, constraints)


def _hold_release(t):
    return 1.0 if 0 < t <= 6 * TC else 0.0


def patch(quick: bool = False) -> dict:
    out = {"relaxation_time_s": TC, "creep": {}, "order": {}}
    stops = np.concatenate([np.linspace(0.2, 3, 15), 6 + np.linspace(0.2, 3, 15)]) * TC
    for scheme, tol in (("euler", 1e-5), ("bdf2", 1e-4)):
        start = time.perf_counter()
        path, t, g, _ = _patch_run(_hold_release, [0, 6 * TC, 12 * TC], stops=stops,
                                   scheme=scheme, tolerance=tol)
        at = np.isin(t, stops)
        creep, rec = at & (t < 6 * TC), at & (t > 6 * TC)
        top = g[np.flatnonzero(t == 6 * TC)[0]]
        exact = np.where(t <= 6 * TC, 1 - np.exp(-t / TC),
                         (1 - np.exp(-6)) * np.exp(-(t - 6 * TC) / TC))
        out["creep"][scheme] = {
            "time_tolerance": tol, "time_steps": len(t) - 1,
            "t_c_creep_s": -1 / np.polyfit(t[creep], np.log(1 - g[creep]), 1)[0],
            "t_c_recovery_s": -1 / np.polyfit(t[rec] - 6 * TC, np.log(g[rec] / top), 1)[0],
            "max_deviation": float(np.abs(g - exact).max()),
            "min_dissipated_J": min(s.dissipated for s in path.steps[1:]),
            "seconds": time.perf_counter() - start}
    steps = TC / np.array([10, 20, 40] if quick else [10, 20, 40, 80, 160])
    for scheme in ("euler", "bdf2"):
        finals = [_patch_run(lambda t: float(t > 0), [0, TC], scheme=scheme, fixed=True,
                             first_step=h)[2][-1] for h in steps]
        diffs = np.abs(np.diff(finals))
        out["order"][scheme] = {"steps_s": list(steps), "gamma_at_t_c": finals,
                                "differences": list(diffs),
                                "slope": np.polyfit(np.log(steps[:-1]), np.log(diffs), 1)[0]}
    out.update(_limits())
    return out


def _limits() -> dict:
    """eta_s = 0 against static solves (largest relative difference of the displacements) and
    the state after 200 t_c of creep against the static equilibrium."""
    path, _, _, (model, load, c) = _patch_run(lambda t: (1 + t / TC) * (t > 0), [0, 2 * TC],
                                              eta=0.0, stops=np.array([0.5, 1.0, 1.5]) * TC)
    worst = 0.0
    for s in path.steps[1:]:
        u = solve_load_steps(model, lambda lam: lam * load, [0, s.load_factor], c,
                             options=TIGHT).steps[-1].u
        worst = max(worst, float(np.abs(s.u - u).max() / np.abs(u).max()))
    static = solve_load_steps(model, lambda lam: lam * load, [0, 1], c, options=TIGHT).steps[-1].u
    long = {}
    for scheme in ("euler", "bdf2"):
        p = _patch_run(lambda t: float(t > 0), [0, 200 * TC], scheme=scheme)[0]
        long[scheme] = float(np.abs(p.steps[-1].u - static).max() / np.abs(static).max())
    return {"zero_viscosity_vs_static": worst, "creep_200_t_c_vs_static": long}


HOCHMUTH = {"resolution": "coarse", "force_max": 100e-12, "loading.kind": "step",
            "loading.hold_s": 1.0, "loading.release_s": 1.0, "loading.time_tolerance": 1e-3}


def hochmuth(quick: bool = False) -> dict:
    import ngsolve

    ngsolve.SetNumThreads(1)
    runs = {}
    setup = {**HOCHMUTH, **({"loading.time_tolerance": 1e-2} if quick else {})}
    for eta in (ETA,) if quick else (ETA, 2 * ETA):
        start = time.perf_counter()
        runs[f"{eta:g}"] = config.run("tweezers", {**setup, "membrane.shear_viscosity": eta})
        runs[f"{eta:g}"]["benchmark_seconds"] = time.perf_counter() - start
    start = time.perf_counter()
    static = config.run("tweezers", {"resolution": "coarse", "force_max": 100e-12,
                                     "steps": 2 if quick else 8})
    static["benchmark_seconds"] = time.perf_counter() - start
    return {"runs": runs, "static": static}


def _recovery_curve(run: dict) -> list[tuple[float, float]]:
    """(t − release, DI/DI_release) over the recovery."""
    rows = [s for s in run["steps"] if s["time_s"] >= 1.0]
    di = np.array([(s["axial_m"] - s["transverse_m"]) / (s["axial_m"] + s["transverse_m"])
                   for s in rows])
    return [(s["time_s"] - 1.0, d / di[0]) for s, d in zip(rows, di)]


def patch_lines(r: dict) -> list[str]:
    lines = ["## Flat patch in uniform shear (exact: 1 − exp(−t/t_c), t_c = η_s/µ0 = "
             f"{r['relaxation_time_s']:.5f} s)", "",
             "| scheme | time_tolerance | time steps | t_c creep (s) | t_c recovery (s) | "
             "error of t_c | max deviation from the exponential | smallest step dissipation (J) |",
             "|---|---|---|---|---|---|---|---|"]
    for scheme, c in r["creep"].items():
        err = max(abs(c["t_c_creep_s"] / r["relaxation_time_s"] - 1),
                  abs(c["t_c_recovery_s"] / r["relaxation_time_s"] - 1))
        lines.append(f"| {scheme} | {c['time_tolerance']:g} | {c['time_steps']} | "
                     f"{c['t_c_creep_s']:.5f} | {c['t_c_recovery_s']:.5f} | {err:.2%} | "
                     f"{c['max_deviation']:.1e} | {c['min_dissipated_J']:.2e} |")
    lines += ["", "Constant steps, creep strain at t = t_c; differences between successive "
              "halvings and their log-log slope:", "",
              "| scheme | Δt = t_c/10 → /20 | /20 → /40 | /40 → /80 | /80 → /160 | slope | theory |",
              "|---|---|---|---|---|---|---|"]
    for scheme, o in r["order"].items():
        lines.append(f"| {scheme} | " + " | ".join(f"{d:.2e}" for d in o["differences"])
                     + f" | {o['slope']:.3f} | {1 if scheme == 'euler' else 2} |")
    lines += ["", f"- η_s = 0, a ramped load: largest relative difference to the static solves "
              f"{r['zero_viscosity_vs_static']:.1e}.",
              "- Creep for 200 t_c against the static equilibrium: "
              + ", ".join(f"{k} {v:.1e}" for k, v in r["creep_200_t_c_vs_static"].items()) + "."]
    return lines


def hochmuth_lines(r: dict) -> list[str]:
    static = r["static"]
    lines = ["## Hochmuth-type recovery: tweezers, coarse, 100 pN held 1 s, released 1 s (BDF2)", "",
             "| η_s (N s/m) | η_s/µ0 (s) | 1/e recovery time (s) | ratio | time steps (rejected) | "
             "Newton iterations | solve (s) |", "|---|---|---|---|---|---|---|"]
    for run in r["runs"].values():
        eta = run["membrane"]["shear_viscosity"]
        lines.append(f"| {eta:.2e} | {run['relaxation_time_s']:.4f} | "
                     f"{run['recovery_time_s']:.4f} | "
                     f"{run['recovery_time_s'] / run['relaxation_time_s']:.3f} | "
                     f"{run['time_steps']} ({run['rejected_time_steps']}) | "
                     f"{run['newton_iterations']} | {run['wall_times_s']['solve']:.1f} |")
    first = next(iter(r["runs"].values()))
    per_eta = first["recovery_time_s"] / first["membrane"]["shear_viscosity"]
    lines += ["", "η_s enters the incremental problem only as η_s/Δt, so from the same (equilibrium) "
              "state the recovery time is proportional to η_s (the table's ratio at 2 η_s): "
              f"t_1/e / η_s = {per_eta:.4g} s per N s/m. A recovery with a 1/e time of 0.2 s "
              "(inside Hochmuth & Hampel's 0.1–0.3 s) therefore means "
              f"η_s = {0.2 / per_eta * 1e6:.3f} µN s/m for this cell "
              f"(µ0 = {MU * 1e6:.2f} µN/m); Hochmuth & Hampel's order of magnitude is 0.5 µN s/m "
              "at µ ≈ 4 µN/m (their η/µ ≈ 0.13 s). Not a least-squares fit (that is "
              "`rbc-ngs fit` with a `time_s` column: benchmarks/fits/recovery_fit.py); an exact "
              "inversion of the computed curve's 1/e time."]
    held = [s for s in first["steps"] if s["time_s"] <= 1.0][-1]
    lines += ["", f"At the release: axial {held['axial_m'] * 1e6:.3f} µm, transverse "
              f"{held['transverse_m'] * 1e6:.3f} µm; the static load path at 100 pN: axial "
              f"{static['steps'][-1]['axial_m'] * 1e6:.3f} µm, transverse "
              f"{static['steps'][-1]['transverse_m'] * 1e6:.3f} µm (static solve "
              f"{static['wall_times_s']['solve']:.1f} s).", "",
              "Recovery of the deformation index DI = (axial − transverse)/(axial + transverse) "
              "(η_s = 0.5 µN s/m) against exp(−t/t_c), t_c = η_s/µ0 and t_c = the measured 1/e "
              "time:", "", "| t − release (s) | DI/DI_release | exp(−t/(η_s/µ0)) | "
              "exp(−t/t_1/e) |", "|---|---|---|---|"]
    curve = _recovery_curve(first)
    for t, ratio in curve[::max(1, len(curve) // 14)]:
        lines.append(f"| {t:.4f} | {ratio:.4f} | {np.exp(-t / first['relaxation_time_s']):.4f} | "
                     f"{np.exp(-t / first['recovery_time_s']):.4f} |")
    return lines


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", default=["patch", "hochmuth"],
                        choices=["patch", "hochmuth"])
    parser.add_argument("--from-json", action="store_true",
                        help="rewrite the sections of the results page dynamics.md from the "
                             "stored JSON")
    add_output_options(parser, "the patch's order on three steps; one recovery at tolerance "
                               "1e-2, the static path in two steps")
    args = parser.parse_args(argv)
    out = Outputs(__file__, args.out)
    parts = {"patch": (patch, patch_lines), "hochmuth": (hochmuth, hochmuth_lines)}
    head = ["# Viscoelastic membrane: creep, order of the time schemes, recovery", "",
            "Made by `.venv/bin/python -m benchmarks.dynamics.dynamics --parts patch` and "
            "`... --parts hochmuth` (single-threaded, see its docstring; wall times on a 2-core "
            "machine shared with two other jobs); `--from-json` rewrites their sections from "
            "`benchmarks/dynamics_*.json`."]
    for name in ("patch", "hochmuth"):
        path = out.data(f"dynamics_{name}.json")
        if args.from_json:
            path = out.stored(path.name)
        elif name in args.parts:
            write_json(path, parts[name][0](args.quick))
        if path.exists():
            section = parts[name][1](json.loads(path.read_text()))
            write_results_section(out.page("dynamics"), section, head)
            print("\n".join(section))


if __name__ == "__main__":
    main()
