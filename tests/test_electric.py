"""Electric solver (16), membrane fields (35)-(36) and tractions (10), (7)₂ against Appendix B.

Thresholds come from docs/validation/results/ellipsoid.md (one-eighth model, exact boundary data,
membrane_h = 0.5 µm, curvaturesafety 2): p = 2 gives relative L² errors 3.94e-7 (potential over
the domain, the paper's metric), 1.26e-4 (potential in the near field), 5.18e-4 (transmembrane
potential) and 2.46e-2 (traction) and a half-force error of 1.0e-3; p = 3 gives 4.99e-8, 8.90e-6,
5.86e-5, 5.24e-3 and 4.2e-5. The tests allow 25 % above these values: the meshes are
deterministic, so the margin only absorbs round-off and the CG tolerance, while a loss of a
fraction of an order of convergence is caught.
"""
import math

import numpy as np
import pytest

from rbc_ngs.electric import (evaluate, half_cell_force, membrane_points, membrane_quadrature,
                              nodal_loads, outward_normal, solve_potential, vertex_values)
from rbc_ngs.electric.analytic import CoatedEllipsoid
from rbc_ngs.experiments.ellipsoid import (PAPER_FIELD, PAPER_SEMI_AXES, Settings,
                                          analytic_potential_cf, simulate)
from rbc_ngs.geometry import ellipsoid_domain, membrane_surface
from rbc_ngs.params import ElectricalParameters

AXES = np.array(PAPER_SEMI_AXES)


def solve(**options):
    return simulate(Settings(**options))


@pytest.fixture(scope="module")
def coarse():
    """p = 2 one-eighth model with the exact potential on the outer faces."""
    return solve(order=2, membrane_h=0.5e-6, curvature_safety=2.0, bc="exact")


@pytest.fixture(scope="module")
def full():
    """p = 2 full model (split at x = 0), exact boundary data as in `coarse`."""
    return solve(order=2, membrane_h=0.5e-6, curvature_safety=2.0, bc="exact", symmetric=False)


@pytest.mark.parametrize("order, potential, near, jump, traction, force", [
    (2, 3.94e-7, 1.26e-4, 5.18e-4, 2.46e-2, 1.0e-3),
    (3, 4.99e-8, 8.90e-6, 5.86e-5, 5.24e-3, 4.2e-5)])
def test_numerical_matches_analytic(order, potential, near, jump, traction, force, coarse):
    result = coarse if order == 2 else solve(order=3, membrane_h=0.5e-6, curvature_safety=2.0,
                                             bc="exact")
    # the paper's domain-wide metric, and the two that see the cell: Ψ within twice the
    # semi-axes and the transmembrane potential [Ψ] over Γ (h-rates 2.8 / 2.4 at p = 2)
    assert result.data["error_potential_l2"] < 1.25 * potential
    assert result.data["error_potential_near_l2"] < 1.25 * near
    assert result.data["error_jump_l2"] < 1.25 * jump
    assert result.data["error_traction_l2"] < 1.25 * traction
    assert abs(result.data["half_force_relative_error"]) < 1.25 * force
    # §4.1: E_n from eq. (36) beats the direct −∇Ψ·n
    assert result.data["error_traction_l2_direct_En"] > 2.0 * result.data["error_traction_l2"]


def test_appendix_b_half_force_is_230_pN():
    """This package's Appendix B evaluation; the paper's §5.1 number, 231 pN, is COMSOL's."""
    exact = CoatedEllipsoid(AXES, PAPER_FIELD, ElectricalParameters())
    assert abs(exact.half_force()[0] - 230e-12) < 1e-12


@pytest.mark.parametrize("model", ["coarse", "full"])
def test_nodal_loads_of_the_half_sum_to_the_half_cell_force(model, request):
    """q_i = ∫ f λ_i dA with Σ λ_i = 1: the loads of the half's faces add up to the reported
    resultant to round-off (one-eighth model: 4 × the octant's x sum)."""
    result = request.getfixturevalue(model)
    domain, traction = result.domain, result.fields.traction()
    order = 2 * domain.order + 2                        # the rule of the reported force
    q = nodal_loads(traction, domain.mesh, faces=domain.positive_faces, order=order).sum(axis=0)
    force = result.data["half_force_vector_N"]
    if domain.symmetric:
        assert 4.0 * q[0] == pytest.approx(force[0], rel=1e-9)
    else:
        assert np.allclose(q, force, rtol=0, atol=1e-9 * force[0])
        # all faces: the two halves' resultants cancel to the discretisation (cf. the transverse
        # components, measured 1.1e-4 of the half force)
        total = nodal_loads(traction, domain.mesh, order=order).sum(axis=0)
        assert np.abs(total).max() < 1e-3 * force[0]


