"""Tests of the coated-ellipsoid solution of Appendix B (rbc_ngs.electric.analytic).

Expected values come only from independent references: closed forms (sphere, prolate spheroid,
effective-conductivity sphere), the raw integral (A.22) by scipy.integrate.quad, the field equations
(11)-(13) themselves, and the paper's half-cell force (§5.1).
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from rbc_ngs import ElectricalParameters
from rbc_ngs.electric.analytic import CoatedEllipsoid, depolarization, ellipsoidal_xi

UM = 1e-6
PAPER_AXES = (7.05 * UM, 2.32 * UM, 1.22 * UM)  # 2a = 14.1, 2b = 4.64, 2c = 2.44 µm (§5.1)
PAPER_FIELD = 0.125 / UM                         # 0.125 V/µm
ROUND_OFF = 1e-12                                # relative; exact identities evaluated in double


@pytest.fixture(scope="module")
def paper():
    return CoatedEllipsoid(PAPER_AXES, PAPER_FIELD, ElectricalParameters())


def surface_points(axes, n=50, seed=0):
    """Points on the ellipsoid: a random unit vector scaled by the semi-axes."""
    u = np.random.default_rng(seed).normal(size=(n, 3))
    return np.asarray(axes) * u / np.linalg.norm(u, axis=1)[:, None]


def raw_depolarization(axes, field_axis, xi):
    """Eq. (A.22) by adaptive quadrature of the raw integral, lengths in units of the largest
    semi-axis."""
    scale = max(axes)
    a2 = (np.asarray(axes) / scale) ** 2
    b2, c2 = np.delete(a2, field_axis)
    a2 = a2[field_axis]
    integrand = lambda s: ((a2 + s) ** 3 * (b2 + s) * (c2 + s)) ** -0.5  # noqa: E731
    value, _ = quad(integrand, xi / scale**2, np.inf, epsabs=0.0, epsrel=1e-13, limit=200)
    return 0.5 * math.sqrt(a2 * b2 * c2) * value


# --- depolarisation function A(ξ), eq. (A.22) ---------------------------------------------------

def test_sphere_depolarization_closed_form():
    r = 3.0 * UM
    xi = np.array([0.0, 0.5, 4.0, 1e4]) * r**2
    # sphere: A(ξ) = R³/(3 (R²+ξ)^(3/2)), A(0) = 1/3
    np.testing.assert_allclose(depolarization((r, r, r), 1, xi), r**3 / (3 * (r**2 + xi) ** 1.5),
                               rtol=ROUND_OFF)
    assert depolarization((r, r, r)) == pytest.approx(1 / 3, rel=ROUND_OFF)


def test_prolate_spheroid_depolarization_factor():
    a, b = 5.0 * UM, 2.0 * UM
    e = math.sqrt(1 - b**2 / a**2)
    expected = (1 - e**2) / e**3 * (math.atanh(e) - e)
    assert depolarization((b, a, b), field_axis=1) == pytest.approx(expected, rel=ROUND_OFF)


def test_depolarization_factors_sum_to_one():
    factors = [depolarization(PAPER_AXES, k) for k in range(3)]
    assert sum(factors) == pytest.approx(1.0, rel=ROUND_OFF)


@pytest.mark.parametrize("field_axis", [0, 1, 2])
def test_depolarization_matches_raw_integral(field_axis):
    xi = np.array([0.0, 0.1, 1.0, 30.0, 1e4]) * UM**2
    values = depolarization(PAPER_AXES, field_axis, xi)
    assert values.shape == xi.shape
    expected = [raw_depolarization(PAPER_AXES, field_axis, x) for x in xi]
    np.testing.assert_allclose(values, expected, rtol=1e-10)


def test_far_field_series_matches_depolarization(paper):
    axes = np.array(PAPER_AXES)
    # ξ at the centre of the nearest face of a box of half-sides 80 a_i, and at (80 max a_i)²
    xi = np.array([6399 * axes.min() ** 2, (80 * axes.max()) ** 2])
    n = 8
    d = paper.far_field_series(n)
    series = (d * xi[:, None] ** (-1.5 - np.arange(n))).sum(axis=1)
    # truncation bound of the docstring for r = max a²/ξ (< 2e-18 here) plus round-off
    np.testing.assert_allclose(series, depolarization(axes, 0, xi), rtol=1e-14)
    assert d[0] == pytest.approx(np.prod(axes) / 3, rel=ROUND_OFF)


# --- confocal coordinate ξ, eq. (A.17) ------------------------------------------------------------

def test_ellipsoidal_xi_sphere_and_cubic():
    r = 2.0 * UM
    pts = np.array([[3.0, 0.0, 0.0], [1.0, 2.0, -2.0], [1e4, 1e4, 0.0]]) * UM
    np.testing.assert_allclose(ellipsoidal_xi(pts, (r, r, r)), (pts**2).sum(1) - r**2,
                               rtol=ROUND_OFF)

    axes = np.array(PAPER_AXES)
    pts = np.concatenate([surface_points(axes) * s for s in (1.001, 1.5, 10.0, 1e4)])
    xi = ellipsoidal_xi(pts, axes)
    residual = (pts**2 / (axes**2 + xi[:, None])).sum(1) - 1
    assert np.all(xi > 0) and np.max(np.abs(residual)) < 1e-14

    inside = np.array([[0.0, 0.0, 0.0], [3.0 * UM, 1.0 * UM, 0.5 * UM]])
    np.testing.assert_array_equal(ellipsoidal_xi(inside, axes), 0.0)


# --- membrane admittance, eqs. (A.18)-(A.19) -----------------------------------------------------

def test_metric_coefficient_is_half_inverse_support(paper):
    """1/h of eq. (A.19) (η, ζ the other roots of the cubic (A.17)) equals 2 x·n on Γ."""
    axes = np.array(PAPER_AXES) / UM
    pts = surface_points(axes, n=10)
    n = paper.outward_normal(pts * UM)
    for x, normal in zip(pts, n):
        # Π(a_i² + s) − Σ x_i² Π_{j≠i}(a_j² + s) = (s − ξ)(s − η)(s − ζ), ξ = 0 on Γ
        poly = np.poly1d(np.poly(-axes**2))
        for i in range(3):
            poly = poly - x[i] ** 2 * np.poly1d(np.poly(-np.delete(axes, i) ** 2))
        eta, zeta = sorted(poly.roots.real)[:2]
        h = 0.5 * math.sqrt(eta * zeta) / np.prod(axes)
        assert 1 / h == pytest.approx(2 * (x @ normal), rel=1e-9)  # polynomial roots: ~1e-12


def test_admittance_averages_to_y0(paper):
    """Y0 is the mean admittance over Γ (A.18); surface quadrature independent of the module."""
    a, b, c = PAPER_AXES
    t, w_t = np.polynomial.legendre.leggauss(96)
    t, w_t = (t + 1) * math.pi / 2, w_t * math.pi / 2
    p = 2 * math.pi * np.arange(96) / 96
    t, p = np.meshgrid(t, p, indexing="ij")
    x = np.stack([a * np.sin(t) * np.cos(p), b * np.sin(t) * np.sin(p), c * np.cos(t)], -1)
    # |x_t × x_φ| for this parametrisation
    d_area = np.sin(t) * np.sqrt((a * b * np.cos(t)) ** 2
                                 + c**2 * np.sin(t) ** 2 * ((b * np.cos(p)) ** 2
                                                            + (a * np.sin(p)) ** 2))
    w = w_t[:, None] * (2 * math.pi / 96) * d_area
    area = w.sum()
    assert paper.area == pytest.approx(area, rel=1e-10)
    y0 = ElectricalParameters().membrane_admittance
    assert (w * paper.admittance(x)).sum() / area == pytest.approx(y0, rel=1e-10)


def test_prolate_spheroid_area():
    a, b = 5.0 * UM, 2.0 * UM
    e = math.sqrt(1 - b**2 / a**2)
    expected = 2 * math.pi * b**2 * (1 + a / (b * e) * math.asin(e))
    model = CoatedEllipsoid((b, b, a), 1.0, ElectricalParameters(), field_axis=2)
    assert model.area == pytest.approx(expected, rel=ROUND_OFF)


# --- potential, eqs. (11)-(13), (A.20), (A.24)-(A.25) ---------------------------------------------

def test_interface_conditions_and_jump(paper):
    x = surface_points(PAPER_AXES)
    n = paper.outward_normal(x)
    p = ElectricalParameters()
    flux_cell = p.sigma_star_cell * (paper.potential_gradient(x, "cell") * n).sum(1)
    flux_medium = p.sigma_star_medium * (paper.potential_gradient(x, "medium") * n).sum(1)
    jump = paper.potential(x, "medium") - paper.potential(x, "cell")
    scale = np.abs(flux_cell).max()
    # (12): continuity of the normal current
    assert np.abs(flux_medium - flux_cell).max() < ROUND_OFF * scale
    # (13): membrane law
    assert np.abs(paper.admittance(x) * jump - flux_cell).max() < ROUND_OFF * scale
    # (A.25)
    assert np.abs(paper.jump(x) - jump).max() < ROUND_OFF * np.abs(jump).max()


def test_sphere_matches_effective_conductivity_model():
    """A thin membrane on a sphere acts as a homogeneous sphere of σ_eff = σ1 Y R/(Y R + σ1), whose
    exterior potential is −E x (1 − K R³/r³), K = (σ_eff − σ2)/(σ_eff + 2σ2)."""
    r, e_inf, p = 3.0 * UM, 1e5, ElectricalParameters()
    model = CoatedEllipsoid((r, r, r), e_inf, p)
    y, s1, s2 = p.membrane_admittance, p.sigma_star_cell, p.sigma_star_medium
    s_eff = s1 * y * r / (y * r + s1)
    k = (s_eff - s2) / (s_eff + 2 * s2)
    x = np.array([[4.0, 1.0, 0.5], [-2.0, 3.0, 1.0]]) * UM
    dist = np.linalg.norm(x, axis=1)
    expected = -e_inf * x[:, 0] * (1 - k * r**3 / dist**3)
    np.testing.assert_allclose(model.potential(x), expected, rtol=ROUND_OFF)


def test_far_field_tends_to_uniform_field(paper):
    x = surface_points(PAPER_AXES, n=20, seed=1) * 1e3
    psi_inf = -PAPER_FIELD * x[:, 0]
    xi = ellipsoidal_xi(x, PAPER_AXES)
    # A(ξ) ≤ (abc/2) ∫_ξ^∞ s^(−5/2) ds = abc/(3 ξ^(3/2))
    bound = abs(paper.c3 * paper.c4) * np.prod(PAPER_AXES) / (3 * xi**1.5)
    assert np.all(bound < 1e-8)
    assert np.all(np.abs(paper.potential(x) / psi_inf - 1) <= bound * (1 + 1e-12))


def exterior_points():
    return surface_points(PAPER_AXES, n=8, seed=2) * np.array([1.2, 1.5, 2.0, 3.0] * 2)[:, None]


def test_laplace_equation_outside(paper):
    """Second differences, relative to Σ|∂_ii Ψ|: the residual falls as h² (measured max over the
    points: 2.2e-5, 5.6e-6, 1.4e-6 for h = 4, 2, 1 nm), so it is truncation error, not a non-zero
    Laplacian; round-off takes over below h ≈ 0.5 nm. Tolerance: 7× the h = 1 nm value."""
    h = 1e-3 * UM
    for x in exterior_points():
        second = np.array([paper.potential(np.stack([x + h * e, x, x - h * e])) @ [1, -2, 1]
                           for e in np.eye(3)]) / h**2
        assert abs(second.sum()) < 1e-5 * np.abs(second).sum()


def test_gradient_matches_finite_differences(paper):
    """Central differences, h = 1e-4 µm: truncation ~(h/ℓ)² ~ 1e-8 relative."""
    h = 1e-4 * UM
    interior = surface_points(PAPER_AXES, n=3, seed=3) * 0.7
    for x in np.concatenate([exterior_points(), interior]):
        fd = np.array([paper.potential(np.stack([x + h * e, x - h * e])) @ [1, -1]
                       for e in np.eye(3)]) / (2 * h)
        grad = paper.potential_gradient(x)
        assert np.abs(grad - fd).max() < 1e-7 * np.abs(grad).max()


# --- membrane fields and traction, eqs. (10), (7)₂, (36), (A.26)-(A.29) --------------------------

def test_surface_field_equals_minus_gradient(paper):
    x = surface_points(PAPER_AXES)
    for side in ("cell", "medium"):
        e = paper.surface_field(x, side)
        assert np.abs(e + paper.potential_gradient(x, side)).max() < ROUND_OFF * np.abs(e).max()


def test_traction_matches_appendix_formula(paper):
    x = surface_points(PAPER_AXES)
    n = paper.outward_normal(x)
    p = ElectricalParameters()
    f_tau, f_n = 0, 0
    sides = (("medium", p.permittivity_medium, 1), ("cell", p.permittivity_cell, -1))
    for side, eps, sign in sides:
        e = paper.surface_field(x, side)
        e_n = (e * n).sum(1)[:, None]
        e_tau = e - e_n * n
        f_tau = f_tau + sign * eps / 4 * (e_tau * np.conj(e_n) + np.conj(e_tau) * e_n)
        f_n = f_n + sign * eps / 4 * (np.abs(e_n) ** 2 - (np.abs(e_tau) ** 2).sum(1)[:, None])
    expected = (f_tau + f_n * n).real  # eq. (A.28)
    f = paper.traction(x)
    assert np.abs(f - expected).max() < ROUND_OFF * np.abs(expected).max()


def test_appendix_b_half_force_of_the_section_5_1_ellipsoid_is_230_pN(paper):
    force = paper.half_force()
    # this package's Appendix B value: 230.0 pN; the paper's §5.1 number, 231 pN, is its COMSOL
    # finite-element result
    assert force[0] == pytest.approx(230e-12, abs=1e-12)
    # y and z components cancel by the symmetry of the quadrature nodes (φ → −φ, φ → π − φ)
    assert np.abs(force[1:]).max() < ROUND_OFF * force[0]
    finer = paper.half_force(n_theta=128, n_phi=128)
    assert np.abs(finer - force).max() < 1e-6 * force[0]


def test_rotated_problem_gives_permuted_answer(paper):
    a, b, c = PAPER_AXES
    rotated = CoatedEllipsoid((b, a, c), PAPER_FIELD, ElectricalParameters(), field_axis=1)
    swap = [1, 0, 2]
    np.testing.assert_allclose(rotated.half_force()[swap], paper.half_force(),
                               rtol=0, atol=ROUND_OFF * 230e-12)
    x = np.concatenate([exterior_points(), surface_points(PAPER_AXES, n=5) * 0.5])
    np.testing.assert_allclose(rotated.potential(x[:, swap]), paper.potential(x), rtol=ROUND_OFF)
    assert rotated.A0 == pytest.approx(paper.A0, rel=ROUND_OFF)


# --- validation --------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, name, accepted", [
    ({"semi_axes": (0.0, 1e-6, 1e-6)}, "semi_axes", "(0, inf)"),
    ({"semi_axes": (-1e-6, 1e-6, 1e-6)}, "semi_axes", "(0, inf)"),
    ({"semi_axes": (math.nan, 1e-6, 1e-6)}, "semi_axes", "(0, inf)"),
    ({"semi_axes": (math.inf, 1e-6, 1e-6)}, "semi_axes", "(0, inf)"),
    ({"semi_axes": (1e-6, 1e-6)}, "semi_axes", "(0, inf)"),
    ({"semi_axes": "abc"}, "semi_axes", "(0, inf)"),
    ({"field_axis": 3}, "field_axis", "{0, 1, 2}"),
    ({"field_axis": -1}, "field_axis", "{0, 1, 2}"),
    ({"field_axis": 0.5}, "field_axis", "{0, 1, 2}"),
    ({"field_axis": True}, "field_axis", "{0, 1, 2}"),
    ({"field_strength": math.nan}, "field_strength", "(-inf, inf)"),
    ({"field_strength": math.inf}, "field_strength", "(-inf, inf)"),
    ({"field_strength": "strong"}, "field_strength", "(-inf, inf)"),
])
def test_bad_input_names_the_argument(kwargs, name, accepted):
    args = {"semi_axes": PAPER_AXES, "field_strength": PAPER_FIELD,
            "params": ElectricalParameters(), "field_axis": 0} | kwargs
    with pytest.raises(ValueError, match=name) as info:
        CoatedEllipsoid(**args)
    assert accepted in str(info.value)
    if name != "field_strength":
        with pytest.raises(ValueError, match=name):
            depolarization(args["semi_axes"], args["field_axis"])


def test_bad_arguments_of_functions(paper):
    with pytest.raises(ValueError, match="xi"):
        depolarization(PAPER_AXES, 0, -1.0)
    with pytest.raises(ValueError, match="points"):
        ellipsoidal_xi(np.zeros((4, 2)), PAPER_AXES)
    with pytest.raises(ValueError, match="side"):
        paper.surface_field(surface_points(PAPER_AXES), "membrane")
    with pytest.raises(ValueError, match="n_theta"):
        paper.half_force(n_theta=0)
    with pytest.raises(ValueError, match="n_terms"):
        paper.far_field_series(0)
