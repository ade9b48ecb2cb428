"""The coupled equilibrium of the electro-deformation as a path in (u, Ψ²), for the
pseudo-arclength continuation of :mod:`rbc_ngs.coupling.arclength`, and its stability.

Residual: the fixed-point form of the coupled equilibrium (:mod:`rbc_ngs.coupling.newton`),
F(x, λ) = G(x; √λ) − x, λ = Ψ², G the staggered map of Fig. 4 (the shell's equilibrium under
the loads of Γ(x)); its tangent ∂F/∂x = −(I − K⁻¹L) (the Newton–Krylov solve's action, K the
shell tangent at G(x), L the load stiffness by a forward difference of the load map) and
∂F/∂λ = K⁻¹ q_e(x)/λ (the Maxwell tractions (10) scale with Ψ²). The continuation's R is −F
so that its tangent J = I − K⁻¹L is the identity at Ψ = 0 (positive definite on the stable
branch); unknowns scaled, x/ℓ (ℓ the cell size) and λ/Ψ_ref². The bordered systems are solved
by GMRES (:func:`rbc_ngs.coupling.newton.gmres`) to its forcing term; the corrector has
converged where a potential step would (the fixed point's test to the settings' δ).

Residual form (:class:`ResidualPath`): G is defined only where the shell under the frozen loads
of Γ(x) has an equilibrium that its load-stepped Newton reaches; near a singular K (the
frozen-load shell buckles while K − L stays regular) it has none and the fixed-point form stops.
The equilibrium's own residual, scaled by the fixed constrained inverse S of the shell tangent
at the path's first state, R = S (q_int(x) − q_e(x)) + (I − P) x (P the projection on the
constrained displacements), has the same zeros and the tangent S (K(x) − L(x)) + I − P: one
electric solve per residual and per action, K(x) only multiplied.

Stability is that of K − L, not of K (the shell under frozen loads may buckle while the load
stiffness stabilises the mode): at each converged state an Arnoldi run of `krylov` steps on
I − K⁻¹L (doubled, up to 4 `krylov`, until the count below is that of the space half its
size) gives V (orthonormal) and H = Vᵀ(I − K⁻¹L)V, so that L ≈ L̃ = K V (I − H) Vᵀ on the
Krylov space (the space of K⁻¹L's dominant eigenvalues, the ones that make K − L singular);
the constrained K_r = TᵀKT is dense at coarse, and the inertia is the number of eigenvalues of
K_r − Tᵀ L̃ T with negative real part (a dense count). det(K_r − Tᵀ L̃ T) = det K_r · det H, the
parity rule of ``benchmarks/coupled/eds_stability.py``. The test function ψ = ±min|eig|/max|eig|
of the same matrix, its sign (−1) to the number of its real eigenvalues counted negative (the
sign of det where none is near zero); the mode is its eigenvector of smallest modulus, in
displacements.

The count is that of the deformation, not of the cell's rigid-body motions: the six minimal
constraints (:func:`~rbc_ngs.coupling.problem.minimal_constraints`) pin single nodes, so the
constrained space holds nearly rigid motions (a rigid motion less its few pinned components)
whose eigenvalues are of the order of the shell's softest deformation modes and of either sign
(the field's torque on the held cell; a rotation about the field axis, in a nearly uniform
field, is nearly a null mode of K − L).
So the matrix is compressed to the complement of the six rigid motions of the deformed cell
(:func:`~rbc_ngs.coupling.stability.rigid_motions`,
:func:`~rbc_ngs.coupling.stability.deflated`: they get the eigenvalue s, the shell's stiffness
scale max|diag K_r|), and an eigenvalue counts as negative only below −NULL·s: one within round-off
of zero (an exact symmetry's) counts on no CPU.
"""
from __future__ import annotations

import numpy as np

from . import newton
from .arclength import StepFailure, System
from .motion import MeshQualityError
from .staggered import centred, relative_change

