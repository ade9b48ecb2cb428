"""Optical-tweezers stretching of a RBC (paper §5.2, Fig. 5–7): ``rbc-ngs tweezers``.

The full cell (``[cell]``, :class:`~rbc_ngs.geometry.CellShape`: by default the biconcave cell of
eq. 58, Table 2; symmetry axis z) is discretised with the shell model of
§4.2 and the membrane law of Table 3. Two rigid beads hold the rim at the diametrically opposite
points (±R, 0, 0) (the cell's extreme points along x): the contact nodes of a bead are those within half the contact diameter D (1.1 µm)
of its rim point, and they share one x-displacement (one reduced dof per bead, rigid bead), on which
the bead force ±F acts (distributed over the contact nodes by their lumped areas; with the shared
dof only the total enters the equilibrium (40)). F grows in uniform load steps to F_max, each solved
by Newton's method with adaptive sub-steps (:mod:`rbc_ngs.mechanics.newton`); the load path also
stops at the forces of the measurements, where the diameters are compared with them.

Symmetry (``symmetry``). The loaded problem is symmetric about the planes x = 0, y = 0 and z = 0.

- ``"eighth"`` (default; the paper's one-eighth model): the membrane mesh is one eighth of the cell
  (x, y, z ≥ 0, meshed by netgen) mirrored to the full closed surface, and the displacements are
  restricted to mirror-symmetric fields by ``u = T ũ``: the mirror images of a node share its
  displacement up to the signs of the mirrors, and a node on a symmetry plane does not move across
  it. This removes all six rigid-body motions. By the principle of symmetric criticality a
  symmetric equilibrium of the reduced problem is an equilibrium of the full cell: the constrained
  dofs carry no reaction (reported). Modes that break the symmetry are excluded, as in the paper.
- ``"none"``: any closed mesh (``cell_surface``, which is not mirror symmetric) and no symmetry
  imposed. The rigid beads already forbid rotations about y and z (they would move the contact
  nodes by different amounts along x); the four remaining rigid-body motions are removed by
  supports that the symmetric solution satisfies, at the poles P± (where the membrane crosses the z
  axis; the biconcave cell's (0, 0, ±f(0))): u_x(P+) = 0,
  u_y(P+) = u_y(P−) = 0, u_z(P+) = −u_z(P−). They are minimal and the loads self-equilibrated, so
  their reactions vanish. Without the symmetry, the compressed flanks of the rim (y ≈ ±2.5 µm) can
  buckle out of plane at the larger forces, which the Newton solver may not get through.

The largest reaction at the constrained dofs divided by F is ``max_reaction_relative``.

Diameters (Fig. 5, DESIGN.md): axial = extent of the deformed cell along x (the stretch axis),
transverse = along y, polar = along z (the symmetry axis). They are compared with the optical
tweezers measurements of Mills et al. (2004) shipped in ``rbc_ngs/data``.

Python: ``simulate(Settings(...), *, stops=None, on_step=None, out=None, progress=False,
overwrite=False) -> Result``; ``Result.to_dict()`` is the JSON of ``rbc-ngs tweezers --json``.
"""
from __future__ import annotations

import csv
import dataclasses
import io
import math
import re
import time
from importlib import resources
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .. import checks, registry
from ..coupling import consistent_nodal_loads
from ..geometry import LENGTH_UNIT, CellShape, MembraneSurface, cell_surface, diameters
from ..loading import Loading
from ..mechanics.constitutive import small_strain_moduli
from ..mechanics.dynamics import TimeOptions, TimePath, integrate
from ..mechanics.model import ShellModel
from ..mechanics.newton import (ConvergenceError, LinearConstraints, LoadPath, NewtonOptions,
                                solve_load_steps)
from ..mechanics.viscosity import MembraneDissipation
from ..params import MembraneParameters
from ..units import option
from . import tweezers_files as files

# membrane mesh size per resolution; full-cell triangles coarse/medium/fine: 1,440 / 4,040 / 13,080
# (mirrored eighth: 180 / 505 / 1,635 per eighth, the paper had 524) or 1,468 / 4,140 / 13,174 (netgen)
RESOLUTIONS = {"coarse": 0.45e-6, "medium": 0.27e-6, "fine": 0.15e-6}
SYMMETRIES = ("eighth", "none")
#: Every file a run writes to its folder (`overwrite` removes these and nothing else).
OUTPUT_FILES = re.compile(r"(tweezers_\d{3,}\.vtp|tweezers\.pvd|tweezers_diameters\.(csv|png)|"
                          + files.FILES + r")\Z")
MILLS2004 = "mills2004_optical_tweezers.csv"


