"""The coupled tangent of the continuation (rbc_ngs.coupling.stability) from an Arnoldi run of
the preconditioned tangent I − K⁻¹L: dense checks of its pieces."""
import numpy as np
import pytest

from rbc_ngs.coupling.stability import arnoldi, projected_tangent


def test_a_full_arnoldi_space_gives_the_coupled_tangent_and_its_inertia():
    rng = np.random.default_rng(3)
    n = 8
    Q = np.linalg.qr(rng.standard_normal((n, n)))[0]
    K = Q @ np.diag([-0.5, 0.2, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0]) @ Q.T  # indefinite
    L = 0.8 * rng.standard_normal((n, n))                                # not symmetric
    A = np.eye(n) - np.linalg.solve(K, L)
    V, H = arnoldi(lambda v: A @ v, rng.standard_normal(n), n)
    np.testing.assert_allclose(V.T @ V, np.eye(n), atol=1e-12)
    np.testing.assert_allclose(V.T @ A @ V, H, atol=1e-10)
    J = projected_tangent(K, V, H)
    np.testing.assert_allclose(J, K - L, atol=1e-10)
    # det(K − L) = det K · det H: the parity rule of the stability benchmark
    assert np.sign(np.linalg.det(J)) == np.sign(np.linalg.det(K) * np.linalg.det(H))


def test_an_invariant_krylov_space_stops_the_arnoldi_run():
    A = np.diag([1.0, 2.0, 3.0, 4.0])
    V, H = arnoldi(lambda v: A @ v, np.array([1.0, 1.0, 0.0, 0.0]), 4)
    assert V.shape == (4, 2)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(H).real), [1.0, 2.0], rtol=1e-12)


def test_one_arnoldi_run_gives_the_spaces_of_each_size():
    """stability.krylov_spaces: the (V, H) after 3 and 6 steps of one run are those of runs of
    3 and 6 steps (the doubling of the inertia count's space costs no restart)."""
    from rbc_ngs.coupling.stability import krylov_spaces

    rng = np.random.default_rng(5)
    A = rng.standard_normal((9, 9))
    b = rng.standard_normal(9)
    spaces = list(krylov_spaces(lambda v: A @ v, b, [3, 6]))
    assert [V.shape[1] for V, _ in spaces] == [3, 6]
    for (V, H), steps in zip(spaces, (3, 6)):
        W, G = arnoldi(lambda v: A @ v, b, steps)
        np.testing.assert_array_equal(V, W)
        np.testing.assert_array_equal(H, G)


def test_a_failed_runs_path_following_is_reported_in_one_sentence(monkeypatch):
    """rbc_ngs.experiments.electrodeform.critical: the continuation's finding (here a stand-in
    path with a limit point, and one without) in the words of the run's failure message."""
    from types import SimpleNamespace

    from rbc_ngs.coupling import arclength, stability
    from rbc_ngs.experiments.electrodeform import critical

    system = SimpleNamespace(size=1e-6, lam_ref=4.0)
    states = [arclength.PathState([0.0] * 3, lam, [0.0] * 4, 0.1) for lam in (0.5, 0.7, 0.6)]
    fold = arclength.Critical("limit point", 0.64, np.zeros(3), complex(-1e-9), np.ones(3),
                              (0.5, 0.7), (0, 1), 0, np.zeros(4))
    found = {"path": arclength.Path(states, [fold])}
    monkeypatch.setattr(stability, "follow", lambda *a, **k: (found["path"], system))
    problem = SimpleNamespace(describe_mode=lambda u, mode: "a polar mode")
    state = SimpleNamespace(voltage=1.4)
    sentence, numbers, end = critical.analyse(problem, state, 2.0, None)
    assert end is None  # the path did not reach Ψ_max
    assert sentence.startswith("path-following from Ψ = 1.4 V: a limit point at Ψ = 1.6 V")
    assert "between" not in sentence and "1.4142 and 1.6733 V" in sentence
    assert "0 → 1" in sentence and "-1e-09 N/m" in sentence and "a polar mode" in sentence
    assert sentence.endswith("no equilibrium beyond it nearby: the path turns back (to Ψ = "
                             "1.549 V)")
    assert numbers["voltage_V"] == 1.6 and numbers["inertia"] == [0, 1]
    found["path"] = arclength.Path(states, [])
    sentence, numbers, _ = critical.analyse(problem, state, 2.0, None)
    assert "does not change up to Ψ = 1.549 V" in sentence and numbers["kind"] is None