#: Arnoldi steps of the inertia count at first (electric solves per converged state); the
#: space is doubled (up to 4 KRYLOV) until the count is that of the space half its size.
KRYLOV = 20
#: Eigenvalues of the coupled tangent with real part above −NULL·s (s the shell's stiffness
#: scale, max|diag K_r|) are not counted as negative (module docstring): far above the
#: round-off of the dense eigenvalues (~1e-15·s), far below the softest deformation modes
#: (~1e-4·s at coarse; measured in ``benchmarks/coupled/inertia_reference.py``).
NULL = 1e-7


class CoupledPath(System):
    """The path of `problem` (:class:`~rbc_ngs.coupling.problem.ElectroDeformation`) from its
    converged `state`; λ scaled by `lam_ref` (V²). Caches the last evaluation of G."""

    def __init__(self, problem, state, lam_ref: float, krylov: int = KRYLOV):
        if problem.settings.electrostatic_tension:
            raise ValueError("continuation: electrostatic_tension must be off (∂G/∂λ assumes "
                             "loads proportional to Ψ²)")
        self.problem, self.lam_ref, self.krylov = problem, float(lam_ref), krylov
        self.size = problem.cell_size
        self.seed = state          # the shell's Newton starts from the last equilibrium
        self.cache = {}
        self.analysed = {}

    def _x(self, u):
        return np.asarray(u, dtype=float).reshape(-1, 3) * self.size

    def _map(self, u, lam):
        """(x, g, mech, voltage) of G at the scaled (u, λ), cached for the last point."""
        key = (np.asarray(u).tobytes(), float(lam))
        if self.cache.get("key") != key:
            from ..mechanics.newton import ConvergenceError

            voltage = float(np.sqrt(max(lam, 0.0) * self.lam_ref))
            x = self._x(u)
            G, mech = self.problem.fixed_point_map(self.seed, voltage)
            try:
                g = G(x)
            except (ConvergenceError, MeshQualityError) as exc:
                raise StepFailure(str(exc)) from exc
            self.cache = dict(key=key, x=x, g=g, mech=mech, voltage=voltage)
        c = self.cache
        return c["x"], c["g"], c["mech"], c["voltage"]

    def residual(self, u, lam):
        x, g, _, _ = self._map(u, lam)
        return (x - g).ravel() / self.size

    def converged(self, y, delta, tol):
        """The potential step's test at y (the fixed point's, ‖G(x) − x‖/‖X + G(x)‖ below the
        settings' δ; `tol` unused): the corrector converges as a step does."""
        x, g, _, _ = self._map(y[:-1], y[-1])
        reference = centred(self.problem.surface.vertices)
        return relative_change(x.ravel(), g.ravel(), reference) < self.problem.settings.tolerance

    def equilibrium(self, u, lam):
        """(u, total electric load, shell Newton iterations) of the equilibrium at the path's
        converged (u, λ) (scaled): G evaluated once more there."""
        voltage = float(np.sqrt(max(lam, 0.0) * self.lam_ref))
        G, mech = self.problem.fixed_point_map(self.seed, voltage)
        u = G(self._x(u))
        return u, mech["load"], mech["newton"]

    def _preconditioned(self, u, lam):
        """v ↦ (I − K(g)⁻¹L(x)) v at (u, λ) (flat, scaled): the tangent the inertia is counted
        on. (The forward difference needs a direction: a zero v, as the bordered systems' first
        Krylov vector has, maps to zero.)"""
        x, g, mech, voltage = self._map(u, lam)
        action = self.problem.map_derivative(voltage, mech)(x, g)
        return lambda v: v - action(v) if np.any(v) else v

    def _linear(self, u, lam):
        """The actions v ↦ (I − K⁻¹L) v (flat, scaled) and R_λ at (u, λ)."""
        x, g, mech, voltage = self._map(u, lam)
        solve = self.problem.model.tangent(g).solver(transform=self.problem.constraints.T)
        maxwell = mech["electric"][0]
        # ∂G/∂λ_scaled = K⁻¹ q_e / λ · λ_ref, displacement scaled by ℓ; R = −F
        r_lam = -solve(maxwell.ravel()) / max(lam, 1e-300) / self.size
        return self._preconditioned(u, lam), r_lam

    def solve_bordered(self, u, lam, row, rhs):
        apply, r_lam = self._linear(u, lam)
        n = len(u)

        def bordered(z):
            return np.append(apply(z[:n]) + z[n] * r_lam, row @ z)

        # an inexact Newton step, as the coupled solve's (its forcing term)
        return newton.gmres(bordered, rhs, max_iterations=newton.MAX_KRYLOV)[0]

    def accept(self, u, lam):
        """A converged state: the next shell solves start from its equilibrium, the electric
        mesh motion is rebased near it (as a potential step's start is)."""
        from .problem import State

        x, g, mech, voltage = self._map(u, lam)
        self.seed = State(voltage, g, mech["load"])
        self.problem._prepare_mesh(g)

    def _analysis(self, u, lam):
        """(eigenvalues, eigenvectors in reduced coordinates, stiffness scale s) of
        K_r − Tᵀ L̃ T on the complement of the rigid motions (module docstring), cached per
        point."""
        key = (np.asarray(u).tobytes(), float(lam))
        if key not in self.analysed:
            apply = self._preconditioned(u, lam)
            x, g, _, _ = self._map(u, lam)
            T = self.problem.constraints.T
            start = T @ (T.T @ (x.ravel() if np.any(x) else np.ones(x.size)))
            K = self.problem.model.tangent(g).toarray()
            reduced = T.T @ (T.T @ K).T
            scale = float(np.max(np.abs(np.diag(reduced))))
            rigid = np.linalg.qr(T.T @ rigid_motions(self.problem.surface.vertices + g))[0]
            count = None
            for V, H in krylov_spaces(apply, start, [self.krylov * 2 ** k for k in range(3)]):
                coupled = projected_tangent(reduced, T.T @ V, H)
                values, vectors = np.linalg.eig(deflated(coupled, rigid, scale))
                new = int(np.sum(values.real < -NULL * scale))
                if new == count:
                    break  # the doubled space counts the same
                count = new
            self.analysed = {key: (values, vectors, scale)}
        return self.analysed[key]

    def test(self, u, lam):
        """ψ = (−1)^(the real eigenvalues counted negative) · min|eig| / max|eig|."""
        values, _, scale = self._analysis(u, lam)
        real = values.real[np.abs(values.imag) < 1e-12 * np.abs(values)]
        sign = (-1.0) ** np.sum(real < -NULL * scale)
        return float(sign * np.min(np.abs(values)) / np.max(np.abs(values)))

    def inertia(self, u, lam):
        values, _, scale = self._analysis(u, lam)
        return int(np.sum(values.real < -NULL * scale))

    def mode(self, u, lam):
        values, vectors, _ = self._analysis(u, lam)
        k = int(np.argmin(np.abs(values)))
        full = self.problem.constraints.T @ np.real(vectors[:, k])
        return complex(values[k]), full / np.linalg.norm(full)