@dataclasses.dataclass(frozen=True)
class Settings:
    """Inputs of the experiment (SI), validated on construction. `maxh` None: from `resolution`."""

    force_max: float = option(200e-12, "N", "F_max")  # on each bead
    steps: int = 16                   # uniform load steps
    contact_diameter: float = option(1.1e-6, "m", "contact diameter")
    resolution: str = "medium"
    maxh: float | None = option(None, "m", "membrane mesh size")
    symmetry: str = "eighth"
    residual_tol: float = 1e-8        # Newton's relative residual tolerance (NewtonOptions)
    membrane: MembraneParameters = MembraneParameters()
    cell: CellShape = CellShape()
    loading: Loading = Loading()

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        registry.check_sections(self)
        diameter = self.cell.diameter
        put("force_max", checks.real("force_max", self.force_max, 0.0, low_open=True))
        put("steps", checks.integer("steps", self.steps, 1))
        put("contact_diameter", checks.real("contact_diameter", self.contact_diameter, 0.0,
                                            diameter, low_open=True, high_open=True))
        checks.choice("resolution", self.resolution, tuple(RESOLUTIONS))
        if self.maxh is not None:
            put("maxh", checks.real("maxh", self.maxh, 0.0, diameter, low_open=True,
                                    high_open=True))
        checks.choice("symmetry", self.symmetry, SYMMETRIES)
        put("residual_tol", checks.real("residual_tol", self.residual_tol, 0.0, 1.0,
                                        low_open=True, high_open=True))


@dataclasses.dataclass
class Result(registry.Reported):
    """A finished (or, attached to a ConvergenceError, partial) run: `data` (every reported
    number, :meth:`to_dict`), the mesh, the model, the load path and the constraints u = T ũ
    (rigid beads, symmetry) under which it was solved."""

    EXPERIMENT = "tweezers"
    data: dict
    surface: MembraneSurface
    model: ShellModel
    path: LoadPath | TimePath
    constraints: LinearConstraints

    def states_at(self, stops) -> list:
        """The states of the path at the `stops` given to :func:`simulate` (each landed on
        exactly): bead forces (N) of a static run, times (s) of a time-dependent one (a fit's
        measured loads or times). ValueError for a stop the path did not reach."""
        timed = isinstance(self.path, TimePath)
        scale = 1.0 if timed else self.data["inputs"]["force_max_N"]
        at = np.array([s.time if timed else s.load_factor for s in self.path.steps]) * scale
        found = [int(np.argmin(np.abs(at - stop))) for stop in np.atleast_1d(stops)]
        if any(abs(at[k] - stop) > 1e-9 * max(abs(stop), 1e-300) for k, stop in
               zip(found, np.atleast_1d(stops))):
            raise ValueError("stops: the path has no state at some of them")
        return [self.path.steps[k] for k in found]


def contact_nodes(vertices: np.ndarray, centre, diameter: float) -> np.ndarray:
    """Nodes of the circular contact area of diameter D about the rim point `centre` (within D/2)."""
    nodes = np.flatnonzero(np.linalg.norm(vertices - np.asarray(centre), axis=1) <= 0.5 * diameter)
    if nodes.size < 3:
        raise ValueError(f"contact_diameter {diameter:g} m holds only {nodes.size} mesh node(s); "
                         "use a larger contact diameter or a finer mesh")
    return nodes


def tweezers_constraints(vertices: np.ndarray, beads: tuple[np.ndarray, np.ndarray],
                         pole_z: float):
    """Rigid beads (one shared x-dof each) and the four symmetric minimal supports at the poles
    (0, 0, ±pole_z) (m; the nearest nodes).

    Returns (LinearConstraints, support dofs whose reactions must vanish).
    """
    top = int(np.argmin(np.linalg.norm(vertices - [0.0, 0.0, pole_z], axis=1)))
    bottom = int(np.argmin(np.linalg.norm(vertices - [0.0, 0.0, -pole_z], axis=1)))
    fixed = [3 * top, 3 * top + 1, 3 * bottom + 1]
    pair = [3 * top + 2, 3 * bottom + 2]
    tied = [3 * beads[0], 3 * beads[1], (np.array(pair), np.array([1.0, -1.0]))]
    constraints = LinearConstraints.from_dofs(3 * len(vertices), fixed=fixed, tied=tied)
    return constraints, np.array(fixed + pair)