class CoupledStandIn:
    """In place of rbc_ngs.coupling.stability.CoupledPath: the pitchfork of test_arclength
    (u₁(1 − λ − u₂/2) + u₁³ = 0, u₂ = λ², a bifurcation at λ_c = √3 − 1) and u₃ = λ, dense,
    its accepted states the seeds (as the coupled path's shell equilibria are)."""

    size = 1.0

    def __init__(self, problem, state, lam_ref):
        from rbc_ngs.coupling.arclength import System

        self.lam_ref, self.seed, self.dense = lam_ref, state, System()
        self.dense.residual = lambda u, lam: np.array(
            [u[0] * (1 - lam - 0.5 * u[1]) + u[0] ** 3, u[1] - lam ** 2, u[2] - lam])
        self.dense.jacobian = lambda u, lam: np.array(
            [[1 - lam - 0.5 * u[1] + 3 * u[0] ** 2, -0.5 * u[0], 0.0], [0.0, 1.0, 0.0],
             [0.0, 0.0, 1.0]])
        self.dense.parameter_derivative = lambda u, lam: np.array([-u[0], -2 * lam, -1.0])

    def __getattr__(self, name):
        return getattr(self.dense, name)

    def accept(self, u, lam):
        from rbc_ngs.coupling.problem import State

        self.seed = State(float(np.sqrt(lam * self.lam_ref)), np.reshape(u, (1, 3)),
                          np.zeros((1, 3)))


def test_a_stopped_and_resumed_path_following_takes_the_same_path(monkeypatch, tmp_path):
    """A run's path-following checkpointed at every state (critical.PATH_CHECKPOINT: tangent,
    step length, branch, seed, critical points so far) and interrupted after the bifurcation
    continues, on the run's resume, the same path: the same states bit for bit, the same
    critical point, the same end at Ψ_max."""
    from types import SimpleNamespace

    from rbc_ngs.coupling import stability
    from rbc_ngs.coupling.problem import State
    from rbc_ngs.experiments.electrodeform import critical

    monkeypatch.setattr(stability, "CoupledPath", CoupledStandIn)
    monkeypatch.setattr(stability, "write_mode", lambda *a: None)
    monkeypatch.setattr(critical, "end_state", lambda problem, system, path: path.states[-1])
    problem = SimpleNamespace(describe_mode=lambda u, mode: "the mode",
                              _prepare_mesh=lambda u: None)
    start = State(0.2, np.array([[0.0, 0.04, 0.04]]), np.zeros((1, 3)))
    written, real = [], critical.write_path

    def write(out, first, state, seed, found, form):
        real(out, first, state, seed, found, form)
        written.append((state, len(found)))
        if out.name == "stopped" and len(written) == 9:
            raise KeyboardInterrupt  # a kill after the checkpoint of the 9th state

    monkeypatch.setattr(critical, "write_path", write)
    whole = critical.analyse(problem, start, 1.0, tmp_path)
    states = [s for s, _ in written]
    assert whole[1]["kind"] == "bifurcation" and whole[2].lam == 1.0
    assert abs(whole[1]["voltage_V"] ** 2 - (3 ** 0.5 - 1)) < 1e-4
    assert written[8][1] == 1 and states[8].branch == 1  # the 9th state is past the switch
    (tmp_path / "stopped").mkdir()
    written.clear()
    with pytest.raises(KeyboardInterrupt):
        critical.analyse(problem, start, 1.0, tmp_path / "stopped")
    written.clear()
    resumed = critical.analyse(problem, start, 1.0, tmp_path / "stopped")
    assert "resumed at" in resumed[0] and resumed[1] == whole[1]
    assert len(states) >= 12 and [s for s, _ in written] == states[9:]  # 3 or more resumed
    assert resumed[2] == whole[2]
    # a checkpoint from another converged step is not this path's
    other = State(0.3, start.u, start.load)
    assert critical.read_path(tmp_path / "stopped", other) is None


class LinearShell:
    """A stand-in ElectroDeformation at its unloaded state (G(x) = 0): the shell tangent K = I
    and the load stiffness L = I − A, so that the coupled tangent K − L is the given A; the
    rigid motions held by the 3-2-1 constraints (node 0: x, y, z; node 1: y, z; node 2: z)."""

    cell_size = 1.0

    def __init__(self, points, A):
        from types import SimpleNamespace

        from rbc_ngs.mechanics.newton import LinearConstraints

        n = 3 * len(points)
        self.settings = SimpleNamespace(electrostatic_tension=False)
        self.surface = SimpleNamespace(vertices=points)
        self.constraints = LinearConstraints.from_dofs(n, fixed=[0, 1, 2, 4, 5, 8])
        T = self.constraints.T
        K = np.eye(n)
        reduced = T.T @ (T.T @ K).T
        tangent = SimpleNamespace(toarray=lambda: K, solver=lambda transform: (
            lambda b: T @ np.linalg.solve(reduced, T.T @ b)))
        self.model = SimpleNamespace(tangent=lambda g: tangent)
        self.L = K - A

    def fixed_point_map(self, seed, voltage):
        return (lambda x: np.zeros_like(x)), {"electric": (np.zeros_like(self.surface.vertices),)}

    def map_derivative(self, voltage, mech):
        solve = self.model.tangent(None).solver(transform=self.constraints.T)
        return lambda x, g: (lambda v: solve(self.L @ v))


