"""Newton–Krylov on the coupled residual (rbc_ngs.coupled): GMRES and its Ritz values against
dense linear algebra, Newton on a map whose fixed-point iteration diverges, and the derivative
G'(x) v = K(g)⁻¹ L(x) v of the electro-deformation map against a central difference of the map."""
import numpy as np
import pytest

from rbc_ngs import coupled
from rbc_ngs.coupling import FixedPointError, fixed_point
from rbc_ngs.la import SingularTangent


def test_gmres_solves_and_its_ritz_values_are_the_eigenvalues_of_a_full_krylov_space():
    rng = np.random.default_rng(1)
    A = np.eye(6) + 0.4 * rng.standard_normal((6, 6))
    b = rng.standard_normal(6)
    x, residual, values, vectors = coupled.gmres(lambda v: A @ v, b, rtol=1e-12,
                                                 max_iterations=6)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9)
    assert residual <= 1e-12
    np.testing.assert_allclose(np.sort_complex(values), np.sort_complex(np.linalg.eigvals(A)),
                               rtol=1e-8)
    for value, vector in zip(values, vectors.T):  # Ritz vectors: eigenvectors of A
        np.testing.assert_allclose(A @ vector, value * vector, atol=1e-8 * np.linalg.norm(vector))


def test_gmres_stops_at_its_tolerance():
    A = np.diag(np.linspace(1.0, 2.0, 50))
    b = np.ones(50)
    x, residual, _, _ = coupled.gmres(lambda v: A @ v, b, rtol=1e-3, max_iterations=50)
    assert residual <= 1e-3
    assert np.linalg.norm(b - A @ x) <= 1e-3 * np.linalg.norm(b) * (1 + 1e-9)


def oscillating_map(x):
    """G(x) = c + M tanh(x): G'(0) = M has the eigenvalue −1.6 (the staggered iteration
    oscillates and diverges) and 0.3."""
    M = np.array([[-1.6, 0.0], [0.0, 0.3]])
    return np.array([1e-3, 2e-3]) + M @ np.tanh(x), M


def test_newton_converges_where_the_fixed_point_iteration_oscillates():
    reference = np.zeros((1, 2))  # the change relative to |G(x)|
    x0 = np.zeros((1, 2))
    G = lambda x: oscillating_map(x.ravel())[0].reshape(1, 2)  # noqa: E731

    def derivative(x, g):
        _, M = oscillating_map(x.ravel())
        return lambda v: M @ ((1.0 - np.tanh(x.ravel()) ** 2) * v)

    with pytest.raises(FixedPointError):
        fixed_point(G, x0, reference, tol=1e-10, max_iterations=30)
    result = coupled.solve(G, derivative, x0, reference, tol=1e-10, max_iterations=8)
    exact = result.solution.ravel()
    np.testing.assert_allclose(exact, oscillating_map(exact)[0], rtol=0, atol=1e-14)
    assert result.corrections <= 3
    # the stability: the eigenvalue of I − G' of smallest real part, 1 − 0.3 at the solution
    assert result.stability.eigenvalue.real == pytest.approx(0.7, rel=1e-4)
    assert abs(result.stability.mode[1]) == pytest.approx(1.0)


def test_the_map_derivative_of_electrodeformation_matches_a_central_difference_of_the_map():
    """G'(x) v = K(g)⁻¹ L(x) v (the implicit function theorem, L by a forward difference of the
    electric load) against [G(x + hv) − G(x − hv)] / 2h, each G a full electric solve and
    nonlinear shell equilibrium: coarse, 1.5 V, x = the equilibrium of the reference geometry's
    loads, v the deformation it makes."""
    from rbc_ngs.experiments.electrodeform import Settings
    from rbc_ngs.experiments.electrodeform_step import ElectroDeformation, State

    problem = ElectroDeformation(Settings(resolution="coarse", frequency=5e5))
    zero = np.zeros_like(problem.surface.vertices)
    G, mech = problem.fixed_point_map(State(0.0, zero, zero), 1.5)
    x = G(zero)
    g = G(x)
    action = problem.map_derivative(1.5, mech)(x, g)
    v = x / np.max(np.linalg.norm(x, axis=1))  # unit largest nodal displacement
    h = 2e-3 * np.max(np.linalg.norm(problem.surface.vertices, axis=1))
    central = (G(x + h * v) - G(x - h * v)).ravel() / (2 * h)
    derivative = action(v.ravel())
    assert np.linalg.norm(derivative - central) <= 2e-2 * np.linalg.norm(central)
    assert np.linalg.norm(central) > 1e-2  # the load stiffness is felt: not a trivial check

    # a shell tangent that cannot be factorised at g is a failed step (split), not a crash
    class SingularShell:
        def tangent(self, g):
            return self

        def solver(self, transform):
            def solve(b):
                raise SingularTangent("zero pivot")
            return solve

    singular = problem.map_derivative(1.5, mech, SingularShell())(x, g)
    with pytest.raises(FixedPointError, match="shell tangent at G\\(x\\) is singular"):
        singular(v.ravel())


def test_coupled_newton_and_the_fixed_point_reach_one_equilibrium():
    """Where both converge (coarse, 500 kHz, 1.2 V), to δ = 1e-6: the same diameters and force;
    Newton in fewer coupled iterations."""
    from rbc_ngs.experiments.electrodeform import Settings, simulate

    runs = {c: simulate(Settings(resolution="coarse", frequency=5e5, voltage_max=1.2, steps=2,
                                 tolerance=1e-6, max_iterations=30, coupling=c,
                                 acceleration="aitken")).data
            for c in ("newton", "fixed-point")}
    newton, fixed = (runs[c]["steps"][-1] for c in ("newton", "fixed-point"))
    for key in ("axial_m", "transverse_m", "polar_m", "half_force_x_N"):
        assert newton[key] == pytest.approx(fixed[key], rel=1e-5)
    assert newton["coupled_stability"] > 0 and fixed["coupled_stability"] is None
    assert runs["newton"]["counts"]["load_derivatives"] > 0
    assert runs["fixed-point"]["counts"]["load_derivatives"] == 0
    assert runs["newton"]["peak_rss_bytes"] > 100e6  # NGSolve and the meshes: well above 100 MB
    assert sum(s["fixed_point_iterations"] for s in runs["newton"]["steps"]) < \
        sum(s["fixed_point_iterations"] for s in runs["fixed-point"]["steps"])
