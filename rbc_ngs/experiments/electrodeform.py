"""`rbc-ngs electrodeform`: electro-deformation of a RBC between two electrodes (paper §5.3, Fig. 8–10).

The cell (``[cell]``, :class:`~rbc_ngs.geometry.CellShape`; by default the biconcave cell of
eq. 58) sits at the centre of the chamber of Fig. 8 (two facing square
electrodes, `gap` apart along the field axis x, insulated lateral walls, Table 1 media, double layer
C_e). Its disc plane contains the field axis (`rotation` turns the cell about its centre; only
the difference of the two electrode potentials matters, so Ψ is applied as ±Ψ/2). A voltage Ψ at `frequency` is raised in `steps`
quadratically spaced potential steps to `voltage_max`; each step is solved by the fixed point of
Fig. 4 (:mod:`rbc_ngs.coupling`): electric problem (16) on the current geometry → Maxwell tractions
(7)₂, (10) on the curved membrane → consistent nodal loads (42) ∫ f_Γ λ_i dA
(:func:`rbc_ngs.electric.nodal_loads`) → Newton equilibrium (40) from the previous equilibrium →
new geometry, until the relative change of the nodal coordinates is < δ. With
``electrostatic_tension`` the membrane stress ⟨t_Γ⟩ = −¼ C ``|[Ψ]|²`` of eq. (5) is added (the
paper drops it, §2.1): per fixed-point iteration t_e is evaluated on the current geometry, as the
tractions are, and its work on the area change Σ_e t_e (A_e − A0_e) is part of the potential
energy of the Newton solve (:class:`rbc_ngs.coupling.MembraneTension`), so that its negative
stiffness is in the tangent; as a dead load (its nodal loads alone) the fixed point diverged. With
Table 3's area modulus it grows the area by 16 % at 2.5 V, see benchmarks/RESULTS_electrodeform.md.

The shell elements are the membrane triangles of the electric mesh. The full cell is modelled (the
shell model needs a closed surface); the mesh is split by the plane x = 0 so that the half-cell
resultant is integrated over whole elements (the faces of the half are fixed when the mesh is
built, ``ElectricDomain.positive_faces``); ``applied_half_force_N`` is the x component of the sum
of the Maxwell nodal loads of that half, which equals the resultant to round-off. Rigid-body
motions are removed by six minimal constraints (:func:`minimal_constraints`), which leave the
cell centred between the electrodes.

Outputs (``--out DIR``): ``state.json`` (written after every converged step: inputs, the step table
and the displacement and load of the last step — ``--resume`` continues from it), a VTK series
``electrodeform.pvd`` of ``membrane_NNN.vtp`` (displacement, traction, transmembrane potential
[Ψ], nodal_load_N), ``electrodeform.csv`` (the step table) and ``fig10.png`` (diameters and
half-cell force versus Ψ, the paper's Fig. 10), also of the converged steps of a run that fails or
is interrupted. A folder holding the outputs of an earlier run is refused unless ``--resume`` (the
same inputs; the solver controls ``--max-splits``, ``--max-iterations``, ``--acceleration`` may
change, e.g. to get through the step that failed) or ``--overwrite`` (removes them, and only them).
After a resume the wall times and counts cover the whole run (``resumed``: the part before it).

Python: ``simulate(Settings(...), out=None, resume=False, overwrite=False) -> Result``;
``Result.to_dict()`` is the
JSON of ``rbc-ngs electrodeform --json``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import re
import time
from pathlib import Path

import numpy as np

from .. import checks, coupling, registry
from ..geometry import CellShape, check_rotation, diameters
from ..params import ElectricalParameters, MembraneParameters, electrical_at

# membrane and far-field mesh sizes (m) and order p of the electric discretisation
RESOLUTIONS = {
    "coarse": dict(membrane_h=1.0e-6, far_h=5e-6, order=2),
    "medium": dict(membrane_h=0.5e-6, far_h=4e-6, order=2),
    "paper": dict(membrane_h=0.26e-6, far_h=2.5e-6, order=2),  # 4,144 triangles ≈ 8 × 524
}
# the next step is predicted by the polynomial in Ψ² through this many + 1 converged states; on the
# medium path, linear beat quadratic from the fourth step on (prediction errors 2.0-7.0e-2 against
# 2.6-9.7e-2 of the coordinates: the steps grow faster than the path stays polynomial)
PREDICTOR_DEGREE = 1
CHAMBER_MESHES = ("mirrored", "netgen")
REMESH_QUALITY = 0.3  # remesh before a step whose start's mesh quality fell below this
# the electric solver of the fixed point (benchmarks/RESULTS_electric_reuse.md measured the
# choice); in NGSolve's TaskManager on all the threads ngsolve.SetNumThreads allows (a study's
# worker: its share of the cores), which on the idle 2 cores halves each solve; CG to 1e-8 of
# the cold start's preconditioned residual, five orders below the fixed point's δ = 1e-3 (at
# paper the end point moves by 2.6e-7 relative from 1e-10; a warm solve needs 10 CG iterations
# instead of 15, a cold one 21 instead of 28)
ELECTRIC_SOLVER = dict(solver="cg", preconditioner="two_level_patches", refresh_iterations=40,
                       parallel=True, tol=1e-8)
PAPER = {"half_force_N": 252e-12, "diameters_m": (14.1e-6, 4.64e-6, 2.44e-6),
         "average_fixed_point_iterations": 3.4,
         # §5.1: the paper's COMSOL value for the ellipsoid of the 2.5 V diameters (this package's
         # Appendix B evaluation of the same ellipsoid gives 230.0 pN)
         "section_5_1_ellipsoid_half_force_N": 231e-12}


@dataclasses.dataclass(frozen=True)
class Settings:
    """Inputs of the experiment (SI), validated on construction. `order`, `membrane_h`, `far_h`
    None: from `resolution`. `frequency` is an alias of ``electrical.frequency`` (both given and
    different: ValueError)."""

    voltage_max: float = registry.option(2.5, "V", "Ψ_max")
    steps: int = 8                    # potential steps, quadratic spacing
    frequency: float | None = registry.option(None, "Hz", "frequency")  # alias of electrical.frequency
    resolution: str = "coarse"
    order: int | None = None
    membrane_h: float | None = registry.option(None, "m", "membrane mesh size")
    far_h: float | None = registry.option(None, "m", "far-field mesh size")
    acceleration: str = "none"
    gap: float = registry.option(20e-6, "m", "electrode gap")
    rotation: tuple | None = None     # 3×3 rotation of the cell about its centre (rows)
    electrode_size: float = registry.option(50e-6, "m", "electrode size")
    tolerance: float = 1e-3           # δ of §4.3
    max_iterations: int = 10          # fixed-point iterations before a step is split
    max_splits: int = 4               # splits of one scheduled step
    electrostatic_tension: bool = False  # add the membrane stress of eq. (5) (the paper drops it)
    # "mirrored": the octant meshed and reflected (mirror-symmetric mesh, unrotated cell only);
    # "netgen": the whole chamber meshed by netgen; None: mirrored unless the cell is rotated
    chamber_mesh: str | None = None
    electrical: ElectricalParameters | None = None
    membrane: MembraneParameters = MembraneParameters()
    cell: CellShape = CellShape()


    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        put("voltage_max", checks.real("voltage_max", self.voltage_max, 0.0))
        put("steps", checks.integer("steps", self.steps, 1))
        put("max_iterations", checks.integer("max_iterations", self.max_iterations, 1))
        put("max_splits", checks.integer("max_splits", self.max_splits, 0))
        checks.choice("resolution", self.resolution, tuple(RESOLUTIONS))
        checks.choice("acceleration", self.acceleration, coupling.ACCELERATIONS)
        if self.order is not None:
            put("order", checks.integer("order", self.order, 1))
        for name in ("membrane_h", "far_h"):
            if getattr(self, name) is not None:
                put(name, checks.real(name, getattr(self, name), 0.0, low_open=True))
        put("tolerance", checks.real("tolerance", self.tolerance, 0.0, 1.0, low_open=True,
                                     high_open=True))
        electrical = electrical_at(self.frequency, self.electrical, ElectricalParameters())
        put("electrical", electrical)
        put("frequency", electrical.frequency)
        if not isinstance(self.membrane, MembraneParameters):
            raise ValueError(f"membrane must be MembraneParameters, got {self.membrane!r}")
        if not isinstance(self.cell, CellShape):
            raise ValueError(f"cell must be a CellShape, got {self.cell!r}")
        put("electrostatic_tension", checks.flag("electrostatic_tension",
                                                 self.electrostatic_tension))
        if self.rotation is not None:
            put("rotation", tuple(map(tuple, check_rotation(self.rotation).tolist())))
        if self.chamber_mesh is not None:
            checks.choice("chamber_mesh", self.chamber_mesh, CHAMBER_MESHES)
        if self.chamber_mesh == "mirrored" and self.rotation is not None:
            raise ValueError("chamber_mesh 'mirrored' needs the unrotated cell (rotation None); "
                             "use 'netgen' for a rotated cell")
        diameter = self.cell.diameter
        for name in ("gap", "electrode_size"):
            put(name, checks.real(name, getattr(self, name), diameter, low_open=True))

    @property
    def chamber(self) -> str:
        """The chamber mesh used: `chamber_mesh`, or its default."""
        if self.chamber_mesh is not None:
            return self.chamber_mesh
        return "mirrored" if self.rotation is None else "netgen"

    @property
    def mesh(self) -> dict:
        preset = dict(RESOLUTIONS[self.resolution])
        for name in ("order", "membrane_h", "far_h"):
            if getattr(self, name) is not None:
                preset[name] = getattr(self, name)
        return preset


@dataclasses.dataclass
class State:
    """A converged equilibrium: potential (V), displacement and nodal load (n, 3) (m, N; the
    electric load under which it balances the shell: Maxwell, plus the tension's at u), the
    step's reported numbers (:meth:`ElectroDeformation.record`) and the (potential, displacement)
    of the converged states before it (the last PREDICTOR_DEGREE, oldest first), from which the next
    step is predicted."""

    voltage: float
    u: np.ndarray
    load: np.ndarray
    record: dict | None = None
    history: tuple = ()


def minimal_constraints(vertices, field_axis: int = 0):
    """Six constraints removing the rigid-body motions without stressing the cell.

    With a± the vertices extreme along the field axis f and b the one extreme along the next axis
    g (h the third): u_g(a±) = u_h(a±) = 0, u_h(b) = 0 and u_f(a+) = −u_f(a−). For the symmetric
    deformation of the unrotated cell these hold exactly, so the cell stays centred; any six
    independent constraints are minimal (they only take up the load's net force and moment).
    """
    from ..mechanics.newton import LinearConstraints

    x = np.asarray(vertices)
    f = field_axis
    g, h = (f + 1) % 3, (f + 2) % 3
    ap, am, b = int(np.argmax(x[:, f])), int(np.argmin(x[:, f])), int(np.argmax(x[:, g]))
    fixed = [3 * ap + g, 3 * ap + h, 3 * am + g, 3 * am + h, 3 * b + h]
    tied = [(np.array([3 * ap + f, 3 * am + f]), np.array([1.0, -1.0]))]
    return LinearConstraints.from_dofs(3 * len(x), fixed=fixed, tied=tied)


class ElectroDeformation:
    """The coupled problem of §5.3 on one chamber mesh (Fig. 4); SI in and out.

    Attributes: `domain` (:class:`rbc_ngs.geometry.ElectricDomain`), `potential` (its
    :class:`rbc_ngs.electric.PotentialSolver`), `surface` (the shared
    membrane triangulation), `model` (:class:`rbc_ngs.mechanics.model.ShellModel`), `motion`
    (:class:`rbc_ngs.coupling.MeshMotion`), `timings` (accumulated wall times, s) and `counts`.
    """

    def __init__(self, settings: Settings):
        from ..electric import PotentialSolver
        from ..geometry import (chamber_domain, membrane_curvature, membrane_surface,
                                mirrored_chamber_domain)
        from ..mechanics import ShellModel

        start = time.perf_counter()
        self.settings = settings
        self.electrical = settings.electrical
        mesh = settings.mesh
        if settings.chamber == "mirrored":  # a mirror-symmetric mesh (see RESULTS_electrodeform)
            self.domain = mirrored_chamber_domain(cell=settings.cell,
                                                  electrode_size=settings.electrode_size,
                                                  gap=settings.gap, **mesh)
        else:
            self.domain = chamber_domain(cell=settings.cell, electrode_size=settings.electrode_size,
                                         gap=settings.gap, rotation=settings.rotation,
                                         split_axis=0, **mesh)
        self.potential = PotentialSolver(self.domain, self.electrical, **ELECTRIC_SOLVER)
        rotation = np.eye(3) if settings.rotation is None else np.asarray(settings.rotation, float)
        self.polar_axis = rotation[:, 2]  # the cell's symmetry axis
        self.surface = membrane_surface(self.domain.mesh)   # the shell's reference
        self.membrane = self.surface                        # its vertices in the current mesh
        self.model = ShellModel(self.surface.vertices, self.surface.triangles,
                                settings.membrane)
        # the membrane's order-p geometry, carried onto remeshed (straight) meshes
        self.curvature = membrane_curvature(self.domain.mesh, self.surface.vertex_numbers,
                                            self.domain.order)
        self.motion = coupling.MeshMotion(self.domain.mesh, self.surface.vertex_numbers,
                                          curvature=self.domain.curvature)
        self.remeshed = None  # last remesh: {"displacement": u, "file": its .vol once saved}
        self.constraints = minimal_constraints(self.surface.vertices, self.domain.field_axis)
        self.timings = {"mesh": time.perf_counter() - start, "electric": 0.0, "mechanics": 0.0,
                        "motion": 0.0, "transfer": 0.0, "post": 0.0}
        self.counts = {"electric_solves": 0, "mechanical_solves": 0, "mesh_updates": 0,
                       "remeshes": 0}
        self.last = {}  # fields of the last electric solve (at the membrane vertices)
        # membrane quadrature of the loads and of the half-cell resultant (the same rule, so that
        # the nodal loads of a half sum to the reported force to round-off): 2p + 2 as in §5.1
        self.load_order = 2 * self.domain.order + 2

    def loads(self, u, voltage: float):
        """Nodal loads (42) ∫ f_Γ λ_i dA (N, (n, 3)) of the Maxwell tractions on the curved
        membrane of the electric mesh, geometry Γ(u), at potential Ψ, and the membrane stress
        ⟨t_Γ⟩ of eq. (5) per shell triangle (N/m; None without ``electrostatic_tension``)."""
        from ngsolve import TaskManager

        from ..electric import MembraneFields, element_means, membrane_sample

        t0 = time.perf_counter()
        quality = self.motion.apply(u)["quality"]
        t1 = time.perf_counter()
        potentials = {"electrode_1": -0.5 * voltage, "electrode_2": 0.5 * voltage}
        if self.last and potentials != self.last["potentials"]:
            # a new potential step starts from a fresh solver, as one resumed from a checkpoint
            # does (so that a resumed run reproduces the uninterrupted one)
            self.potential.reset()
        solution = self.potential.solve(potentials)
        t2 = time.perf_counter()
        fields = MembraneFields(solution)
        # the traction evaluated once: these loads and the reported half-cell force
        with TaskManager():
            traction = membrane_sample(fields.traction_values, self.domain.mesh, self.load_order)
        load = traction.nodal_loads(self.membrane)
        tension = None
        if self.settings.electrostatic_tension:
            tension = element_means(fields.electrostatic_tension(), self.domain.mesh,
                                    self.load_order)
        self.last = {"fields": fields, "sample": traction, "potentials": potentials,
                     "ndof": solution.ndof, "quality": quality}
        t3 = time.perf_counter()
        self.timings["motion"] += t1 - t0
        self.timings["electric"] += t2 - t1
        self.timings["transfer"] += t3 - t2
        self.counts["mesh_updates"] += 1
        self.counts["electric_solves"] += 1
        return load, tension

    def equilibrium(self, load, u_start, load_start, tension=None):
        """Equilibrium (40) under the dead load `load` (+ the membrane stress `tension` frozen,
        :class:`~rbc_ngs.coupling.MembraneTension`: its work on the area change is part of the
        potential energy, so Newton sees its stiffness) from the state (u_start, load_start),
        load_start the total electric load there (Maxwell + tension). Newton along
        D + λ (load − D), λ: 0 → 1, where D is load_start in this model (D = load_start − q_t,
        q_t the tension's loads at u_start). Returns (u, Newton iterations, the total electric
        load at u)."""
        from ..mechanics.newton import NewtonOptions, solve_load_steps

        model = self.model if tension is None else \
            coupling.MembraneTension(self.model, self.surface.triangles, tension)
        start = load_start if tension is None else load_start - model.loads(u_start)
        t0 = time.perf_counter()
        path = solve_load_steps(model, lambda lam: start + lam * (load - start),
                                [0.0, 1.0], self.constraints, u0=u_start,
                                options=NewtonOptions())
        self.timings["mechanics"] += time.perf_counter() - t0
        self.counts["mechanical_solves"] += 1
        u = path.steps[-1].u
        total = load if tension is None else load + model.loads(u)
        return u, path.steps[-1].newton_iterations, total

    def step(self, state: State, voltage: float, bar=None) -> State:
        """One potential step by the fixed point of Fig. 4, from the converged `state`.

        The fixed-point map is u ↦ equilibrium under the loads of Γ(u); each Newton solve starts
        from the previous one's equilibrium (the accelerated iterates only define geometries). The
        first geometry is the prediction from the last converged states
        (:func:`coupling.extrapolate`, PREDICTOR_DEGREE); if the iteration from it degrades the
        electric mesh, it is restarted from the converged state itself, and if that degrades it
        too, the electric volume is remeshed at the converged state and the step retried (a split
        follows only if the fresh mesh fails as well). All evaluations of the map count as
        fixed-point iterations."""
        self._prepare_mesh(state.u)
        mech = {"u": state.u, "load": state.load, "newton": 0, "iteration": 0}
        # a step starts with the solver state a resumed run starts with (nothing kept)
        self.model.forget_factorisation()

        def G(u):
            load, mech["tension"] = self.loads(u, voltage)
            mech["maxwell"] = load
            mech["u"], its, mech["load"] = self.equilibrium(load, mech["u"], mech["load"],
                                                            mech["tension"])
            mech["newton"] += its
            mech["iteration"] += 1
            if bar is not None:
                bar.set_postfix(voltage=f"{voltage:.3g} V", iteration=mech["iteration"])
            return mech["u"]

        s = self.settings
        known = [*state.history, (state.voltage, state.u)]
        starts = [state.u] if len(known) == 1 else [coupling.extrapolate(voltage, known), state.u]

        def solve():
            for k, start in enumerate(starts):
                try:
                    return coupling.fixed_point(G, start, self.surface.vertices,
                                                tol=s.tolerance, max_iterations=s.max_iterations,
                                                acceleration=s.acceleration)
                except coupling.MeshQualityError:
                    if k == len(starts) - 1:
                        raise

        try:
            result = solve()
        except coupling.MeshQualityError:
            # the mesh motion cannot reach this step's geometries from the converged one (left
            # in it): remesh there and retry, unless the mesh is already fresh (then: split)
            if self.motion.quality() > 1.0 - 1e-12:
                raise
            self.remesh(state.u)
            result = solve()
        new = State(float(voltage), result.solution, mech["load"],
                    history=tuple(known[-PREDICTOR_DEGREE:]))
        self._report_fields()
        new.record = self.record(new, result.changes, mech["iteration"], mech["newton"])
        return new

    def _prepare_mesh(self, u) -> None:
        """Make the converged configuration `u` the base of the mesh motion of the step that starts
        from it, remeshed if the moved mesh is degraded (quality below REMESH_QUALITY; if no valid
        new mesh can be made, the moved one, valid, goes on). Done when a step starts, not when
        the one before it ends, so that the last step of a run prepares nothing; a resumed run
        (whose checkpoint holds the base before `u`) does the same here as the uninterrupted one."""
        if np.array_equal(self.motion.base_displacement, u):  # first step, split, fresh mesh
            return
        t0 = time.perf_counter()
        if self.motion.apply(u)["quality"] < REMESH_QUALITY:
            try:
                self.remesh(u)
            except coupling.MeshQualityError:
                self.motion.rebase()
        else:
            self.motion.rebase()
        self.timings["motion"] += time.perf_counter() - t0

    def _report_fields(self) -> None:
        """Half-cell resultant of the last electric solve: reported per converged step, not
        needed by the iteration."""
        t0 = time.perf_counter()
        sample = self.last["sample"]
        self.last["half_force"] = sample.half_cell_force(self.domain)
        self.last["applied_half_force"] = sample.nodal_loads(
            self.membrane, self.domain.positive_faces).sum(axis=0)[self.domain.field_axis]
        self.timings["post"] += time.perf_counter() - t0

    def vertex_fields(self) -> tuple[np.ndarray, np.ndarray]:
        """Traction f_Γ (N/m², (n, 3)) and transmembrane potential [Ψ] (V, complex (n,)) at the
        membrane vertices, of the last electric solve on its geometry (until the next step
        starts and moves the mesh): for the outputs of a converged step."""
        from ngsolve import TaskManager

        from ..electric import vertex_values

        t0 = time.perf_counter()
        fields, mesh = self.last["fields"], self.domain.mesh
        with TaskManager():
            values = (vertex_values(fields.traction(), mesh, self.membrane),
                      vertex_values(fields.jump, mesh, self.membrane))
        self.timings["post"] += time.perf_counter() - t0
        return values

    def remesh(self, u) -> None:
        """Re-mesh the electric volume from the current deformed surfaces (:func:`coupling.remesh`);
        the membrane triangulation and its order-p geometry are unchanged."""
        domain = coupling.remesh(self.domain, self.motion, maxh=self.settings.mesh["far_h"])
        self._use_mesh(domain, u)
        self.counts["remeshes"] += 1

    def _use_mesh(self, domain, u) -> None:
        from ..electric import PotentialSolver
        from ..geometry import membrane_surface

        membrane = membrane_surface(domain.mesh)
        if not (np.array_equal(membrane.triangles, self.surface.triangles)
                and np.allclose(membrane.vertices, self.surface.vertices + u, rtol=0, atol=1e-12)):
            raise RuntimeError("remeshing changed the membrane triangulation")
        self.domain, self.membrane = domain, membrane
        self.potential = PotentialSolver(domain, self.electrical, **ELECTRIC_SOLVER)
        self.motion = coupling.MeshMotion(domain.mesh, membrane.vertex_numbers, displacement=u,
                                          curvature=domain.curvature)
        self.remeshed = {"displacement": np.array(u), "file": None}

    def load_mesh(self, path, u) -> None:
        """Continue on a remeshed electric mesh saved as netgen ``.vol`` (resume)."""
        from ngsolve import Mesh

        from ..geometry import curve_membrane, membrane_surface

        mesh = Mesh(str(path))
        curvature = curve_membrane(mesh, membrane_surface(mesh).vertex_numbers, self.curvature)
        self._use_mesh(dataclasses.replace(self.domain, mesh=mesh, curvature=curvature), u)
        self.remeshed["file"] = Path(path).name

    def record(self, state: State, changes: list, iterations: int, newton_iterations: int) -> dict:
        """The reported numbers of a converged step (Fig. 10 and the acceptance quantities)."""
        x = self.surface.vertices + state.u
        axial, transverse, polar = diameters(x, np.eye(3)[self.domain.field_axis],
                                             self.polar_axis)
        half = self.last["half_force"]
        polar_extent = x @ self.polar_axis  # min and max: the mid-plane symmetry
        return {"voltage_V": state.voltage, "half_force_N": float(np.linalg.norm(half)),
                "polar_extent_m": (float(polar_extent.min()), float(polar_extent.max())),
                "half_force_vector_N": half,
                "applied_half_force_N": float(self.last["applied_half_force"]),
                "axial_m": axial, "transverse_m": transverse,
                "polar_m": polar, "fixed_point_iterations": iterations,
                "relative_changes": changes, "newton_iterations": newton_iterations,
                "electric_ndof": self.last["ndof"], "mesh_quality": self.last["quality"],
                "area_change": self.model.area(state.u) / self.model.reference_area - 1.0,
                "volume_change": self.model.volume(state.u) / self.model.reference_volume - 1.0}


# ---------------------------------------------------------------------------------------------
# the experiment: steps, checkpoints, outputs
# ---------------------------------------------------------------------------------------------

CHECKPOINT = "state.json"
# options that change how, not what, is computed: a resumed run may change them (e.g. more splits
# to get through the step at which it failed)
SOLVER_CONTROLS = ("acceleration", "max_iterations", "max_splits")
# every file a run writes to its folder (`overwrite` removes these and nothing else)
OUTPUT_FILES = re.compile(r"(state\.json(\.tmp)?|electrodeform\.(csv|pvd)|fig10\.png"
                          r"|membrane_\d{3,}\.vtp|electric_mesh_\d{3,}\.vol)\Z")
CSV_COLUMNS = ("voltage_V", "half_force_N", "applied_half_force_N", "axial_m", "transverse_m",
               "polar_m", "fixed_point_iterations", "newton_iterations", "electric_ndof",
               "area_change", "volume_change")
STEP_KEYS = (*CSV_COLUMNS, "scheduled", "vtk")  # of a step record, read back from a checkpoint
STATE_KEYS = ("voltage_V", "u_m", "load_N", "history", "mesh_motion", "remeshed")


def _checkpoint(out: Path, inputs: dict, steps: list, state: State, problem: ElectroDeformation,
                wall_times: dict) -> dict:
    """Write ``state.json`` (and the electric mesh, if it was remeshed) for a resume; the wall
    times and counts are those of the whole run so far. Returns what was written."""
    from ..io import write_json

    remeshed = problem.remeshed
    if remeshed is not None and remeshed["file"] is None:  # remeshed at this step
        remeshed["file"] = f"electric_mesh_{len(steps) - 1:03d}.vol"
        problem.domain.mesh.ngmesh.Save(str(out / remeshed["file"]))
    data = {"inputs": inputs, "steps": list(steps),
            "state": {"voltage_V": state.voltage, "u_m": state.u, "load_N": state.load,
                      "history": state.history, "mesh_motion": problem.motion.state(),
                      "remeshed": remeshed},
            "wall_times_s": wall_times, "counts": dict(problem.counts)}
    write_json(out / CHECKPOINT, data)
    return data


def _prepare(out: Path | None, inputs: dict, resume: bool, overwrite: bool):
    """Check the run's folder before any computation. A new run refuses a folder holding the
    outputs of an earlier one unless `overwrite` (they are removed, and only they); `resume`
    needs the folder's checkpoint: returns it as :func:`_read_checkpoint` does (None otherwise)."""
    from ..io import check_output_folder

    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other: continue the run in "
                         "--out, or replace it")
    if out is None:
        if resume or overwrite:
            raise ValueError(f"{'--resume' if resume else '--overwrite'} needs --out (the folder of "
                             f"the run{' holding state.json' if resume else ''})")
        return None
    check_output_folder(out, "--out")
    if resume:
        if not out.is_dir():
            raise ValueError(f"--resume: {out} does not exist: there is no run to continue (start "
                             "one without --resume)")
        if not (out / CHECKPOINT).is_file():
            raise ValueError(f"--resume: {out} holds no checkpoint ({CHECKPOINT}): there is no run "
                             "to continue (start one without --resume)")
        return _read_checkpoint(out, inputs)
    earlier = sorted(p for p in out.iterdir() if OUTPUT_FILES.match(p.name) and p.is_file()) \
        if out.is_dir() else []
    if earlier and not overwrite:
        names = sorted((p.name for p in earlier), key=lambda name: name != CHECKPOINT)
        listed = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
        raise ValueError(f"--out: {out} holds the outputs of an earlier run ({listed}): continue "
                         "it with --resume, replace it with --overwrite, or choose another --out")
    for path in earlier:
        path.unlink()
    return None


def _finite(obj) -> bool:
    """No NaN or infinity in the nested lists/dicts `obj` (as JSON holds them: also the strings
    ``"nan"``, ``"inf"``, ``"-inf"`` that :func:`rbc_ngs.io.write_json` writes for them)."""
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    if isinstance(obj, float):
        return np.isfinite(obj)
    return not (isinstance(obj, str) and obj.lower() in ("nan", "inf", "-inf", "infinity"))


def _read_checkpoint(out: Path, inputs: dict) -> tuple[dict, State]:
    """(the data of ``out/state.json``, its last converged State), checked before any
    computation: ValueError naming the file and what to do if it cannot be read, is not JSON
    (e.g. truncated), lacks a key, holds a non-number or a NaN, was written with other inputs
    (:data:`SOLVER_CONTROLS` may differ), or names a remeshed electric mesh that is missing."""
    from ..config import plain

    path = out / CHECKPOINT

    def need(ok, why):
        if not ok:
            raise ValueError(f"--resume: {path} is not a usable checkpoint ({why}); start the run "
                             "again with --overwrite, or use another --out")

    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise ValueError(f"--resume: cannot read {path}: {exc.strerror or exc}") from None
    except ValueError as exc:  # not UTF-8, not JSON (e.g. truncated)
        need(False, f"not valid JSON, perhaps truncated: {exc}")
    need(isinstance(data, dict), "not a JSON object of inputs, steps and state")
    missing = [k for k in ("inputs", "steps", "state", "wall_times_s", "counts") if k not in data]
    need(not missing, f"no {', '.join(missing)}")
    steps, s = data["steps"], data["state"]
    need(isinstance(data["inputs"], dict) and isinstance(s, dict), "inputs and state must be "
         "JSON objects")
    need(isinstance(steps, list) and steps and all(isinstance(r, dict) for r in steps),
         "steps must be a list of the converged steps")
    for k, record in enumerate(steps):
        missing = [key for key in STEP_KEYS if key not in record]
        need(not missing, f"step {k} has no {', '.join(missing)}")
        need(all(isinstance(record[c], (int, float)) and not isinstance(record[c], bool)
                 and np.isfinite(record[c]) for c in CSV_COLUMNS),
             f"step {k}: its numbers must be finite numbers")
    missing = [key for key in STATE_KEYS if key not in s]
    need(not missing, f"no {', '.join('state.' + key for key in missing)}")
    need(_finite(s), "the state holds NaN or infinite numbers")
    need(all(isinstance(v, (int, float)) and not isinstance(v, bool)
             for v in (*data["wall_times_s"].values(), *data["counts"].values()))
         if isinstance(data["wall_times_s"], dict) and isinstance(data["counts"], dict) else False,
         "wall_times_s and counts must map names to numbers")
    try:
        u, load = np.array(s["u_m"], dtype=float), np.array(s["load_N"], dtype=float)
        history = tuple((float(v), np.array(w, dtype=float)) for v, w in s["history"])
        voltage = float(s["voltage_V"])
        remeshed = s["remeshed"]
        if remeshed is not None:
            shift = np.array(remeshed["displacement"], dtype=float)
            need(isinstance(remeshed["file"], str) and shift.shape == u.shape,
                 "state.remeshed must name its mesh file and displacement")
    except (TypeError, ValueError, KeyError):
        need(False, "state.u_m, load_N, history and remeshed must hold arrays of numbers")
    need(u.ndim == 2 and u.shape[1] == 3 and load.shape == u.shape
         and all(w.shape == u.shape for _, w in history),
         "state.u_m, load_N and history must be (vertices, 3) arrays")
    need(voltage == steps[-1]["voltage_V"], "state.voltage_V is not the last step's potential")
    inputs = json.loads(json.dumps(plain(inputs)))
    written = data["inputs"]
    changed = sorted(k for k in inputs.keys() | written.keys()
                     if written.get(k) != inputs.get(k) and k not in SOLVER_CONTROLS)
    if changed:
        raise ValueError(f"--resume: {path} was written with other inputs ({', '.join(changed)}); "
                         "use the same options or another --out")
    if remeshed is not None and not (out / remeshed["file"]).is_file():
        raise ValueError(f"--resume: {out / remeshed['file']} is missing (the remeshed electric "
                         f"mesh that {path} continues on): restore it, or start the run again "
                         "with --overwrite")
    return data, State(voltage, u, load, history=history)


def _restore(out: Path, data: dict, state: State, problem: ElectroDeformation) -> None:
    """Put `problem` back on the electric mesh and mesh-motion base of the checkpoint `data`."""
    path = out / CHECKPOINT
    if state.u.shape != problem.surface.vertices.shape:
        raise ValueError(f"--resume: {path} does not match this mesh ({len(state.u)} membrane "
                         f"vertices, the mesh has {len(problem.surface.vertices)}); start the run "
                         "again with --overwrite, or use another --out")
    s = data["state"]
    try:
        if s["remeshed"] is not None:
            problem.load_mesh(out / s["remeshed"]["file"],
                              np.array(s["remeshed"]["displacement"], dtype=float))
        problem.motion.restore(s["mesh_motion"])
    except Exception as exc:  # any failure here means the files do not fit: one line, no trace
        raise ValueError(f"--resume: the checkpoint {path} cannot be restored on this mesh "
                         f"({type(exc).__name__}: {' '.join(str(exc).split())}); start the run "
                         "again with --overwrite, or use another --out") from None


def _write_vtk(out: Path, problem: ElectroDeformation, state: State, index: int) -> str:
    from ..io import (DISPLACEMENT, NODAL_LOAD, TRACTION, TRANSMEMBRANE_POTENTIAL,
                      write_surface_vtk)

    name = f"membrane_{index:03d}.vtp"
    traction, jump = problem.vertex_fields()
    write_surface_vtk(out / name, problem.surface.vertices + state.u, problem.surface.triangles,
                      point_data={DISPLACEMENT: state.u, TRACTION: traction,
                                  TRANSMEMBRANE_POTENTIAL: jump, NODAL_LOAD: state.load})
    return name


@dataclasses.dataclass
class Result(registry.Reported):
    """A finished (or, attached to a failed step's error as ``solution``, partial) run: `data`
    (every reported number, :meth:`to_dict`) and the coupled `problem` (:class:`ElectroDeformation`,
    on its last mesh)."""

    EXPERIMENT = "electrodeform"
    data: dict
    problem: ElectroDeformation


def checkpoint_inputs(settings: Settings) -> dict:
    """The inputs a checkpoint must match to be resumed (except :data:`SOLVER_CONTROLS`): the
    options (unit-suffixed keys) and the sections' fields as dotted keys
    (``electrical.sigma_cell``)."""
    from .. import config

    echo = config.echo(settings)
    flat = dict(echo.pop("inputs"))
    for section, values in echo.items():
        flat.update({f"{section}.{k}": v for k, v in values.items()})
    return flat


def schedule(settings: Settings, stops=None) -> np.ndarray:
    """The potentials of the scheduled steps: the quadratic schedule of §5.3
    (:func:`rbc_ngs.coupling.voltage_schedule`) and the `stops` (V, the potentials at which the
    caller wants states: a fit's measured ones) up to ``voltage_max``, in increasing order."""
    voltages = coupling.voltage_schedule(settings.voltage_max, settings.steps)
    if stops is None:
        return voltages
    stops = np.asarray(stops, dtype=float).ravel()
    if not np.all(np.isfinite(stops)) or np.any(stops < 0) or \
            np.any(stops > settings.voltage_max * (1 + 1e-12)):
        raise ValueError(f"stops must be potentials in [0, voltage_max = {settings.voltage_max:g}]"
                         f" V, got {stops.tolist()!r}")
    return np.union1d(voltages, stops[stops > 0])


def simulate(settings: Settings, *, stops=None, on_step=None, out=None, progress: bool = False,
             resume: bool = False, overwrite: bool = False) -> Result:
    """Run the experiment; with `out`, checkpoint every converged step to ``out/state.json``.

    The scheduled potentials are :func:`schedule` (`stops`: potentials, V, at which states are
    wanted besides the quadratic schedule); `on_step(record)` is called with the record of every
    converged step (a dict of :data:`CSV_COLUMNS`, SI), the split ones included.

    A folder `out` holding the outputs of an earlier run is refused (ValueError) unless `resume`
    (continue from its checkpoint: the same inputs, except that :data:`SOLVER_CONTROLS` may
    change) or `overwrite` (its outputs, the files of :data:`OUTPUT_FILES`, are removed first).
    The folder and the checkpoint are checked before any computation. After a resume the wall
    times and counts cover the whole run; ``resumed`` tells the part before it.

    A step that still fails after ``max_splits`` splits raises its error
    (:class:`~rbc_ngs.coupling.FixedPointError`, :class:`~rbc_ngs.coupling.MeshQualityError`,
    :class:`~rbc_ngs.mechanics.newton.ConvergenceError`) with a message naming the potential at
    which it failed, and ``.solution``, the :class:`Result` of the converged steps (None if none),
    whose outputs are written to `out`; so does an interrupt (KeyboardInterrupt, its note saying
    how far the run got).
    """
    from tqdm.auto import tqdm

    from .. import config
    from ..io import write_json
    from ..mechanics.newton import ConvergenceError

    wall = time.perf_counter()
    voltages = schedule(settings, stops)
    inputs = checkpoint_inputs(settings)
    if stops is not None:  # a resumed run must have the same schedule
        inputs["stops_V"] = voltages.tolist()
    out = None if out is None else Path(out)
    checkpoint = _prepare(out, inputs, resume, overwrite)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    problem = ElectroDeformation(settings)
    steps, state = [], State(0.0, np.zeros_like(problem.surface.vertices),
                             np.zeros_like(problem.surface.vertices))
    earlier, written = None, {}  # the run before this resume; the checkpoint last written
    if checkpoint is not None:
        written, state = checkpoint
        steps = list(written["steps"])
        _restore(out, written, state, problem)
        earlier = {"converged_steps": len(steps), "voltage_V": state.voltage,
                   "wall_times_s": written["wall_times_s"], "counts": written["counts"]}
        for key, value in earlier["counts"].items():
            problem.counts[key] = problem.counts.get(key, 0) + value
        for key, value in earlier["wall_times_s"].items():
            if key != "total":
                problem.timings[key] = problem.timings.get(key, 0.0) + value
    before = 0.0 if earlier is None else earlier["wall_times_s"].get("total", 0.0)

    def wall_times() -> dict:
        return dict(problem.timings, total=before + time.perf_counter() - wall)

    done = sum(s["scheduled"] for s in steps)
    bar = tqdm(total=len(voltages), initial=done, desc="potential steps", disable=not progress)

    def converged(new: State, scheduled: bool):
        record = new.record
        record["scheduled"] = scheduled
        if out is not None:
            record["vtk"] = _write_vtk(out, problem, new, len(steps))
        steps.append(record)
        if out is not None:
            written.update(_checkpoint(out, inputs, steps, new, problem, wall_times()))
        if scheduled:
            bar.update()
        if on_step is not None:
            on_step(record)

    attempt = {}  # the potential step being solved

    def step(current: State, voltage: float) -> State:
        attempt.update(start=current.voltage, voltage=voltage)
        return problem.step(current, voltage, bar)

    def finish() -> Result | None:
        """The Result of the converged steps (None if none), written to `out`; the checkpoint's
        wall times and counts brought up to now (they include the work on a failed step)."""
        if not steps:
            return None
        result = Result(_result(problem, config.echo(settings), steps, wall_times(), earlier),
                        problem)
        if out is not None:
            if written:  # (an interrupt may come between a step and its checkpoint)
                write_json(out / CHECKPOINT, dict(written, inputs=inputs,
                                                  wall_times_s=result.data["wall_times_s"],
                                                  counts=result.data["counts"]))
            _write_outputs(out, result.data)
        return result

    failures = (coupling.FixedPointError, coupling.MeshQualityError, ConvergenceError)
    try:
        with bar:
            coupling.continuation(step, state, voltages[done:], max_splits=settings.max_splits,
                                  on_step=converged, failures=failures)
    except failures as exc:
        partial = finish()
        error = _failed(exc, settings, attempt, voltages, steps, out)
        error.solution = partial
        raise error from exc
    except KeyboardInterrupt as exc:
        finish()
        k = sum(s["scheduled"] for s in steps)
        if not steps:
            exc.add_note("interrupted before the first step converged")
        else:
            exc.add_note(f"interrupted after step {k} of {len(voltages)} (Ψ = "
                         f"{steps[-1]['voltage_V']:.4g} V); "
                         + ("continue with --resume" if out is not None
                            else "nothing was saved (no --out)"))
        raise
    return finish()


def _failed(exc: RuntimeError, settings: Settings, attempt: dict, schedule, steps: list,
            out: Path | None) -> RuntimeError:
    """`exc`, the error of a step that failed after all splits, again (same class), its message in
    the terms of the options: the potential, why, what was kept and what to do."""
    from ..mechanics.newton import ConvergenceError

    if isinstance(exc, ConvergenceError):
        reached = exc.path.steps[-1].load_factor
        cause = exc.__context__  # Newton's own reason (its error is raised from it)
        why = ("no mechanical equilibrium: Newton's method got through "
               f"{reached:.0%} of the load change of a fixed-point iteration"
               + (f" ({cause})" if cause is not None else ""))
    else:
        why = " ".join(str(exc).split())
    k = sum(s["scheduled"] for s in steps)
    target, voltage = float(schedule[k]), attempt["voltage"]
    where = f"Ψ = {voltage:.4g} V (step {k + 1} of {len(schedule)}"
    if voltage != target:
        where += f", a split of the step from {attempt['start']:.4g} V to {target:.4g} V"
    message = f"no equilibrium at {where}, after {settings.max_splits} splits): {why}; "
    if not steps:
        message += "no step converged"
    else:
        message += (f"{len(steps)} converged step{'s' * (len(steps) > 1)} (to Ψ = "
                    f"{steps[-1]['voltage_V']:.4g} V) "
                    + (f"kept in {out}: continue with --resume, e.g. with a larger --max-splits "
                       "or --max-iterations" if out is not None else "not saved (no --out)"))
    if isinstance(exc, ConvergenceError):
        return ConvergenceError(message, exc.path, exc.load_factor)
    return type(exc)(message)


def _result(problem: ElectroDeformation, echo: dict, steps: list, wall_times: dict,
            earlier: dict | None) -> dict:
    from ..electric import CoatedEllipsoid

    last = steps[-1]
    overhead = (wall_times["motion"] + wall_times["transfer"]) / wall_times["total"]
    result = {
        **echo,
        "mesh": {"chamber": problem.settings.chamber,
                 "membrane_triangles": len(problem.surface.triangles),
                 "membrane_vertices": len(problem.surface.vertices),
                 "tetrahedra": problem.domain.mesh.ne, "order": problem.domain.order,
                 "electric_ndof": last["electric_ndof"]},
        "reference_diameters_m": diameters(problem.surface.vertices,
                                           np.eye(3)[problem.domain.field_axis],
                                           problem.polar_axis),
        "steps": steps,
        "area_change": last["area_change"], "volume_change": last["volume_change"],
        "max_abs_area_change": max(abs(s["area_change"]) for s in steps),
        "max_abs_volume_change": max(abs(s["volume_change"]) for s in steps),
        "average_fixed_point_iterations": float(np.mean([s["fixed_point_iterations"]
                                                         for s in steps])),
        "converged_steps": len(steps),
        # of the whole run, also the part before a resume (`resumed`: that part; None: no resume)
        "wall_times_s": wall_times, "counts": dict(problem.counts), "coupling_overhead": overhead,
        "resumed": earlier,
        "paper": PAPER,
    }
    if last["voltage_V"] > 0:  # Appendix B force on the ellipsoid of the final diameters
        axes = 0.5 * np.array([last["axial_m"], last["transverse_m"], last["polar_m"]])
        field = last["voltage_V"] / problem.settings.gap
        result["analytic_ellipsoid_half_force_N"] = float(np.linalg.norm(
            CoatedEllipsoid(axes, field, problem.electrical).half_force()))
    return result


def _write_outputs(out: Path, result: dict) -> None:
    """The step table (CSV), Fig. 10 (PNG) and the VTK series (.pvd) of the converged steps."""
    from ..io import plot_fig10, write_csv, write_pvd

    steps = result["steps"]
    write_csv(out / "electrodeform.csv", {c: [s[c] for s in steps] for c in CSV_COLUMNS})
    plot_fig10(result, out / "fig10.png")
    write_pvd(out / "electrodeform.pvd", [(s["voltage_V"], s["vtk"]) for s in steps])


# ---------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = Settings()
    parser.add_argument("--voltage-max", type=float, default=d.voltage_max, help="Ψ_max (V)")
    parser.add_argument("--steps", type=int, default=d.steps,
                        help="potential steps, quadratic spacing Ψ_k = Ψ_max (k/N)²")
    parser.add_argument("--frequency", type=float, default=d.frequency,
                        help="frequency (Hz), alias of electrical.frequency")
    parser.add_argument("--order", type=int, help="order p of the electric problem")
    parser.add_argument("--resolution", choices=tuple(RESOLUTIONS), default=d.resolution,
                        help="membrane mesh preset (paper: 0.26 µm, 4,144 triangles ≈ 8 × 524)")
    parser.add_argument("--membrane-h", type=float, help="membrane mesh size (m), overrides the preset")
    parser.add_argument("--far-h", type=float, help="far-field mesh size (m), overrides the preset")
    parser.add_argument("--acceleration", choices=coupling.ACCELERATIONS, default=d.acceleration,
                        help="fixed-point acceleration of the displacement map")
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
    parser.add_argument("--electrostatic-tension", action="store_true",
                        help="add the membrane stress <t> = -C|[psi]|^2/4 of eq. (5) to the loads "
                             "(default off, as in the paper)")
    parser.add_argument("--chamber-mesh", choices=CHAMBER_MESHES,
                        help="mirrored: the octant meshed and reflected (mirror-symmetric; the "
                             "default for the unrotated cell); netgen: the whole chamber meshed "
                             "by netgen (the default for a rotated cell)")
    parser.add_argument("--resume", action="store_true",
                        help="continue from the last converged step in --out (the same inputs; "
                             "--max-splits, --max-iterations, --acceleration may change)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the outputs of an earlier run in --out (removes them first)")


class _RowsOf3(argparse.Action):
    """Stores 9 numbers as 3 rows of 3 (a matrix, as the config gives it)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, [list(values[i:i + 3]) for i in (0, 3, 6)])


def summary(result: dict) -> str:
    m = result["mesh"]
    lines = [f"electro-deformation (§5.3): {m['chamber']} chamber mesh, "
             f"{m['membrane_triangles']} membrane triangles, "
             f"{m['tetrahedra']} tetrahedra, p = {m['order']}, {m['electric_ndof']} electric dofs, "
             f"acceleration {result['inputs']['acceleration']}",
             f"{'Ψ (V)':>8} {'F½ (pN)':>9} {'axial':>7} {'transv':>7} {'polar':>7} (µm) "
             f"{'fixed-pt':>8} {'Newton':>6}"]
    for s in result["steps"]:
        lines.append(f"{s['voltage_V']:8.4f} {s['half_force_N'] * 1e12:9.2f} {s['axial_m'] * 1e6:7.3f} "
                     f"{s['transverse_m'] * 1e6:7.3f} {s['polar_m'] * 1e6:7.3f}      "
                     f"{s['fixed_point_iterations']:8d} {s['newton_iterations']:6d}")
    p = result["paper"]
    last = result["steps"][-1]
    lines.append(f"applied half-cell load (sum of the nodal loads of the half, x) "
                 f"{last['applied_half_force_N'] * 1e12:.2f} pN"
                 + ("; electrostatic tension of eq. (5) on"
                    if result["inputs"]["electrostatic_tension"] else ""))
    lines.append(f"area change {result['area_change']:+.2e}, volume change "
                 f"{result['volume_change']:+.2e}; average fixed-point iterations "
                 f"{result['average_fixed_point_iterations']:.2f} (paper {p['average_fixed_point_iterations']})")
    if "analytic_ellipsoid_half_force_N" in result:
        lines.append(f"analytic force on the ellipsoid of these diameters in the uniform field "
                     f"Ψ/gap: {result['analytic_ellipsoid_half_force_N'] * 1e12:.1f} pN "
                     f"(paper at 2.5 V: 252 pN computed; §5.1 ellipsoid 231 pN, COMSOL)")
    t = result["wall_times_s"]
    lines.append(f"wall time {t['total']:.1f} s: mesh {t['mesh']:.1f}, electric "
                 f"{t['electric']:.1f}, mechanics {t['mechanics']:.1f}, mesh motion "
                 f"{t['motion']:.1f}, transfer {t['transfer']:.1f}, reported fields {t['post']:.1f} "
                 f"(coupling overhead {100 * result['coupling_overhead']:.1f} %)")
    if result["resumed"] is not None:
        r = result["resumed"]
        lines.append(f"resumed after {r['converged_steps']} converged steps (Ψ = "
                     f"{r['voltage_V']:.4g} V): the wall times and counts include the "
                     f"{r['wall_times_s']['total']:.1f} s before")
    return "\n".join(lines)
