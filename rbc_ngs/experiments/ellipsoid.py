"""`rbc-ngs ellipsoid`: coated ellipsoid in a uniform field, the validation of §5.1.

The ellipsoid (semi-axes ``AX`` along the field x, ``AY``, ``AZ``) sits at the centre of a box
whose sides are `box_factor` × the semi-axes; its membrane admittance varies as in Appendix B,
``Y = Y0 p(x)/⟨p⟩`` (eq. (A.18), DESIGN.md), so that the numerical problem (16) is exactly the one
solved analytically by :class:`rbc_ngs.electric.analytic.CoatedEllipsoid`. Boundary conditions
(``--bc``): ``faces`` is the paper's set-up — ideal electrodes on the two faces normal to the field
with the voltage E∞ × box length, insulating elsewhere; ``exact`` imposes the analytic potential on
the outer faces, which isolates the discretisation error (the finite box alone changes the
membrane jump by ~1e-4, see benchmarks/RESULTS_ellipsoid.md). By default the one-eighth model is
solved (the paper's); ``--full`` meshes the whole box, split at x = 0.

Reported errors are relative L² errors, at the integration points of the curved mesh against the
analytic solution (eq. (A.24) for Ψ, eqs. (A.28)–(A.29) for f_Γ at the membrane points scaled onto
the ellipsoid):

- ``error_potential_l2``: Ψ over the whole domain — the paper's metric (§5.1). It is dominated by
  the far field, where Ψ ≈ −E∞·x: a cell potential Ψ ≡ 0 would register as ~3e-5;
- ``error_potential_near_l2``: Ψ over the near field, cell plus medium with
  Σ (x_i / (2 a_i))² < 1 (within twice the semi-axes), which the cell's solution dominates;
- ``error_jump_l2``: the transmembrane potential [Ψ] over Γ;
- ``error_traction_l2``: f_Γ over Γ, E_n from eq. (36) (and ``_direct_En`` from −∇Ψ·n). The
benchmark is run with ideal electrodes (Ce = ∞): the analytic problem has no electrode layer.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from ..params import ElectricalParameters

PAPER_SEMI_AXES = (7.05e-6, 2.32e-6, 1.22e-6)
PAPER_FIELD = 1.25e5  # V/m
# order p, membrane mesh size (m), netgen curvature safety
RESOLUTIONS = {
    "coarse": dict(order=2, membrane_h=0.5e-6, curvature_safety=2.0),
    "medium": dict(order=3, membrane_h=0.5e-6, curvature_safety=3.0),
    "fine": dict(order=4, membrane_h=0.5e-6, curvature_safety=5.0),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--semi-axes", nargs=3, type=float, metavar=("AX", "AY", "AZ"),
                        default=list(PAPER_SEMI_AXES), help="semi-axes (m), AX along the field x")
    parser.add_argument("--field", type=float, default=PAPER_FIELD, help="E∞ (V/m)")
    parser.add_argument("--frequency", type=float, default=ElectricalParameters.frequency,
                        help="frequency (Hz)")
    parser.add_argument("--resolution", choices=sorted(RESOLUTIONS), default="coarse",
                        help="preset of order and mesh sizes (explicit flags override it)")
    parser.add_argument("--order", type=int, help="polynomial order p (mesh curved to p)")
    parser.add_argument("--membrane-h", type=float, help="mesh size on the membrane (m)")
    parser.add_argument("--far-h", type=float, help="mesh size far from the cell (m)")
    parser.add_argument("--curvature-safety", type=float,
                        help="netgen curvaturesafety (refines the strongly curved tips)")
    parser.add_argument("--grading", type=float, default=0.3, help="netgen mesh grading")
    parser.add_argument("--box-factor", type=float, default=80.0,
                        help="box sides / semi-axes (the paper: 80)")
    parser.add_argument("--bc", choices=("faces", "exact"), default="faces",
                        help="faces: voltage between the faces normal to the field (paper); "
                             "exact: analytic potential on the outer boundary")
    parser.add_argument("--full", dest="symmetric", action="store_false",
                        help="mesh the whole box (default: the one-eighth model)")
    parser.add_argument("--solver", choices=("auto", "direct", "cg"), default="auto",
                        help="linear solver: direct (sparse Cholesky), cg (CG with a two-level "
                             "preconditioner) or auto (direct up to 25,000 dofs, else cg)")
    parser.add_argument("--export-traction", metavar="FILE.csv",
                        help="write x,y,z,fx,fy,fz (SI) at the membrane vertices")
    parser.add_argument("--export-loads", metavar="FILE.csv",
                        help="write x,y,z (m), fx,fy,fz (N): the consistent nodal loads ∫ f λ_i dA "
                             "at the membrane vertices of the meshed domain (one-eighth model: "
                             "4 × Σ fx is the half-cell force)")


def analytic_potential_cf(exact, coordinates, n_terms: int = 8):
    """Ψ of eq. (A.24) outside the ellipsoid as a CoefficientFunction of SI `coordinates`.

    Valid where ξ > max a_i² (e.g. on the box, for box_factor > 2√2): ξ is the largest root of the
    cubic (A.17) (Π(a_i²+ξ) − Σ x_i² Π_{j≠i}(a_j²+ξ) = 0), in closed trigonometric form, and A(ξ)
    is :meth:`CoatedEllipsoid.far_field_series`. Lengths are scaled by the largest semi-axis.
    """
    from ngsolve import IfPos, acos, cos, sqrt

    axes = exact.semi_axes
    scale = axes.max()
    al = (axes / scale) ** 2
    u2 = [(coordinates[i] / scale) ** 2 for i in range(3)]
    others = [[j for j in range(3) if j != i] for i in range(3)]
    b = al.sum() - sum(u2)
    c = al[0] * al[1] + al[0] * al[2] + al[1] * al[2] - sum(
        u2[i] * (al[others[i][0]] + al[others[i][1]]) for i in range(3))
    d = al.prod() - sum(u2[i] * al[others[i][0]] * al[others[i][1]] for i in range(3))
    p = c - b * b / 3.0                     # depressed cubic w³ + p w + q, ξ = w − b/3
    q = 2.0 * b**3 / 27.0 - b * c / 3.0 + d
    arg = 1.5 * q / p * sqrt(-3.0 / p)
    arg = IfPos(arg - 1.0, 1.0, IfPos(-1.0 - arg, -1.0, arg))
    xi = 2.0 * sqrt(-p / 3.0) * cos(acos(arg) / 3.0) - b / 3.0
    dk = exact.far_field_series(n_terms) / scale ** (3.0 + 2.0 * np.arange(n_terms))
    depolarization = sum(float(dk[k]) * xi ** (-1.5 - k) for k in range(n_terms))
    psi_inf = -exact.field_strength * coordinates[exact.field_axis]
    return psi_inf * (1.0 - exact.c3 * exact.c4 * depolarization)


def appendix_b_admittance(exact, coordinates):
    """Y = Y0 p(x)/⟨p⟩ (eq. (A.18)) as a CoefficientFunction of SI `coordinates` (S/m²)."""
    from ngsolve import sqrt

    axes = exact.semi_axes
    support = 1.0 / sqrt(sum(coordinates[i] ** 2 / axes[i] ** 4 for i in range(3)))
    return exact.params.membrane_admittance / exact.mean_support * support


def _settings(args) -> dict:
    preset = RESOLUTIONS[args.resolution]
    chosen = {key: preset[key] if getattr(args, key) is None else getattr(args, key)
              for key in ("order", "membrane_h", "curvature_safety")}
    chosen["far_h"] = args.far_h
    if int(chosen["order"]) != chosen["order"] or not 1 <= chosen["order"] <= 8:
        raise ValueError(f"order must be an integer in [1, 8], got {chosen['order']!r}")
    for key, value in (("curvature-safety", chosen["curvature_safety"]), ("grading", args.grading)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{key} must be finite and > 0, got {value!r}")
    return chosen


def _relative_l2(weights, numerical, exact) -> float:
    diff = np.abs(numerical - exact) ** 2
    ref = np.abs(exact) ** 2
    if diff.ndim == 2:
        diff, ref = diff.sum(axis=1), ref.sum(axis=1)
    return float(np.sqrt(weights @ diff / (weights @ ref)))


def solve(semi_axes=PAPER_SEMI_AXES, field=PAPER_FIELD, frequency=500e3, *, order=2,
          membrane_h=0.5e-6, far_h=None, curvature_safety=2.0, grading=0.3, box_factor=80.0,
          bc="faces", symmetric=True, solver="auto", refinements=0) -> dict:
    """Run the benchmark; returns the result dict of :func:`run` plus the live objects under
    ``"_objects"`` (domain, solution, fields, exact) for plots and further evaluation.
    `refinements`: uniform refinements of the generated mesh (convergence studies)."""
    from ngsolve import TaskManager

    from ..electric.analytic import CoatedEllipsoid
    from ..electric.fields import (MembraneFields, evaluate, half_cell_force,
                                   membrane_quadrature, volume_quadrature)
    from ..electric.solver import si_coordinates, solve_potential
    from ..geometry import ellipsoid_domain

    if bc not in ("faces", "exact"):
        raise ValueError(f"bc must be 'faces' or 'exact', got {bc!r}")
    params = ElectricalParameters(frequency=frequency, electrode_capacitance=math.inf)
    exact = CoatedEllipsoid(semi_axes, field, params, field_axis=0)
    t0 = time.perf_counter()
    # (netgen meshes on its own threads; a TaskManager around it only adds contention)
    domain = ellipsoid_domain(semi_axes, box_factor=box_factor, field_axis=0, symmetric=symmetric,
                              order=order, membrane_h=membrane_h, far_h=far_h, grading=grading,
                              curvaturesafety=curvature_safety, split_axis=None if symmetric else 0,
                              refinements=refinements)
    t_mesh = time.perf_counter() - t0
    X = si_coordinates(domain)
    h = domain.half_lengths[0]
    solution = solve_potential(
        domain, params, {"electrode_1": field * h, "electrode_2": -field * h},
        admittance=appendix_b_admittance(exact, X),
        boundary_potential=analytic_potential_cf(exact, X) if bc == "exact" else None,
        solver=solver)

    t0 = time.perf_counter()
    quad = 2 * order + 2
    fields = MembraneFields(solution)
    direct = MembraneFields(solution, direct=True)
    with TaskManager():
        mips, points, weights = membrane_quadrature(domain.mesh, quad)
        on_gamma = points / np.sqrt((points**2 / exact.semi_axes**2).sum(axis=1))[:, None]
        traction_exact = exact.traction(on_gamma)
        error_traction = _relative_l2(weights, evaluate(fields.traction(), mips), traction_exact)
        error_direct = _relative_l2(weights, evaluate(direct.traction(), mips), traction_exact)
        error_jump = _relative_l2(weights, evaluate(fields.jump, mips), exact.jump(on_gamma))
        vmips, vpoints, vweights = volume_quadrature(domain.mesh, 2 * order)
        # the analytic branch (A.24) follows the element's region, not the point's position
        # relative to the exact ellipsoid (the curved mesh differs from it by O(h^(p+1)))
        in_cell = evaluate(domain.mesh.MaterialCF({"cell": 1.0}, default=0.0), vmips) > 0.5
        psi_exact = np.where(in_cell, exact.potential(vpoints, side="cell"),
                             exact.potential(vpoints, side="medium"))
        psi = evaluate(solution.potential(), vmips)
        error_potential = _relative_l2(vweights, psi, psi_exact)
        near = ((vpoints / (2.0 * exact.semi_axes)) ** 2).sum(axis=1) < 1.0
        error_near = _relative_l2(vweights[near], psi[near], psi_exact[near])
        force = half_cell_force(fields.traction(), domain, quad)
    analytic_force = exact.half_force()
    t_post = time.perf_counter() - t0

    result = {
        "inputs": {"semi_axes_m": list(map(float, semi_axes)), "field_V_per_m": float(field),
                   "frequency_Hz": float(frequency), "order": int(order),
                   "membrane_h_m": float(membrane_h),
                   "far_h_m": None if far_h is None else float(far_h),
                   "curvature_safety": float(curvature_safety), "grading": float(grading),
                   "box_factor": float(box_factor), "bc": bc, "symmetric": bool(symmetric),
                   "refinements": int(refinements),
                   "solver": solver, "membrane_admittance": "Y0 p(x)/<p> (eq. A.18)",
                   "electrical_parameters": dict(vars(params))},
        "ndof": int(solution.ndof),
        "n_elements": int(domain.mesh.ne),
        "n_vertices": int(domain.mesh.nv),
        "solver": solution.solver,
        "iterations": int(solution.iterations),
        "wall_times_s": {"mesh": t_mesh, **solution.timings, "post": t_post},
        "error_potential_l2": error_potential,
        "error_potential_near_l2": error_near,
        "error_traction_l2": error_traction,
        "error_traction_l2_direct_En": error_direct,
        "error_jump_l2": error_jump,
        "half_force_N": force,
        "analytic_half_force_N": analytic_force,
        "half_force_relative_error": float(force[0] / analytic_force[0] - 1.0),
        "_objects": {"domain": domain, "solution": solution, "fields": fields, "exact": exact},
    }
    return result


def run(args) -> dict:
    """The benchmark for parsed CLI `args`; writes --export-traction and --out files."""
    from ..electric.fields import nodal_loads, vertex_values
    from ..geometry import membrane_surface
    from ..io import write_csv, write_surface_vtk

    settings = _settings(args)
    result = solve(args.semi_axes, args.field, args.frequency, grading=args.grading,
                   box_factor=args.box_factor, bc=args.bc, symmetric=args.symmetric,
                   solver=args.solver, **settings)
    objects = result.pop("_objects")
    result["inputs"]["resolution"] = args.resolution
    if args.export_traction or args.export_loads or args.out:
        mesh, fields = objects["domain"].mesh, objects["fields"]
        surface = membrane_surface(mesh)
        if args.export_loads:
            loads = nodal_loads(fields.traction(), mesh, surface, order=2 * settings["order"] + 2)
            write_csv(args.export_loads, {
                "x": surface.vertices[:, 0], "y": surface.vertices[:, 1],
                "z": surface.vertices[:, 2], "fx": loads[:, 0], "fy": loads[:, 1],
                "fz": loads[:, 2]})
            result["loads_csv"] = str(args.export_loads)
        traction = vertex_values(fields.traction(), mesh, surface)
        if args.export_traction:
            write_csv(args.export_traction, {
                "x": surface.vertices[:, 0], "y": surface.vertices[:, 1],
                "z": surface.vertices[:, 2], "fx": traction[:, 0], "fy": traction[:, 1],
                "fz": traction[:, 2]})
            result["traction_csv"] = str(args.export_traction)
        if args.out:
            path = Path(args.out) / "ellipsoid_membrane.vtp"
            exact = objects["exact"]
            write_surface_vtk(path, surface.vertices, surface.triangles, point_data={
                "jump_V": vertex_values(fields.jump, mesh, surface),
                "E_cell_V_per_m": vertex_values(fields.field("cell"), mesh, surface),
                "E_medium_V_per_m": vertex_values(fields.field("medium"), mesh, surface),
                "traction_N_per_m2": traction,
                "traction_analytic_N_per_m2": exact.traction(surface.vertices)})
            result["vtk"] = str(path)
    return result


def summary(result: dict) -> str:
    inputs, t = result["inputs"], result["wall_times_s"]
    model = "one-eighth" if inputs["symmetric"] else "full"
    lines = [
        f"coated ellipsoid (paper §5.1): p = {inputs['order']}, {model} model, "
        f"bc = {inputs['bc']}, {result['ndof']} dofs, {result['solver']} solver"
        + (f" ({result['iterations']} CG iterations)" if result["iterations"] else ""),
        f"  relative L2 error   potential {result['error_potential_l2']:.3e} (domain, the paper's "
        f"metric)   {result['error_potential_near_l2']:.3e} (near field, within 2 x the "
        f"semi-axes)   jump [psi] {result['error_jump_l2']:.3e}",
        f"  relative L2 error   traction {result['error_traction_l2']:.3e} (eq. 36)   "
        f"{result['error_traction_l2_direct_En']:.3e} (E_n = -grad psi . n)"
        + ("\n  (bc = faces: includes the finite-box error, ~2e-5 in the potential at box factor "
           "80; --bc exact gives the discretisation error alone)" if inputs["bc"] == "faces"
           else ""),
        f"  half-cell force x > 0   {result['half_force_N'][0] * 1e12:.3f} pN   Appendix B "
        f"(this package) {result['analytic_half_force_N'][0] * 1e12:.3f} pN   "
        f"(relative error {result['half_force_relative_error']:+.2e}; the paper's COMSOL "
        "value: 231 pN)",
        f"  wall time (s)   mesh {t['mesh']:.2f}   assemble {t['assemble']:.2f}   solve "
        f"{t['solve']:.2f}   post {t['post']:.2f}",
    ]
    return "\n".join(lines)
