"""Newton–Raphson solution of the discrete equilibrium (40) with load steps and adaptive sub-steps.

The unknown nodal displacements ``u`` (node-major, ``(x0, y0, z0, x1, ...)``) are restricted by linear
constraints ``u = T ũ + u_fixed`` (:class:`LinearConstraints`): fixed dofs have no column in the
sparse matrix ``T``; dofs that move together (the contact nodes of a rigid bead, a symmetric pair of
supports) share one column. For a load factor λ the reduced equilibrium is

    Tᵀ [q_ext(λ) − q_int(u)] = 0                                      (40)

where ``q_int`` is the model's internal force (41), (43) and ``q_ext(λ)`` the nodal external force
(42) returned by the user's load callback. The callback is evaluated once per load factor and held
fixed while Newton iterates (a dead load within the step): forces depending on the configuration,
e.g. the Maxwell tractions of the electro-mechanical fixed point (§4.3), are updated by the caller
between solves, so the load stiffness (45) is not needed.

Each Newton correction solves ``Tᵀ K T δũ = Tᵀ r`` with the consistent tangent (44)–(46) (sparse
LU and Sherman–Morrison for the rank-one volume term, the tangent's ``solver(transform=T)``,
:meth:`rbc_ngs.mechanics.model.ShellTangent.solver`) and is
damped by a backtracking (Armijo) line search on the total potential energy

    Π(u) = W_in-plane + W_bend + W_vol − q_ext · u                      (18), (39)

(``+inf`` for an inadmissible state, which is then rejected). The iterations of a sub-step start
from the secant predictor (the last accepted sub-step extrapolated) when that state is admissible.
Convergence of a sub-step: the reduced residual is at its tolerance and either the last correction
is small or the residual is at round-off. The scales of the problem come from one uniform dilation
``u_ref = ε_ref (X − X̄)`` of the reference mesh (``ε_ref = reference_strain``, 1e-4):

- ``F_s = |Tᵀ (q_int(u_ref) − q_int(0))| / ε_ref``, the force of a unit strain (N): the size of the
  element force terms whose sum is the internal force;
- ``ℓ = max |X − X̄|``, the size of the cell (m), and ``E_s = F_s ℓ``, the size of the energy terms
  whose sum is Π.

Round-off floors (ε the machine epsilon, ``ρ = ROUNDOFF_FACTOR`` = 100 for the ~10 rounded operations
of each element term and the ~6 elements that meet at a node): the positions ``X + u`` are rounded
to ``ε ℓ``, so the residual cannot be computed better than ``r_ε = ρ ε (F_s + |Tᵀ q_ext|)``, nor Π
better than ``Π_ε = ρ ε (E_s + |W(u)| + |q_ext·u|)``, nor can a correction below ``δ_ε = ρ ε ℓ``
move a node. Measured: the stress-free coarse tweezers membrane has ``|q_int(0)| = 0.06 ε F_s`` and
the spring network of the tests stagnates at 0.3–0.9 ε F_s, whatever BLAS kernel rounds the solve.

The residual tolerance is ``max(residual_tol · max(|Tᵀ q_ext|, |Tᵀ r₀|), residual_tol ε_ref F_s,
r_ε)``. The second, absolute floor is the residual_tol-fraction of the force that a strain of ε_ref
needs, so a state that meets it is in equilibrium to a strain equivalent of residual_tol · ε_ref =
1e-12, ~45 r_ε: a purely relative test asks for less than round-off below ~1e-15 N of load and can
never be met (e.g. a 4 mV step: residual 2.4e-23 N, relative tolerance 1.7e-28 N). Loads below the
floor leave the start state unchanged (zero load: no iteration at all). A state within the
tolerance is accepted when the last correction is at most ``max(displacement_tol · |u − u_start|,
δ_ε)`` (a tiny sub-step makes the first bound round-off itself) or when the residual is at most
``r_ε`` (then the correction is round-off noise whatever its size); and when the line search finds
no step that lowers either Π or the residual by a sufficient fraction, the state has stagnated
at round-off and is accepted if its residual is at most ``max(r_ε, residual_tol ε_ref F_s)``
(counted in ``SolverStatistics.stagnations``). None of these decisions depends on the last bits
of a BLAS call: each compares a norm with a floor, or with a fraction of another norm, some
orders of magnitude above its rounding. A sub-step has failed on
too many iterations, a failed line search above that floor, a growing residual or a singular
tangent.

A failed sub-step is halved (at most
``max_cuts`` times within one load step); a sub-step that converged in at most ``easy_iterations``
lets the next one grow again. When a load step cannot be completed, :class:`ConvergenceError` is
raised; it carries every converged state, so nothing non-finite is ever handed back.
"""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import numpy as np
import scipy.sparse as sp