def eighth_cell_surface(maxh: float, cell: CellShape | None = None) -> MembraneSurface:
    """The membrane of `cell` (default: the biconcave cell, eq. 58) meshed by netgen on one eighth
    (x, y, z ≥ 0) and mirrored about the three coordinate planes: a closed, outward,
    mirror-symmetric triangulation (m)."""
    import netgen.meshing as nm
    from netgen.occ import Box, OCCGeometry, Pnt

    cell = cell or CellShape()
    solid = cell.solid()
    for face in solid.faces:
        face.name = "membrane"
    box = Box(Pnt(0, 0, 0), Pnt(*(2 * cell.half_extents / LENGTH_UNIT)))
    tiny = 1e-9 * cell.diameter  # coordinates closer than this coincide
    ngmesh = OCCGeometry(solid * box).GenerateMesh(maxh=maxh / LENGTH_UNIT,
                                                   perfstepsend=nm.MeshingStep.MESHSURFACE)
    faces = [i for i in range(ngmesh.GetNFaceDescriptors())
             if ngmesh.FaceDescriptor(i + 1).bcname == "membrane"]
    elements = ngmesh.Elements2D().NumPy()
    keep = np.isin(np.asarray(elements["index"]) - 1, faces)
    tris = np.asarray(elements["nodes"])[keep, :3].astype(np.int64) - 1
    points = np.asarray(ngmesh.Coordinates()) * LENGTH_UNIT
    points[np.abs(points) < tiny] = 0.0  # nodes on the cut planes lie on them exactly
    copies, offset = [], 0
    for signs in np.array(np.meshgrid([1, -1], [1, -1], [1, -1])).T.reshape(-1, 3):
        # a mirror reverses the orientation; swapping the first two vertices keeps the first edge
        # (the shell's lattice axis g1, eq. 48) the mirror image of the original's, so that the
        # discrete energy is exactly mirror invariant
        t = tris if np.prod(signs) > 0 else tris[:, [1, 0, 2]]
        copies.append((points * signs, t + offset))
        offset += len(points)
    allpoints = np.vstack([p for p, _ in copies])
    alltris = np.vstack([t for _, t in copies])
    # merge the copies' coincident nodes (those on the planes), drop netgen's unused points
    _, first, inverse = np.unique(np.round(allpoints / tiny), axis=0,
                                  return_index=True, return_inverse=True)
    alltris = inverse.ravel()[alltris]
    used, compact = np.unique(alltris, return_inverse=True)
    vertices = allpoints[first][used]
    triangles = compact.reshape(alltris.shape)
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    if np.einsum("ij,ij->", a, np.cross(b, c)) < 0:
        triangles = triangles[:, [1, 0, 2]]
    return MembraneSurface(vertices=vertices, triangles=triangles,
                           vertex_numbers=np.arange(len(vertices)))


def symmetric_constraints(vertices: np.ndarray, beads: tuple[np.ndarray, np.ndarray]):
    """Mirror-symmetric displacements of a mirror-symmetric mesh, with rigid beads.

    A node and its mirror images (its orbit) share one unknown per component c, entering node i
    with the sign of its coordinate x_c; a component normal to a symmetry plane the node lies on is
    zero. The x-dofs of all contact nodes share one unknown (the two beads move symmetrically).
    Returns (LinearConstraints, the constrained-to-zero dofs whose reactions must vanish).
    """
    tiny = 1e-9 * np.abs(vertices).max()  # coordinates closer than this coincide
    _, orbit = np.unique(np.round(np.abs(vertices) / tiny), axis=0,
                         return_inverse=True)
    orbit = orbit.ravel()
    sign = np.where(vertices < 0, -1.0, 1.0)
    on_plane = vertices == 0.0
    contact = np.zeros(len(vertices), bool)
    contact[np.concatenate(beads)] = True
    fixed = np.flatnonzero(on_plane.ravel())
    order = np.argsort(orbit, kind="stable")
    members = np.split(order, np.flatnonzero(np.diff(orbit[order])) + 1)
    tied = [(3 * np.flatnonzero(contact) + 0, sign[contact, 0])]
    for nodes in members:
        for c in range(3):
            if not on_plane[nodes[0], c] and not (c == 0 and contact[nodes[0]]):
                tied.append((3 * nodes + c, sign[nodes, c]))
    constraints = LinearConstraints.from_dofs(3 * len(vertices), fixed=fixed, tied=tied)
    return constraints, fixed


def load_mills2004() -> dict[str, np.ndarray]:
    """Mills et al. (2004) optical-tweezers diameters (SI): force_N, axial_m, axial_lo_m, ... ."""
    text = resources.files("rbc_ngs").joinpath("data", MILLS2004).read_text()
    rows = [line for line in text.splitlines() if line and not line.startswith("#")]
    table = list(csv.reader(io.StringIO("\n".join(rows))))
    data = np.array(table[1:], dtype=float)
    out = {}
    for name, column in zip(table[0], data.T):
        unit = name.rsplit("_", 1)[1]
        out[name.replace("_pN", "_N").replace("_um", "_m")] = column * {"pN": 1e-12, "um": 1e-6}[unit]
    return out


