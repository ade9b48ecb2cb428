"""The coupled problem of one potential step of the electro-deformation (paper §4.3, Fig. 4).

:class:`ElectroDeformation` holds the chamber mesh, its electric solver, the shell model and the
mesh motion of one experiment (:class:`rbc_ngs.experiments.electrodeform.Settings`), and solves a
potential step from a converged :class:`State` by the fixed point of Fig. 4: electric problem (16)
on the current geometry → Maxwell tractions (7)₂, (10) → consistent nodal loads (42) → Newton
equilibrium (40) → new geometry. The run loop, the checkpoints and the outputs are in
:mod:`rbc_ngs.experiments.electrodeform` and :mod:`rbc_ngs.experiments.electrodeform.files`: a
coupled Newton solve, or a time step, replaces this module's :meth:`ElectroDeformation.step`.
The electric side — the domain's upkeep between steps (rebase, remesh), the electric solve and the
membrane loads — is :class:`~rbc_ngs.coupling.mesh.MovingDomain`'s.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..geometry import diameters
from ..la import SingularTangent
from ..mechanics.loads import MembraneTension, tension_nodal_loads
from . import newton
from .mesh import MovingDomain
from .motion import MeshQualityError
from .potential_steps import extrapolate
from .solves import StepSolve

# the next step is predicted by the polynomial in Ψ² through this many + 1 converged states; on the
# medium path, linear beat quadratic from the fourth step on (prediction errors 2.0-7.0e-2 against
# 2.6-9.7e-2 of the coordinates: the steps grow faster than the path stays polynomial)
PREDICTOR_DEGREE = 1
# the electric solver of the fixed point (docs/validation/results/electric_reuse.md measured the
# choice); in NGSolve's TaskManager on all the threads ngsolve.SetNumThreads allows (a study's
# worker: its share of the cores), faster on idle cores (the page above); CG to 1e-8 of
# the cold start's preconditioned residual, five orders below the fixed point's δ = 1e-3 (at
# paper the end point moves by 2.6e-7 relative from 1e-10; a warm solve needs 10 CG iterations
# instead of 15, a cold one 21 instead of 28)
ELECTRIC_SOLVER = dict(solver="cg", preconditioner="two_level_patches", refresh_iterations=40,
                       parallel=True, tol=1e-8)


@dataclasses.dataclass
class State:
    """A converged equilibrium: potential (V), displacement and nodal load (n, 3) (m, N; the
    electric load under which it balances the shell: Maxwell, plus the tension's at u), the
    step's reported numbers (:func:`record`) and the (potential, displacement)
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


def chamber(settings):
    """The electric domain of the chamber of `settings` (its mesh, cell and electrodes): the
    mirror-symmetric mesh, or netgen's of the (rotated) cell split on its field axis."""
    from ..geometry import chamber_domain, mirrored_chamber_domain

    mesh = settings.mesh
    if settings.chamber == "mirrored":  # a mirror-symmetric mesh (see its results page)
        return mirrored_chamber_domain(cell=settings.cell, electrode_size=settings.electrode_size,
                                       gap=settings.gap, **mesh)
    return chamber_domain(cell=settings.cell, electrode_size=settings.electrode_size,
                          gap=settings.gap, rotation=settings.rotation, split_axis=0, **mesh)


class _OfElectric:
    """An attribute of :class:`ElectroDeformation` that its electric side
    (:class:`~rbc_ngs.coupling.mesh.MovingDomain`, ``problem.electric``) holds, read and set
    there; `name`: its name there (default: the same)."""

    def __init__(self, name: str | None = None):
        self.name = name

    def __set_name__(self, owner, name):
        self.name = self.name or name

    def __get__(self, problem, owner=None):
        return self if problem is None else getattr(problem.electric, self.name)

    def __set__(self, problem, value):
        setattr(problem.electric, self.name, value)


class ElectroDeformation:
    """The coupled problem of §5.3 on one chamber mesh (Fig. 4); SI in and out.

    Attributes: `electric` (:class:`~rbc_ngs.coupling.mesh.MovingDomain`: the electric side — the
    domain, its upkeep between steps, the electric solve and the membrane loads), `surface` (the
    shared membrane triangulation), `model` (:class:`rbc_ngs.mechanics.model.ShellModel`),
    `constraints`, `timings` (accumulated wall times, s) and `counts`. The moving domain's
    `domain`, `potential`, `membrane`, `motion`, `curvature`, `remeshed`, `rebase_quality`,
    `last`, `loads`, `vertex_fields`, `remesh` and `load` (as `load_mesh`) are also the problem's.
    """

    domain, potential, membrane, motion, curvature, remeshed, rebase_quality, last = (
        _OfElectric() for _ in range(8))
    loads, vertex_fields, remesh = _OfElectric(), _OfElectric(), _OfElectric()
    load_mesh, _prepare_mesh = _OfElectric("load"), _OfElectric("prepare")

    def __init__(self, settings):
        from ..electric import PotentialSolver
        from ..mechanics import ShellModel

        start = time.perf_counter()
        self.settings = settings
        self.electrical = settings.electrical
        self.timings = {"mesh": 0.0, "electric": 0.0, "mechanics": 0.0, "motion": 0.0,
                        "transfer": 0.0, "post": 0.0}
        # load_derivatives: the electric solves of the load stiffness's action (coupled Newton),
        # part of electric_solves
        self.counts = {"electric_solves": 0, "mechanical_solves": 0, "mesh_updates": 0,
                       "remeshes": 0, "load_derivatives": 0}
        self.electric = MovingDomain(
            chamber(settings), lambda domain: PotentialSolver(domain, self.electrical,
                                                              **ELECTRIC_SOLVER),
            maxh=settings.mesh["far_h"], tension=settings.electrostatic_tension,
            timings=self.timings, counts=self.counts)
        rotation = np.eye(3) if settings.rotation is None else np.asarray(settings.rotation, float)
        self.polar_axis = rotation[:, 2]  # the cell's symmetry axis
        self.surface = self.electric.surface
        self.model = ShellModel(self.surface.vertices, self.surface.triangles,
                                settings.membrane)
        self.constraints = minimal_constraints(self.surface.vertices, self.domain.field_axis)
        # ℓ, the largest distance of a reference vertex from the centroid (m): the scale of the
        # load map's difference step and of a mode's description
        self.cell_size = float(np.max(np.linalg.norm(
            self.surface.vertices - self.surface.vertices.mean(axis=0), axis=1)))
        self.solve = StepSolve(self, settings.coupling)  # the solve of a potential step
        self.timings["mesh"] = time.perf_counter() - start

    def equilibrium(self, load, u_start, load_start, tension=None, mechanics=None):
        """Equilibrium (40) of `mechanics` (default the shell `model`; a time step's incremental
        potential, :class:`~rbc_ngs.mechanics.viscosity.IncrementalPotential`, makes it the
        dissipative step of :mod:`rbc_ngs.mechanics.dynamics`) under the dead load `load` (+ the
        membrane stress `tension` frozen,
        :class:`~rbc_ngs.mechanics.loads.MembraneTension`: its work on the area change is part of the
        potential energy, so Newton sees its stiffness) from the state (u_start, load_start),
        load_start the total electric load there (Maxwell + tension). Newton along
        D + λ (load − D), λ: 0 → 1, where D is load_start in this model (D = load_start − q_t,
        q_t the tension's loads at u_start). Returns (u, Newton iterations, the total electric
        load at u)."""
        from ..mechanics.newton import NewtonOptions, solve_load_steps

        mechanics = self.model if mechanics is None else mechanics
        model = mechanics if tension is None else \
            MembraneTension(mechanics, self.surface.triangles, tension)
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

    def step(self, state: State, voltage: float, bar=None, *, mechanics=None,
             predicted=None, tolerance=None) -> State:
        """One potential step from the converged `state`, by the settings' `coupling`
        (:class:`~rbc_ngs.coupling.solves.StepSolve`: the fixed point of Fig. 4, Newton on the
        coupled residual, or auto), each mechanical solve an equilibrium of `mechanics`
        (:meth:`equilibrium`; a time step's incremental potential in a time-dependent run), to
        the relative change `tolerance` (default the settings' δ).

        The first geometry is `predicted`, by default the prediction from the last converged
        states (:func:`~rbc_ngs.coupling.potential_steps.extrapolate`, PREDICTOR_DEGREE); if the
        iteration from it degrades the electric mesh (or Newton finds no shell equilibrium
        there, :meth:`~rbc_ngs.coupling.solves.StepSolve.restarts`), it is restarted from the
        converged state itself, and if the mesh degrades again, the electric volume is remeshed
        at the converged state and the step retried (a split follows only if the fresh mesh
        fails as well)."""
        self._prepare_mesh(state.u)
        # a step starts with the solver state a resumed run starts with (nothing kept)
        self.model.forget_factorisation()
        known = [*state.history, (state.voltage, state.u)]
        if predicted is None and len(known) > 1:
            predicted = extrapolate(voltage, known)
        starts = [state.u] if predicted is None else [predicted, state.u]

        def solve():
            for k, start in enumerate(starts):
                try:
                    return self.solve(state, voltage, start, bar, mechanics,
                                      tolerance or self.settings.tolerance)
                except Exception as exc:
                    if k == len(starts) - 1 or not isinstance(exc, self.solve.restarts()):
                        raise

        try:
            solved = solve()
        except MeshQualityError:
            # the mesh motion cannot reach this step's geometries from the converged one (left
            # in it): remesh there and retry, unless the mesh is already fresh (then: split)
            if self.motion.quality() > 1.0 - 1e-12:
                raise
            self.electric.remesh(state.u)
            solved = solve()
        u, load, report = solved
        new = State(float(voltage), u, load, history=tuple(known[-PREDICTOR_DEGREE:]))
        self.electric.report_fields()
        new.record = record(self, new, **report)
        return new

    def unloaded(self, state: State, mechanics=None, predicted=None) -> State:
        """The step to Ψ = 0 from `state`: the Maxwell tractions (10) and the membrane stress (5)
        scale with Ψ² and vanish on every geometry, so the step is one equilibrium of `mechanics`
        (:meth:`equilibrium`) under no load — no electric solve, no fixed point. The electric
        mesh follows `state` as at a loaded step's start (:meth:`_prepare_mesh`: with
        `rebase_quality` set, the motion's base stays near the cell, so that a loaded step after
        many unloaded ones starts from a valid motion). Newton starts from `predicted` (default
        ``state.u``). Its record's electric numbers are zero, its mesh quality None."""
        self._prepare_mesh(state.u)
        self.model.forget_factorisation()
        start = state.u if predicted is None else predicted
        u, newton, load = self.equilibrium(np.zeros_like(state.u), start, state.load,
                                           mechanics=mechanics)
        self.last.update(fields=None, potentials=None, quality=None, half_force=np.zeros(3),
                         applied_half_force=0.0, ndof=self.potential.fes.ndof,
                         nucleus_half_force=np.zeros(3))
        new = State(0.0, u, load)
        new.record = record(self, new, changes=[], iterations=0, newton_iterations=newton)
        return new

    def describe_mode(self, u, mode) -> str:
        """A displacement mode (3n) at the state u in words: the rates of change of the three
        diameters along it (per unit largest nodal displacement) and the share of its norm in
        the x, y, z components."""
        m = np.real(np.asarray(mode)).reshape(-1, 3)
        m = m / np.max(np.linalg.norm(m, axis=1))
        x = self.surface.vertices + u
        axis = np.eye(3)[self.domain.field_axis]
        step = 1e-3 * self.cell_size
        rates = (np.array(diameters(x + step * m, axis, self.polar_axis))
                 - np.array(diameters(x, axis, self.polar_axis))) / step
        share = np.sqrt((m ** 2).sum(axis=0) / (m ** 2).sum())
        return (f"diameters (axial, transverse, polar) change by {rates[0]:+.2f}, "
                f"{rates[1]:+.2f}, {rates[2]:+.2f} per unit nodal displacement, x/y/z share "
                f"{share[0]:.2f}/{share[1]:.2f}/{share[2]:.2f}")

    def electric_load(self, x, voltage: float, electric=None) -> np.ndarray:
        """The electric load (n, 3) on Γ(x) at potential Ψ = `voltage`: the Maxwell nodal loads
        (42), plus those of the membrane stress (5) of the same geometry with
        ``electrostatic_tension``; `electric`: the (Maxwell, stress) of an electric solve already
        made on Γ(x) (:meth:`~rbc_ngs.coupling.mesh.MovingDomain.loads`), else one is made."""
        maxwell, tension = self.loads(x, voltage) if electric is None else electric
        if tension is None:
            return maxwell
        return maxwell + tension_nodal_loads(self.surface.vertices + x, self.surface.triangles,
                                             tension)

    def set_parameters(self, membrane, electrical) -> None:
        """Go on with the membrane and electrical parameters `membrane`, `electrical` (a fit's
        next point, warm-started from this problem's converged states): the shell model made
        anew on the same triangulation (if its parameters change), the electric solver's
        coefficients changed in place (its preconditioner and warm start kept,
        :meth:`~rbc_ngs.electric.solver.PotentialSolver.set_parameters`); the domain and its
        motion stay where they are."""
        from ..mechanics import ShellModel

        self.settings = dataclasses.replace(self.settings, membrane=membrane,
                                            electrical=electrical)
        if membrane != self.model.params:
            self.model = ShellModel(self.surface.vertices, self.surface.triangles, membrane)
        self.electrical = electrical
        self.electric.potential.set_parameters(electrical)
        self.electric.last = {}
        # the solve anew too: auto's choice of the last ramp must not decide the next point's
        self.solve = StepSolve(self, self.settings.coupling)

    def map_derivative(self, voltage: float, mech: dict, mechanics=None):
        """derivative(x, g) -> (v ↦ G'(x) v = K(g)⁻¹ L(x) v, flat), for the map of :meth:`fixed_point_map`
        whose last evaluation (`mech`) was G(x) = g: L v the forward difference of the electric
        load (Maxwell, plus the nodal loads of the membrane stress (5) of the same geometry with
        ``electrostatic_tension``), K(g) the tangent of `mechanics` (default the shell's) at g. A
        singular K(g) raises :class:`~rbc_ngs.coupling.newton.CoupledNewtonError` (the step fails)."""
        mechanics = self.model if mechanics is None else mechanics

        def load(x, electric=None):
            return self.electric_load(x, voltage, electric)

        def derivative(x, g):
            t0 = time.perf_counter()
            solve = mechanics.tangent(g).solver(transform=self.constraints.T)
            self.timings["mechanics"] += time.perf_counter() - t0
            # q(x) of the map's last electric solve (at x)
            action = newton.load_derivative(load, x, load(x, mech["electric"]), self.cell_size)

            def apply(v):
                try:
                    return solve(action(v))
                except SingularTangent as exc:   # (factorised at the first action)
                    # no correction from this state: a failed step, split as a stalled one
                    raise newton.CoupledNewtonError(
                        f"no coupled Newton correction: the shell tangent at G(x) is singular "
                        f"({exc})") from None

            return apply

        return derivative

    def fixed_point_map(self, state: State, voltage: float, bar=None, mechanics=None,
                        first=None):
        """The map of Fig. 4, u ↦ the equilibrium of `mechanics` (:meth:`equilibrium`) under the
        loads of Γ(u), each Newton solve starting from the previous one's equilibrium (the first
        from `first`, default ``state.u``), and its record {u, load, newton, iteration} (the last
        equilibrium and its total electric load)."""
        mech = {"u": state.u if first is None else first, "load": state.load, "newton": 0,
                "iteration": 0}

        def G(u):
            load, tension = mech["electric"] = self.loads(u, voltage)
            mech["u"], its, mech["load"] = self.equilibrium(load, mech["u"], mech["load"],
                                                            tension, mechanics)
            mech["newton"] += its
            mech["iteration"] += 1
            if bar is not None:
                bar.set_postfix(voltage=f"{voltage:.3g} V", iteration=mech["iteration"])
            return mech["u"]

        return G, mech


def record(problem: ElectroDeformation, state: State, changes: list, iterations: int,
           newton_iterations: int, stability=None, coupling_used=None) -> dict:
    """The reported numbers of `problem`'s converged step (Fig. 10 and the acceptance quantities);
    `stability` (:class:`rbc_ngs.coupling.newton.Stability`, Newton only): the eigenvalue of the
    preconditioned coupled tangent of smallest real part, ``coupled_stability``;
    `coupling_used`: the solve that converged (``"fixed-point"`` or ``"newton"``,
    ``"continuation"`` for the end state of a run's path-following, None for an unloaded
    step). A nucleated cell's record has ``nucleus_half_force_x_N`` too (the envelope's
    half x > 0, signed like ``half_force_x_N``)."""
    x = problem.surface.vertices + state.u
    axial, transverse, polar = diameters(x, np.eye(3)[problem.domain.field_axis],
                                         problem.polar_axis)
    half = problem.last["half_force"]
    polar_extent = x @ problem.polar_axis  # min and max: the mid-plane symmetry
    return {"voltage_V": state.voltage, "half_force_x_N": float(half[problem.domain.field_axis]),
            "half_force_norm_N": float(np.linalg.norm(half)),
            "polar_extent_m": (float(polar_extent.min()), float(polar_extent.max())),
            "half_force_vector_N": half,
            "applied_half_force_x_N": float(problem.last["applied_half_force"]),
            "axial_m": axial, "transverse_m": transverse,
            "polar_m": polar, "fixed_point_iterations": iterations,
            "relative_changes": changes, "newton_iterations": newton_iterations,
            "electric_ndof": problem.last["ndof"], "mesh_quality": problem.last["quality"],
            "area_change": problem.model.area(state.u) / problem.model.reference_area - 1.0,
            "volume_change": problem.model.volume(state.u) / problem.model.reference_volume - 1.0,
            "coupled_stability": None if stability is None else stability.eigenvalue.real,
            "coupling_used": coupling_used,
            **({"nucleus_half_force_x_N": float(
                problem.last["nucleus_half_force"][problem.domain.field_axis])}
               if problem.domain.has_nucleus else {})}