def test_nodal_loads_are_ngsolve_s_p1_load_vector(coarse):
    """The vectorised quadrature against NGSolve's own assembly of ∫ f·e_k v ds with the P1
    (vertex) functions of the membrane and the same integration rule: equal to round-off."""
    from ngsolve import H1, TRIG, IntegrationRule, LinearForm, ds

    mesh, traction = coarse.domain.mesh, coarse.fields.traction()
    surface = membrane_surface(mesh)
    q = nodal_loads(traction, mesh, surface, order=6)
    fes = H1(mesh, order=1, definedon=mesh.Boundaries("membrane"))   # dof i = vertex i
    v = fes.TestFunction()
    rule = {TRIG: IntegrationRule(TRIG, 6)}
    for k in range(3):
        f = LinearForm(fes)
        f += 1e12 * traction[k] * v * ds("membrane", intrules=rule)   # µm² → m², scaled to pN
        f.Assemble()
        reference = 1e-24 * f.vec.FV().NumPy()[surface.vertex_numbers]
        assert np.allclose(q[:, k], reference, rtol=0, atol=1e-10 * np.abs(q).max())


def test_traction_values_are_the_traction_cf_at_the_points(coarse):
    """MembraneFields.traction_values (the fields evaluated once, eq. (10) on their values) is
    the CoefficientFunction of traction() at the same points, to round-off, and membrane_sample
    takes either."""
    from rbc_ngs.electric.fields import _membrane_rule, membrane_sample

    mesh, fields = coarse.domain.mesh, coarse.fields
    mips = _membrane_rule(mesh, 6)[0]
    reference = evaluate(fields.traction(), mips)
    assert np.abs(fields.traction_values(mips) - reference).max() <= 1e-13 * np.abs(reference).max()
    from_cf, from_values = (membrane_sample(t, mesh, 6)
                            for t in (fields.traction(), fields.traction_values))
    assert np.allclose(from_cf.resultant(), from_values.resultant(), rtol=1e-13, atol=0)


def test_half_cell_force_follows_the_faces_not_the_coordinates(full):
    """A rigid shift of the mesh across x = 0 (0.3 µm, more than the elements next to the plane)
    leaves the half — a set of faces — unchanged: the resultant of a uniform density f = e_x
    (N/m²) is the area of the half membrane before and after (a split by the current x would
    gain or lose the elements that crossed the plane)."""
    from ngsolve import CF, GridFunction, VectorH1

    domain, exact = full.domain, full.exact
    uniform = CF((1.0, 0.0, 0.0))
    before = half_cell_force(uniform, domain)
    shift = GridFunction(VectorH1(domain.mesh, order=1))
    shift.Set(CF((0.3, 0.0, 0.0)))
    domain.mesh.SetDeformation(shift)
    try:
        after = half_cell_force(uniform, domain)
        _, points, _ = membrane_quadrature(domain.mesh, 2)
        assert points[:, 0].min() > -AXES[0] + 0.29e-6        # the mesh did move
    finally:
        domain.mesh.UnsetDeformation()
    assert np.allclose(after, before, rtol=0, atol=1e-12 * before[0])
    # half the ellipsoid's area |Γ| = 4πabc/⟨p⟩ (Appendix B), to the p = 2 geometry error
    assert before[0] == pytest.approx(0.5 * 4 * np.pi * AXES.prod() / exact.mean_support,
                                      rel=1e-3)


def test_outward_normal(coarse):
    mesh = coarse.domain.mesh
    mips, points, _ = membrane_quadrature(mesh, 4)
    n = evaluate(outward_normal(mesh), mips)
    exact = CoatedEllipsoid(AXES, PAPER_FIELD, ElectricalParameters()).outward_normal(points)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.min((n * exact).sum(axis=1)) > 0.99       # p = 2 geometry: normals agree to ~1e-2
    # and with the geometric orientation of the membrane triangulation (independent of netgen's)
    surface = membrane_surface(mesh)
    tri = surface.vertices[surface.triangles]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    at_centroids = evaluate(outward_normal(mesh), membrane_points(mesh, tri.mean(axis=1)))
    assert np.all((normals * at_centroids).sum(axis=1) > 0)


