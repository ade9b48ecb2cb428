"""`rbc-ngs ellipsoid`: coated ellipsoid in a uniform field, the validation of §5.1.

The ellipsoid (semi-axes ``AX`` along the field x, ``AY``, ``AZ``) sits at the centre of a box
whose sides are `box_factor` × the semi-axes; its membrane admittance varies as in Appendix B,
``Y = Y0 p(x)/⟨p⟩`` (eq. (A.18), DESIGN.md), so that the numerical problem (16) is exactly the one
solved analytically by :class:`rbc_ngs.electric.analytic.CoatedEllipsoid`. Boundary conditions
(``--bc``): ``faces`` is the paper's set-up — ideal electrodes on the two faces normal to the field
with the voltage E∞ × box length, insulating elsewhere; ``exact`` imposes the analytic potential on
the outer faces, which isolates the discretisation error (the finite box alone changes the
membrane jump by ~1e-4, see docs/validation/results/ellipsoid.md). By default the one-eighth model is
solved (the paper's); ``--full`` meshes the whole box, split at x = 0.

Reported errors are relative L² errors, at the integration points of the curved mesh against the
analytic solution (eq. (A.24) for Ψ, eqs. (A.28)–(A.29) for f_Γ at the membrane points scaled onto
the ellipsoid):

- ``error_potential_l2``: Ψ over the whole domain — the paper's metric (§5.1). It is dominated by
  the far field, where Ψ ≈ −E∞·x: a cell potential Ψ ≡ 0 would register as ~3e-5;
- ``error_potential_near_l2``: Ψ over the near field, cell plus medium with
  Σ (x_i / (2 a_i))² < 1 (within twice the semi-axes), which the cell's solution dominates;
- ``error_jump_l2``: the transmembrane potential [Ψ] over Γ;
- ``error_traction_l2``: f_Γ over Γ, E_n from eq. (36) (and ``_direct_En`` from −∇Ψ·n).

The benchmark is run with ideal electrodes (Ce = ∞): the analytic problem has no electrode layer,
so an ``electrical.electrode_capacitance`` other than ``inf`` is rejected (ValueError).

Python: ``simulate(Settings(...), *, out=None) -> Result``; ``Result.to_dict()`` is the JSON of
``rbc-ngs ellipsoid --json``.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path
from typing import ClassVar

import numpy as np

from .. import checks, registry
from ..params import ElectricalParameters, electrical_at
from ..units import option

PAPER_SEMI_AXES = (7.05e-6, 2.32e-6, 1.22e-6)
PAPER_FIELD = 1.25e5  # V/m
# order p, membrane mesh size (m), netgen curvature safety
RESOLUTIONS = {
    "coarse": dict(order=2, membrane_h=0.5e-6, curvature_safety=2.0),
    "medium": dict(order=3, membrane_h=0.5e-6, curvature_safety=3.0),
    "fine": dict(order=4, membrane_h=0.5e-6, curvature_safety=5.0),
}


IDEAL_ELECTRODES = ElectricalParameters(electrode_capacitance=math.inf)


@dataclasses.dataclass(frozen=True)
class Settings:
    """Inputs of the benchmark (SI), validated on construction. `order`, `membrane_h`,
    `curvature_safety` None: from `resolution`; `far_h` None: a tenth of the largest box half
    length. `frequency` is an alias of ``electrical.frequency``; `electrical` must have ideal
    electrodes (Appendix B has no electrode layer). `export_traction`: CSV file of the vertex
    tractions, or None; `export_loads`: CSV file of the consistent nodal loads (N), or None.
    `refinements`: uniform refinements of the generated mesh.

    `moved_from` (semi-axes, m): mesh that ellipsoid instead and move the mesh with the coupled
    experiment's mesh motion (:class:`rbc_ngs.coupling.MeshMotion`, one increment) so that the
    membrane vertices land on the ellipsoid of `semi_axes` (displacement by the linear map
    between the two); with `remesh`, the moved mesh is then remeshed as the coupled experiment
    does (:func:`rbc_ngs.coupling.remesh`). The errors are against Appendix B for `semi_axes`.
    A moved mesh keeps its triangles, so a mesh made for a blunter ellipsoid is too coarse at the
    target's sharper tips (a density error, not one of the motion: docs/validation/results/ellipsoid.md).
    With `size_for_target` (default) the ellipsoid `moved_from` is therefore meshed with
    netgen's curvature safety multiplied by κ_max(semi_axes)/κ_max(moved_from) when that exceeds
    1 (:func:`curvature_ratio`), so that its tips have, once moved, about the density netgen
    gives the target; False meshes it as it would be meshed for itself."""

    semi_axes: tuple = option(PAPER_SEMI_AXES, "m", "semi-axes")  # AX along the field x
    field: float = option(PAPER_FIELD, "V/m", "E∞")
    frequency: float | None = option(None, "Hz", "frequency")  # alias of electrical.frequency
    resolution: str = "coarse"
    order: int | None = None
    membrane_h: float | None = option(None, "m", "membrane mesh size")
    far_h: float | None = option(None, "m", "far-field mesh size")
    curvature_safety: float | None = None
    grading: float = 0.3
    box_factor: float = 80.0
    bc: str = "faces"
    symmetric: bool = True
    solver: str = "auto"
    refinements: int = 0
    moved_from: tuple | None = option(None, "m", "meshed semi-axes")
    remesh: bool = False
    size_for_target: bool = True
    export_traction: str | None = None
    export_loads: str | None = None
    electrical: ElectricalParameters | None = None

    PATHS: ClassVar[tuple] = ("export_traction", "export_loads")  # relative to the config file

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        put("semi_axes", checks.reals("semi_axes", self.semi_axes, 3, 0.0, low_open=True))
        put("field", checks.real("field", self.field))
        electrical = electrical_at(self.frequency, self.electrical, IDEAL_ELECTRODES)
        if not electrical.ideal_electrodes:
            raise ValueError("electrical.electrode_capacitance must be inf: the ellipsoid "
                             "benchmark has ideal electrodes (Appendix B has no electrode layer), "
                             f"got {electrical.electrode_capacitance!r}")
        put("electrical", electrical)
        put("frequency", electrical.frequency)
        checks.choice("resolution", self.resolution, sorted(RESOLUTIONS))
        if self.order is not None:
            put("order", checks.integer("order", self.order, 1, 8))
        for name in ("membrane_h", "far_h", "curvature_safety"):
            if getattr(self, name) is not None:
                put(name, checks.real(name, getattr(self, name), 0.0, low_open=True))
        put("grading", checks.real("grading", self.grading, 0.0, low_open=True))
        put("box_factor", checks.real("box_factor", self.box_factor, 2.0, low_open=True))
        checks.choice("bc", self.bc, ("faces", "exact"))
        put("symmetric", checks.flag("symmetric", self.symmetric))
        checks.choice("solver", self.solver, ("auto", "direct", "cg"))
        put("refinements", checks.integer("refinements", self.refinements, 0))
        if self.moved_from is not None:
            put("moved_from", checks.reals("moved_from", self.moved_from, 3, 0.0, low_open=True))
        put("remesh", checks.flag("remesh", self.remesh))
        put("size_for_target", checks.flag("size_for_target", self.size_for_target))
        if self.remesh and self.moved_from is None:
            raise ValueError("remesh needs moved_from (the remesh of a moved mesh)")
        put("export_traction", checks.optional_path("export_traction", self.export_traction))
        put("export_loads", checks.optional_path("export_loads", self.export_loads))

    @property
    def mesh(self) -> dict:
        """order, membrane_h, curvature_safety (the preset's unless given; for a mesh to be moved,
        scaled by :func:`curvature_ratio` with `size_for_target`) and far_h of the mesh made."""
        preset = dict(RESOLUTIONS[self.resolution], far_h=self.far_h)
        sizes = {k: preset[k] if getattr(self, k) is None else getattr(self, k) for k in preset}
        if self.moved_from is not None and self.size_for_target:
            sizes["curvature_safety"] *= max(1.0, curvature_ratio(self.semi_axes, self.moved_from))
        return sizes


def curvature_ratio(target, meshed) -> float:
    """κ_max(target)/κ_max(meshed), κ_max = a/c² the largest principal curvature of an ellipsoid
    with largest and smallest semi-axes a and c (at the ends of its long axis)."""
    def largest(semi_axes):
        a = sorted(semi_axes)
        return a[2] / a[0] ** 2
    return largest(target) / largest(meshed)


@dataclasses.dataclass
class Result(registry.Reported):
    """A finished benchmark: `data` (every reported number, :meth:`to_dict`), the live objects
    (`domain`, `solution`, `fields`: :class:`~rbc_ngs.electric.MembraneFields`, `exact`:
    :class:`~rbc_ngs.electric.CoatedEllipsoid`) for plots and further evaluation, and the
    `settings` it ran (their exports, :func:`write_outputs`)."""

    EXPERIMENT = "ellipsoid"
    data: dict
    domain: object
    solution: object
    fields: object
    exact: object
    settings: Settings


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = Settings()
    parser.add_argument("--semi-axes", nargs=3, type=float, metavar=("AX", "AY", "AZ"),
                        default=list(d.semi_axes), help="semi-axes (m), AX along the field x")
    parser.add_argument("--field", type=float, default=d.field, help="E∞ (V/m)")
    parser.add_argument("--frequency", type=float, default=d.frequency,
                        help="frequency (Hz), alias of electrical.frequency")
    parser.add_argument("--resolution", choices=sorted(RESOLUTIONS), default=d.resolution,
                        help="preset of order and mesh sizes (explicit flags override it)")
    parser.add_argument("--order", type=int, help="polynomial order p (mesh curved to p)")
    parser.add_argument("--membrane-h", type=float, help="mesh size on the membrane (m)")
    parser.add_argument("--far-h", type=float, help="mesh size far from the cell (m)")
    parser.add_argument("--curvature-safety", type=float,
                        help="netgen curvaturesafety (refines the strongly curved tips)")
    parser.add_argument("--grading", type=float, default=d.grading, help="netgen mesh grading")
    parser.add_argument("--box-factor", type=float, default=d.box_factor,
                        help="box sides / semi-axes (the paper: 80)")
    parser.add_argument("--bc", choices=("faces", "exact"), default=d.bc,
                        help="faces: voltage between the faces normal to the field (paper); "
                             "exact: analytic potential on the outer boundary")
    parser.add_argument("--full", dest="symmetric", action="store_false",
                        help="mesh the whole box (default: the one-eighth model)")
    parser.add_argument("--solver", choices=("auto", "direct", "cg"), default=d.solver,
                        help="linear solver: direct (sparse Cholesky), cg (CG with a two-level "
                             "preconditioner) or auto (direct up to 25,000 dofs, else cg)")
    parser.add_argument("--refinements", type=int, default=d.refinements,
                        help="uniform refinements of the generated mesh")
    parser.add_argument("--moved-from", nargs=3, type=float, metavar=("AX0", "AY0", "AZ0"),
                        help="mesh the ellipsoid of these semi-axes (m) and move the mesh with the "
                             "coupling's mesh motion onto --semi-axes (a mesh-motion check)")
    parser.add_argument("--remesh", action="store_true",
                        help="with --moved-from: remesh the moved mesh as electrodeform does")
    parser.add_argument("--no-size-for-target", dest="size_for_target", action="store_false",
                        help="with --moved-from: mesh that ellipsoid as for itself (default: "
                             "its curvature safety scaled for the target's sharper tips)")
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


def ellipsoid_projection(semi_axes, unit: float):
    """The radial projection x → x / sqrt(Σ x_i²/a_i²) onto the ellipsoid of `semi_axes` (m), a
    3-vector CoefficientFunction of the mesh coordinates (mesh units, `unit` m each); it keeps the
    coordinate planes, the symmetry planes of the one-eighth model."""
    from ngsolve import CF, sqrt, x, y, z

    a = np.asarray(semi_axes, dtype=float) / unit
    return CF((x, y, z)) / sqrt((x / a[0]) ** 2 + (y / a[1]) ** 2 + (z / a[2]) ** 2)


def _moved(domain, meshed, target, remesh: bool, far_h, grading: float):
    """`domain` (the ellipsoid `meshed`) moved by the coupling's mesh motion onto the ellipsoid
    `target` (membrane vertex x → diag(target/meshed) x), its curved membrane then projected onto
    the target (:func:`rbc_ngs.coupling.project_membrane`: the shape is known here), remeshed if
    `remesh` (far field `far_h`, m, default a tenth of the largest box half length, as meshed).
    Returns (domain, quality of the moved mesh)."""
    from .. import coupling
    from ..geometry import membrane_surface

    surface = membrane_surface(domain.mesh)
    motion = coupling.MeshMotion(domain.mesh, surface.vertex_numbers, unit=domain.unit)
    stretch = np.asarray(target, dtype=float) / np.asarray(meshed, dtype=float) - 1.0
    quality = motion.apply(surface.vertices * stretch)["quality"]
    coupling.project_membrane(domain, motion, ellipsoid_projection(target, domain.unit))
    if remesh:
        far_h = float(np.max(domain.half_lengths)) / 10.0 if far_h is None else far_h
        domain = coupling.remesh(domain, motion, maxh=far_h, grading=grading)
    return domain, quality


def _domain(s: Settings):
    """The electric domain of the benchmark and the quality of its moved mesh (None unless
    `moved_from`): the ellipsoid of `semi_axes` meshed directly, or that of `moved_from` moved
    onto it (and remeshed with `remesh`)."""
    from ..geometry import ellipsoid_domain

    mesh_sizes = s.mesh
    meshed = s.semi_axes if s.moved_from is None else s.moved_from
    # (netgen meshes on its own threads; a TaskManager around it only adds contention)
    domain = ellipsoid_domain(meshed, box_factor=s.box_factor, field_axis=0,
                              symmetric=s.symmetric, order=mesh_sizes["order"],
                              membrane_h=mesh_sizes["membrane_h"], far_h=mesh_sizes["far_h"],
                              grading=s.grading, curvaturesafety=mesh_sizes["curvature_safety"],
                              split_axis=None if s.symmetric else 0, refinements=s.refinements)
    if s.moved_from is None:
        return domain, None
    return _moved(domain, meshed, s.semi_axes, s.remesh, mesh_sizes["far_h"], s.grading)


def _errors(exact, domain, solution, fields, order: int) -> dict:
    """Relative L2 errors against Appendix B — the potential (over the box and within 2 × the
    semi-axes), the traction f_Γ with E_n from eq. (36) and from −∇Ψ·n, the jump [Ψ] — on the
    membrane quadrature of degree 2p + 2 (as the loads use) and the volume one of degree 2p, and
    the half-cell force ``half_force_vector_N`` (eq. 7₂, 10) on the same membrane rule."""
    from ngsolve import TaskManager

    from ..electric.fields import (MembraneFields, evaluate, half_cell_force,
                                   membrane_quadrature, volume_quadrature)

    quad = 2 * order + 2
    direct = MembraneFields(solution, direct=True)
    with TaskManager():
        mips, points, weights = membrane_quadrature(domain.mesh, quad)
        on_gamma = points / np.sqrt((points**2 / exact.semi_axes**2).sum(axis=1))[:, None]
        traction_exact = exact.traction(on_gamma)
        errors = {
            "error_traction_l2": _relative_l2(weights, evaluate(fields.traction(), mips),
                                              traction_exact),
            "error_traction_l2_direct_En": _relative_l2(weights, evaluate(direct.traction(), mips),
                                                        traction_exact),
            "error_jump_l2": _relative_l2(weights, evaluate(fields.jump, mips),
                                          exact.jump(on_gamma))}
        vmips, vpoints, vweights = volume_quadrature(domain.mesh, 2 * order)
        # the analytic branch (A.24) follows the element's region, not the point's position
        # relative to the exact ellipsoid (the curved mesh differs from it by O(h^(p+1)))
        in_cell = evaluate(domain.mesh.MaterialCF({"cell": 1.0}, default=0.0), vmips) > 0.5
        psi_exact = np.where(in_cell, exact.potential(vpoints, side="cell"),
                             exact.potential(vpoints, side="medium"))
        psi = evaluate(solution.potential(), vmips)
        near = ((vpoints / (2.0 * exact.semi_axes)) ** 2).sum(axis=1) < 1.0
        errors.update(error_potential_l2=_relative_l2(vweights, psi, psi_exact),
                      error_potential_near_l2=_relative_l2(vweights[near], psi[near],
                                                           psi_exact[near]),
                      half_force_vector_N=half_cell_force(fields.traction(), domain, quad))
    return errors


def _forces(force, analytic) -> dict:
    """The reported half-cell forces (N): the signed x components (negative = compressive), the
    vectors, and the relative error of the x component (None where Appendix B's vanishes)."""
    return {"half_force_x_N": float(force[0]), "analytic_half_force_x_N": float(analytic[0]),
            "half_force_vector_N": force, "analytic_half_force_vector_N": analytic,
            "half_force_relative_error": (float(force[0] / analytic[0] - 1.0)
                                          if analytic[0] != 0 else None)}


def _relative_l2(weights, numerical, exact) -> float | None:
    """Relative L² error; None (undefined) when the exact field vanishes (zero applied field)."""
    diff = np.abs(numerical - exact) ** 2
    ref = np.abs(exact) ** 2
    if diff.ndim == 2:
        diff, ref = diff.sum(axis=1), ref.sum(axis=1)
    norm = weights @ ref
    return float(np.sqrt(weights @ diff / norm)) if norm > 0 else None


def simulate(settings: Settings, *, stops=None, on_step=None, out=None,
             progress: bool = False) -> Result:
    """Run the benchmark; with `out`, write ``ellipsoid_membrane.vtp`` there (vertex values of
    [Ψ], the fields on both sides and the numerical and analytic tractions), and the CSV
    ``settings.export_traction`` if set. (No progress bar: a single linear solve.) The benchmark
    has no load path: `stops` must be None, and `on_step` is never called."""
    if stops is not None:
        raise ValueError("stops: the ellipsoid benchmark has no load path (one linear solve)")

    from .. import config
    from ..electric.analytic import CoatedEllipsoid
    from ..electric.fields import MembraneFields
    from ..electric.solver import si_coordinates, solve_potential
    from ..io import check_output_file

    s, mesh_sizes = settings, settings.mesh
    if s.export_traction:  # checked before the computation, whose result it would lose
        check_output_file(s.export_traction, "export_traction")
    order, params, field = mesh_sizes["order"], s.electrical, s.field
    exact = CoatedEllipsoid(s.semi_axes, field, params, field_axis=0)
    t0 = time.perf_counter()
    domain, quality = _domain(s)
    t_mesh = time.perf_counter() - t0
    X = si_coordinates(domain)
    h = domain.half_lengths[0]
    solution = solve_potential(
        domain, params, {"electrode_1": field * h, "electrode_2": -field * h},
        admittance=appendix_b_admittance(exact, X),
        boundary_potential=analytic_potential_cf(exact, X) if s.bc == "exact" else None,
        solver=s.solver)

    t0 = time.perf_counter()
    fields = MembraneFields(solution)
    errors = _errors(exact, domain, solution, fields, order)
    analytic_force = exact.half_force()
    force = errors.pop("half_force_vector_N")
    t_post = time.perf_counter() - t0

    data = {
        **config.echo(s),
        "mesh": {"order": int(order), "membrane_h_m": mesh_sizes["membrane_h"],
                 "far_h_m": mesh_sizes["far_h"], "curvature_safety": mesh_sizes["curvature_safety"]},
        "membrane_admittance": "Y0 p(x)/<p> (eq. A.18)",
        "ndof": int(solution.ndof),
        "n_elements": int(domain.mesh.ne),
        "n_vertices": int(domain.mesh.nv),
        "solver": solution.solver,
        "iterations": int(solution.iterations),
        "wall_times_s": {"mesh": t_mesh, **solution.timings, "post": t_post},
        **errors, **_forces(force, analytic_force),
        "mesh_quality": quality,
    }
    result = Result(data, domain, solution, fields, exact, s)
    if s.export_traction or s.export_loads or out is not None:
        write_outputs(result, out)
    return result


def write_outputs(result: Result, out) -> None:
    """The files of `result`: the CSVs of its settings' ``export_loads`` (consistent nodal loads)
    and ``export_traction`` (vertex tractions), and with `out` (None: none)
    ``ellipsoid_membrane.vtp``; their paths are added to ``result.data``."""
    from ..electric.fields import nodal_loads, vertex_values
    from ..geometry import membrane_surface
    from ..io import (ELECTRIC_FIELD_CELL, ELECTRIC_FIELD_MEDIUM, TRACTION, TRACTION_ANALYTIC,
                      TRANSMEMBRANE_POTENTIAL, write_csv, write_surface_vtk)

    mesh, fields, settings = result.domain.mesh, result.fields, result.settings
    surface = membrane_surface(mesh)
    if settings.export_loads:
        loads = nodal_loads(fields.traction(), mesh, surface, order=2 * result.domain.order + 2)
        write_csv(settings.export_loads, {
            "x": surface.vertices[:, 0], "y": surface.vertices[:, 1],
            "z": surface.vertices[:, 2], "fx": loads[:, 0], "fy": loads[:, 1],
            "fz": loads[:, 2]})
        result.data["loads_csv"] = str(settings.export_loads)
    traction = vertex_values(fields.traction(), mesh, surface)
    export_traction = settings.export_traction
    if export_traction:
        write_csv(export_traction, {
            "x": surface.vertices[:, 0], "y": surface.vertices[:, 1],
            "z": surface.vertices[:, 2], "fx": traction[:, 0], "fy": traction[:, 1],
            "fz": traction[:, 2]})
        result.data["traction_csv"] = str(export_traction)
    if out is not None:
        path = Path(out) / "ellipsoid_membrane.vtp"
        write_surface_vtk(path, surface.vertices, surface.triangles, point_data={
            TRANSMEMBRANE_POTENTIAL: vertex_values(fields.jump, mesh, surface),
            ELECTRIC_FIELD_CELL: vertex_values(fields.field("cell"), mesh, surface),
            ELECTRIC_FIELD_MEDIUM: vertex_values(fields.field("medium"), mesh, surface),
            TRACTION: traction,
            TRACTION_ANALYTIC: result.exact.traction(surface.vertices)})
        result.data["vtk"] = str(path)


def _format(value, spec: str) -> str:
    return "undefined" if value is None else format(value, spec)


def summary(result: dict) -> str:
    """Relative errors are 'undefined' at zero field (the exact fields vanish)."""
    inputs, t = result["inputs"], result["wall_times_s"]
    model = "one-eighth" if inputs["symmetric"] else "full"
    lines = [
        f"coated ellipsoid (paper §5.1): p = {result['mesh']['order']}, {model} model, "
        f"bc = {inputs['bc']}, {result['ndof']} dofs, {result['solver']} solver"
        + (f" ({result['iterations']} CG iterations)" if result["iterations"] else ""),
        f"  relative L2 error   potential {_format(result['error_potential_l2'], '.3e')} (domain, "
        f"the paper's metric)   {_format(result['error_potential_near_l2'], '.3e')} (near "
        f"field, within 2 x the semi-axes)   jump [psi] {_format(result['error_jump_l2'], '.3e')}",
        f"  relative L2 error   traction {_format(result['error_traction_l2'], '.3e')} (eq. 36)   "
        f"{_format(result['error_traction_l2_direct_En'], '.3e')} (E_n = -grad psi . n)"
        + ("\n  (bc = faces: includes the finite-box error, ~2e-5 in the potential at box factor "
           "80; --bc exact gives the discretisation error alone)" if inputs["bc"] == "faces"
           else ""),
        *([f"  mesh moved from semi-axes {inputs['moved_from_m']} m (quality "
           f"{result['mesh_quality']:.3f}, curvature safety {result['mesh']['curvature_safety']:.3g})"
           + (", remeshed" if inputs["remesh"] else "")]
          if inputs.get("moved_from_m") else []),
        f"  half-cell force x > 0   {result['half_force_x_N'] * 1e12:.3f} pN   Appendix B "
        f"(this package) {result['analytic_half_force_x_N'] * 1e12:.3f} pN   (relative error "
        f"{_format(result['half_force_relative_error'], '+.2e')}; the paper's COMSOL value: "
        "231 pN)",
        f"  wall time (s)   mesh {t['mesh']:.2f}   assemble {t['assemble']:.2f}   solve "
        f"{t['solve']:.2f}   post {t['post']:.2f}",
    ]
    return "\n".join(lines)