def compare_with_mills(steps: list[dict]) -> dict:
    """Simulated diameters at the measured forces ≤ the largest simulated one (linear interpolation
    in F, exact where the load path stops at the measured forces, see :func:`load_factors`); whether
    each lies within the error bar; RMS deviation from the means (m)."""
    data = load_mills2004()
    force = np.array([s["force_N"] for s in steps])
    keep = data["force_N"] <= force[-1] * (1 + 1e-12)
    out = {"force_N": data["force_N"][keep]}
    for name in ("axial", "transverse"):
        sim = np.interp(out["force_N"], force, [s[f"{name}_m"] for s in steps])
        lo, mean, hi = (data[f"{name}{k}_m"][keep] for k in ("_lo", "", "_hi"))
        out[f"{name}_simulated_m"] = sim
        out[f"{name}_measured_m"] = mean
        out[f"{name}_inside_error_bar"] = (lo <= sim) & (sim <= hi)
        out[f"{name}_rms_deviation_m"] = float(np.sqrt(np.mean((sim - mean) ** 2)))
    out["all_inside_error_bars"] = bool(out["axial_inside_error_bar"].all()
                                        and out["transverse_inside_error_bar"].all())
    return out


def load_factors(steps: int, force_max: float, stops=None) -> np.ndarray:
    """F/F_max of the load path: the uniform steps k/steps and the `stops` (N, measured forces;
    default: those of Mills (2004)) below F_max, so that a comparison needs no interpolation."""
    measured = np.asarray(load_mills2004()["force_N"] if stops is None else stops,
                          dtype=float) / force_max
    return np.union1d(np.linspace(0.0, 1.0, steps + 1), measured[(measured > 0) & (measured < 1)])


def simulate(settings: Settings, *, stops=None, on_step=None, out=None, progress: bool = False,
             overwrite: bool = False, surface: MembraneSurface | None = None,
             grid=None, resume: bool = False) -> Result:
    """Stretch the cell by two rigid beads with forces F = F_max k/steps, k = 0..steps (§5.2).

    The membrane mesh has the size `maxh` (from `resolution` unless given): the mirrored eighth
    (:func:`eighth_cell_surface`) for ``symmetry="eighth"``, ``cell_surface(cell, maxh)`` for
    ``"none"``; or it is `surface` (a closed triangulation of ``settings.cell`` with symmetry axis
    z, in m; mirror symmetric if ``symmetry="eighth"``). With `out`, writes the outputs of
    :func:`write_outputs` there (also of the converged steps when a step fails or an interrupt
    comes: KeyboardInterrupt, its note saying how far it got). Raises
    :class:`~rbc_ngs.mechanics.newton.ConvergenceError` if a load step cannot be completed, its
    ``solution`` (a :class:`Result`) the converged steps. The load path also stops at the `stops`
    (N, a measurement's forces; default: Mills 2004's). `on_step(record)` gets the record
    (:func:`step_record`) of every converged state (the start, the steps, the stops). A folder
    `out` holding an earlier run's :data:`OUTPUT_FILES` is refused (ValueError, before any
    computation) unless `overwrite`.

    A time-dependent run lands on the `stops` as times (s), steps to the `grid` (s) without
    error control if given (:class:`~rbc_ngs.inverse.RecoveryForward`) and with `out`
    checkpoints every state (:mod:`~rbc_ngs.experiments.tweezers_files`) for `resume`.
    """
    from .. import config

    s = settings
    if grid is not None and not s.loading.time_dependent:
        raise ValueError("grid: a time grid needs a time-dependent loading (loading.kind)")
    out = None if out is None else Path(out)
    checkpoint = files.prepare(out, s, files.checkpoint_inputs(s, stops, grid), OUTPUT_FILES,
                               resume, overwrite)
    surface, mesh, model, beads, constraints, supports, pattern, timings = _problem(s, surface)
    X, tri = surface.vertices, surface.triangles
    echo = dict(config.echo(s), mesh=mesh) | ({"resumed": checkpoint and checkpoint.resumed()}
                                              if s.loading.time_dependent else {})

    def finished(path):
        timings["solve"] = time.perf_counter() - t0
        return Result(_result(s, echo, X, model, constraints, beads, supports, path, timings),
                      surface, model, path, constraints)

    t0 = time.perf_counter()
    try:
        if s.loading.time_dependent:
            path = _evolve(s, model, X, tri, constraints, pattern, (stops, grid), on_step,
                           progress, checkpoint)
        else:
            path = _solve(s, model, X, constraints, pattern,
                          load_factors(s.steps, s.force_max, stops), on_step, progress)
    except (ConvergenceError, KeyboardInterrupt) as exc:  # hand the converged steps back
        if not hasattr(exc, "path"):  # interrupted before the load path started
            raise
        exc.solution = finished(exc.path)
        _keep(exc, s, out, checkpoint)
        raise
    result = finished(path)
    if out is not None:
        write_outputs(result, out)
    if checkpoint is not None:
        checkpoint.complete(path)
    return result


