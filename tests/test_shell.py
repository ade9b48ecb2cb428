"""Shell element and ShellModel (§4.2, App. A): derivatives, invariance, stress-free reference,
Helfrich limit, uniform stretch, numba kernel vs the plain-numpy reference, constrained solves."""
import math

import numpy as np
import pytest
import scipy.sparse as sp

from rbc_ngs import MembraneParameters
from rbc_ngs.geometry import (RBC_COEFFICIENTS, RBC_RADIUS, icosphere, icosphere_cell,
                              smooth_displacement)
from rbc_ngs.mechanics import InadmissibleState, ShellModel
from rbc_ngs.mechanics import shell
from rbc_ngs.mechanics.constitutive import in_plane_energy, in_plane_response, law_coefficients

@pytest.fixture(scope="module")
def rbc():
    X, f = icosphere_cell(3)
    return X, f, smooth_displacement(X, 0.05 * 2 * RBC_RADIUS, seed=1)

def element(x, args, order):
    """Kernel of one element: (in-plane, bending, J, gradient, Hessian) for order 0, 1, 2."""
    n = shell.N_INV
    ws = shell.arena(n if order >= 1 else 0, n if order >= 2 else 0)
    g, H = np.zeros(18 if order >= 1 else 0), np.zeros((18, 18) if order >= 2 else (0, 0))
    return shell.element_energy(x, *args, ws, g, H) + (g, H)

def central(fun, h):
    """Fourth-order central difference of t -> fun(t) at t = 0 (truncation O(h^4))."""
    return (-fun(2 * h) + 8 * fun(h) - 8 * fun(-h) + fun(-2 * h)) / (12 * h)

# ----------------------------------------------------------------------------- derivatives
@pytest.mark.parametrize("volume_penalty", [MembraneParameters().volume_penalty, 1e-30])
def test_force_and_tangent_match_finite_differences(rbc, volume_penalty):
    X, f, u = rbc
    model = ShellModel(X, f, MembraneParameters(volume_penalty=volume_penalty))
    assert math.isfinite(model.energy(u)["total"])          # no link beyond L_max
    force = model.internal_force(u)
    K = model.tangent(u)
    rng = np.random.default_rng(2)
    h = 3e-4 * 2 * RBC_RADIUS  # O(h^4) stencil: measured error 1e-11..1e-12 here, x81 per 3x larger h
    for _ in range(3):
        v = smooth_displacement(X, 1.0, rng.integers(1 << 30)) + 0.1 * rng.standard_normal(X.shape)
        fd = central(lambda t: model.energy(u + t * v)["total"], h)
        assert abs(fd - np.sum(force * v)) <= 1e-6 * abs(fd)
        fd = central(lambda t: model.internal_force(u + t * v).ravel(), h)
        assert np.linalg.norm(K @ v.ravel() - fd) <= 1e-6 * np.linalg.norm(fd)

def test_kernel_matches_numpy_reference(rbc):
    """Fact (i) (strain independent of R, theta from the reference g1) and fact (ii) (curvature
    independent of the in-plane frame): the invariant kernel equals the paper's literal route
    (polar decomposition, filtered coordinates, 6x6 paraboloid fit); its gradient equals the
    finite-difference gradient of the reference energy and its Hessian that of its gradient."""
    X, f, u = rbc
    params = MembraneParameters()
    model = ShellModel(X, f, params)
    x = (X + u) / 1e-6
    for e in (0, 17, 500, 1000):
        P = model.patches[e]
        args = (model._M[e], model._A0[e], model._J0[e], model._coeffs[e], model._w_scale, model._kc)
        wm, wb, J, g, H = element(x[P], args, 2)
        ref = shell.reference_element(X[P], X[P] + u[P], params, J0=model._J0[e] / 1e-6)
        assert wm * 1e-18 == pytest.approx(ref["in_plane"], rel=1e-11)
        assert wb * 1e-18 == pytest.approx(ref["bending"], rel=1e-9)
        assert J / 1e-6 == pytest.approx(ref["J"], rel=1e-10)
        # gradient vs the reference energy (um, aJ), Hessian vs the kernel gradient, O(h^4) stencils
        def ref_energy(y):
            r = shell.reference_element(X[P], y * 1e-6, params, J0=model._J0[e] / 1e-6)
            return (r["in_plane"] + r["bending"]) * 1e18
        h = 1e-3
        eye = np.eye(18).reshape(18, 6, 3)
        g_fd = np.array([central(lambda t: ref_energy(x[P] + t * d), h) for d in eye])
        assert np.abs(g - g_fd).max() <= 1e-7 * np.abs(g).max()
        H_fd = np.array([central(lambda t: element(x[P] + t * d, args, 1)[3], h)
                         for d in eye])
        assert np.abs(H - H_fd).max() <= 1e-7 * np.abs(H).max()
        assert np.abs(H - H.T).max() <= 1e-12 * np.abs(H).max()
        # second directional derivative of the reference energy, O(h^4) stencil (measured <= 2e-8)
        rng = np.random.default_rng(e)
        for _ in range(3):
            d = rng.standard_normal((6, 3))
            E = [ref_energy(x[P] + k * h * d) for k in (-2, -1, 0, 1, 2)]
            fd2 = (-E[0] + 16 * E[1] - 30 * E[2] + 16 * E[3] - E[4]) / (12 * h * h)
            assert abs(fd2 - d.ravel() @ H @ d.ravel()) <= 1e-6 * abs(fd2)

