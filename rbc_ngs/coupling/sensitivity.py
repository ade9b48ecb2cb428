"""Sensitivities of the coupled equilibrium to the model's parameters: the Jacobian of a fit of
the electro-deformation without a coupled run per parameter (the implicit function theorem on
the coupled residual of :mod:`rbc_ngs.coupling.newton`).

A converged state u at potential Ψ satisfies R(u; t) = Tᵀ [q_e(u; t) − q_int(u; t)] = 0 (eq. 40
with the loads of Γ(u)) along any path t of the parameters, so

    Tᵀ (K − L) T du/dt = Tᵀ (∂q_e/∂t − ∂q_int/∂t)|_u ,

K the shell tangent (44)–(46) at u and L = ∂q_e/∂u the load stiffness. It is solved as the
coupled Newton correction is, preconditioned by the shell tangent's factorisation,

    (I − K⁻¹L) du/dt = K⁻¹ (∂q_e/∂t − ∂q_int/∂t),

by a minimal-residual Krylov solve that shares its space between the parameters
(:func:`recycled_solves`, to :data:`KRYLOV_TOLERANCE`; L's action the forward difference of the
load map, :func:`rbc_ngs.coupling.newton.load_derivative`, one electric solve per iteration). ∂q_int/∂t is the shell model's derivative along the material direction
dz/dt (:meth:`rbc_ngs.mechanics.model.ShellModel.internal_force_derivative`); ∂q_e/∂t of an
electrical parameter is the forward difference of the electric load at the fixed geometry Γ(u),
one electric solve with the parameters at t + h and one at t for all of them (the load is smooth
in them; a truncation error ~h, h = :data:`ELECTRIC_STEP` in the fitted variable; the solves'
error ~tol/h, so CG goes to :data:`DIFFERENCE_TOLERANCE` there: where the load hardly depends
on a parameter, as on C at 15 MHz, the coupled solve's 1e-8 is not enough). Where K − L is
close to singular (a critical point of the path) du/dt grows without bound and the Krylov solve
needs more iterations: its relative residual is returned.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from . import newton

#: The relative residual of a sensitivity solve: that of the load derivative's own error (~1e-3
#: of L); a fit's Gauss–Newton steps and standard errors need far less.
KRYLOV_TOLERANCE = 1e-3
#: New Krylov directions (electric solves) per parameter at most.
MAX_KRYLOV = 40
#: The step h, in the fitted variable, of the difference of the electric load (module docstring).
ELECTRIC_STEP = 1e-3
#: CG's tolerance for the electric solves of that difference: their error, ~tol/h of the load,
#: is the derivative's (at the coupled solve's 1e-8 it was 7 % of dD/d log C at 15 MHz, where
#: the load hardly depends on C; at 1e-12 the check's central differences agree to 1e-3).
DIFFERENCE_TOLERANCE = 1e-12


@dataclasses.dataclass(frozen=True)
class Direction:
    """A path t of the parameters through the current ones: `material`, dz/dt of the shell
    model's material vector (:func:`rbc_ngs.mechanics.model.material_vector`; None: the
    membrane does not change), `electrical`, the electrical parameters at t = h
    (:class:`~rbc_ngs.params.ElectricalParameters` for h = `step`; None: they do not change)."""

    material: np.ndarray | None = None
    electrical: object | None = None
    step: float = ELECTRIC_STEP


def electric_load_derivatives(problem, u, voltage: float, directions) -> list:
    """∂q_e/∂t (n, 3) at the fixed geometry Γ(u) of `problem`
    (:class:`~rbc_ngs.coupling.problem.ElectroDeformation`) along each :class:`Direction` of
    `directions` (None where its electrical parameters do not change): the forward difference of
    the electric load, at t and with the direction's parameters at t + h, both solved by the
    problem's own solver to CG's :data:`DIFFERENCE_TOLERANCE` (its parameters, tolerance and
    last solve set back afterwards)."""
    if all(d.electrical is None for d in directions):
        return [None] * len(directions)
    solver = problem.electric.potential
    kept, last, tol = problem.electrical, problem.electric.last, solver.tol
    out = []
    try:
        solver.tol = DIFFERENCE_TOLERANCE
        q = problem.electric_load(u, voltage)
        for direction in directions:
            if direction.electrical is None:
                out.append(None)
                continue
            problem.electrical = direction.electrical
            solver.set_parameters(direction.electrical)
            out.append((problem.electric_load(u, voltage) - q) / direction.step)
    finally:
        problem.electrical, problem.electric.last, solver.tol = kept, last, tol
        solver.set_parameters(kept)
    return out


def recycled_solves(apply, rhs, *, rtol: float = KRYLOV_TOLERANCE,
                    max_iterations: int = MAX_KRYLOV) -> tuple[list, list]:
    """Solutions x_j of A x_j = b_j for the right-hand sides `rhs` (A given by `apply`, flat
    vectors) in one shared Krylov space: generalised conjugate residuals (GCR, the minimal
    residual of GMRES) whose search directions z_i and orthonormal images w_i = A z_i are kept
    from one right-hand side to the next, so that b_j is first projected on the images already
    made and only its remainder costs new applications of A. Each stops at ‖b − A x‖ ≤ `rtol`
    ‖b‖ or after `max_iterations` new applications. Returns (solutions, relative residuals)."""
    Z, W = [], []
    solutions, residuals = [], []
    for b in rhs:
        norm = float(np.linalg.norm(b))
        x, r = np.zeros_like(b), b.copy()
        for z, w in zip(Z, W):
            c = float(w @ r)
            x, r = x + c * z, r - c * w
        for _ in range(max_iterations):
            if float(np.linalg.norm(r)) <= rtol * norm:
                break
            z, w = r.copy(), apply(r)
            for _ in range(2):   # modified Gram–Schmidt, once repeated
                for zi, wi in zip(Z, W):
                    c = float(wi @ w)
                    z, w = z - c * zi, w - c * wi
            scale = float(np.linalg.norm(w))
            z, w = z / scale, w / scale
            Z.append(z)
            W.append(w)
            c = float(w @ r)
            x, r = x + c * z, r - c * w
        solutions.append(x)
        residuals.append(float(np.linalg.norm(r)) / norm if norm > 0 else 0.0)
    return solutions, residuals


def equilibrium_sensitivities(problem, u, voltage: float, directions) -> tuple[np.ndarray, list]:
    """du/dt_j (n_dir, n, 3) of the converged coupled equilibrium u of `problem` at `voltage`
    along each :class:`Direction` of `directions` (module docstring), and the relative residual
    of each solve (:func:`recycled_solves`). The shell tangent is factorised once at u; the
    electric load of Γ(u) and the load stiffness's action are the problem's at its current
    parameters."""
    X = problem.surface.vertices
    solve = problem.model.tangent(u).solver(transform=problem.constraints.T)
    q = problem.electric_load(u, voltage)
    action = newton.load_derivative(lambda x: problem.electric_load(x, voltage), u, q,
                                    problem.cell_size)

    def coupled_tangent(v):
        problem.counts["load_derivatives"] += 1
        return v - solve(action(v))

    rhs = []
    electric = electric_load_derivatives(problem, u, voltage, directions)
    for direction, dq in zip(directions, electric):
        force = np.zeros_like(X) if dq is None else dq
        if direction.material is not None:
            force = force - problem.model.internal_force_derivative(u, direction.material)
        rhs.append(solve(force.ravel()))
    du, residuals = recycled_solves(coupled_tangent, rhs)
    return np.array([d.reshape(X.shape) for d in du]), residuals