def _problem(s: Settings, surface: MembraneSurface | None):
    """(the mesh, its description, the model, bead nodes, constraints, support dofs, load
    pattern, the wall times of meshing and model set-up) of a run (:func:`_loading`)."""
    t0 = time.perf_counter()
    surface, mesh = _surface(s, surface)
    t_mesh = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = ShellModel(surface.vertices, surface.triangles, s.membrane)
    timings = {"mesh": t_mesh, "model_setup": time.perf_counter() - t0}
    return (surface, mesh, model, *_loading(s, surface.vertices, surface.triangles), timings)


def _solve(s: Settings, model, X, constraints, pattern, factors, on_step, progress) -> LoadPath:
    """The load path through the load factors `factors` of the nodal load pattern (eq. 40),
    with a progress bar and `on_step` called with each converged step's record."""
    bar = tqdm(total=factors.size - 1, disable=not progress, desc="load steps", leave=False)

    def report(state):
        if state.load_factor > factors[0]:
            bar.set_postfix(force=f"{state.load_factor * s.force_max:.3g} N",
                            newton=state.newton_iterations, substeps=state.substeps)
            bar.update()
        if on_step is not None:
            on_step(step_record(s.force_max, model, X, state))

    with bar:
        return solve_load_steps(model, lambda lam: lam * pattern, factors, constraints,
                                options=NewtonOptions(residual_tol=s.residual_tol),
                                on_step=report)


def relaxation_time(membrane: MembraneParameters) -> float:
    """t_c = eta_s / mu0 (s), the membrane's small-strain creep and recovery time."""
    return membrane.shear_viscosity / small_strain_moduli(membrane)["shear_modulus"]


def _evolve(s: Settings, model, X, tri, constraints, pattern, times, on_step, progress,
            checkpoint: files.Checkpoint | None) -> TimePath:
    """The time evolution under the force ``loading.envelope(t) F_max`` on each bead (held, then
    released for ``kind = "step"``) with the membrane viscosity (:mod:`rbc_ngs.mechanics.dynamics`),
    landing on the times `stops` (s) of `times` = (stops, grid): adaptive steps, or with a `grid`
    fixed steps to each next time of the grid and the stops; a progress bar and `on_step` with
    each state's record; each accepted state written to the `checkpoint` (if any), whose path
    (``checkpoint.earlier``) the run continues."""
    loading = s.loading
    stops, grid = (np.asarray(() if t is None else t, dtype=float) for t in times)
    dissipation = MembraneDissipation(X, tri, s.membrane.shear_viscosity,
                                      s.membrane.dilatational_viscosity)
    if times[1] is None:
        first = loading.first_step(relaxation_time(s.membrane))
    else:  # a step as long as the longest gap: every step lands on the next time
        stops = np.union1d(stops, grid)
        first = float(np.diff(np.union1d(stops, loading.breakpoints())).max())
    options = TimeOptions(first_step=first, scheme=loading.scheme, fixed=times[1] is not None,
                          tolerance=loading.time_tolerance, measure=loading.error_measure,
                          newton=NewtonOptions(residual_tol=s.residual_tol))
    bar = tqdm(total=loading.duration, disable=not progress, desc="time (s)", leave=False)

    def report(state):
        if checkpoint is not None:
            checkpoint.state(state)
        bar.update(state.time - bar.n)
        bar.set_postfix(force=f"{state.load_factor * s.force_max:.3g} N",
                        newton=state.newton_iterations)
        if on_step is not None:
            on_step(time_record(s.force_max, model, X, state))

    with bar:
        return integrate(model, dissipation, pattern, loading.envelope, loading.breakpoints(),
                         constraints, options, stops=stops, on_step=report,
                         resume=None if checkpoint is None else checkpoint.earlier)