from .. import timelimit
from ..la import SingularTangent, vector_dot, vector_norm

ROUNDOFF_FACTOR = 100.0  # ρ: rounded operations per element term × elements per node (docstring)
EPS = float(np.finfo(float).eps)


class ConvergenceError(RuntimeError):
    """A load step could not be completed; ``path`` holds every converged state (``path.steps[-1]``
    is the last one) and ``load_factor`` the factor that was being attempted."""

    def __init__(self, message: str, path: "LoadPath", load_factor: float):
        super().__init__(message)
        self.path = path
        self.load_factor = load_factor


@dataclasses.dataclass(frozen=True)
class LinearConstraints:
    """Displacements restricted to ``u = T ũ + u_fixed`` (``T`` sparse, shape (ndof, n_reduced))."""

    T: sp.csr_matrix
    u_fixed: np.ndarray

    @classmethod
    def from_dofs(cls, ndof: int, fixed: Sequence[int] = (), tied: Sequence = (),
                  u_fixed: np.ndarray | None = None) -> "LinearConstraints":
        """Build ``T`` from dof lists (dof ``3 i + k`` is component k of node i).

        `fixed`: dofs held at ``u_fixed`` (zero by default). `tied`: groups of dofs that share one
        reduced unknown; a group is either a sequence of dofs (all with coefficient 1) or a pair
        ``(dofs, coefficients)`` so that ``u[dofs] = coefficients * ũ_group``. Every other dof is free.
        """
        fixed = np.asarray(fixed, dtype=np.int64).ravel()
        groups = []
        for group in tied:
            if len(group) == 2 and np.ndim(group[0]) == 1:
                dofs, coeffs = (np.asarray(g) for g in group)
            else:
                dofs = np.asarray(group)
                coeffs = np.ones(len(dofs))
            groups.append((dofs.astype(np.int64).ravel(), coeffs.astype(float).ravel()))
        used = np.concatenate([fixed] + [d for d, _ in groups])
        if used.size and (used.min() < 0 or used.max() >= ndof):
            raise ValueError(f"constraint dofs must lie in [0, {ndof}), got {used.min()}..{used.max()}")
        if np.unique(used).size != used.size:
            raise ValueError("constraints: a dof appears in more than one fixed/tied group")
        free = np.setdiff1d(np.arange(ndof), used)
        rows = [free] + [d for d, _ in groups]
        cols = [np.arange(free.size)] + [np.full(d.size, free.size + k) for k, (d, _) in
                                         enumerate(groups)]
        vals = [np.ones(free.size)] + [c for _, c in groups]
        T = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(ndof, free.size + len(groups)))
        u0 = np.zeros(ndof) if u_fixed is None else np.asarray(u_fixed, dtype=float).ravel().copy()
        if u0.shape != (ndof,):
            raise ValueError(f"u_fixed must have {ndof} entries, got {u0.size}")
        u0[rows[0]] = 0.0
        for d, _ in groups:
            u0[d] = 0.0
        return cls(T=T, u_fixed=u0)

    @property
    def n_reduced(self) -> int:
        return self.T.shape[1]

    def expand(self, u_reduced: np.ndarray) -> np.ndarray:
        """Full displacement vector ``T ũ + u_fixed``."""
        return self.T @ u_reduced + self.u_fixed

    def reduce(self, u: np.ndarray) -> np.ndarray:
        """Reduced unknowns ũ of a full vector that satisfies the constraints (least squares)."""
        TtT = self.T.multiply(self.T).sum(axis=0).A1  # Tᵀ T is diagonal: each dof has one column
        return (self.T.T @ (np.ravel(u) - self.u_fixed)) / TtT


