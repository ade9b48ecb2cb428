"""Mesh convergence of the §5.3 end point (issue 21): the 2.5 V half-cell force and diameters at
four membrane mesh sizes, their observed orders, Richardson-extrapolated values and error estimates.

The levels refine the membrane only — ``membrane_h`` (m) 1.0, 0.5, 0.26 (the paper's) and 0.18
µm — with everything else at the ``paper`` preset (far-field size 2.5 µm, p = 2, the default
coupling and tolerance): one parameter refined. netgen grades the membrane mesh by curvature, so
the triangle count N does not grow as membrane_h⁻² at the coarse levels (1.0 → 0.5 µm: ×1.44); the
size of a level is therefore N^(−1/2), the mean triangle size up to a constant. Per level the
coupled run to 2.5 V (8 steps, ``rbc_ngs.config.run``), stored as
``benchmarks/coupled/electrodeform_convergence/h_<membrane_h>.json`` and reused by later invocations
(``--rerun`` runs them again). For every reported number :func:`rbc_ngs.convergence.estimate` on
the last three levels: the observed order, f* by Richardson from the two finest and the error
estimate 1.25 ‖f₄ − f₃‖/(r^p − 1) of the finest (Roache's grid convergence index); the orders of
the coarser triple beside it show whether the levels are in the asymptotic range.

Writes its section ``## Mesh convergence of the 2.5 V end point`` of
``docs/validation/results/electrodeform.md`` (the rest of the page is kept) and prints it.

    python -m benchmarks.coupled.electrodeform_convergence [--levels 1e-6 5e-7 2.6e-7 1.8e-7] [--rerun]
        [--tolerance DELTA] [--remesh-quality Q] [--quick] [--out DIR]

``--quick``: three coarse levels at the ``coarse`` preset, two steps to 1 V (a smoke run).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from benchmarks.common import Outputs, add_output_options, write_results_section
from rbc_ngs import config, convergence
from rbc_ngs.io import write_json

HERE = Path(__file__).resolve().parent
RUNS = HERE / "electrodeform_convergence"  # where the levels are stored: main sets it (--out)
HEADING = "## Mesh convergence of the 2.5 V end point"
LEVELS = (1.0e-6, 0.5e-6, 0.26e-6, 0.18e-6)
BASE = {"resolution": "paper"}
#: --quick: the levels and the settings over BASE
QUICK_LEVELS = (1.2e-6, 1.0e-6, 0.8e-6)
QUICK = {"resolution": "coarse", "steps": 2, "voltage_max": 1.0}
#: The observed orders are limited to this (convergence.estimate's max_order): no part of the
#: coupled discretisation is of a higher order — the potential is P2, the shell's element strains
#: and curvatures at most second order on smooth meshes.
FORMAL_ORDER = 2.0
#: (result key of the last step, label, scale to the printed unit)
QUANTITIES = (("half_force_x_N", "F½,x (pN)", 1e12), ("axial_m", "axial (µm)", 1e6),
              ("transverse_m", "transverse (µm)", 1e6), ("polar_m", "polar (µm)", 1e6))


def _path(membrane_h: float, tolerance: float | None, remesh: float | None = None) -> Path:
    return RUNS / (f"h_{membrane_h:.3g}" + ("" if tolerance is None else f"_tol_{tolerance:.0e}")
                   + ("" if remesh is None else f"_remesh_{remesh:g}") + ".json")


def run_level(membrane_h: float, rerun: bool, tolerance: float | None,
              remesh: float | None = None, base: dict = BASE) -> dict:
    """The stored result of the level `membrane_h` (at `tolerance`; with `remesh`, the remesh
    threshold ``electrodeform_step.REMESH_QUALITY`` set to it), else its run (stored)."""
    path = _path(membrane_h, tolerance, remesh)
    if path.exists() and not rerun:
        return json.loads(path.read_text())
    print(f"membrane_h = {membrane_h:.3g} m ...", flush=True)
    if remesh is not None:
        from rbc_ngs.experiments import electrodeform_step

        electrodeform_step.REMESH_QUALITY = remesh
    t0 = time.perf_counter()
    options = {} if tolerance is None else {"tolerance": tolerance}
    result = config.run("electrodeform", dict(base, membrane_h=membrane_h, **options), out=None,
                        progress=False)
    result = config.plain(result)
    result["benchmark_seconds"] = time.perf_counter() - t0
    if remesh is not None:
        result["remesh_quality"] = remesh
    write_json(path, result)
    return result


def end_point(result: dict) -> dict:
    last = result["steps"][-1]
    return {key: last[key] for key, _, _ in QUANTITIES}


def sizes(results) -> list[float]:
    """The levels' sizes N^(−1/2), N the membrane triangles (module docstring)."""
    return [r["mesh"]["membrane_triangles"] ** -0.5 for r in results]


