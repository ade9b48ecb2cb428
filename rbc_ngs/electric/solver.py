"""Imperfect-interface potential problem, weak form (16), on an :class:`ElectricDomain`.

The unknown is the pair (Ψ_cell, Ψ_medium) in ``H1(cell) × H1(medium)`` (complex, order p of the
domain's mesh), so the potential may jump across the membrane Γ:

    ∫ σ* ∇Ψ·∇Φ dV + ∫_Γ Y [Ψ][Φ] dA + Σ_i ∫_{e_i} Y_e Ψ Φ dA = Σ_i ∫_{e_i} Y_e Ψ_i Φ dA,     (16)

with ``[q] = q_medium − q_cell``. In a nucleated cell (the domain has the region ``nucleus``) the
unknown is (Ψ_cell, Ψ_medium, Ψ_nucleus) and (16) has the second jump term
``∫_{Γ_env} Y_env [Ψ][Φ] dA`` of the nuclear envelope, ``[q] = q_cell − q_nucleus`` (outside minus
inside), and ``σ*_nucleus`` in the nucleus. Faces other than electrodes are insulating (14, natural); ideal
electrodes (``Ce = inf``) impose ``Ψ = Ψ_i``. In the one-eighth model the symmetry plane normal
to the field carries the midpoint potential (Ψ is antisymmetric about it) and the two others are
natural (Ψ is symmetric about them).

Forms are assembled in mesh units (µm): with x = L x', (16) divided by L reads
``∫ σ* ∇'Ψ·∇'Φ dV' + ∫ (L Y)[Ψ][Φ] dA' + ...``; Ψ stays in volts and every public quantity is SI.

Solvers: a sparse direct factorisation for small systems; otherwise conjugate gradients for the
complex-symmetric matrix (``conjugate=False``) with a two-level additive Schwarz preconditioner,
:func:`~rbc_ngs.electric.preconditioners.two_level_preconditioner`. :class:`PotentialSolver`
solves repeatedly on a moving mesh (warm start, kept preconditioner, parameters changed in
place); :func:`solve_potential` is its one-shot form. Static condensation is used for p ≥ 4
(tetrahedra of order ≤ 3 have no interior dofs).
"""
from __future__ import annotations

import cmath
import contextlib
import dataclasses
import math
import numbers
import time

import numpy as np

from .. import timelimit
from ..geometry import ElectricDomain
from ..params import ElectricalParameters
from .preconditioners import two_level_preconditioner, vertex_patches

ELECTRODES = ("electrode_1", "electrode_2")
# ndof up to which solver="auto" factorises: on the ellipsoid (2 cores) sparsecholesky and CG
# broke even near 2e4 dofs (p = 3); at 5e4 (p = 4) CG was twice as fast
DIRECT_LIMIT = 25_000
#: The coefficients of (15)–(16) that :meth:`PotentialSolver.set_parameters` changes: the
#: :class:`~rbc_ngs.params.ElectricalParameters` properties of those names.
COEFFICIENTS = ("sigma_star_cell", "sigma_star_medium", "sigma_star_nucleus",
                "membrane_admittance", "envelope_admittance", "electrode_admittance")


class LinearSolverError(RuntimeError):
    """The CG solve of (16) did not reach its tolerance within the allowed iterations."""