class ResidualPath(CoupledPath):
    """The same path by the equilibrium's own residual (module docstring, "Residual form"),
    R(x, λ) = S [q_int(x) − q_e(x; λ)]/ℓ + (x − P x)/ℓ: S = T (TᵀK₀T)⁻¹ Tᵀ the constrained
    inverse of the shell tangent at the path's first state (a fixed scaling, so that R is one
    function along the path and its tangent S (K(x) − L(x)) + I − P is the identity at Ψ = 0),
    P the projection on the constrained displacements. No shell equilibrium under frozen loads
    is solved: the path goes on where the frozen-load shell has none near it while K − L is
    regular. The inertia is counted as :class:`CoupledPath`'s, with K at the state itself."""

    def __init__(self, problem, state, lam_ref: float, krylov: int = KRYLOV):
        from ..mechanics.model import ShellTangent

        super().__init__(problem, state, lam_ref, krylov)
        K0 = problem.model.tangent(state.u)
        T = self._T = problem.constraints.T
        # its own factorisation: the model's is refilled by the inertia count's tangents
        self._scale = ShellTangent(K0.sparse, K0.volume_coefficient, K0.volume_gradient
                                   ).solver(transform=T)
        self._weights = np.asarray(T.T @ T @ np.ones(T.shape[1])).ravel()

    def _project(self, v):
        return self._T @ ((self._T.T @ v) / self._weights)

    def _map(self, u, lam):
        """(x, x, the loads' record, voltage) at the scaled (u, λ): the electric loads and the
        internal forces at x itself, cached for the last point."""
        key = (np.asarray(u).tobytes(), float(lam))
        if self.cache.get("key") != key:
            voltage = float(np.sqrt(max(lam, 0.0) * self.lam_ref))
            x = self._x(u)
            try:
                electric = self.problem.loads(x, voltage)
                load = self.problem.electric_load(x, voltage, electric)
                force = self.problem.model.internal_force(x)
            except (ValueError, MeshQualityError) as exc:  # an inadmissible shell or mesh
                raise StepFailure(str(exc)) from exc
            self.cache = dict(key=key, x=x, g=x, voltage=voltage, force=force,
                              mech={"electric": electric, "load": load, "u": x})
        c = self.cache
        return c["x"], c["g"], c["mech"], c["voltage"]

    def equilibrium(self, u, lam):
        """(x, its electric load, 0): the converged x itself (no shell solve)."""
        x, _, mech, _ = self._map(u, lam)
        return x, mech["load"], 0

    def residual(self, u, lam):
        x, _, mech, _ = self._map(u, lam)
        x = x.ravel()
        return (self._scale(self.cache["force"].ravel() - mech["load"].ravel())
                + x - self._project(x)) / self.size

    def converged(self, y, delta, tol):
        """The potential step's test with x − ℓR in place of G(x) (to first order the same)."""
        x = self._x(y[:-1]).ravel()
        reference = centred(self.problem.surface.vertices)
        g = x - self.residual(y[:-1], y[-1]) * self.size
        return relative_change(x, g, reference) < self.problem.settings.tolerance

    def _linear(self, u, lam):
        """The actions v ↦ (S (K − L) + I − P) v (flat, scaled) and R_λ = −S q_e/λ/ℓ."""
        x, _, mech, voltage = self._map(u, lam)
        K = self.problem.model.tangent(x)
        load = newton.load_derivative(lambda z: self.problem.electric_load(z, voltage), x,
                                      mech["load"], self.size)

        def apply(v):
            return self._scale(K @ v - load(v)) + v - self._project(v) if np.any(v) else v

        return apply, -self._scale(mech["load"].ravel()) / max(lam, 1e-300) / self.size


