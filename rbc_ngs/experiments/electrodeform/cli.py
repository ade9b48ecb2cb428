"""The command line of `rbc-ngs electrodeform`: its options (:func:`add_arguments`) and the
:func:`summary` of a result (the step table, or of a time-dependent run the states in time,
:func:`~rbc_ngs.experiments.electrodeform.in_time.summary_lines`).
"""
from __future__ import annotations

import argparse

from ... import coupling
from ..run_options import add_restart_options
from . import in_time as timed
from .settings import CHAMBER_MESHES, COUPLINGS, RESOLUTIONS, Settings


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = Settings()
    parser.add_argument("--voltage-max", type=float, default=d.voltage_max, help="Ψ_max (V)")
    parser.add_argument("--steps", type=int, default=d.steps,
                        help="potential steps, quadratic spacing Ψ_k = Ψ_max (k/N)²")
    parser.add_argument("--frequency", type=float, default=d.frequency,
                        help="frequency (Hz), alias of electrical.frequency")
    parser.add_argument("--order", type=int, help="order p of the electric problem")
    parser.add_argument("--resolution", choices=tuple(RESOLUTIONS), default=d.resolution,
                        help="membrane mesh preset (paper: 0.26 µm, 4,144 triangles ≈ 8 × 524; "
                             "fine: 0.13 µm)")
    parser.add_argument("--membrane-h", type=float, help="membrane mesh size (m), overrides the preset")
    parser.add_argument("--far-h", type=float, help="far-field mesh size (m), overrides the preset")
    parser.add_argument("--acceleration", choices=coupling.ACCELERATIONS, default=d.acceleration,
                        help="fixed-point acceleration of the displacement map (default none; "
                             "the packaged config, rbc_ngs/data/electrodeform_default.toml, "
                             "sets aitken)")
    parser.add_argument("--coupling", choices=COUPLINGS, default=d.coupling,
                        help="the solve of a potential step: auto (the default: the fixed "
                             "point while it contracts, Newton from the step on which it stops), "
                             "fixed-point (the staggered scheme of Fig. 4 throughout) or newton "
                             "(Newton on the coupled residual, with the load stiffness)")
    parser.add_argument("--gap", type=float, default=d.gap, help="electrode distance (m)")
    parser.add_argument("--electrode-size", type=float, default=d.electrode_size,
                        help="electrode side (m)")
    parser.add_argument("--rotation", type=float, nargs=9, metavar="R", action=_RowsOf3,
                        help="3×3 rotation of the cell (row by row); the config takes a nested list")
    parser.add_argument("--tolerance", type=float, default=d.tolerance,
                        help="δ: relative change of the nodal coordinates (§4.3)")
    parser.add_argument("--max-iterations", type=int, default=d.max_iterations,
                        help="fixed-point iterations before a step is split")
    parser.add_argument("--max-splits", type=int, default=d.max_splits,
                        help="splits allowed per scheduled step")
    parser.add_argument("--no-locate-critical", dest="locate_critical", action="store_false",
                        help="where a step of the coupled Newton solve fails after its splits, "
                             "do not follow the path from the last converged state (by default "
                             "its critical point is located and reported, its mode written to "
                             "critical_mode.vtu)")
    parser.add_argument("--electrostatic-tension", action="store_true",
                        help="add the membrane stress <t> = -C|[psi]|^2/4 of eq. (5) to the loads "
                             "(default off, as in the paper)")
    parser.add_argument("--chamber-mesh", choices=CHAMBER_MESHES,
                        help="mirrored: the octant meshed and reflected (mirror-symmetric; the "
                             "default for the unrotated cell); netgen: the whole chamber meshed "
                             "by netgen (the default for a rotated cell)")
    add_restart_options(parser, "continue from the checkpoint in --out: the last converged "
                        "step, of a time-dependent loading the last accepted time state (the "
                        "same inputs; --max-splits, --max-iterations, --acceleration, "
                        "--coupling may change)")
    parser.add_argument("--error-estimate", action="store_true",
                        help="then the run with the membrane mesh size doubled, and the end "
                             "point's discretisation error estimated from the two (value ± "
                             "estimate)")