# ----------------------------------------------------------------------------- invariance
def test_rigid_motion_invariance(rbc):
    X, f, u = rbc
    model = ShellModel(X, f, MembraneParameters())
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    A = np.cross(np.eye(3), axis)                              # rotation by 2.5 rad (Rodrigues)
    Rot = np.eye(3) + math.sin(2.5) * A + (1 - math.cos(2.5)) * A @ A
    x = X + u
    u_moved = x @ Rot.T + np.array([5e-6, -3e-6, 8e-6]) - X
    e0, e1 = model.energy(u), model.energy(u_moved)
    for key in ("in_plane", "bending", "total"):
        assert abs(e1[key] - e0[key]) <= 1e-10 * abs(e0[key])
    f0, f1 = model.internal_force(u), model.internal_force(u_moved)
    assert np.abs(f1 - f0 @ Rot.T).max() <= 1e-10 * np.abs(f0).max()

def test_reference_state_is_stress_free(rbc):
    X, f, _ = rbc
    model = ShellModel(X, f, MembraneParameters())
    f_ref = np.abs(model.internal_force(np.zeros_like(X))).max()
    stretch = np.column_stack([0.01 * X[:, 0], np.zeros(len(X)), np.zeros(len(X))])
    membrane = ShellModel(X, f, MembraneParameters(volume_penalty=1e-30))  # no volume force
    f_stretch = np.abs(membrane.internal_force(stretch)).max()
    assert f_ref <= 1e-8 * f_stretch

# ----------------------------------------------------------------------------- consistency
def test_helfrich_sphere_limit():
    """Bending energy of a sphere (J0 = 0) -> 4 pi (2 kc + kg) (eq. 34), observed rate 2."""
    params = MembraneParameters(spontaneous_curvature=0.0)
    exact = 4 * np.pi * (2 * params.bending_modulus + params.gaussian_modulus)
    levels = np.array([2, 3, 4, 5])
    err = []
    for level in levels:
        v, f = icosphere(level, 3e-6)
        err.append(abs(ShellModel(v, f, params).energy(np.zeros_like(v))["bending"] / exact - 1))
    rate = -np.polyfit(levels * np.log(2.0), np.log(err), 1)[0]   # h ~ 2^-level
    assert abs(rate - 2.0) < 0.05
    assert err[-1] < 4e-3

@pytest.mark.parametrize("eps", [0.05, 0.1, 0.2])
def test_uniform_stretch_in_plane_energy(eps):
    params = MembraneParameters()
    v, f = icosphere(2, 3e-6)
    model = ShellModel(v, f, params)
    E = 0.5 * ((1 + eps) ** 2 - 1) * np.eye(2)
    expected = model.reference_area * in_plane_energy(E, params)
    assert model.energy(eps * v)["in_plane"] == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(model.element_areal_stretch(eps * v), (1 + eps) ** 2, rtol=1e-12)
    np.testing.assert_allclose(model.element_principal_stretches(eps * v), 1 + eps, rtol=1e-12)
    # equibiaxial: Cauchy tension = F S F^T / alpha = S11 (lambda^2 = alpha)
    S = in_plane_response(np.array([E[0, 0], E[1, 1], 0.0]), law_coefficients(params))[1]
    np.testing.assert_allclose(model.element_tension(eps * v), S[0], rtol=1e-10)

def test_volume_and_area(rbc):
    X, f, _ = rbc
    model = ShellModel(X, f, MembraneParameters())
    assert model.volume(2e-2 * X) == pytest.approx(1.02 ** 3 * model.reference_volume, rel=1e-12)
    assert model.area(2e-2 * X) == pytest.approx(1.02 ** 2 * model.reference_area, rel=1e-12)
    # eq. (58) solid: V = pi R^3 (2 C0/3 + 4 C1/15 + 16 C2/105) = 94.09 um^3; the inscribed
    # polyhedron is smaller by O(h^2) (-0.9 % at this level)
    c0, c1, c2 = RBC_COEFFICIENTS
    exact = math.pi * RBC_RADIUS ** 3 * (2 * c0 / 3 + 4 * c1 / 15 + 16 * c2 / 105)
    assert 0 < 1 - model.reference_volume / exact < 0.015

