"""The electric side of the coupled problem: the domain that follows the membrane (paper §4.3,
Fig. 4).

:class:`MovingDomain` holds the electric domain, its mesh motion
(:class:`~rbc_ngs.coupling.motion.MeshMotion`) and the electric solver on its current mesh. For a
membrane displacement it moves the mesh, solves the electric problem (16) and turns the Maxwell
tractions (7)₂, (10) into the consistent nodal loads (42); when a potential step starts it decides
whether the converged configuration becomes the motion's new base (a rebase) or the volume is
meshed anew (:func:`~rbc_ngs.coupling.remeshing.remesh`). The membrane triangulation (the
shell's) is the same on every mesh.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from .motion import MeshMotion, MeshQualityError
from .remeshing import remesh

REMESH_QUALITY = 0.3  # remesh before a step whose start's mesh quality fell below this
# a remesh keeps the medium's moved tetrahedra (and fills only the cell) while every one of them
# keeps this relative quality: the cell's interior is what the stretch distorts
KEEP_MEDIUM_QUALITY = 0.5
# the time-dependent path (experiments.electrodeform.in_time) rebases the mesh motion only when the moved mesh's
# quality against its base falls below this (its steps are short: the membrane moves little)
REBASE_QUALITY = 0.9


class MovingDomain:
    """The electric `domain` (:class:`rbc_ngs.geometry.ElectricDomain`) that follows the membrane,
    its electric solve and the membrane loads of that solve (:meth:`loads`).

    Attributes: `surface` (the shared membrane triangulation, the shell's reference), `membrane`
    (its vertices in the current mesh), `curvature` (the order-p geometry of the membrane and of a
    nucleus's envelope, :func:`~rbc_ngs.geometry.curvature.interface_curvatures`, carried onto
    remeshed meshes), `motion` (:class:`~rbc_ngs.coupling.motion.MeshMotion`), `potential` (the
    electric solver of the current mesh, ``solver(domain)``), `remeshed` (the last remesh:
    {"displacement": u, "file": its .vol once saved}, or None) and `rebase_quality` (None: the
    motion is rebased when every step starts; a number: only when the moved mesh's quality falls
    below it, REBASE_QUALITY on the time-dependent path), `last` (the fields of the last electric
    solve). `maxh` (m): a remesh's far-field size; `tension`: the loads include the membrane
    stress of eq. (5). Wall times and counts add up in `timings` and `counts` (the coupled
    problem's dictionaries).
    """

    def __init__(self, domain, solver, *, maxh: float, tension: bool, timings: dict,
                 counts: dict):
        from ..geometry import interface_curvatures, membrane_surface

        self.domain, self.solver, self.maxh = domain, solver, maxh
        self.timings, self.counts = timings, counts
        self.potential = solver(domain)
        self.surface = membrane_surface(domain.mesh)   # the shell's reference
        self.membrane = self.surface                   # its vertices in the current mesh
        # the interfaces' order-p geometry, carried onto remeshed (straight) meshes
        self.curvature = interface_curvatures(domain.mesh, domain.order)
        self.motion = MeshMotion(domain.mesh, self.surface.vertex_numbers,
                                 curvature=domain.curvature)
        self.remeshed = None
        self.rebase_quality = None
        self.tension = tension
        self.last = {}  # fields of the last electric solve (at the membrane vertices)
        # membrane quadrature of the loads and of the half-cell resultant (the same rule, so that
        # the nodal loads of a half sum to the reported force to round-off): 2p + 2 as in §5.1
        self.load_order = 2 * domain.order + 2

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
        if self.tension:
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

    def report_fields(self) -> None:
        """Half-cell resultant of the last electric solve (and, in a nucleated cell, the
        half-envelope's, on the same rule): reported per converged step, not needed by the
        iteration."""
        from ngsolve import TaskManager

        from ..electric import MembraneFields, half_cell_force

        t0 = time.perf_counter()
        sample = self.last["sample"]
        self.last["half_force"] = sample.half_cell_force(self.domain)
        self.last["applied_half_force"] = sample.nodal_loads(
            self.membrane, self.domain.positive_faces).sum(axis=0)[self.domain.field_axis]
        if self.domain.has_nucleus:
            envelope = MembraneFields(self.last["fields"].solution, interface="envelope")
            with TaskManager():
                self.last["nucleus_half_force"] = half_cell_force(
                    envelope.traction(), self.domain, self.load_order, "envelope")
        self.timings["post"] += time.perf_counter() - t0

    def vertex_fields(self) -> tuple[np.ndarray, np.ndarray]:
        """Traction f_Γ (N/m², (n, 3)) and transmembrane potential [Ψ] (V, complex (n,)) at the
        membrane vertices, of the last electric solve on its geometry (until the next step
        starts and moves the mesh): for the outputs of a converged step."""
        from ngsolve import TaskManager

        from ..electric import vertex_values

        t0 = time.perf_counter()
        fields, mesh = self.last["fields"], self.domain.mesh
        if fields is None:  # an unloaded step (ElectroDeformation.unloaded)
            n = len(self.surface.vertices)
            return np.zeros((n, 3)), np.zeros(n, dtype=complex)
        with TaskManager():
            values = (vertex_values(fields.traction(), mesh, self.membrane),
                      vertex_values(fields.jump, mesh, self.membrane))
        self.timings["post"] += time.perf_counter() - t0
        return values

    def prepare(self, u) -> None:
        """Make the converged configuration `u` the base of the mesh motion of the step that starts
        from it, remeshed if the moved mesh is degraded (quality below REMESH_QUALITY; if no valid
        new mesh can be made, the moved one, valid, goes on; with `rebase_quality` set, `u` becomes
        the base only if the moved mesh's quality is below it). Done when a step starts, not when
        the one before it ends, so that the last step of a run prepares nothing; a resumed run
        (whose checkpoint holds the base before `u`) does the same here as the uninterrupted one."""
        if np.array_equal(self.motion.base_displacement, u):  # first step, split, fresh mesh
            return
        t0 = time.perf_counter()
        quality = self.motion.apply(u)["quality"]
        if quality < REMESH_QUALITY:
            try:
                self.remesh(u)
            except MeshQualityError:
                self.motion.rebase()
        elif self.rebase_quality is None or quality < self.rebase_quality:
            self.motion.rebase()
        self.timings["motion"] += time.perf_counter() - t0

    def snapshot(self) -> tuple:
        """The electric mesh as it is, for :meth:`revert`: the domain, its motion with the base
        configuration (and its factorised operator), the membrane's vertices on it, its solver
        and the last remesh."""
        return (self.domain, self.motion, self.membrane, self.potential, self.remeshed,
                self.motion.state(), self.motion.operator())

    def revert(self, snapshot: tuple) -> None:
        """Return to the mesh of `snapshot` (:meth:`snapshot`), in its base configuration: what
        follows is then what followed it (the moved mesh depends on the base it moved from)."""
        (self.domain, self.motion, self.membrane, self.potential, self.remeshed, state,
         operator) = snapshot
        self.motion.restore(state, operator)

    def remesh(self, u) -> None:
        """Re-mesh the electric volume from the current deformed surfaces
        (:func:`~rbc_ngs.coupling.remeshing.remesh`); the membrane triangulation and its order-p
        geometry are unchanged."""
        domain = remesh(self.domain, self.motion, maxh=self.maxh, keep_quality=KEEP_MEDIUM_QUALITY)
        self._use(domain, u)
        self.counts["remeshes"] += 1

    def _use(self, domain, u) -> None:
        from ..geometry import membrane_surface

        membrane = membrane_surface(domain.mesh)
        if not (np.array_equal(membrane.triangles, self.surface.triangles)
                and np.allclose(membrane.vertices, self.surface.vertices + u, rtol=0, atol=1e-12)):
            raise RuntimeError("remeshing changed the membrane triangulation")
        self.domain, self.membrane = domain, membrane
        self.potential = self.solver(domain)
        self.motion = MeshMotion(domain.mesh, membrane.vertex_numbers, displacement=u,
                                 curvature=domain.curvature)
        self.remeshed = {"displacement": np.array(u), "file": None}

    def load(self, path, u) -> None:
        """Continue on a remeshed electric mesh saved as netgen ``.vol`` (resume)."""
        from ngsolve import Mesh

        from ..geometry import curve_interfaces

        mesh = Mesh(str(path))
        curvature = curve_interfaces(mesh, self.curvature)
        self._use(dataclasses.replace(self.domain, mesh=mesh, curvature=curvature), u)
        self.remeshed["file"] = Path(path).name