def _keep(exc, s: Settings, out, checkpoint) -> None:
    """The converged steps of a failed or interrupted run (``exc.solution``) written to `out`
    (and to the `checkpoint` of a time-dependent run); an interrupt's note says how far the run
    got."""
    if out is not None:
        write_outputs(exc.solution, out)
    if checkpoint is not None:
        checkpoint.complete(exc.path)
    if isinstance(exc, KeyboardInterrupt):
        last = exc.path.steps[-1]
        done = (f"t = {last.time:.4g} s of {s.loading.duration:.4g} s"
                if s.loading.time_dependent else
                f"F = {last.load_factor * s.force_max:.4g} N of {s.force_max:.4g} N")
        exc.add_note(f"interrupted after {done}; "
                     + (f"the converged steps are in {out}" if out is not None
                        else "nothing was saved (no --out)")
                     + ("; continue with --resume" if checkpoint is not None else ""))


def _surface(s: Settings, surface: MembraneSurface | None):
    """The membrane mesh of the run (`surface` if given) and its description for the JSON."""
    if surface is not None:
        return surface, {"maxh_m": None, "surface": "given"}
    maxh = RESOLUTIONS[s.resolution] if s.maxh is None else s.maxh
    surface = (eighth_cell_surface(maxh, s.cell) if s.symmetry == "eighth"
               else cell_surface(s.cell, maxh=maxh))
    return surface, {"maxh_m": maxh, "surface": "netgen, " + (
        "mirrored eighth" if s.symmetry == "eighth" else "full cell")}


def _loading(s: Settings, X, tri):
    """(bead contact nodes, constraints u = T ũ, support dofs, nodal load pattern at F_max): the
    beads at the rim ±x, the force of each spread over its contact nodes by their lumped areas."""
    rim = s.cell.half_extents[0]
    beads = tuple(contact_nodes(X, [sign * rim, 0.0, 0.0], s.contact_diameter) for sign in (1, -1))
    if s.symmetry == "eighth":
        constraints, supports = symmetric_constraints(X, beads)
    else:
        constraints, supports = tweezers_constraints(X, beads, s.cell.pole_height)
    # lumped nodal areas (a third of each triangle at the node) = nodal loads (42) of a unit traction
    areas = consistent_nodal_loads(X, tri, np.ones_like(X))[:, 0]
    pattern = np.zeros_like(X)
    for sign, nodes in zip((1.0, -1.0), beads):
        a = areas[nodes]
        pattern[nodes, 0] = sign * s.force_max * a / a.sum()
    return beads, constraints, supports, pattern


def step_record(force_max: float, model: ShellModel, X, state) -> dict:
    """The reported numbers of one converged state (an Equilibrium of the load path): the force
    on each bead, the diameters (Fig. 5: the stretch along x, the symmetry axis z), the area and
    volume changes."""
    axial, transverse, polar = diameters(X + state.u, (1, 0, 0), (0, 0, 1))
    return {"force_N": state.load_factor * force_max, "axial_m": axial,
            "transverse_m": transverse, "polar_m": polar,
            "area_change": model.area(state.u) / model.reference_area - 1.0,
            "volume_change": model.volume(state.u) / model.reference_volume - 1.0}


def time_record(force_max: float, model: ShellModel, X, state) -> dict:
    """The reported numbers of one state of a time-dependent run (a TimeState): its time, those
    of :func:`step_record`, the energy dissipated over the time step that ended there, its
    Newton iterations and rejected attempts."""
    return {"time_s": state.time, **step_record(force_max, model, X, state),
            "dissipated_J": state.dissipated, "newton_iterations": state.newton_iterations,
            "rejected_steps": state.rejected}


def recovery_time(rows: list[dict], release: float) -> float | None:
    """The 1/e time (s) of the recovery after the release at `release` (s): the first time at
    which the deformation index (axial - transverse)/(axial + transverse) — Hochmuth & Hampel's
    (lambda - 1)/(lambda + 1) of the aspect ratio lambda, which recovers as exp(-t/t_c) for a
    Kelvin–Voigt membrane — has fallen to 1/e of its value at the release, relative to the
    reference's (log-linear interpolation between states); None if it does not within the run."""
    t = np.array([r["time_s"] for r in rows])
    index = np.array([(r["axial_m"] - r["transverse_m"]) / (r["axial_m"] + r["transverse_m"])
                      for r in rows])
    index = index - index[0]
    after = t >= release
    t, index = t[after], index[after]
    if index.size == 0 or index[0] <= 0.0:  # (an interrupted run may end before the release)
        return None
    below = np.flatnonzero(index <= index[0] / math.e)
    if below.size == 0:
        return None
    k = below[0]
    a, b = np.log(index[k - 1:k + 1] / index[0])
    return float(t[k - 1] + (t[k] - t[k - 1]) * (-1.0 - a) / (b - a) - release)


