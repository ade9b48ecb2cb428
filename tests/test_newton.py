"""Newton solver with load steps (rbc_ngs.mechanics.newton) on a small stand-in membrane model.

The stand-in is a nonlinear spring network on the edges of a closed triangulated sphere with the volume
penalty (20): it has the interface of the shell model (energy, internal force, tangent with a sparse
and a rank-one part), exact rigid-body invariance, and its spring law can stiffen up to a limit
stretch (energy +inf beyond: an inadmissible state) or saturate (bounded force: no equilibrium above
a limit load).
"""
import numpy as np
import pytest
import scipy.sparse as sp

from rbc_ngs.mechanics import newton
from rbc_ngs.mechanics.model import ShellTangent
from rbc_ngs.mechanics.newton import (ConvergenceError, LinearConstraints, NewtonOptions,
                                      solve_load_steps)


def octasphere(levels=2):
    """Octahedron refined `levels` times and projected on the unit sphere (nodes at ±e_i)."""
    v = [np.array(p, float) for p in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))]
    tris = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]
    for _ in range(levels):
        index, new = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in index:
                p = v[a] + v[b]
                v.append(p / np.linalg.norm(p))
                index[key] = len(v) - 1
            return index[key]

        for a, b, c in tris:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
        tris = new
    return np.array(v), np.array(tris)