class _RowsOf3(argparse.Action):
    """Stores 9 numbers as 3 rows of 3 (a matrix, as the config gives it)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, [list(values[i:i + 3]) for i in (0, 3, 6)])


def _step_table(steps: list) -> list:
    """The summary's table of the potential steps."""
    lines = [f"{'Ψ (V)':>8} {'F½,x (pN)':>9} {'axial':>7} {'transv':>7} {'polar':>7} (µm) "
             f"{'coupled':>8} {'Newton':>6} solve"]
    for s in steps:
        lines.append(f"{s['voltage_V']:8.4f} {s['half_force_x_N'] * 1e12:9.2f} {s['axial_m'] * 1e6:7.3f} "
                     f"{s['transverse_m'] * 1e6:7.3f} {s['polar_m'] * 1e6:7.3f}      "
                     f"{s['fixed_point_iterations']:8d} {s['newton_iterations']:6d} "
                     f"{s.get('coupling_used') or '-'}")
    return lines


def summary(result: dict) -> str:
    m = result["mesh"]
    lines = [f"electro-deformation (§5.3): {m['chamber']} chamber mesh, "
             f"{m['membrane_triangles']} membrane triangles, "
             f"{m['tetrahedra']} tetrahedra, p = {m['order']}, {m['electric_ndof']} electric dofs, "
             f"coupling {result['inputs']['coupling']}"
             + (f", acceleration {result['inputs']['acceleration']}"
                if result["inputs"]["coupling"] != "newton" else "")]
    lines += (timed.summary_lines(result) if "time_s" in result["steps"][0]
              else _step_table(result["steps"]))
    p = result["paper"]
    last = result["steps"][-1]
    lines.append(f"applied half-cell load (sum of the nodal loads of the half, x) "
                 f"{last['applied_half_force_x_N'] * 1e12:.2f} pN"
                 + ("; electrostatic tension of eq. (5) on"
                    if result["inputs"]["electrostatic_tension"] else ""))
    lines.append(f"area change {result['area_change']:+.2e}, volume change "
                 f"{result['volume_change']:+.2e}; average fixed-point iterations "
                 f"{result['average_fixed_point_iterations']:.2f} (paper {p['average_fixed_point_iterations']})")
    if "analytic_ellipsoid_half_force_x_N" in result:
        lines.append(f"analytic force (x) on the ellipsoid of these diameters in the uniform field "
                     f"Ψ/gap: {result['analytic_ellipsoid_half_force_x_N'] * 1e12:.1f} pN "
                     f"(paper at 2.5 V: 252 pN computed; §5.1 ellipsoid 231 pN, COMSOL)")
    negative = [st for st in result["steps"] if (st.get("coupled_stability") or 0.0) < 0.0]
    if negative:
        lines.append(f"coupled tangent: a Ritz value of I − K⁻¹L below zero from Ψ = "
                     f"{negative[0]['voltage_V']:.4g} V ({negative[0]['coupled_stability']:.3g}; "
                     f"{len(negative)} of {len(result['steps'])} steps): the shell under the frozen "
                     "loads or the coupled equilibrium is past a critical point "
                     "(benchmarks/coupled/eds_stability.py tells which)")
    if "path_following" in result:  # the last step was reached by the path-following
        lines.append(result["path_following"])
    t = result["wall_times_s"]
    lines.append(f"wall time {t['total']:.1f} s: mesh {t['mesh']:.1f}, electric "
                 f"{t['electric']:.1f}, mechanics {t['mechanics']:.1f}, mesh motion "
                 f"{t['motion']:.1f}, transfer {t['transfer']:.1f}, reported fields {t['post']:.1f} "
                 f"(coupling overhead {100 * result['coupling_overhead']:.1f} %)")
    if "error_estimate" in result:
        lines.append(_error_line(result["error_estimate"]))
    if result["resumed"] is not None:
        r = result["resumed"]
        at = f"t = {r['time_s']:.4g} s, " if "time_s" in r else ""
        lines.append(f"resumed after {r['converged_steps']} converged steps ({at}Ψ = "
                     f"{r['voltage_V']:.4g} V): the wall times and counts include the "
                     f"{r['wall_times_s']['total']:.1f} s before")
    return "\n".join(lines)


def _error_line(estimates: dict) -> str:
    """The summary's line of --error-estimate: each end-point number ± its estimate."""
    units = {"half_force_x_N": ("F½,x", 1e12, "pN", ".2f"), "axial_m": ("axial", 1e6, "µm", ".4f"),
             "transverse_m": ("transverse", 1e6, "µm", ".4f"), "polar_m": ("polar", 1e6, "µm", ".4f")}
    parts = [f"{label} {estimates[k]['value'] * s:{form}} ± {estimates[k]['error'] * s:{form}} {unit}"
             for k, (label, s, unit, form) in units.items()]
    return (f"discretisation error estimate (the run at membrane_h = "
            f"{estimates['coarser_membrane_h_m'] * 1e6:.3g} µm, "
            f"{estimates['coarser_wall_s']:.0f} s; assumed orders): " + ", ".join(parts))