@pytest.mark.parametrize("medium_first", [False, True])
def test_orientation_follows_the_regions_not_the_face(medium_first):
    """Glued the other way round, netgen's membrane face has domin = medium and its normal points
    into the cell; membrane_surface and outward_normal must still point out of the cell."""
    from netgen.occ import Box, Glue, OCCGeometry, Pnt, Sphere
    from ngsolve import Mesh, specialcf

    cell = Sphere(Pnt(0, 0, 0), 1.0)
    cell.mat("cell")
    cell.faces.name = "membrane"
    medium = Box(Pnt(-3, -3, -3), Pnt(3, 3, 3)) - cell
    medium.mat("medium")
    mesh = Mesh(OCCGeometry(Glue([medium, cell] if medium_first else [cell, medium]))
                .GenerateMesh(maxh=1.0))
    mesh.Curve(2)
    mips, points, _ = membrane_quadrature(mesh, 2)
    raw = np.sign((evaluate(specialcf.normal(3), mips) * points).sum(axis=1))
    assert np.all(raw == (-1.0 if medium_first else 1.0))  # the case this test is about
    assert np.all((evaluate(outward_normal(mesh), mips) * points).sum(axis=1) > 0)
    surface = membrane_surface(mesh)
    tri = surface.vertices[surface.triangles]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all((normals * tri.mean(axis=1)).sum(axis=1) > 0)


def test_symmetric_and_full_models_agree(coarse, full):
    """The one-eighth model (symmetry conditions) and the full box agree to within their
    discretisation errors (different meshes): each half force is within 9.3e-4 of the analytic one
    at p = 2, so they agree within 2e-3 (measured 6.4e-5)."""
    sym, whole = coarse, full
    assert full.data["half_force_x_N"] == pytest.approx(coarse.data["half_force_x_N"], rel=2e-3)
    # transverse components vanish by symmetry, here only to the discretisation (measured 1.1e-4)
    assert abs(full.data["half_force_vector_N"][1:]).max() < 1e-3 * full.data["half_force_x_N"]
    # traction at points spread over the octant: the largest pointwise error of either model at
    # these points is 3.5e-2 of the peak traction (measured), so they agree within 7e-2
    rng = np.random.default_rng(1)
    t, p = rng.uniform(0.05, 0.95 * np.pi / 2, (2, 300))
    points = AXES * np.stack([np.cos(t), np.sin(t) * np.cos(p), np.sin(t) * np.sin(p)], axis=1)
    values = [evaluate(o.fields.traction(), membrane_points(o.domain.mesh, points))
              for o in (sym, whole)]
    assert np.abs(values[0] - values[1]).max() < 7e-2 * np.abs(values[0]).max()
    # the full solution is antisymmetric about x = 0, Ψ(−x) = −Ψ(x), to the discretisation error
    # of a mesh that is not mirror-symmetric (measured 5.5e-5 of max |Ψ| in the cell)
    psi, mesh = whole.solution.psi_cell, whole.domain.mesh
    inside = 0.5 * points / 1e-6
    plus = np.asarray(psi(mesh(inside[:, 0], inside[:, 1], inside[:, 2])))
    minus = np.asarray(psi(mesh(-inside[:, 0], inside[:, 1], inside[:, 2])))
    assert np.abs(plus + minus).max() < 5e-4 * np.abs(plus).max()