class SpringNetwork:
    """Edge springs psi(l) + volume penalty 1/2 k_vol (V − V0)²/V0 on a closed triangulation.

    law 'stiffening': psi = k l0² s_m² [1/(1 − s) − 1 − s], s = (l/l0 − 1)/s_m (+inf for s ≥ 1);
    law 'saturating': psi = k l0² log cosh(l/l0 − 1) (the spring force never exceeds k l0).
    """

    def __init__(self, vertices, triangles, law="stiffening", k=1.0, k_vol=0.5, s_max=0.5):
        self.x0, self.tri = vertices, triangles
        e = np.sort(np.vstack([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
        self.edges = np.unique(e, axis=0)
        self.l0 = np.linalg.norm(vertices[self.edges[:, 1]] - vertices[self.edges[:, 0]], axis=1)
        self.law, self.k, self.k_vol, self.s_max = law, k, k_vol, s_max
        self.V0 = self._volume(vertices)
        self.vertices = vertices

    def _volume(self, x):
        a, b, c = (x[self.tri[:, i]] for i in range(3))
        return np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0

    def _psi(self, l):
        """Spring energy and its first two derivatives with respect to l."""
        x = l / self.l0 - 1.0
        if self.law == "saturating":
            logcosh = np.abs(x) + np.log1p(np.exp(-2 * np.abs(x))) - np.log(2.0)
            return (self.k * self.l0**2 * logcosh, self.k * self.l0 * np.tanh(x),
                    self.k * (1 - np.tanh(x) ** 2))
        s, sm = x / self.s_max, self.s_max
        with np.errstate(divide="ignore"):
            e = np.where(s < 1, self.k * self.l0**2 * sm**2 * (1 / (1 - s) - 1 - s), np.inf)
        return (e, self.k * self.l0 * sm * (1 / (1 - s) ** 2 - 1), 2 * self.k / (1 - s) ** 3)

    def _grad_volume(self, x):
        g = np.zeros_like(x)
        a, b, c = (x[self.tri[:, i]] for i in range(3))
        for i, w in enumerate((np.cross(b, c), np.cross(c, a), np.cross(a, b))):
            np.add.at(g, self.tri[:, i], w / 6.0)
        return g

    def energy(self, u):
        x = self.x0 + u
        l = np.linalg.norm(x[self.edges[:, 1]] - x[self.edges[:, 0]], axis=1)
        springs = float(np.sum(self._psi(l)[0]))
        volume = 0.5 * self.k_vol * (self._volume(x) - self.V0) ** 2 / self.V0
        return {"in_plane": springs, "bending": 0.0, "volume": volume, "total": springs + volume}

    def internal_force(self, u):
        x = self.x0 + u
        d = x[self.edges[:, 1]] - x[self.edges[:, 0]]
        l = np.linalg.norm(d, axis=1)
        f = (self._psi(l)[1] / l)[:, None] * d
        q = np.zeros_like(x)
        np.add.at(q, self.edges[:, 1], f)
        np.add.at(q, self.edges[:, 0], -f)
        return q + self.k_vol * (self._volume(x) - self.V0) / self.V0 * self._grad_volume(x)

    def tangent(self, u):
        x = self.x0 + u
        n = len(x)
        d = x[self.edges[:, 1]] - x[self.edges[:, 0]]
        l = np.linalg.norm(d, axis=1)
        _, dpsi, d2psi = self._psi(l)
        e = d / l[:, None]
        kb = (d2psi - dpsi / l)[:, None, None] * e[:, :, None] * e[:, None, :] \
            + (dpsi / l)[:, None, None] * np.eye(3)
        rows, cols, vals = [], [], []
        for a, b, s in ((0, 0, 1), (1, 1, 1), (0, 1, -1), (1, 0, -1)):
            ia, ib = self.edges[:, a], self.edges[:, b]
            rows.append((3 * ia[:, None, None] + np.arange(3)[None, :, None]).repeat(3, 2).ravel())
            cols.append((3 * ib[:, None, None] + np.arange(3)[None, None, :]).repeat(3, 1).ravel())
            vals.append((s * kb).ravel())
        # volume Hessian k_vol (V − V0)/V0 ∇²V: d(x_b × x_c)/dx_b = −[x_c]×, d/dx_c = [x_b]×
        p = self.k_vol * (self._volume(x) - self.V0) / self.V0
        for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            for jj, sign, other in ((j, -1, k), (k, 1, j)):
                w = x[self.tri[:, other]]
                skew = np.zeros((len(w), 3, 3))
                skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
                skew -= skew.transpose(0, 2, 1)
                ia, ib = self.tri[:, i], self.tri[:, jj]
                rows.append((3 * ia[:, None, None] + np.arange(3)[None, :, None]).repeat(3, 2).ravel())
                cols.append((3 * ib[:, None, None] + np.arange(3)[None, None, :]).repeat(3, 1).ravel())
                vals.append((sign * p / 6.0 * skew).ravel())
        K = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(3 * n, 3 * n))
        return ShellTangent(K, self.k_vol / self.V0, self._grad_volume(x).ravel())


def pull_problem(model, force):
    """Opposite forces ±force·e_x at the nodes (±1, 0, 0) and six minimal supports (3-2-1)."""
    x = model.x0
    a, b = np.argmax(x[:, 0]), np.argmin(x[:, 0])
    c = np.argmax(x[:, 1])
    fixed = [3 * a + 1, 3 * a + 2, 3 * b + 1, 3 * b + 2, 3 * c + 0, 3 * c + 2]
    constraints = LinearConstraints.from_dofs(3 * len(x), fixed=fixed)

    def load(lam):
        f = np.zeros_like(x)
        f[a, 0], f[b, 0] = lam * force, -lam * force
        return f

    return constraints, load, fixed


QUIET = NewtonOptions()


def test_stand_in_model_derivatives():
    """The stand-in's force is the gradient of its energy and the tangent the force's derivative."""
    rng = np.random.default_rng(0)
    model = SpringNetwork(*octasphere(1))
    u = 0.05 * rng.standard_normal(model.x0.shape)
    v = rng.standard_normal(u.shape)
    h = 1e-6
    de = (model.energy(u + h * v)["total"] - model.energy(u - h * v)["total"]) / (2 * h)
    assert de == pytest.approx(np.sum(model.internal_force(u) * v), rel=1e-7)
    df = (model.internal_force(u + h * v) - model.internal_force(u - h * v)).ravel() / (2 * h)
    np.testing.assert_allclose(model.tangent(u).toarray() @ v.ravel(), df, rtol=0,
                               atol=1e-7 * np.abs(df).max())


def test_constraints_fixed_and_tied():
    c = LinearConstraints.from_dofs(9, fixed=[0, 4], tied=[[1, 2], ([6, 7], [1.0, -1.0])],
                                    u_fixed=np.arange(9.0))
    assert c.n_reduced == 9 - 2 - 4 + 2
    u = c.expand(np.arange(1.0, c.n_reduced + 1))
    assert u[0] == 0.0 and u[4] == 4.0
    assert u[1] == u[2] and u[6] == -u[7]
    np.testing.assert_allclose(c.expand(c.reduce(u)), u)
    with pytest.raises(ValueError, match="more than one"):
        LinearConstraints.from_dofs(9, fixed=[0], tied=[[0, 1]])


def test_quadratic_convergence_and_zero_reactions():
    model = SpringNetwork(*octasphere(2))
    constraints, load, fixed = pull_problem(model, force=0.3)
    options = NewtonOptions(residual_tol=1e-13, displacement_tol=1e-10)
    path = solve_load_steps(model, load, [0.0, 1.0], constraints, options=options)
    r = np.array(path.steps[-1].residuals) / path.steps[-1].residuals[0]
    assert path.steps[-1].substeps == 1 and len(r) >= 4
    # order of convergence log(r_{k+1}/r_k) / log(r_k/r_{k-1}) → 2 while above round-off (1e-12)
    rates = [np.log(r[k + 1] / r[k]) / np.log(r[k] / r[k - 1]) for k in range(1, len(r) - 1)
             if r[k + 1] > 1e-12]
    assert max(rates) > 1.8
    # supports are minimal and the loads self-equilibrated: their reactions vanish
    out = path.steps[-1].out_of_balance.ravel()
    assert np.abs(out[fixed]).max() <= 1e-10 * 0.3
    assert np.abs(out).max() <= 1e-10 * 0.3


def test_inadmissible_trial_state_is_rejected_by_the_line_search():
    """The first full Newton step overstretches springs past their limit (energy +inf); the line
    search backtracks and the step still converges to a finite state."""
    model = SpringNetwork(*octasphere(2), s_max=0.3)
    constraints, load, _ = pull_problem(model, force=0.25)
    tangent = model.tangent(np.zeros_like(model.x0))
    predictor = tangent.solver(transform=constraints.T)(load(1.0).ravel())
    assert model.energy(predictor.reshape(-1, 3))["total"] == np.inf
    path = solve_load_steps(model, load, [0.0, 1.0], constraints, options=QUIET)
    u = path.steps[-1].u
    assert np.isfinite(model.energy(u)["total"])
    assert path.statistics.energies > path.steps[-1].newton_iterations + 1  # backtracking happened


def test_substeps_are_cut_on_divergence_and_regrown():
    model = SpringNetwork(*octasphere(2), s_max=0.3)
    constraints, load, _ = pull_problem(model, force=0.25)
    tight = NewtonOptions(max_iterations=5, easy_iterations=4)
    path = solve_load_steps(model, load, [0.0, 1.0, 1.01], constraints, options=tight)
    assert path.statistics.rejected_substeps > 0
    assert 1 < path.steps[1].substeps < 2 ** path.statistics.rejected_substeps  # regrown after cuts
    assert path.steps[2].substeps == 1  # the sub-step grew back to the (small) last load step
    reference = solve_load_steps(model, load, np.linspace(0.0, 1.0, 41), constraints, options=QUIET)
    scale = np.abs(reference.steps[-1].u).max()
    np.testing.assert_allclose(path.steps[1].u, reference.steps[-1].u, atol=1e-7 * scale)


def test_iterations_of_rejected_substeps_are_counted():
    """Every Newton correction is one linear solve: the steps' counts add up to all of them."""
    model = SpringNetwork(*octasphere(2), s_max=0.3)
    constraints, load, _ = pull_problem(model, force=0.25)
    tight = NewtonOptions(max_iterations=5, easy_iterations=4)
    path = solve_load_steps(model, load, [0.0, 1.0, 1.01], constraints, options=tight)
    assert path.steps[1].rejected_substeps == path.statistics.rejected_substeps > 0
    assert sum(s.newton_iterations for s in path.steps) == path.statistics.linear_solves


def linear_response(model, constraints, load):
    """u = T (Tᵀ K(0) T)⁻¹ Tᵀ q: the equilibrium under an infinitesimal load, one linear solve."""
    tangent = model.tangent(np.zeros_like(model.vertices))
    return tangent.solver(transform=constraints.T)(load.ravel()).reshape(-1, 3)


@pytest.mark.parametrize("force", [1e-10, 1e-9, 1e-8])
def test_small_loads_converge_to_the_linear_response(force):
    """The springs' internal force is rounded at ~1e-16 (k = 1, l0 ~ 0.4): below a load of ~1e-8
    the relative tolerance asks for less; the absolute floor (1e-8 of the force of a 1e-4
    dilation, ~1e-12) lets Newton stop, and the state is the linearised response (nonlinear
    corrections are O(force), 1e-6 relative at 1e-8)."""
    model = SpringNetwork(*octasphere(2))
    constraints, load, _ = pull_problem(model, force=force)
    path = solve_load_steps(model, load, [0.0, 1.0], constraints, options=QUIET)
    expected = linear_response(model, constraints, load(1.0))
    assert path.steps[-1].newton_iterations > 0
    np.testing.assert_allclose(path.steps[-1].u, expected, rtol=0,
                               atol=1e-5 * np.abs(expected).max())


@pytest.mark.parametrize("force", [1e-10, 1e-9])
def test_the_residual_of_small_loads_stagnates_between_the_relative_tolerance_and_round_off(force):
    """At the linearised response (exact to O(force²)) the residual is round-off: far above what the
    relative tolerance alone asks for (so that the floors are needed) and far below the round-off
    floor r_ε = 100 ε (F_s + |load|) of the module docstring (so that Newton may stop there)."""
    model = SpringNetwork(*octasphere(2))
    constraints, load, _ = pull_problem(model, force=force)
    solver = newton._Solver(model, constraints, QUIET)
    f = load(1.0).ravel()
    u = linear_response(model, constraints, load(1.0)).ravel()
    residual = np.linalg.norm(constraints.T.T @ (f - model.internal_force(u.reshape(-1, 3)).ravel()))
    load_norm = np.linalg.norm(constraints.T.T @ f)
    assert residual > 10 * QUIET.residual_tol * load_norm
    assert residual < 0.1 * (solver.force_roundoff + newton.ROUNDOFF_FACTOR * newton.EPS * load_norm)


def test_loads_below_the_floor_leave_the_state_unchanged():
    """A 1e-14 load needs a strain of ~1e-14 < residual_tol × reference_strain: the start state
    (here u = 0) is already in equilibrium to the tolerance."""
    model = SpringNetwork(*octasphere(2))
    constraints, load, _ = pull_problem(model, force=1e-14)
    path = solve_load_steps(model, load, [0.0, 1.0], constraints, options=QUIET)
    assert np.all(path.steps[-1].u == 0.0) and path.steps[-1].newton_iterations == 0
    assert np.linalg.norm(constraints.T.T @ path.steps[-1].out_of_balance.ravel()) <= 1e-12


def test_zero_load_is_the_trivial_equilibrium():
    model = SpringNetwork(*octasphere(2))
    constraints, load, _ = pull_problem(model, force=0.0)
    path = solve_load_steps(model, load, [0.0, 0.5, 1.0], constraints, options=QUIET)
    for state in path.steps:
        assert np.all(state.u == 0.0) and state.newton_iterations == 0
        assert np.all(np.isfinite(state.out_of_balance))


def test_no_equilibrium_raises_with_last_converged_state():
    """Saturating springs carry at most k l0: a larger pull has no equilibrium."""
    model = SpringNetwork(*octasphere(1), law="saturating")
    constraints, load, _ = pull_problem(model, force=1.0)
    factors = np.linspace(0.0, 5.0, 6)
    options = NewtonOptions(max_cuts=4)
    with pytest.raises(ConvergenceError) as info:
        solve_load_steps(model, load, factors, constraints, options=options)
    err = info.value
    assert isinstance(err, RuntimeError)
    last = err.path.steps[-1]
    assert last.load_factor < err.load_factor <= factors[-1]
    for state in err.path.steps:
        assert np.all(np.isfinite(state.u)) and np.all(np.isfinite(state.out_of_balance))
    # the last converged state is an equilibrium of its own load
    free = constraints.T.T @ last.out_of_balance.ravel()
    assert np.linalg.norm(free) <= 1e-8 * np.linalg.norm(constraints.T.T @ last.external_force.ravel())


@pytest.mark.parametrize("kwargs, field", [({"residual_tol": 0.0}, "residual_tol"),
                                           ({"max_iterations": 0}, "max_iterations"),
                                           ({"max_cuts": -1}, "max_cuts"),
                                           ({"growth": 0.5}, "growth")])
def test_bad_options(kwargs, field):
    with pytest.raises(ValueError, match=field):
        NewtonOptions(**kwargs)


def test_bad_load_factors():
    model = SpringNetwork(*octasphere(1))
    constraints, load, _ = pull_problem(model, force=0.1)
    with pytest.raises(ValueError, match="load_factors"):
        solve_load_steps(model, load, [0.0, 0.5, 0.5], constraints, options=QUIET)
    with pytest.raises(ValueError, match="load_factors"):
        solve_load_steps(model, load, [0.0], constraints, options=QUIET)


def test_reduced_solver_matches_dense_solve_with_ties_and_volume_term():
    rng = np.random.default_rng(1)
    model = SpringNetwork(*octasphere(1))
    u = 0.05 * rng.standard_normal(model.x0.shape)
    constraints, _, _ = pull_problem(model, force=1.0)
    n = len(model.x0)
    tied = LinearConstraints.from_dofs(3 * n, fixed=constraints.T.shape[0] - 1 - np.arange(4),
                                       tied=[[0, 3, 6], ([1, 4], [1.0, -1.0])])
    K = model.tangent(u)
    T = tied.T.toarray()
    r = rng.standard_normal(3 * n)
    expected = T @ np.linalg.solve(T.T @ K.toarray() @ T, T.T @ r)
    np.testing.assert_allclose(K.solver(transform=tied.T)(r), expected, rtol=1e-9,
                               atol=1e-9 * np.abs(expected).max())


class DoubleWell:
    """One node, Π = k/2 (x² + z²) + y⁴/4 − y²/2: y = 0 is a saddle, y = ±1 are the minima."""

    k = 1.0
    vertices = np.zeros((1, 3))

    def energy(self, u):
        x, y, z = u[0]
        return {"total": 0.5 * self.k * (x * x + z * z) + 0.25 * y**4 - 0.5 * y * y}

    def internal_force(self, u):
        x, y, z = u[0]
        return np.array([[self.k * x, y**3 - y, self.k * z]])

    def tangent(self, u):
        y = u[0, 1]
        return ShellTangent(sp.diags([self.k, 3 * y * y - 1, self.k]).tocsr(), 0.0, np.zeros(3))


def test_newton_leaves_a_saddle_for_a_stable_state():
    """Started at y = 1e-3, plain Newton would jump to the saddle y ≈ -2e-9 (K_yy < 0 there, the
    step raises Π); the search along the negative-curvature direction reaches the minimum y = 1."""
    model = DoubleWell()
    path = solve_load_steps(model, lambda lam: np.zeros(3), [0.0, 1.0], LinearConstraints.from_dofs(3),
                            u0=np.array([0.0, 1e-3, 0.0]), options=QUIET)
    np.testing.assert_allclose(path.steps[-1].u, [[0.0, 1.0, 0.0]], atol=1e-8)
    assert model.energy(path.steps[-1].u)["total"] == pytest.approx(-0.25)