# ----------------------------------------------------------------------------- tangent solves
def test_constrained_solve():
    v, f = icosphere(2, 3e-6)
    model = ShellModel(v, f, MembraneParameters())
    u = 0.02 * v + smooth_displacement(v, 0.1e-6, seed=3)
    K = model.tangent(u)
    Kd = K.toarray()
    rng = np.random.default_rng(4)
    r = rng.standard_normal(K.shape[0]) * 1e-12
    fixed = np.array([0, 1, 2, 3 * 17, 3 * 17 + 1, 3 * 40 + 2])      # removes the rigid motions
    du = K.solve(r, fixed=fixed)
    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    assert np.all(du[fixed] == 0)
    ref = np.linalg.solve(Kd[np.ix_(free, free)], r[free])
    assert np.linalg.norm(du[free] - ref) <= 1e-8 * np.linalg.norm(ref)
    # general u = T u~: nodes 5 and 9 share their x dof ("rigid bead"), plus the fixed dofs
    cols = np.arange(K.shape[0])
    cols[3 * 9] = 3 * 5
    keep = np.setdiff1d(np.unique(cols), fixed)
    index = {c: j for j, c in enumerate(keep)}
    rows = [i for i in range(K.shape[0]) if cols[i] in index]
    T = sp.csr_matrix((np.ones(len(rows)), (rows, [index[cols[i]] for i in rows])),
                      shape=(K.shape[0], len(keep)))
    du = K.solve(r, transform=T)
    Td = T.toarray()
    ref = Td @ np.linalg.solve(Td.T @ Kd @ Td, Td.T @ r)
    assert du[3 * 9] == du[3 * 5]
    assert np.linalg.norm(du - ref) <= 1e-8 * np.linalg.norm(ref)

def test_sparse_ldlt_reuses_its_factorisation_and_refuses_singular_matrices():
    """SparseLDLT meets its residual contract (≤ tol) on an indefinite and on a definite matrix of
    one pattern; a slightly changed matrix is solved by CG with the earlier factorisation (no new
    one); a singular matrix raises SingularTangent."""
    from rbc_ngs.mechanics.model import SingularTangent, SparseLDLT

    rng = np.random.default_rng(5)
    n = 40
    pattern = sp.random(n, n, density=0.1, random_state=6) + sp.eye(n)
    factorise = SparseLDLT()

    def matrix(shift):
        B = pattern.copy()
        B.data = rng.standard_normal(B.nnz)
        return sp.csr_matrix(B + B.T + shift * np.sqrt(n) * sp.eye(n))

    def residual(A, x, b):
        return np.linalg.norm(A @ x - b) / np.linalg.norm(b)

    for shift in (-2.0, 3.0):     # indefinite, then definite, on the same pattern
        A, b = matrix(shift), rng.standard_normal(n)
        assert residual(A, factorise(A)(b), b) <= factorise.tol
    factorise = SparseLDLT()
    factorise(A)(b)
    before = dict(factorise.counts)
    changed = sp.csr_matrix(A * (1.0 + 1e-4 * rng.standard_normal()))
    changed.data *= 1.0 + 1e-6 * rng.standard_normal(changed.nnz)
    changed = sp.csr_matrix(0.5 * (changed + changed.T))
    assert residual(changed, factorise(changed)(b), b) <= factorise.tol
    assert factorise.counts["factorisations"] == before["factorisations"]
    assert factorise.counts["krylov_iterations"] > before["krylov_iterations"]
    laplacian = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]).tolil()
    laplacian[0, 0] = laplacian[-1, -1] = 1.0   # free ends: the constants are in the kernel
    with pytest.raises(SingularTangent):
        factorise(laplacian.tocsr())(rng.standard_normal(n))