@dataclasses.dataclass(frozen=True)
class NewtonOptions:
    """Tolerances and limits of :func:`solve_load_steps` (defaults suit the membrane models)."""

    residual_tol: float = 1e-8      # |Tᵀ r| ≤ residual_tol · max(|Tᵀ q_ext|, first |Tᵀ r|, |Tᵀ q_ref|)
    reference_strain: float = 1e-4  # ε of the dilation whose internal force is q_ref (the floor)
    displacement_tol: float = 1e-6  # |δu|∞ ≤ displacement_tol · |u − u_start|∞ (sub-step increment)
    max_iterations: int = 20        # per sub-step
    easy_iterations: int = 4        # a sub-step converged in ≤ this many iterations lets the next grow
    growth: float = 2.0             # sub-step growth factor after easy convergence
    max_cuts: int = 8               # halvings of the sub-step allowed within one load step
    armijo: float = 1e-4            # sufficient-decrease constant of the line search
    max_backtracks: int = 10        # step-length halvings of the line search
    divergence: float = 1e4         # a residual this many times the sub-step's first one fails

    def __post_init__(self):
        for name in ("residual_tol", "displacement_tol", "armijo", "reference_strain"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ValueError(f"{name} must lie in (0, 1), got {getattr(self, name)!r}")
        for name in ("max_iterations", "easy_iterations", "max_backtracks"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if int(self.max_cuts) < 0:
            raise ValueError(f"max_cuts must be an integer >= 0, got {self.max_cuts!r}")
        if not self.growth >= 1.0:
            raise ValueError(f"growth must be >= 1, got {self.growth!r}")
        if not self.divergence > 1.0:
            raise ValueError(f"divergence must be > 1, got {self.divergence!r}")


@dataclasses.dataclass
class SolverStatistics:
    """Counts and wall times (s) of the solver's work, accumulated over a load path."""

    assemblies: int = 0          # internal force + tangent evaluations
    assembly_time: float = 0.0
    linear_solves: int = 0       # factorization + solve of Tᵀ K T δũ = Tᵀ r
    linear_solve_time: float = 0.0
    residuals: int = 0           # internal-force evaluations (line search and convergence checks)
    residual_time: float = 0.0
    energies: int = 0            # energy evaluations (line search)
    energy_time: float = 0.0
    rejected_substeps: int = 0
    stagnations: int = 0         # sub-steps accepted because the residual stagnated at its floor


@dataclasses.dataclass(frozen=True)
class Equilibrium:
    """A converged state at the end of a load step.

    `residuals`: the reduced residual norm at each Newton iteration of the step's last sub-step
    (first entry before the first correction), for convergence-rate checks. `newton_iterations`
    counts every Newton correction computed in the step, those of rejected sub-steps included.
    """

    load_factor: float
    u: np.ndarray            # (n, 3) displacements, m
    external_force: np.ndarray  # (n, 3) q_ext(λ), N
    out_of_balance: np.ndarray  # (n, 3) q_int(u) − q_ext(λ): reactions of the constraints, N
    newton_iterations: int   # summed over the step's sub-steps, the rejected ones included
    substeps: int            # accepted sub-steps
    rejected_substeps: int   # sub-steps that failed and were halved
    residuals: tuple[float, ...]


@dataclasses.dataclass
class LoadPath:
    """Converged states (the initial one first) and the solver's statistics."""

    steps: list[Equilibrium]
    statistics: SolverStatistics


class _SubstepFailed(Exception):
    """A sub-step failed after `iterations` Newton corrections."""

    def __init__(self, message: str, iterations: int = 0):
        super().__init__(message)
        self.iterations = iterations


class _Solver:
    """Newton iterations for one model, constraint set and options (see the module docstring)."""

    def __init__(self, model, constraints: LinearConstraints, options: NewtonOptions):
        self.model = model
        self.c = constraints
        self.opt = options
        self.stats = SolverStatistics()
        X = np.asarray(model.vertices, dtype=float)
        dilation = options.reference_strain * (X - X.mean(axis=0))
        T = constraints.T
        unit_strain_force = vector_norm(T.T @ (
            self.internal_force(dilation.ravel()) - self.internal_force(np.zeros(X.size)))) \
            / options.reference_strain  # F_s
        size = float(np.abs(X - X.mean(axis=0)).max())  # ℓ
        self.residual_floor = options.residual_tol * options.reference_strain * unit_strain_force
        self.force_roundoff = ROUNDOFF_FACTOR * EPS * unit_strain_force    # r_ε without the load
        self.energy_roundoff = ROUNDOFF_FACTOR * EPS * unit_strain_force * size  # Π_ε without W, w
        self.step_roundoff = ROUNDOFF_FACTOR * EPS * size                 # δ_ε

    def internal_force(self, u):
        t = time.perf_counter()
        f = np.asarray(self.model.internal_force(u.reshape(-1, 3)), dtype=float).ravel()
        self.stats.residuals += 1
        self.stats.residual_time += time.perf_counter() - t
        return f

    def potential(self, u, f_ext):
        """Total potential energy Π(u) = internal energy − q_ext·u, eq. (18), (39), and its
        round-off Π_ε (module docstring)."""
        t = time.perf_counter()
        e = float(self.model.energy(u.reshape(-1, 3))["total"])
        self.stats.energies += 1
        self.stats.energy_time += time.perf_counter() - t
        w = vector_dot(f_ext, u)
        return e - w, self.energy_roundoff + ROUNDOFF_FACTOR * EPS * (abs(e) + abs(w))

    def residual(self, u, f_ext):
        """Reduced residual norm |Tᵀ (q_ext − q_int(u))| and the full residual."""
        r = f_ext - self.internal_force(u)
        return vector_norm(self.c.T.T @ r), r

    def correction(self, u, r):
        """Newton correction δu = T δũ with Tᵀ K T δũ = Tᵀ r, K the tangent (44)–(46)."""
        t = time.perf_counter()
        K = self.model.tangent(u.reshape(-1, 3))
        self.stats.assemblies += 1
        self.stats.assembly_time += time.perf_counter() - t
        t = time.perf_counter()
        try:
            delta = K.solver(transform=self.c.T)(r)
        except SingularTangent as exc:
            raise _SubstepFailed(f"linear solve failed ({exc})") from None
        finally:
            self.stats.linear_solves += 1
            self.stats.linear_solve_time += time.perf_counter() - t
        if not np.all(np.isfinite(delta)):
            raise _SubstepFailed("non-finite Newton correction")
        return delta

    def line_search(self, u0, delta, r0, res0, f_ext, pi0, roundoff0, at_roundoff):
        """Backtracking along δu; returns (accepted step, new state, Π, Π_ε, residual norm,
        residual) or raises :class:`_SubstepFailed`.

        A step length α is accepted on the Armijo condition Π(α) ≤ Π(0) − c α |rᵀδu|, or, where
        Π cannot resolve the step (|Π(α) − Π(0)| ≤ Π_ε: under loads of 1e-10 of the stiffness Π
        ~ 1e-20 J is the difference of much larger rounded terms), when the reduced residual
        decreases by the same fraction c (not by a rounding difference) or is at its round-off
        `at_roundoff` (r_ε). An inadmissible state (Π = +inf) is rejected.

        If δu is not a descent direction, δuᵀ K δu = rᵀδu < 0: the tangent is indefinite (an unstable
        equilibrium, e.g. past a bifurcation of a symmetric path) and δu a direction of negative
        curvature; the search then runs along −δu, which descends, so that a saddle is left for a
        stable state instead of being converged to.
        """
        slope = -vector_dot(r0, delta)  # dΠ/dα at α = 0
        if slope > 0.0:  # δᵀKδ = rᵀδ < 0: K is indefinite and −δ descends along negative curvature
            delta, slope = -delta, -slope
        alpha = 1.0
        for _ in range(self.opt.max_backtracks):
            u = u0 + alpha * delta
            pi, roundoff = self.potential(u, f_ext)
            if np.isfinite(pi):
                if pi <= pi0 + self.opt.armijo * alpha * slope:
                    return (alpha * delta, u, pi, roundoff) + self.residual(u, f_ext)
                if abs(pi - pi0) <= max(roundoff, roundoff0):
                    res, r = self.residual(u, f_ext)
                    if res <= (1.0 - self.opt.armijo) * res0 or res <= at_roundoff:
                        return alpha * delta, u, pi, roundoff, res, r
            alpha *= 0.5
        raise _SubstepFailed("line search found no admissible decrease of the potential energy "
                             "or of the residual")

    def newton(self, u_start, f_ext, guess):
        """Equilibrium for the dead load `f_ext`, starting from `guess` (3n,) if it is admissible
        and from the converged state `u_start` otherwise; returns (u, iterations, residual history)
        or raises :class:`_SubstepFailed`. The stopping rules are the module docstring's."""
        pi, roundoff = self.potential(guess, f_ext)
        u = guess
        if not np.isfinite(pi):
            u = u_start
            pi, roundoff = self.potential(u, f_ext)
        res, r = self.residual(u, f_ext)
        history = [res]
        load = vector_norm(self.c.T.T @ f_ext)
        at_roundoff = self.force_roundoff + ROUNDOFF_FACTOR * EPS * load  # r_ε
        tol = max(self.opt.residual_tol * max(load, res), self.residual_floor, at_roundoff)
        if res <= tol:
            return u, 0, history
        iteration = 0
        try:
            while iteration < self.opt.max_iterations:
                timelimit.check("in a Newton iteration of the shell")
                iteration += 1
                delta = self.correction(u, r)
                try:
                    step, u, pi, roundoff, res, r = self.line_search(u, delta, r, res, f_ext, pi,
                                                                      roundoff, at_roundoff)
                except _SubstepFailed:
                    if res <= max(at_roundoff, self.residual_floor):  # stagnated at round-off
                        self.stats.stagnations += 1
                        return u, iteration, history
                    raise
                history.append(res)
                if not np.isfinite(res) or res > self.opt.divergence * history[0]:
                    raise _SubstepFailed(f"residual diverged ({res:.3e})")
                small_step = np.abs(step).max() <= max(
                    self.opt.displacement_tol * np.abs(u - u_start).max(), self.step_roundoff)
                if res <= tol and (small_step or res <= at_roundoff):
                    return u, iteration, history
            raise _SubstepFailed(f"no convergence in {self.opt.max_iterations} iterations "
                                 f"(residual {history[-1]:.3e}, tolerance {tol:.3e})")
        except _SubstepFailed as exc:
            exc.iterations = iteration  # the corrections computed, the failed one included
            raise

    def equilibrium(self, lam, u, f_ext, iterations, substeps, rejected, history):
        out = self.internal_force(u) - f_ext
        return Equilibrium(float(lam), u.reshape(-1, 3), f_ext.reshape(-1, 3), out.reshape(-1, 3),
                           iterations, substeps, rejected, tuple(history))


def _load_step(solver: _Solver, external_force, path: LoadPath, u, lam0, lam1, size,
               last_increment):
    """One load step λ0 → λ1 by adaptive sub-steps of initial length `size` (module docstring),
    each started from the secant predictor of `last_increment` (Δλ, Δu); appends the converged
    :class:`Equilibrium` to `path` and returns (u, the next sub-step length, last increment), or
    raises :class:`ConvergenceError` after ``max_cuts`` halvings."""
    options = solver.opt
    lam, iterations, substeps, cuts = lam0, 0, 0, 0
    while lam < lam1:
        target = lam1 if lam + size >= lam1 - 1e-12 * (lam1 - lam0) else lam + size
        f_ext = external_force(target)
        guess = u + (target - lam) / last_increment[0] * last_increment[1]  # secant predictor
        try:
            u_new, its, history = solver.newton(u, f_ext, guess)
        except _SubstepFailed as exc:
            solver.stats.rejected_substeps += 1
            iterations += exc.iterations
            cuts += 1
            if cuts > options.max_cuts:
                raise ConvergenceError(
                    f"load step {lam0:g} -> {lam1:g} failed at load factor {target:g} after "
                    f"{options.max_cuts} sub-step halvings: {exc}; the last converged state is "
                    f"at load factor {path.steps[-1].load_factor:g}",
                    path, float(target)) from None
            size = 0.5 * (target - lam)
            continue
        last_increment = (target - lam, u_new - u)
        u, lam = u_new, target
        iterations += its
        substeps += 1
        if its <= options.easy_iterations:
            size *= options.growth
    path.steps.append(solver.equilibrium(lam1, u, f_ext, iterations, substeps, cuts, history))
    return u, size, last_increment


def solve_load_steps(model, load: Callable[[float], np.ndarray], load_factors: Sequence[float],
                     constraints: LinearConstraints, *, u0: np.ndarray | None = None,
                     options: NewtonOptions = NewtonOptions(),
                     on_step: Callable[[Equilibrium], None] | None = None) -> LoadPath:
    """Follow the equilibrium path of `model` through increasing `load_factors` (eq. 40).

    `model` provides ``vertices`` (n, 3) (reference positions, m: the dilation of the residual
    floor), ``energy(u)['total']`` (J, +inf if inadmissible), ``internal_force(u)`` (N) and
    ``tangent(u)`` for u of shape (n, 3), the tangent with ``solver(transform=T)`` returning
    ``solve(r) -> T (Tᵀ K T)⁻¹ Tᵀ r`` and raising :class:`~rbc_ngs.mechanics.model.SingularTangent`
    on a singular constrained tangent (as :class:`rbc_ngs.mechanics.model.ShellTangent`). `load(λ)`
    returns the nodal external force q_ext(λ) (shape (n, 3) or (3n,), N). The first factor is the
    start: `u0` (default: ``constraints.u_fixed``) is taken as the equilibrium there (not solved).
    Each further factor is a load step, solved by adaptive sub-steps; `on_step` is called with each
    converged :class:`Equilibrium` (the caller's hook for progress reports). Raises
    :class:`ConvergenceError` (carrying the converged path) when a step fails after
    ``options.max_cuts`` halvings, and :class:`ValueError` on bad input; an interrupt
    (KeyboardInterrupt) carries the converged path as ``.path``.
    """
    factors = np.asarray(load_factors, dtype=float)
    if factors.ndim != 1 or factors.size < 2 or not np.all(np.isfinite(factors)):
        raise ValueError("load_factors must be a finite 1-D sequence of at least 2 values")
    if np.any(np.diff(factors) <= 0):
        raise ValueError("load_factors must be strictly increasing")
    solver = _Solver(model, constraints, options)

    def external_force(lam):
        f = np.asarray(load(lam), dtype=float).ravel()
        if f.shape != constraints.u_fixed.shape or not np.all(np.isfinite(f)):
            raise ValueError(f"load({lam:g}) must return {constraints.u_fixed.size} finite values")
        return f

    u = constraints.expand(constraints.reduce(constraints.u_fixed if u0 is None else u0))
    f_ext = external_force(factors[0])
    path = LoadPath([solver.equilibrium(factors[0], u, f_ext, 0, 0, 0, ())], solver.stats)
    size = factors[1] - factors[0]
    last_increment = (1.0, np.zeros_like(u))  # (Δλ, Δu) of the last accepted sub-step
    try:
        if on_step is not None:
            on_step(path.steps[0])
        for lam0, lam1 in zip(factors[:-1], factors[1:]):
            u, size, last_increment = _load_step(solver, external_force, path, u, lam0, lam1,
                                                 min(size, lam1 - lam0), last_increment)
            if on_step is not None:
                on_step(path.steps[-1])
    except KeyboardInterrupt as exc:  # the caller may keep what converged
        exc.path = path
        raise
    return path