def _mesh_numbers(X, model, constraints, beads) -> dict:
    return {"elements": len(model.triangles), "vertices": len(X), "ndof": 3 * len(X),
            "ndof_reduced": constraints.n_reduced, "contact_nodes": [len(b) for b in beads],
            "reference_area_m2": model.reference_area,
            "reference_volume_m3": model.reference_volume}


def _solver_numbers(statistics, timings) -> dict:
    stats = dataclasses.asdict(statistics)
    return {"solver": stats, "wall_times_s": dict(
        timings, per_assembly=stats["assembly_time"] / max(stats["assemblies"], 1),
        per_linear_solve=stats["linear_solve_time"] / max(stats["linear_solves"], 1))}


def _result(settings: Settings, echo: dict, X, model, constraints, beads, supports, path,
            timings) -> dict:
    """The JSON result of :func:`simulate` from its load path (reference vertices `X`): `steps`
    lists the uniform load steps (Newton iterations and sub-steps counted since the previous one,
    including the path's stops at the measured forces); the Mills comparison uses every state.
    A time-dependent run's (a TimePath): :func:`_time_result`."""
    if isinstance(path, TimePath):
        return _time_result(settings, echo, X, model, constraints, beads, path, timings)
    force_max, steps = settings.force_max, settings.steps
    rows, states, pending = [], [], np.zeros(2, int)
    for state in path.steps:
        pending += (state.newton_iterations, state.substeps)
        row = dict(step_record(force_max, model, X, state), newton_iterations=int(pending[0]),
                   substeps=int(pending[1]))
        states.append(row)
        if abs(state.load_factor * steps - round(state.load_factor * steps)) < 1e-9:  # uniform step
            rows.append(row)
            pending[:] = 0
    reactions = max(np.abs(s.out_of_balance.ravel()[supports]).max() for s in path.steps)
    return {
        **echo, **_mesh_numbers(X, model, constraints, beads),
        "steps": rows,
        "area_change": rows[-1]["area_change"], "volume_change": rows[-1]["volume_change"],
        "max_reaction_relative": float(reactions / force_max),
        "newton_iterations": int(sum(r["newton_iterations"] for r in rows)),
        "mills2004": compare_with_mills(states),
        **_solver_numbers(path.statistics, timings),
    }


def _time_result(settings: Settings, echo: dict, X, model, constraints, beads, path: TimePath,
                 timings) -> dict:
    """The JSON result of a time-dependent run: `steps` lists every accepted time step
    (:func:`time_record`), with the relaxation time eta_s/mu0 and, for a creep and recovery from
    zero to zero load (``kind = "step"``, ``low = 0``), the measured 1/e recovery time."""
    rows = [time_record(settings.force_max, model, X, state) for state in path.steps]
    loading = settings.loading
    recovery = (recovery_time(rows, loading.hold_s) if loading.kind == "step"
                and loading.release_s > 0 and loading.low == 0 else None)
    return {
        **echo, **_mesh_numbers(X, model, constraints, beads),
        "relaxation_time_s": relaxation_time(settings.membrane),
        "steps": rows,
        "area_change": rows[-1]["area_change"], "volume_change": rows[-1]["volume_change"],
        "time_steps": len(rows) - 1,
        "rejected_time_steps": int(sum(r["rejected_steps"] for r in rows)),
        "newton_iterations": int(sum(r["newton_iterations"] for r in rows)),
        "dissipated_J": float(sum(r["dissipated_J"] for r in rows)),
        **({} if recovery is None else {"recovery_time_s": recovery}),
        **_solver_numbers(path.statistics, timings),
    }


def write_outputs(solution: Result, out) -> None:
    """VTK series of the deformed membrane (+ .pvd: its steps are the bead forces, or the times
    of a time-dependent run), CSV of the diameters table, PNG of Fig. 7 (or of the diameters
    against time). The tensions are the elastic ones (eq. 32)."""
    from ..io import (DISPLACEMENT, PRINCIPAL_STRETCHES, TENSION, write_csv, write_pvd,
                      write_surface_vtk)
    from ..plot import plot_diameters_in_time, plot_fig7_diameters

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    X, tri, model = solution.surface.vertices, solution.surface.triangles, solution.model
    timed = isinstance(solution.path, TimePath)
    entries = []
    for k, state in enumerate(solution.path.steps):
        name = f"tweezers_{k:03d}.vtp"
        write_surface_vtk(out / name, X + state.u, tri, point_data={DISPLACEMENT: state.u},
                          cell_data={PRINCIPAL_STRETCHES: model.element_principal_stretches(state.u),
                                     TENSION: model.element_tension(state.u)})
        entries.append((state.time if timed else
                        state.load_factor * solution.data["inputs"]["force_max_N"], name))
    write_pvd(out / "tweezers.pvd", entries)
    rows = solution.data["steps"]
    write_csv(out / "tweezers_diameters.csv", {k: [r[k] for r in rows] for k in rows[0]})
    if timed:
        plot_diameters_in_time(solution.data, out / "tweezers_diameters.png")
    else:
        plot_fig7_diameters(solution.data, load_mills2004(), out / "tweezers_diameters.png")