@dataclasses.dataclass
class PotentialSolution:
    """Solution of (16): the compound GridFunction and how it was obtained (SI outside).

    `admittance` is the membrane admittance Y (S/m², CoefficientFunction) that was used, and
    `envelope_admittance` the nuclear envelope's (None without a nucleus); `timings` (s) has keys
    ``assemble`` and ``solve``; `iterations` is 0 for the direct solver.
    """

    domain: ElectricDomain
    params: ElectricalParameters
    gfu: object
    admittance: object
    ndof: int
    iterations: int
    solver: str
    timings: dict
    envelope_admittance: object = None

    @property
    def psi_cell(self):
        """Ψ in the cell (GridFunction on H1(cell), V)."""
        return self.gfu.components[0]

    @property
    def psi_medium(self):
        """Ψ in the medium (GridFunction on H1(medium), V)."""
        return self.gfu.components[1]

    @property
    def psi_nucleus(self):
        """Ψ in the nucleus (GridFunction on H1(nucleus), V); None without a nucleus."""
        components = self.gfu.components
        return components[2] if len(components) > 2 else None

    def psi(self, region: str):
        """Ψ in `region` (``"cell"``, ``"medium"`` or ``"nucleus"``)."""
        return {"cell": self.psi_cell, "medium": self.psi_medium,
                "nucleus": self.psi_nucleus}[region]

    def potential(self):
        """Ψ as one CoefficientFunction on the whole domain (V), region by region."""
        if self.psi_nucleus is not None:
            return self.domain.mesh.MaterialCF({"cell": self.psi_cell, "medium": self.psi_medium,
                                                "nucleus": self.psi_nucleus})
        return self.domain.mesh.MaterialCF({"cell": self.psi_cell, "medium": self.psi_medium})


def si_coordinates(domain: ElectricDomain):
    """The position (x, y, z) in metres as a CoefficientFunction on `domain`'s mesh."""
    from ngsolve import CF, x, y, z

    return domain.unit * CF((x, y, z))


def _admittance_cf(default: complex, admittance, name: str = "admittance"):
    from ngsolve import CF, CoefficientFunction

    if admittance is None:
        return CF(default)
    if isinstance(admittance, CoefficientFunction):
        if admittance.dim != 1:
            raise ValueError(f"{name} must be a scalar CoefficientFunction, "
                             f"got dim {admittance.dim}")
        return admittance
    if isinstance(admittance, numbers.Number) and math.isfinite(abs(admittance)) \
            and complex(admittance).real >= 0 and admittance != 0:
        return CF(complex(admittance))
    raise ValueError(f"{name} must be a CoefficientFunction or a finite non-zero complex "
                     f"number with real part in [0, inf) S/m², got {admittance!r}")


def _check_electrodes(domain: ElectricDomain, electrode_potentials) -> dict:
    if not isinstance(electrode_potentials, dict) or not electrode_potentials:
        raise ValueError("electrode_potentials must be a non-empty dict {electrode name: "
                         f"potential (V)}} with names in {ELECTRODES}, "
                         f"got {electrode_potentials!r}")
    present = set(domain.mesh.GetBoundaries())
    potentials = {}
    for name, value in electrode_potentials.items():
        if name not in ELECTRODES:
            raise ValueError(f"electrode_potentials: unknown electrode {name!r}; accepted: "
                             f"{', '.join(ELECTRODES)}")
        if name not in present and not (domain.symmetric and name == "electrode_1"):
            raise ValueError(f"electrode_potentials: boundary {name!r} is not in the mesh; "
                             f"available: {', '.join(sorted(present))}")
        if not isinstance(value, numbers.Number) or not math.isfinite(abs(value)):
            raise ValueError(f"electrode_potentials[{name!r}] must be a finite number (V), "
                             f"got {value!r}")
        potentials[name] = complex(value)
    if domain.symmetric and set(potentials) != set(ELECTRODES):
        raise ValueError("electrode_potentials: the one-eighth model needs both electrode_1 and "
                         "electrode_2 (their mean is the potential of the symmetry plane)")
    return potentials