def test_sparse_ldlt_reduces_on_a_fixed_pattern_and_solves_the_rank_one_term():
    """reduce(K, T) equals the product T^T K T and keeps the entries that cancel to zero (a tied
    pair with coefficients ±1 under a K whose four entries cancel); the solves of A + c h h^T by
    factorisation and by CG with it meet the residual contract against the dense matrix."""
    from rbc_ngs.experiments.electrodeform_step import minimal_constraints
    from rbc_ngs.mechanics.model import SparseLDLT

    X, f = icosphere_cell(2)
    model = ShellModel(X, f, MembraneParameters())
    T = minimal_constraints(X).T
    K = model.tangent(0.01 * X)
    factorise = SparseLDLT()
    A = factorise.reduce(K.sparse, T)
    assert abs(A - T.T @ K.sparse @ T).max() <= 1e-12 * abs(K.sparse).max()
    # values (on K's pattern) whose product cancels on the tied pair: the pattern must stay
    tied = np.flatnonzero(np.abs(T).sum(axis=0).A1 == 2)
    assert tied.size == 1
    zero = K.sparse.copy()
    first, second = np.flatnonzero(T[:, tied[0]].toarray().ravel())
    zero[first, first], zero[second, second] = 1.0, -1.0   # (±1)² K_ff + (±1)² K_ss = 0
    assert np.array_equal(zero.indices, K.sparse.indices)
    cancelled = factorise.reduce(zero, T)
    assert cancelled[tied[0], tied[0]] == 0.0
    assert (T.T @ zero @ T).nnz < cancelled.nnz   # scipy's product drops that entry
    assert np.array_equal(cancelled.indices, A.indices) and np.array_equal(cancelled.indptr,
                                                                           A.indptr)
    rng = np.random.default_rng(3)
    h, c = T.T @ K.volume_gradient, K.volume_coefficient
    dense = A.toarray() + c * np.outer(h, h)
    for scale in (1.0, 1.0 + 1e-6):      # factorised, then CG with that factorisation
        b = rng.standard_normal(A.shape[0])
        y = factorise(A * scale, h, c * scale)(b)
        assert np.linalg.norm(dense * scale @ y - b) <= factorise.tol * np.linalg.norm(b)
    assert factorise.counts["factorisations"] == 1 and factorise.counts["krylov_iterations"] > 0


def test_inadmissible_state_propagates():
    v, f = icosphere(2, 3e-6)
    model = ShellModel(v, f, MembraneParameters())
    u = 1.5 * v                                   # stretch 2.5 > L_max / L0 = 2.2
    assert model.energy(u)["total"] == math.inf
    with pytest.raises(InadmissibleState):
        model.internal_force(u)

# ----------------------------------------------------------------------------- validation
def test_input_validation():
    v, f = icosphere(1, 3e-6)
    p = MembraneParameters()
    with pytest.raises(ValueError, match="vertices"):
        ShellModel(v[:, :2], f, p)
    bad = v.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="vertices"):
        ShellModel(bad, f, p)
    with pytest.raises(ValueError, match="triangles"):
        ShellModel(v, f[1:], p)                                   # open
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    with pytest.raises(ValueError, match="triangles"):
        ShellModel(v, flipped, p)                                 # inconsistent orientation
    with pytest.raises(ValueError, match="triangles"):
        ShellModel(v, f[:, ::-1], p)                              # inward
    with pytest.raises(ValueError, match="triangles"):
        ShellModel(v, np.vstack([f, f[:1]]), p)                   # edge in three triangles
    with pytest.raises(ValueError, match="triangles"):
        ShellModel(v, f.astype(float), p)
    a, b, c = f[0]                                                # vertex of valence 3: its
    split = np.vstack([f[1:], [[a, b, len(v)], [b, c, len(v)], [c, a, len(v)]]])  # patches degenerate
    with pytest.raises(ValueError, match="triangles"):
        ShellModel(np.vstack([v, 1.01 * v[f[0]].mean(axis=0)]), split, p)
    with pytest.raises(ValueError, match="u"):
        ShellModel(v, f, p).energy(np.zeros((3, 3)))


def test_vector_reductions_and_pcg_match_numpy_and_a_direct_solve():
    """vector_dot/vector_norm (no BLAS) equal numpy's to round-off beyond OpenBLAS's threading
    threshold (10,000 entries); _pcg meets its residual test and agrees with a direct solve to
    the accuracy the tolerance allows (error ≤ cond · tol for this well-conditioned matrix)."""
    import scipy.sparse.linalg as spla

    from rbc_ngs.mechanics.model import _pcg, vector_dot, vector_norm

    rng = np.random.default_rng(8)
    a, b = rng.standard_normal(30_000), rng.standard_normal(30_000)
    assert vector_dot(a, b) == pytest.approx(float(np.dot(a, b)), rel=1e-12, abs=1e-10)
    assert vector_norm(a) == pytest.approx(float(np.linalg.norm(a)), rel=1e-13)
    n = 500
    A = sp.diags([-np.ones(n - 1), 3.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]).tocsr()
    rhs = rng.standard_normal(n)
    x, iterations, converged = _pcg(lambda y: A @ y, lambda r: r / 3.0, rhs, 1e-10, 200)
    assert converged and 0 < iterations < 200
    assert np.linalg.norm(A @ x - rhs) <= 1e-9 * np.linalg.norm(rhs)
    exact = spla.spsolve(A.tocsc(), rhs)
    # ‖x − x*‖/‖x*‖ ≤ cond(A) ‖A x − b‖/‖b‖, cond(A) ≤ 5
    assert np.linalg.norm(x - exact) <= 5 * 1e-9 * np.linalg.norm(exact)
    _, iterations, converged = _pcg(lambda y: A @ y, lambda r: r / 3.0, rhs, 1e-10, 3)
    assert not converged and iterations == 3