def projected_tangent(K, V, H) -> np.ndarray:
    """K − L̃, L̃ = K V (I − H) Vᵀ: the coupled tangent with the load stiffness L restricted to
    the Arnoldi space V (orthonormal columns) of I − K⁻¹L, H = Vᵀ(I − K⁻¹L)V (module docstring;
    exact, K − L, when V spans the whole space)."""
    return K - K @ V @ (np.eye(H.shape[0]) - H) @ V.T


def rigid_motions(points) -> np.ndarray:
    """The six rigid-body motions (3n, 6) of `points` (n, 3): the translations along the axes
    and the rotations about the axes through their centroid (flat, node-major)."""
    arm = points - np.mean(points, axis=0)
    return np.column_stack([np.tile(e, len(points)) for e in np.eye(3)]
                           + [np.cross(e, arm).ravel() for e in np.eye(3)])


def deflated(A, Q, shift: float) -> np.ndarray:
    """(I − QQᵀ) A (I − QQᵀ) + shift QQᵀ, Q (n, k) orthonormal: in the basis [Q⊥, Q] the
    block diagonal of A compressed to the complement of range Q and shift·I on range Q, so
    its eigenvalues are those of the compression and k times `shift`."""
    P = np.eye(len(A)) - Q @ Q.T
    return P @ A @ P + shift * (Q @ Q.T)