def solve_potential(domain: ElectricDomain, params: ElectricalParameters, electrode_potentials,
                    *, admittance=None, envelope_admittance=None, boundary_potential=None,
                    solver: str = "auto", tol: float = 1e-10,
                    maxiter: int = 1000) -> PotentialSolution:
    """Solve the weak form (16) on `domain` for the electrode potentials Ψ_i (V), once.

    `electrode_potentials`: ``{"electrode_1": Ψ1, "electrode_2": Ψ2}`` (a subset for the full
    model; both for the one-eighth model, where the symmetry plane normal to the field carries
    (Ψ1 + Ψ2)/2). Robin condition (15) with ``params.electrode_admittance``, or Ψ = Ψ_i for ideal
    electrodes. `admittance`: membrane Y (S/m²) as a number or a CoefficientFunction (of
    :func:`si_coordinates`, e.g. Appendix B's ``Y0 p(x)/⟨p⟩``); default
    ``params.membrane_admittance``. `envelope_admittance`: the nuclear envelope's Y_env likewise
    (default ``params.envelope_admittance``; used only on a domain with a nucleus).
    `boundary_potential`: a CoefficientFunction (V) imposed as Dirichlet data on every outer face
    (electrodes and insulated faces, not symmetry planes) instead of (14)–(15) — used to isolate the
    discretisation error against an exact solution. `solver`: ``"direct"``, ``"cg"`` or ``"auto"``
    (direct up to ``DIRECT_LIMIT`` dofs); `tol` is CG's relative residual. Repeated solves on a
    moving mesh: :class:`PotentialSolver`.
    """
    return PotentialSolver(domain, params, electrodes=electrode_potentials, admittance=admittance,
                           envelope_admittance=envelope_admittance,
                           boundary_potential=boundary_potential, solver=solver, tol=tol,
                           maxiter=maxiter).solve(electrode_potentials)


def _space(domain: ElectricDomain, plane, dirichlet_medium):
    """H1(cell) × H1(medium) (× H1(nucleus)), complex, of the domain's order; `plane` the
    antisymmetry plane (or None), `dirichlet_medium` the medium's Dirichlet boundaries."""
    from ngsolve import H1, Compress, FESpace

    mesh, p = domain.mesh, domain.order
    cell = Compress(H1(mesh, order=p, complex=True, definedon="cell", dirichlet=plane or ""))
    medium = Compress(H1(mesh, order=p, complex=True, definedon="medium",
                         dirichlet="|".join(dirichlet_medium)))
    if not domain.has_nucleus:
        return cell * medium
    nucleus = Compress(H1(mesh, order=p, complex=True, definedon="nucleus",
                          dirichlet=plane or ""))
    return FESpace([cell, medium, nucleus])


def _volume_and_interfaces(fes, domain: ElectricDomain, coefficients: dict, Y,
                           envelope_admittance):
    """The volume terms and one jump term per interface of eq. (16), divided by the length unit
    L: σ* ∇'Ψ·∇'Φ dV' + (L Y)[Ψ][Φ] dA' (the envelope's if `envelope_admittance` is not None);
    `coefficients`: the σ* of :data:`COEFFICIENTS` (NGSolve Parameters)."""
    from ngsolve import ds, dx, grad

    unit = domain.unit
    trial, test = fes.TnT()
    (uc, um), (vc, vm) = trial[:2], test[:2]
    s1, s2 = coefficients["sigma_star_cell"], coefficients["sigma_star_medium"]
    form = s1 * grad(uc) * grad(vc) * dx("cell") + s2 * grad(um) * grad(vm) * dx("medium")
    form += unit * Y * (um - uc) * (vm - vc) * ds("membrane")
    if envelope_admittance is not None:
        un, vn = trial[2], test[2]
        form += coefficients["sigma_star_nucleus"] * grad(un) * grad(vn) * dx("nucleus")
        form += unit * envelope_admittance * (uc - un) * (vc - vn) * ds("envelope")
    return form