def test_the_inertia_counts_the_deformation_not_the_held_rigid_motions_nor_a_null_mode():
    """K − L with, on the deformation modes (orthogonal to the six rigid motions, zero at the
    held dofs), one known negative eigenvalue −1 and an exact null mode, and a field torque
    that makes the two rotations off the field axis unstable (−γ) while the rotation about it
    is a null mode: the count on the full Arnoldi space is 1 — the constrained matrix itself
    has two more negative eigenvalues, the nearly rigid motions of the held cell."""
    from rbc_ngs.coupling.stability import CoupledPath, deflated, rigid_motions

    rng = np.random.default_rng(7)
    points = rng.standard_normal((8, 3))
    n = points.size
    rigid = np.linalg.qr(rigid_motions(points - points.mean(axis=0)))[0]
    # the six rigid motions move every pair of points rigidly (to first order)
    i, j = np.triu_indices(len(points), 1)
    for r in rigid_motions(points).T:
        r = r.reshape(-1, 3)
        np.testing.assert_allclose(np.sum((points[i] - points[j]) * (r[i] - r[j]), axis=1), 0,
                                   atol=1e-12)
    held = np.zeros(n, dtype=bool)
    held[[0, 1, 2, 4, 5, 8]] = True
    # two deformation modes: orthogonal to the rigid motions and zero at the held dofs
    modes = np.linalg.svd(np.vstack([rigid.T, np.eye(n)[held]]))[2][12:14].T
    basis = np.linalg.qr(np.column_stack([rigid, modes, rng.standard_normal((n, n - 8))]))[0]
    gamma = 0.3
    spectrum = [0, 0, 0, 0, -gamma, -gamma, -1.0, 0.0] + list(np.linspace(1.0, 5.0, n - 8))
    A = basis @ np.diag(spectrum) @ basis.T
    A = A + 0.05 * basis[:, 8:] @ rng.standard_normal((n - 8, n - 8)) @ basis[:, 8:].T
    problem = LinearShell(points, A)
    T = problem.constraints.T
    raw = np.linalg.eigvals(T.T @ A @ T)
    assert np.sum(raw.real < 0) >= 2  # the held rotations count without the compression
    path = CoupledPath(problem, None, 1.0, krylov=n)
    u = np.full(n, 0.1)
    assert path.inertia(u, 1.0) == 1
    value, mode = path.mode(u, 1.0)
    assert abs(value) < 1e-10  # the null mode, not counted
    # the compression's spectrum: its part on the complement, and the shift on the rest
    Q = np.linalg.qr(rng.standard_normal((5, 2)))[0]
    B = np.diag([1.0, 2.0, 3.0, 4.0, 5.0])
    values = np.sort(np.linalg.eigvals(deflated(B, Q, 9.0)).real)
    np.testing.assert_allclose(values[-2:], 9.0)
    Z = np.linalg.svd(np.eye(5) - Q @ Q.T)[0][:, :3]
    np.testing.assert_allclose(values[:3], np.sort(np.linalg.eigvalsh(Z.T @ B @ Z)), atol=1e-12)


class NonlinearShell:
    """A stand-in ElectroDeformation for the residual form: internal forces K x + c x³
    (componentwise), electric loads Ψ² (f + B x) on the geometry x, held by the 3-2-1
    constraints."""

    cell_size = 1.0

    def __init__(self, points, seed=3):
        from types import SimpleNamespace

        import scipy.sparse as sp

        from rbc_ngs.mechanics.model import ShellTangent
        from rbc_ngs.mechanics.newton import LinearConstraints

        rng = np.random.default_rng(seed)
        n = points.size
        M = rng.standard_normal((n, n))
        K, self.B = 2 * np.eye(n) + 0.1 * (M + M.T), 0.3 * rng.standard_normal((n, n))
        self.f, c = rng.standard_normal(n), 0.5
        self.settings = SimpleNamespace(electrostatic_tension=False, tolerance=1e-9)
        self.surface = SimpleNamespace(vertices=points)
        self.constraints = LinearConstraints.from_dofs(n, fixed=[0, 1, 2, 4, 5, 8])
        self.model = SimpleNamespace(
            internal_force=lambda x: (K @ x.ravel() + c * x.ravel() ** 3).reshape(-1, 3),
            tangent=lambda x: ShellTangent(sp.csr_matrix(K + 3 * c * np.diag(
                np.ravel(x) ** 2)), 0.0, np.zeros(n)))

    def loads(self, x, voltage):
        return (voltage ** 2 * (self.f + self.B @ np.ravel(x))).reshape(-1, 3), None

    def electric_load(self, x, voltage, electric=None):
        return (self.loads(x, voltage) if electric is None else electric)[0]