def arnoldi(apply, start, steps: int):
    """`steps` steps of :func:`rbc_ngs.coupling.newton.arnoldi` from `start` (fewer where the
    Krylov space is invariant): the orthonormal basis V (n, m) and H = Vᵀ A V (m, m)."""
    return list(krylov_spaces(apply, start, [steps]))[-1]


def krylov_spaces(apply, start, sizes):
    """(V, H) as :func:`rbc_ngs.coupling.stability.arnoldi` gives them, after each of the
    increasing step numbers `sizes` of one Arnoldi run (it ends early, with a last pair, where
    the Krylov space is invariant)."""
    scale = float(np.linalg.norm(start))
    for j, basis, H in newton.arnoldi(apply, start, sizes[-1]):
        invariant = H[j + 1, j] <= 1e-12 * scale
        if invariant or j + 1 in sizes:
            yield np.column_stack(basis[:j + 1]), H[:j + 1, :j + 1].copy()
        if invariant:
            return


#: The smallest arclength step (scaled unknowns) before the continuation gives up.
MIN_STEP = 1e-4


def follow(problem, state, voltage_stop: float, *, step: float = 0.05, max_steps: int = 40,
           switch: bool = True, resume=None, critical=None, on_state=None,
           form: str = "fixed-point"):
    """Pseudo-arclength continuation (:func:`rbc_ngs.coupling.arclength.follow`) of the coupled
    equilibrium of `problem` from its converged `state` (Ψ > 0) towards Ψ = `voltage_stop`
    (λ scaled by its square), switching at a bifurcation with `switch`. `resume`: a
    :class:`~rbc_ngs.coupling.arclength.PathState` to continue from (the same path), `state`
    then the shell equilibrium accepted there (the seed of its shell solves; the electric mesh
    is moved to it first), `critical` the critical points found before it (the list the path
    appends to). `on_state(path_state, seed)` after each converged state, `seed` its accepted
    equilibrium (a :class:`~rbc_ngs.coupling.problem.State`): what a resume needs. `form`:
    the residual, ``"fixed-point"`` (:class:`CoupledPath`) or ``"residual"``
    (:class:`ResidualPath`). Returns (Path, the system)."""
    from . import arclength

    if form not in FORMS:
        raise ValueError(f"form must be one of {', '.join(FORMS)}, got {form!r}")
    lam_ref = float(voltage_stop) ** 2
    system = (CoupledPath if form == "fixed-point" else ResidualPath)(problem, state, lam_ref)
    if resume is not None:
        problem._prepare_mesh(state.u)
    first = resume or arclength.start(system, state.u.ravel() / system.size,
                                      state.voltage ** 2 / lam_ref, step)
    path = arclength.follow(system, first, lam_stop=1.0, max_steps=max_steps, max_step=4 * step,
                            min_step=MIN_STEP, max_iterations=6, switch=switch,
                            locate_tol=1e-4, critical=critical,
                            on_state=None if on_state is None else
                            (lambda s: on_state(s, system.seed)))
    return path, system


#: The residuals of the path: its fixed-point form (:class:`CoupledPath`) and the
#: equilibrium's own (:class:`ResidualPath`).
FORMS = ("fixed-point", "residual")


def voltage(system: CoupledPath, lam: float) -> float:
    """Ψ (V) of the scaled λ of `system`."""
    return float(np.sqrt(max(lam, 0.0) * system.lam_ref))


def write_mode(path, problem, u, mode) -> None:
    """The critical `mode` (3n, unit norm) on the membrane deformed by `u` (n, 3) as a VTK
    unstructured grid (``*_mode.vtu``): point arrays ``mode`` and ``displacement_m``."""
    from ..io import surface_polydata

    grid = surface_polydata(problem.surface.vertices + u, problem.surface.triangles,
                            point_data={"mode": np.reshape(mode, (-1, 3)), "displacement_m": u})
    grid.cast_to_unstructured_grid().save(str(path))