def add_arguments(parser) -> None:
    d = Settings()
    parser.add_argument("--force-max", type=float, default=d.force_max,
                        help="force on each bead at the last step, N")
    parser.add_argument("--steps", type=int, default=d.steps, help="uniform load steps")
    parser.add_argument("--contact-diameter", type=float, default=d.contact_diameter,
                        help="diameter of each bead's contact area, m")
    parser.add_argument("--resolution", choices=list(RESOLUTIONS), default=d.resolution,
                        help="membrane mesh: coarse ≈1.5k, medium ≈4.1k, fine ≈13k triangles")
    parser.add_argument("--maxh", type=float, default=None,
                        help="membrane mesh size, m (overrides --resolution)")
    parser.add_argument("--symmetry", choices=SYMMETRIES, default=d.symmetry,
                        help="eighth: mirrored one-eighth mesh, symmetric displacements (the paper's "
                             "model); none: netgen full-cell mesh, four pole supports")
    parser.add_argument("--residual-tol", type=float, default=d.residual_tol,
                        help="Newton's relative residual tolerance of each load step")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the outputs of an earlier run in --out (removes them first)")
    parser.add_argument("--resume", action="store_true",
                        help="continue a time-dependent run from its checkpoint in --out (the "
                             "same inputs)")


def summary(result: dict) -> str:
    if "time_s" in result["steps"][0]:
        return _time_summary(result)
    lines = [f"optical tweezers: {result['elements']} elements, {result['ndof']} dofs, "
             f"{result['newton_iterations']} Newton iterations, "
             f"solve {result['wall_times_s']['solve']:.1f} s",
             "  F (pN)  axial (µm)  transverse (µm)  polar (µm)  Newton  substeps"]
    for s in result["steps"]:
        lines.append(f"  {s['force_N'] * 1e12:6.1f}  {s['axial_m'] * 1e6:10.3f}  "
                     f"{s['transverse_m'] * 1e6:15.3f}  {s['polar_m'] * 1e6:10.3f}  "
                     f"{s['newton_iterations']:6d}  {s['substeps']:8d}")
    m = result["mills2004"]
    lines.append(f"  area change {result['area_change']:+.3%}, volume change "
                 f"{result['volume_change']:+.3%}, max support reaction / F "
                 f"{result['max_reaction_relative']:.1e}")
    lines.append(f"  vs Mills 2004: axial RMS {m['axial_rms_deviation_m'] * 1e6:.3f} µm, transverse RMS "
                 f"{m['transverse_rms_deviation_m'] * 1e6:.3f} µm, all within error bars: "
                 f"{m['all_inside_error_bars']}")
    return "\n".join(lines)


def _time_summary(result: dict) -> str:
    """The summary of a time-dependent run: about 12 of its states and the recovery time."""
    loading = result["loading"]
    lines = [f"optical tweezers, {loading['kind']} loading ({loading['scheme']}): "
             f"{result['elements']} elements, {result['time_steps']} time steps "
             f"({result['rejected_time_steps']} rejected), {result['newton_iterations']} Newton "
             f"iterations, solve {result['wall_times_s']['solve']:.1f} s",
             "  t (s)     F (pN)  axial (µm)  transverse (µm)  polar (µm)"]
    steps = result["steps"]
    for s in steps[::max(1, len(steps) // 12)] + ([steps[-1]] if len(steps) > 12 else []):
        lines.append(f"  {s['time_s']:8.4f}  {s['force_N'] * 1e12:6.1f}  {s['axial_m'] * 1e6:10.3f}  "
                     f"{s['transverse_m'] * 1e6:15.3f}  {s['polar_m'] * 1e6:10.3f}")
    lines.append(f"  relaxation time eta_s/mu0 {result['relaxation_time_s']:.4g} s"
                 + (f", measured 1/e recovery time {result['recovery_time_s']:.4g} s"
                    if "recovery_time_s" in result else ""))
    return "\n".join(lines)