class PotentialSolver:
    """Repeated solves of (16) on the mesh of `domain`, which may move between them.

    The mesh keeps its dofs while it is moved by ``mesh.SetDeformation`` (the coupled problem of
    Fig. 4), so the spaces and forms are built once and each :meth:`solve` re-assembles the
    matrix on the current geometry. `electrodes`: the names of the electrodes that carry a
    potential (an insulated face otherwise; default: those of the mesh, both for the one-eighth
    model); every solve gives a potential for each of them. Options as in
    :func:`solve_potential`, and for CG:

    - `warm_start`: CG starts from the last solution scaled by the ratio of the potentials (the
      solution is linear in them), otherwise from zero. The stopping criterion does not depend
      on the start: CG stops when the preconditioned residual norm ``|r·Cr|^½`` is below `tol`
      times that of the zero start (the relative residual of a cold start);
    - `preconditioner`: ``"two_level"``
      (:func:`~rbc_ngs.electric.preconditioners.two_level_preconditioner` with Jacobi),
      ``"two_level_patches"`` (the same with block Jacobi on the vertex patches,
      :func:`~rbc_ngs.electric.preconditioners.vertex_patches`) or ``"factorisation"`` (a
      sparse Cholesky factorisation of the whole matrix), built on the matrix of an earlier
      solve and kept while CG needs at most `refresh_iterations` iterations (0: rebuilt for
      every solve); it is rebuilt before the next solve once a solve needed more;
    - `parallel`: assemble and solve in NGSolve's TaskManager (all cores). On a machine whose
      cores are busy with other work it is several times slower than one thread (its workers
      wait for each other at every vector operation), see docs/validation/results/electric_reuse.md.

    `stats`: counts (``solves``, ``cg_iterations``, ``preconditioner_builds``) and accumulated wall
    times (s: ``assemble``, ``preconditioner``, ``cg``) for benchmarks.
    """

    PRECONDITIONERS = ("two_level", "two_level_patches", "factorisation")

    def __init__(self, domain: ElectricDomain, params: ElectricalParameters, *, electrodes=None,
                 admittance=None, envelope_admittance=None, boundary_potential=None,
                 solver: str = "auto", tol: float = 1e-10, maxiter: int = 1000, warm_start: bool = True,
                 preconditioner: str = "two_level", refresh_iterations: int = 0,
                 parallel: bool = True):
        from ngsolve import BilinearForm, GridFunction, LinearForm, ParameterC, ds

        self._check_options(solver, tol, maxiter, preconditioner, refresh_iterations)
        self.domain, self.params = domain, params
        self.tol, self.maxiter, self.warm_start = tol, maxiter, bool(warm_start)
        self.parallel = bool(parallel)
        self.preconditioner, self.refresh_iterations = preconditioner, refresh_iterations
        self.boundary_potential = boundary_potential
        mesh, unit, p = domain.mesh, domain.unit, domain.order
        boundaries = set(mesh.GetBoundaries())
        # the parameters' coefficients enter the forms as Parameters (set_parameters)
        self._coefficients = {name: ParameterC(0j) for name in COEFFICIENTS}
        self._given = {"admittance": admittance, "envelope_admittance": envelope_admittance}
        self.set_parameters(params)
        Y = (self._coefficients["membrane_admittance"] if admittance is None
             else _admittance_cf(None, admittance))
        Y_env = None
        if domain.has_nucleus:
            Y_env = (self._coefficients["envelope_admittance"] if envelope_admittance is None
                     else _admittance_cf(None, envelope_admittance, "envelope_admittance"))
        if electrodes is None:
            electrodes = [name for name in ELECTRODES
                          if name in boundaries or domain.symmetric]
        self.electrodes = tuple(_check_electrodes(domain, dict.fromkeys(electrodes, 0.0)))
        # the electrode potentials enter the forms as Parameters, set by each solve
        self._potentials = {name: ParameterC(0j) for name in self.electrodes}
        electrodes = [name for name in self.electrodes if name in boundaries]
        outer = [name for name in (*ELECTRODES, "insulated") if name in boundaries]
        self._plane = f"symmetry_{'xyz'[domain.field_axis]}" if domain.symmetric else None
        if boundary_potential is not None:
            self._dirichlet = list(outer)
        elif params.ideal_electrodes:
            self._dirichlet = list(electrodes)
        else:
            self._dirichlet = []
        dirichlet_medium = self._dirichlet + ([self._plane] if self._plane else [])
        fes = _space(domain, self._plane, dirichlet_medium)
        self.condense = p >= 4
        a = BilinearForm(fes, symmetric=True, condense=self.condense)
        a += _volume_and_interfaces(fes, domain, self._coefficients, Y, Y_env)
        f = LinearForm(fes)
        Ye = unit * self._coefficients["electrode_admittance"]
        um, vm = fes.TrialFunction()[1], fes.TestFunction()[1]
        for name in (name for name in electrodes if name not in self._dirichlet):  # eq. (15)
            a += Ye * um * vm * ds(name)
            f += Ye * self._potentials[name] * vm * ds(name)
        self.fes, self._a, self._f = fes, a, f
        self.solver = solver if solver != "auto" else ("direct" if fes.ndof <= DIRECT_LIMIT
                                                       else "cg")
        self._free = fes.FreeDofs(coupling=self.condense)
        self._gfu = GridFunction(fes)          # the Dirichlet lift of the current solve
        self._last = None                      # (potentials, correction) of the last solve
        self._pre = None
        self._patches = None                   # the vertex patches, once needed
        self.stats = {"solves": 0, "cg_iterations": 0, "preconditioner_builds": 0,
                      "assemble": 0.0, "preconditioner": 0.0, "cg": 0.0}

    @classmethod
    def _check_options(cls, solver, tol, maxiter, preconditioner, refresh_iterations) -> None:
        """ValueError naming a solver option outside its accepted values."""
        if solver not in ("auto", "direct", "cg"):
            raise ValueError(f"solver must be 'auto', 'direct' or 'cg', got {solver!r}")
        if not (isinstance(tol, numbers.Real) and 0 < tol < 1):
            raise ValueError(f"tol must lie in (0, 1), got {tol!r}")
        if not (isinstance(maxiter, numbers.Integral) and maxiter >= 1):
            raise ValueError(f"maxiter must be an integer ≥ 1, got {maxiter!r}")
        if preconditioner not in cls.PRECONDITIONERS:
            raise ValueError(f"preconditioner must be one of {', '.join(cls.PRECONDITIONERS)}, "
                             f"got {preconditioner!r}")
        if not (isinstance(refresh_iterations, numbers.Integral) and refresh_iterations >= 0):
            raise ValueError(f"refresh_iterations must be an integer ≥ 0, "
                             f"got {refresh_iterations!r}")

    def set_parameters(self, params: ElectricalParameters) -> None:
        """Go on with the electrical parameters `params` on the same mesh, spaces and forms (a
        fit's next point): the preconditioner and the warm start are kept (CG's stopping test
        does not depend on them). ValueError where `params` changes the problem's structure (the
        ideal electrodes)."""
        if params.ideal_electrodes != self.params.ideal_electrodes:
            raise ValueError("set_parameters: ideal_electrodes cannot change (it decides the "
                             "Dirichlet faces of the space)")
        self.params = params
        for name, value in self._coefficients.items():
            number = getattr(params, name)
            value.Set(number if cmath.isfinite(number) else 0j)   # an ideal electrode: unused
        # what a solution's fields use: the admittances of its own solve
        given = self._given
        self.admittance = _admittance_cf(params.membrane_admittance, given["admittance"])
        self.envelope_admittance = (_admittance_cf(params.envelope_admittance,
                                                   given["envelope_admittance"],
                                                   "envelope_admittance")
                                    if self.domain.has_nucleus else None)

    def reset(self) -> None:
        """Forget the last solution and the preconditioner: the next solve is that of a new
        solver (cold start, fresh preconditioner)."""
        self._last, self._pre = None, None

    def solve(self, electrode_potentials) -> PotentialSolution:
        """Solve (16) on the current (possibly deformed) mesh for the electrode potentials Ψ_i (V),
        as :func:`solve_potential`."""
        from ngsolve import CF, GridFunction

        timelimit.check("before an electric solve")
        potentials = _check_electrodes(self.domain, electrode_potentials)
        if set(potentials) != set(self.electrodes):
            raise ValueError(f"electrode_potentials: this solver needs potentials for exactly "
                             f"{', '.join(self.electrodes)}, got {', '.join(potentials)}")
        mesh, a, f, gfu = self.domain.mesh, self._a, self._f, self._gfu
        t0 = time.perf_counter()
        for name, value in self._potentials.items():
            value.Set(potentials[name])
        with self._threads():
            a.Assemble()
            f.Assemble()
            # Dirichlet data (one Set per component: Set overwrites the whole component)
            gfu.vec[:] = 0
            values = {name: self.boundary_potential if self.boundary_potential is not None
                      else CF(potentials[name]) for name in self._dirichlet}
            if self._plane:  # antisymmetry: the midpoint potential on the plane normal to the field
                values[self._plane] = CF(0.5 * (potentials["electrode_1"]
                                                + potentials["electrode_2"]))
                for k in ([0, 2] if len(gfu.components) > 2 else [0]):   # cell (and nucleus)
                    gfu.components[k].Set(values[self._plane],
                                          definedon=mesh.Boundaries(self._plane))
            if values:
                gfu.components[1].Set(mesh.BoundaryCF(values),
                                      definedon=mesh.Boundaries("|".join(values)))
        t1 = time.perf_counter()
        self.stats["assemble"] += t1 - t0
        du, iterations = self._correction(potentials)
        solution = GridFunction(self.fes)
        solution.vec.data = gfu.vec + du
        self._last = (potentials, du)
        self.stats["solves"] += 1
        return PotentialSolution(domain=self.domain, params=self.params, gfu=solution,
                                 admittance=self.admittance,
                                 envelope_admittance=self.envelope_admittance, ndof=self.fes.ndof,
                                 iterations=iterations, solver=self.solver,
                                 timings={"assemble": t1 - t0,
                                          "solve": time.perf_counter() - t1})

    def _start(self, potentials: dict) -> float:
        """Factor c of the warm start c × (last correction): the least-squares ratio of the
        potentials (the correction is linear in them unless a boundary potential is imposed)."""
        if self._last is None or not self.warm_start:
            return 0.0
        if self.boundary_potential is not None:
            return 1.0
        old = np.array([self._last[0].get(name, 0j) for name in ELECTRODES])
        new = np.array([potentials.get(name, 0j) for name in ELECTRODES])
        norm = np.vdot(old, old).real
        return complex(np.vdot(old, new) / norm) if norm > 0 else 0.0

    def _correction(self, potentials: dict):
        """The free-dof correction du of the lift: A du = f − A u_D; returns (du, iterations)."""
        from ngsolve import Projector
        from ngsolve.krylovspace import CGSolver

        a, free = self._a, self._free
        with self._threads():
            r = self._f.vec.CreateVector()
            r.data = self._f.vec - a.mat * self._gfu.vec
            if self.condense:
                r.data += a.harmonic_extension_trans * r
            du = r.CreateVector()
            t0 = time.perf_counter()
            if self.solver == "direct":
                du.data = a.mat.Inverse(free, inverse="sparsecholesky") * r
                iterations = 0
                self.stats["preconditioner"] += time.perf_counter() - t0
            else:
                if self._pre is None:
                    self._pre = self._build_preconditioner()
                t1 = time.perf_counter()
                self.stats["preconditioner"] += t1 - t0
                # the stopping threshold of a cold start, whatever the start
                w = r.CreateVector()
                w.data = self._pre * r
                threshold = self.tol * math.sqrt(abs(w.InnerProduct(r, conjugate=False)))
                c = self._start(potentials)
                if c:
                    du.data = c * (Projector(free, True) * self._last[1])
                else:
                    du[:] = 0
                cg = CGSolver(a.mat, self._pre, conjugate=False, tol=None, atol=threshold,
                              maxiter=self.maxiter)
                if threshold > 0:
                    cg.Solve(rhs=r, sol=du, initialize=False)
                iterations = cg.iterations
                self.stats["cg"] += time.perf_counter() - t1
                self.stats["cg_iterations"] += iterations
                if iterations >= self.maxiter:
                    raise LinearSolverError(f"CG did not reach tol={self.tol:g} in "
                                            f"{self.maxiter} iterations")
                if iterations > self.refresh_iterations:
                    self._pre = None   # too slow: the next solve builds a new one
            if self.condense:
                du.data += a.harmonic_extension * du
                du.data += a.inner_solve * r
        return du, iterations

    def _threads(self):
        from ngsolve import TaskManager

        return TaskManager() if self.parallel else contextlib.nullcontext()

    def _build_preconditioner(self):
        self.stats["preconditioner_builds"] += 1
        if self.preconditioner == "factorisation":
            return self._a.mat.Inverse(self._free, inverse="sparsecholesky")
        if self.preconditioner == "two_level_patches" and self._patches is None:
            self._patches = vertex_patches(self.fes, self._free)  # the dofs do not move
        return two_level_preconditioner(self._a, self.fes, self._free, self._patches)