def table(levels, results) -> list[str]:
    """The levels' table and the estimate of each number."""
    h = sizes(results)
    rows = ["| membrane_h (µm) | membrane triangles | size ratio to the next | electric dofs | "
            "wall (s) | peak RSS (GiB) | " + " | ".join(label for _, label, _ in QUANTITIES) + " |",
            "|" + "---|" * (6 + len(QUANTITIES))]
    for i, (level, r) in enumerate(zip(levels, results)):
        values = end_point(r)
        rss = r.get("peak_rss_bytes")
        ratio = f"{h[i] / h[i + 1]:.2f}" if i + 1 < len(h) else "—"
        rows.append(f"| {level * 1e6:.3g} | {r['mesh']['membrane_triangles']:,} | {ratio} | "
                    f"{r['mesh']['electric_ndof']:,} | {r['wall_times_s']['total']:.1f} | "
                    + (f"{rss / 2**30:.2f}" if rss else "") + " | "
                    + " | ".join(f"{values[k] * s:.4f}" for k, _, s in QUANTITIES) + " |")
    n = len(results)
    rows += ["", f"| number | order, levels 1–3 | order, levels {n - 2}–{n} | Richardson f* | "
             "finest value ± estimate | estimate / value |", "|---|---|---|---|---|---|"]
    for key, label, scale in QUANTITIES:
        f = [end_point(r)[key] * scale for r in results]
        coarse = convergence.observed_order(h[:3], f[:3]) if len(f) >= 4 else None
        e = convergence.estimate(h, f, max_order=FORMAL_ORDER)
        seen = convergence.observed_order(h, f)
        order = ("none" if seen is None else f"{seen:.2f}"
                 + ("" if seen <= FORMAL_ORDER else f" (used: {FORMAL_ORDER:g})"))
        rows.append(f"| {label} | {'none' if coarse is None else f'{coarse:.2f}'} | "
                    f"{order} | {'—' if e.extrapolated is None else f'{e.extrapolated:.4f}'} | "
                    f"{e.value:.4f} ± {e.error:.4f} | {e.error / abs(e.value):.2e} |")
    return rows


def remesh_lines(levels, results, tolerance) -> list[str]:
    """The levels also run with another remesh threshold (``--remesh-quality``, stored): their
    end points against the default's."""
    lines = []
    for level, result in zip(levels, results):
        for other in sorted(RUNS.glob(_path(level, tolerance).stem + "_remesh_*.json")):
            run = json.loads(other.read_text())
            a, b = end_point(result), end_point(run)
            change = max(abs(b[k] - a[k]) / abs(a[k]) for k, _, _ in QUANTITIES)
            lines.append(f"- {level * 1e6:.3g} µm with the remesh threshold "
                         f"{run['remesh_quality']:g} ({run['counts']['remeshes']} remeshes, the "
                         f"default run {result['counts']['remeshes']}): end point changed by at "
                         f"most {change:.1e} relative (`{other.name}`).")
    return [""] + lines if lines else []


def main(argv=None) -> None:
    global RUNS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=float, nargs="+", default=list(LEVELS),
                        help="membrane_h of the levels (m), coarsest first (at least 3)")
    parser.add_argument("--rerun", action="store_true", help="run the stored levels again")
    parser.add_argument("--tolerance", type=float,
                        help="the fixed-point tolerance δ (default: the experiment's)")
    parser.add_argument("--remesh-quality", type=float,
                        help="run the levels with this remesh threshold instead (a diagnostic: "
                             "stored beside, listed under the table)")
    add_output_options(parser, "three levels of 1.2-0.8 µm at the coarse preset, 2 steps to 1 V")
    args = parser.parse_args(argv)
    out = Outputs(__file__, args.out)
    RUNS = out.data("electrodeform_convergence")
    base = dict(BASE, **QUICK) if args.quick else BASE
    levels = sorted(QUICK_LEVELS if args.quick else args.levels, reverse=True)
    if args.remesh_quality is not None:
        for h in levels:
            run_level(h, args.rerun, args.tolerance, args.remesh_quality, base)
        return
    results = [run_level(h, args.rerun, args.tolerance, base=base) for h in levels]
    tol = "" if args.tolerance is None else f" --tolerance {args.tolerance:g}"
    section = [HEADING, "", "`python -m benchmarks.coupled.electrodeform_convergence --levels "
               + " ".join(f"{h:.3g}" for h in levels) + tol + "`: 2.5 V, 8 potential steps, the "
               "`paper` preset with only the membrane's mesh size changed (far field 2.5 µm, "
               "p = 2, default coupling); the runs in `benchmarks/coupled/electrodeform_convergence/`. "
               "Sizes N^(−1/2) (N membrane triangles: netgen grades the coarse meshes by "
               "curvature). Observed orders (`rbc_ngs.convergence.observed_order`) on the "
               "coarsest and the finest three levels (none: the two changes differ in sign, or "
               "do not shrink as any order in 0.05–20 asks; an order above the formal 2 is used as "
               "2); Richardson from the two finest; the "
               "estimate is Roache's grid convergence index of the finest level, "
               "1.25 ‖f_n − f_(n−1)‖/(r^p − 1), or, without an order, 1.25 × the largest change of "
               "the finest three.", "",
               *table(levels, results), *remesh_lines(levels, results, args.tolerance)]
    write_results_section(out.page("electrodeform"), section)
    print("\n".join(section))


if __name__ == "__main__":
    main()