def test_vertex_values_and_point_evaluation(coarse):
    objects = coarse
    mesh, traction, exact = objects.domain.mesh, objects.fields.traction(), objects.exact
    surface = membrane_surface(mesh)
    at_vertices = vertex_values(traction, mesh, surface)
    reference = exact.traction(surface.vertices)
    assert at_vertices.shape == (len(surface.vertices), 3)
    # vertex averages of the element-wise traction: measured 4.3e-2 at p = 2, the same order as
    # the L² error 2.5e-2 (vertices weigh the strongly curved tips more). The ellipsoid solid with
    # its poles off the cut planes (geometry.ellipsoid_solid) meshes the tips more coarsely than
    # the former OCC ellipsoid, whose octant could not be meshed for some shapes: 3.3e-2 and
    # 2.1e-2 there.
    assert np.linalg.norm(at_vertices - reference) < 5e-2 * np.linalg.norm(reference)
    # points on the true ellipsoid are located on the curved mesh surface (~ geometry error)
    mips = membrane_points(mesh, surface.vertices)
    from ngsolve import CF, x, y, z
    assert np.abs(evaluate(CF((x, y, z)), mips) * 1e-6 - surface.vertices).max() < 1e-12
    # the jump equals (A.25) at the vertices to the discretisation error (L² 5.0e-4 at p = 2,
    # maximum at the vertices measured 2.5e-3)
    jump = vertex_values(objects.fields.jump, mesh, surface)
    assert np.abs(jump - exact.jump(surface.vertices)).max() < 4e-3 * np.abs(jump).max()


def test_point_location_follows_a_mesh_deformation(coarse):
    from ngsolve import CF, GridFunction, VectorH1, x, y, z

    mesh = coarse.domain.mesh
    surface = membrane_surface(mesh)
    stretch = GridFunction(VectorH1(mesh, order=1))
    stretch.Set(CF((0.1 * x, 0.0, 0.0)))       # x → 1.1 x: moves the tips by 0.7 µm
    mesh.SetDeformation(stretch)
    try:
        moved = surface.vertices * np.array([1.1, 1.0, 1.0])
        located = evaluate(CF((x, y, z)), membrane_points(mesh, moved)) * 1e-6
        # the P1 projection of 0.1 x on the curved mesh is exact to ~3e-10 m at the vertices
        assert np.abs(located - moved).max() < 1e-9
    finally:
        mesh.UnsetDeformation()


def test_evaluate_complex_fields_on_a_deformed_order_3_mesh_at_many_points():
    # NGSolve evaluates a complex CF point by point on a 1000-byte heap, which the element map of
    # a mesh deformed at order 3 (a remeshed membrane) overflowed at one point; `evaluate` must
    # give the values at any number of points (here ~5000 points of 8 values: 40 times the
    # bytes of NGSolve's 1000-byte heap, and more than its 50 kB heap of a real evaluation)
    from netgen.csg import unit_cube
    from ngsolve import (CF, H1, TET, VOL, GridFunction, Grad, IntegrationRule, Mesh, VectorH1,
                         x, y, z)

    mesh = Mesh(unit_cube.GenerateMesh(maxh=0.3))
    deformation = GridFunction(VectorH1(mesh, order=3))
    deformation.Set(CF((0.01 * y * y * z, 0.01 * x * x, 0.02 * x * y * z)))
    mesh.SetDeformation(deformation)
    try:
        u = GridFunction(H1(mesh, order=3, complex=True))
        u.Set(2 * x + 1j * (y - z))       # linear in the deformed coordinates: exact in H1(3)
        mips = mesh.MapToAllElements(IntegrationRule(TET, 6), VOL)
        assert len(mips) > 4000
        values = evaluate(CF((u, Grad(u))), mips)
        xyz = evaluate(CF((x, y, z)), mips)
        assert values.shape == (len(mips), 4) and np.iscomplexobj(values)
        one = np.ones(len(mips))
        expected = np.column_stack([2 * xyz[:, 0] + 1j * (xyz[:, 1] - xyz[:, 2]), 2 * one,
                                    1j * one, -1j * one])
        assert np.abs(values - expected).max() < 1e-9
        assert evaluate(u, mips[:1]).shape == (1,)          # a scalar: shape (n,)
    finally:
        mesh.UnsetDeformation()


def test_cg_matches_direct_and_preconditioner_scales():
    params = ElectricalParameters(electrode_capacitance=math.inf)
    domain = ellipsoid_domain(AXES, symmetric=True, order=2, membrane_h=0.5e-6)
    V = {"electrode_1": 1.0, "electrode_2": -1.0}
    direct = solve_potential(domain, params, V, solver="direct")
    cg = solve_potential(domain, params, V, solver="cg", tol=1e-12)
    diff = direct.gfu.vec.CreateVector()
    diff.data = direct.gfu.vec - cg.gfu.vec
    assert diff.Norm() < 1e-8 * direct.gfu.vec.Norm()
    # uniform refinement: ~7× the dofs, the two-level Schwarz iteration count barely grows
    domain.mesh.Refine()
    domain.mesh.Curve(2)
    refined = solve_potential(domain, params, V, solver="cg", tol=1e-12)
    assert refined.ndof > 6 * cg.ndof
    assert refined.iterations <= 1.3 * cg.iterations


