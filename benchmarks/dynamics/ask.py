"""ASK electro-deformation (issue 20): `rbc-ngs electrodeform` at coarse resolution, 2.5 V, an
amplitude-shift-keyed square wave (period 4 s, duty 0.5, low 0, 3 cycles) on a viscous membrane
with t_c = eta_s/mu0 = 0.2 s, against one static run at the same settings (8 quadratic potential
steps to 2.5 V). Reports the per-cycle peak and trough diameters and their changes from cycle to
cycle, the static end point, and the cost per cycle against the static run (wall times of the
whole run, and without the mesh generation that both make once), with where the time goes
(electric solves, Newton iterations, time steps, rejections).

The runs are made in one process, static first, then ASK (``--repeat N``: N such pairs,
alternated). Single-threaded (NGSolve, numba, BLAS): on the shared 2-core machine a parallel
region of two threads waits for a descheduled one (see benchmarks/dynamics/dynamics.py).

Writes benchmarks/dynamics/ask.json and its own section ``## ASK electro-deformation`` at the end of
docs/validation/results/dynamics.md (the rest of the page is left as it is; ``--from-json`` rewrites
the section from the stored JSON). ``--error-measure strain`` and ``--time-tolerance TOL`` (the
loading's, default 1e-3) make a variant with its own JSON (``ask_strain_tol_1e-02.json``) and
section, which also compares its peaks and troughs with those of the same error measure at the
default tolerance (when that run is stored).

    .venv/bin/python -m benchmarks.dynamics.ask [--repeat N] [--error-measure strain]
        [--time-tolerance TOL] [--from-json] [--quick] [--out DIR]

``--quick``: 1 V, one cycle of 1 s at time_tolerance 1e-2, the static run in two steps (a smoke
run).
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

for _name in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from benchmarks.common import Outputs, add_output_options, write_results_section  # noqa: E402
from rbc_ngs import config  # noqa: E402
from rbc_ngs.io import write_json  # noqa: E402
from rbc_ngs.mechanics.constitutive import small_strain_moduli  # noqa: E402
from rbc_ngs.params import MembraneParameters  # noqa: E402

HERE = Path(__file__).parent
PAGE = "dynamics"
HEADING = "## ASK electro-deformation"
DEFAULT_TOLERANCE = 1e-3                  # the loading's time_tolerance (rbc_ngs.loading.Loading)
TC = 0.2                                  # s, inside Hochmuth & Hampel's 0.1–0.3 s
ETA = TC * small_strain_moduli(MembraneParameters())["shear_modulus"]
STATIC = {"resolution": "coarse", "voltage_max": 2.5, "membrane.shear_viscosity": ETA}
ASK = {**STATIC, "loading.kind": "ask", "loading.period_s": 4.0, "loading.duty": 0.5,
       "loading.cycles": 3, "loading.low": 0.0}
#: --quick, over STATIC and ASK
QUICK_STATIC = {"voltage_max": 1.0, "steps": 2}
QUICK_ASK = {"voltage_max": 1.0, "loading.cycles": 1, "loading.period_s": 1.0,
             "loading.time_tolerance": 1e-2}


def _run(settings: dict) -> dict:
    start = time.perf_counter()
    result = config.run("electrodeform", settings)
    result["benchmark_seconds"] = time.perf_counter() - start
    return result


def variant(error_measure: str, tolerance: float) -> tuple[Path, str]:
    """The JSON file and the section heading of the runs with `error_measure` and `tolerance`."""
    parts = ([] if error_measure == "displacement" else [error_measure]) + (
        [] if tolerance == DEFAULT_TOLERANCE else [f"tol_{tolerance:.0e}"])
    label = ([] if error_measure == "displacement" else [f"local error on the {error_measure}s"]
             ) + ([] if tolerance == DEFAULT_TOLERANCE else [f"time_tolerance {tolerance:g}"])
    return (HERE / ("_".join(["ask", *parts]) + ".json"),
            HEADING + "".join(f", {text}" for text in label))


def measure(repeat: int, error_measure: str, tolerance: float, quick: bool = False) -> dict:
    import ngsolve

    ngsolve.SetNumThreads(1)
    ask = {**ASK, "loading.error_measure": error_measure, "loading.time_tolerance": tolerance,
           **(QUICK_ASK if quick else {})}
    static = {**STATIC, **(QUICK_STATIC if quick else {})}
    pairs = [{"static": _run(static), "ask": _run(ask)} for _ in range(repeat)]
    return {"eta_s": ETA, "t_c_s": TC, "static_settings": static, "ask_settings": ask,
            "pairs": pairs}


def _cost(result: dict) -> dict:
    t = result["wall_times_s"]
    return {"total": t["total"], "solve": t["total"] - t["mesh"], "electric": t["electric"],
            "mechanics": t["mechanics"], "motion": t["motion"]}


def _cycle_lines(ask: dict) -> list:
    lines = ["| cycle | peak at (s) | peak axial / transverse / polar (µm) | change of the peak "
             "axial from the cycle before (µm) | trough at (s) | trough axial / transverse / "
             "polar (µm) | change of the trough axial (µm) |",
             "|---|---|---|---|---|---|---|"]
    for c in ask["cycles"]:
        def change(key):
            return "—" if c[key] is None else f"{c[key] * 1e6:+.2e}"

        lines.append(
            f"| {c['cycle']} | {c['peak_time_s']:.3f} | {c['peak_axial_m'] * 1e6:.4f} / "
            f"{c['peak_transverse_m'] * 1e6:.4f} / {c['peak_polar_m'] * 1e6:.4f} | "
            f"{change('peak_axial_change_m')} | {c['trough_time_s']:.3f} | "
            f"{c['trough_axial_m'] * 1e6:.4f} / {c['trough_transverse_m'] * 1e6:.4f} / "
            f"{c['trough_polar_m'] * 1e6:.4f} | {change('trough_axial_change_m')} |")
    return lines


def _cost_lines(pairs: list) -> list:
    lines = ["| run | wall (s) | without the mesh (s) | electric / mechanics / mesh motion (s) | "
             "electric solves | mechanical solves | time steps (rejected, at Ψ = 0) | "
             "Newton iterations |",
             "|---|---|---|---|---|---|---|---|"]
    for k, pair in enumerate(pairs, 1):
        for name in ("static", "ask"):
            r, c = pair[name], _cost(pair[name])
            steps = ("—" if name == "static" else
                     f"{r['time_steps']} ({r['rejected_time_steps']}, {r['unloaded_time_steps']})")
            lines.append(
                f"| {k}: {name} | {c['total']:.1f} | {c['solve']:.1f} | {c['electric']:.1f} / "
                f"{c['mechanics']:.1f} / {c['motion']:.1f} | {r['counts']['electric_solves']} | "
                f"{r['counts']['mechanical_solves']} | {steps} | "
                f"{sum(s['newton_iterations'] for s in r['steps'])} |")
    return lines


def _against_default(ask: dict) -> list:
    """The largest change of a peak or trough diameter from the run of the same error measure at
    the default tolerance (if this is another tolerance and that run is stored)."""
    measure = ask["loading"].get("error_measure", "displacement")
    path, _ = variant(measure, DEFAULT_TOLERANCE)
    if ask["loading"]["time_tolerance"] == DEFAULT_TOLERANCE or not path.exists():
        return []
    reference = json.loads(path.read_text())["pairs"][-1]["ask"]["cycles"]
    keys = [f"{phase}_{d}_m" for phase in ("peak", "trough")
            for d in ("axial", "transverse", "polar")]
    change = max(abs(a[k] - b[k]) for a, b in zip(ask["cycles"], reference) for k in keys)
    return ["", f"Against the run at time_tolerance {DEFAULT_TOLERANCE:g} "
            f"(`{path.name}`): its peak and trough diameters differ by at most "
            f"{change * 1e6:.2e} µm."]


def lines(data: dict) -> list:
    pairs = data["pairs"]
    ask, static = pairs[-1]["ask"], pairs[-1]["static"]
    cycles = ask["loading"]["cycles"]
    ratios = [(_cost(p["ask"])["total"] / cycles / _cost(p["static"])["total"],
               _cost(p["ask"])["solve"] / cycles / _cost(p["static"])["solve"]) for p in pairs]
    end = static["steps"][-1]
    measure = ask["loading"].get("error_measure", "displacement")
    tolerance = ask["loading"]["time_tolerance"]
    out = [variant(measure, tolerance)[1],
           "", "Made by `.venv/bin/python -m benchmarks.dynamics.ask"
           + ("" if measure == "displacement" else f" --error-measure {measure}")
           + ("" if tolerance == DEFAULT_TOLERANCE else f" --time-tolerance {tolerance:g}")
           + f"` ({len(pairs)} pair(s) of "
           "runs in one process, static then ASK; single-threaded; wall times on the 2-core "
           "machine shared with two other jobs). `rbc-ngs electrodeform --resolution coarse "
           "--voltage-max 2.5` with `membrane.shear_viscosity` = "
           f"{data['eta_s']:.4g} N s/m (t_c = η_s/µ0 = {ask['relaxation_time_s']:.4g} s) and "
           "`loading.kind=ask`, period 4 s, duty 0.5, low 0, 3 cycles (BDF2, time_tolerance "
           f"{ask['loading']['time_tolerance']:g}); the static run: the same settings, 8 "
           "quadratic potential steps to 2.5 V.", "",
           f"Static end point at 2.5 V: axial / transverse / polar {end['axial_m'] * 1e6:.4f} / "
           f"{end['transverse_m'] * 1e6:.4f} / {end['polar_m'] * 1e6:.4f} µm. Reference cell: "
           + " / ".join(f"{d * 1e6:.4f}" for d in ask["reference_diameters_m"]) + " µm.", "",
           "Per cycle: the states at the end of the on phase (peak) and of the off phase "
           "(trough):", ""]
    out += _cycle_lines(ask) + _against_default(ask) + ["", "Cost:", ""] + _cost_lines(pairs) + [""]
    out += [f"Cost per cycle against the static run (pair {k}): {total:.2f}× of its wall time, "
            f"{solve:.2f}× without the mesh generation (goal ≤ 10×)."
            for k, (total, solve) in enumerate(ratios, 1)]
    out += ["", f"The ASK run dissipated {ask['dissipated_J']:.4e} J; the smallest dissipation "
            f"of a step is {ask['min_step_dissipated_J']:.3e} J (never negative); average "
            f"fixed-point iterations of the loaded steps {ask['average_fixed_point_iterations']:.2f}."]
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="pairs of runs (static, ASK)")
    parser.add_argument("--error-measure", choices=("displacement", "strain"),
                        default="displacement",
                        help="loading.error_measure of the ASK run (strain: ask_strain.json and "
                             "its own section)")
    parser.add_argument("--time-tolerance", type=float, default=DEFAULT_TOLERANCE,
                        help="loading.time_tolerance of the ASK run (another: its own JSON and "
                             "section)")
    parser.add_argument("--from-json", action="store_true",
                        help="rewrite the section from the stored JSON")
    add_output_options(parser, "1 V, one cycle of 1 s at time_tolerance 1e-2; static: 2 steps")
    args = parser.parse_args(argv)
    out = Outputs(__file__, args.out)
    stored, _ = variant(args.error_measure, args.time_tolerance)
    path = stored if args.from_json else out.data(stored.name)
    if not args.from_json:
        write_json(path, measure(args.repeat, args.error_measure, args.time_tolerance,
                                 args.quick))
    section = lines(json.loads(path.read_text()))
    write_results_section(out.page(PAGE), section)
    print("\n".join(section))


if __name__ == "__main__":
    main()