def test_the_residual_form_vanishes_at_the_equilibrium_and_its_derivatives_are_its_own():
    """ResidualPath: R(x, λ) = S [q_int(x) − q_e(x; λ)] + (I − P) x is zero at an equilibrium
    of the constrained dofs (found by Newton on the plain residual), its tangent action and
    R_λ agree with central differences of R (the load stiffness by its forward difference,
    exact for these linear loads), and a displacement off the constrained space is no
    equilibrium."""
    from rbc_ngs.coupling.problem import State
    from rbc_ngs.coupling.stability import ResidualPath

    points = np.random.default_rng(1).standard_normal((4, 3))
    problem = NonlinearShell(points)
    T = problem.constraints.T
    path = ResidualPath(problem, State(0.0, np.zeros_like(points), np.zeros_like(points)), 1.0)
    lam = 0.7
    x = np.zeros(points.size)
    for _ in range(30):   # Newton on Tᵀ(q_int − q_e) = 0 over the constrained dofs
        r = T.T @ (problem.model.internal_force(x).ravel() - problem.electric_load(
            x, lam ** 0.5).ravel())
        J = T.T @ (problem.model.tangent(x).toarray() - lam * problem.B) @ T
        x = x - T @ np.linalg.solve(J, r)
    assert np.linalg.norm(path.residual(x, lam)) < 1e-12
    v = np.random.default_rng(2).standard_normal(x.size)
    apply, r_lam = path._linear(x + 0.1 * v, lam)
    h = 1e-6
    central = (path.residual(x + 0.1 * v + h * v, lam) - path.residual(x + 0.1 * v - h * v, lam))
    np.testing.assert_allclose(apply(v), central / (2 * h), rtol=1e-6, atol=1e-8)
    central = (path.residual(x + 0.1 * v, lam + h) - path.residual(x + 0.1 * v, lam - h))
    np.testing.assert_allclose(r_lam, central / (2 * h), rtol=1e-6, atol=1e-8)
    off = x + 1e-3 * (v - T @ ((T.T @ v) / np.asarray(T.T @ T @ np.ones(T.shape[1])).ravel()))
    assert np.linalg.norm(path.residual(off, lam)) > 1e-4


def test_where_the_fixed_point_form_stops_the_path_goes_on_by_the_residual_form(monkeypatch):
    """critical.analyse: a fixed-point path that stops (its shell under frozen loads has no
    equilibrium) after two converged states is continued by the residual form from the second,
    its seed the shell equilibrium accepted there; the finding names the switch."""
    from types import SimpleNamespace

    from rbc_ngs.coupling import arclength, stability
    from rbc_ngs.experiments.electrodeform import critical

    states = [arclength.PathState([0.0] * 3, lam, [0.0] * 4, 0.1) for lam in (0.5, 0.6, 0.8)]
    seeds = [SimpleNamespace(voltage=2 * s.lam ** 0.5) for s in states]
    calls = []

    def follow(problem, seed, voltage_max, *, resume, on_state, form, **options):
        calls.append((form, resume, seed))
        if form == "fixed-point":
            for s, accepted in zip(states[:2], seeds):
                on_state(s, accepted)
            raise arclength.StepFailure("no mechanical equilibrium")
        return arclength.Path(states, []), SimpleNamespace(size=1e-6, lam_ref=4.0)

    monkeypatch.setattr(stability, "follow", follow)
    state = SimpleNamespace(voltage=1.4)
    sentence, numbers, end = critical.analyse(SimpleNamespace(), state, 2.0, None)
    assert [c[0] for c in calls] == ["fixed-point", "residual"]
    assert calls[1][1] is states[1] and calls[1][2] is seeds[1]
    assert f"by the residual form from Ψ = {seeds[1].voltage:.4g} V" in sentence
    assert numbers["kind"] is None and end is None