def test_robin_electrodes_carry_the_ohmic_current():
    """Finite Y_e (eq. 15): potential drop Δ = J/Y_e at each electrode, J = σ2* E in the bulk."""
    params = ElectricalParameters()
    domain = ellipsoid_domain(np.array([1.0, 1.0, 1.0]) * 1e-6, symmetric=True, order=2,
                              membrane_h=0.5e-6, box_factor=20)
    h = domain.half_lengths[0]
    solution = solve_potential(domain, params, {"electrode_1": 1.0, "electrode_2": -1.0})
    mesh = solution.domain.mesh
    # far from the (small) cell the field is uniform: Ψ = −E x with 2 = E·2h + 2 σ* E / Y_e
    sigma, ye = params.sigma_star_medium, params.electrode_admittance
    field = 2.0 / (2.0 * h + 2.0 * sigma / ye)
    point = np.array([0.9 * h, 0.9 * h, 0.9 * h]) / 1e-6
    value = complex(solution.psi_medium(mesh(*point)))
    assert value == pytest.approx(-field * 0.9 * h, rel=2e-3)


def test_exact_boundary_potential_cf():
    exact = CoatedEllipsoid(AXES, PAPER_FIELD, ElectricalParameters())
    domain = ellipsoid_domain(AXES, symmetric=True, order=2, membrane_h=1e-6)
    from rbc_ngs.electric import si_coordinates
    cf = analytic_potential_cf(exact, si_coordinates(domain))
    h = domain.half_lengths
    rng = np.random.default_rng(2)
    points = rng.uniform(0.0, 1.0, (60, 3)) * h     # anywhere with ξ > max a², and on the box:
    face = rng.integers(0, 3, 30)
    points[np.arange(30), face] = h[face]
    points = points[(points**2).sum(axis=1) > 4 * AXES.max() ** 2]
    mesh = domain.mesh
    values = np.asarray(cf(mesh(*(points / 1e-6).T)))[:, 0]
    assert np.allclose(values, exact.potential(points), rtol=1e-13, atol=0)


@pytest.mark.parametrize("make, field", [
    (lambda: ElectricalParameters(sigma_cell=-0.1), "sigma_cell"),
    (lambda: ElectricalParameters(frequency=0.0), "frequency"),
    (lambda: ellipsoid_domain((7e-6, 0.0, 1e-6)), "semi_axes"),
    (lambda: solve(semi_axes=(7e-6, 2e-6, -1e-6)), "semi_axes"),
    (lambda: solve(bc="dirichlet"), "bc"),
])
def test_bad_inputs_raise_value_error_naming_the_field(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def test_unknown_region_names_raise(coarse):
    objects = coarse
    domain, params = objects.domain, objects.solution.params
    with pytest.raises(ValueError, match="electrode_3"):
        solve_potential(domain, params, {"electrode_3": 1.0})
    with pytest.raises(ValueError, match="cytoplasm"):
        membrane_quadrature(domain.mesh, 2, bcname="cytoplasm")
    with pytest.raises(ValueError, match="side"):
        objects.fields.field("inside")
    with pytest.raises(ValueError, match="admittance"):
        solve_potential(domain, params, {"electrode_1": 1.0, "electrode_2": 0.0},
                        admittance=-1.0)


@pytest.mark.slow
def test_fine_preset_meets_the_section_5_1_accuracy():
    """Acceptance (issue 2): at the `fine` preset with the analytic potential on the outer faces
    (the discretisation error alone), half force within 0.1 % of Appendix B, traction error
    ≤ 2e-4 and potential error ≤ 1e-5 (docs/validation/results/ellipsoid.md: 9.3e-5, 1.4e-8)."""
    from rbc_ngs.experiments.ellipsoid import RESOLUTIONS

    r = solve(bc="exact", **RESOLUTIONS["fine"])
    assert r.data["error_traction_l2"] <= 2e-4 and r.data["error_potential_l2"] <= 1e-5
    force, exact = np.asarray(r.data["half_force_vector_N"]), np.asarray(r.data["analytic_half_force_vector_N"])
    assert np.linalg.norm(force - exact) <= 1e-3 * np.linalg.norm(exact)
