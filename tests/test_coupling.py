"""Coupling building blocks (paper §4.3): mesh motion, nodal loads (42), fixed point, potential steps."""
import math

import numpy as np
import pytest
from ngsolve import BND

from rbc_ngs.coupling import (FixedPointError, MembraneTension, MeshMotion, MeshQualityError,
                              area_gradients, area_hessians, consistent_nodal_loads, continuation,
                              extrapolate, fixed_point, remesh, shape_quality, split_voltage,
                              tension_nodal_loads, voltage_schedule)
from rbc_ngs.coupling import _mean_ratio
from rbc_ngs.geometry import (CellShape, biconcave_profile, cell_surface, chamber_domain,
                              diameters, ellipsoid_domain, membrane_surface,
                              mirrored_chamber_domain)
from rbc_ngs.mechanics import ShellModel


def _rotation(seed=0):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


# ---------------------------------------------------------------------------------------------
# nodal loads, eq. (42)
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def cell():
    return cell_surface(maxh=1.0e-6)


def test_loads_of_linear_traction_integrate_exactly(cell):
    # f = f0 + G x is P1 on every triangle, so Σ_i q_i = ∫ f dA = Σ_e A_e (f0 + G x̄_e) exactly
    x, t = cell.vertices, cell.triangles
    f0 = np.array([1.0, -2.0, 0.5])
    G = np.random.default_rng(1).normal(size=(3, 3)) * 1e6
    q = consistent_nodal_loads(x, t, f0 + x @ G.T)
    p = x[t]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    exact = (area[:, None] * (f0 + p.mean(axis=1) @ G.T)).sum(axis=0)
    assert np.allclose(q.sum(axis=0), exact, rtol=1e-12, atol=0)
    # constant traction: total load = f0 × area
    assert np.allclose(consistent_nodal_loads(x, t, np.tile(f0, (len(x), 1))).sum(axis=0),
                       f0 * ShellModel(x, t).reference_area, rtol=1e-12, atol=0)


def test_loads_follow_rigid_motions(cell):
    x, t = cell.vertices, cell.triangles
    f = np.random.default_rng(2).normal(size=x.shape)
    R = _rotation(3)
    q = consistent_nodal_loads(x, t, f)
    q_moved = consistent_nodal_loads(x @ R.T + 1e-5, t, f @ R.T)
    assert np.allclose(q_moved, q @ R.T, rtol=0, atol=1e-12 * np.abs(q).max())


def test_loads_reject_mismatched_traction(cell):
    with pytest.raises(ValueError, match="traction"):
        consistent_nodal_loads(cell.vertices, cell.triangles, np.zeros((3, 3)))


def _areas(x, t):
    p = x[t]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def test_area_gradients_match_finite_differences(cell):
    x, t = cell.vertices, cell.triangles
    g = area_gradients(x, t)
    rng = np.random.default_rng(4)
    h = 1e-6 * 1e-6                                   # 1e-6 of the 1 µm elements
    for _ in range(5):
        dx = rng.normal(size=x.shape)
        exact = np.einsum("ekj,ekj->e", g, dx[t])
        central = (_areas(x + h * dx, t) - _areas(x - h * dx, t)) / (2 * h)
        # central differences: error O(h²) ~ 1e-12 of the derivative, round-off ~ 1e-10 here
        assert np.allclose(central, exact, rtol=0, atol=1e-8 * np.abs(exact).max())


def test_tension_loads_on_a_sphere_are_the_pressure_equivalent():
    """Uniform t on a triangulation inscribed in a sphere of radius R: A is homogeneous of degree
    2 in x, so Σ_i q_i·x_i/R = −2tA/R exactly (Laplace: the pressure −2t/R times the area). For a
    non-uniform normal virtual displacement g n, g = (x/R)², the virtual work Σ_i q_i·g_i n_i
    converges to the pressure's −(2t/R) ∫ g dA = −(2t/R) 4πR²/3 at second order in h (measured
    relative errors 2.5e-2 and 6.0e-3 at 252 and 1,008 triangles; 1.6e-3 at 4,050)."""
    R, t = 3e-6, -4.5e-4                      # N/m: −¼ C |[Ψ]|² for C = 10 mF/m², |[Ψ]| ≈ 0.42 V
    errors = []
    for maxh in (1.0e-6, 0.5e-6):
        sphere = cell_surface(CellShape("sphere", radius=R), maxh=maxh)
        x, tri = sphere.vertices, sphere.triangles
        x = R * x / np.linalg.norm(x, axis=1, keepdims=True)       # exactly on the sphere
        q = tension_nodal_loads(x, tri, np.full(len(tri), t))
        n = x / R
        assert np.einsum("ij,ij->", q, n) == pytest.approx(-2 * t * _areas(x, tri).sum() / R,
                                                           rel=1e-12)
        assert np.all(np.einsum("ij,ij->i", q, n) > 0)              # t < 0 pushes outward
        work = np.einsum("ij,ij->", q, (x[:, :1] / R) ** 2 * n)
        errors.append(abs(work / (-(2 * t / R) * 4 * np.pi * R**2 / 3) - 1))
    assert 1.8 < math.log2(errors[0] / errors[1]) < 2.2 and errors[1] < 1e-2


def test_tension_loads_are_invariant_under_rigid_motions(cell):
    x, t = cell.vertices, cell.triangles
    tension = np.random.default_rng(5).uniform(-1e-3, 0.0, len(t))
    q = tension_nodal_loads(x, t, tension)
    scale = np.abs(q).max()
    # each element's loads derive from its area, a rigid invariant: no net force, no net moment
    assert np.allclose(q.sum(axis=0), 0.0, rtol=0, atol=1e-12 * scale)
    assert np.allclose(np.cross(x, q).sum(axis=0), 0.0, rtol=0, atol=1e-12 * scale * 1e-5)
    R = _rotation(6)
    q_moved = tension_nodal_loads(x @ R.T + 2e-6, t, tension)
    assert np.allclose(q_moved, q @ R.T, rtol=0, atol=1e-12 * scale)
    with pytest.raises(ValueError, match="tension"):
        tension_nodal_loads(x, t, tension[:-1])


def test_area_hessians_match_finite_differences_of_the_gradients(cell):
    x, t = cell.vertices, cell.triangles
    H = area_hessians(x, t)
    assert np.allclose(H, H.transpose(0, 2, 1), rtol=0, atol=1e-15)
    rng = np.random.default_rng(7)
    h = 1e-6 * 1e-6                                   # 1e-6 of the 1 µm elements
    for _ in range(3):
        dx = rng.normal(size=x.shape)
        exact = np.einsum("eij,ej->ei", H, dx[t].reshape(-1, 9))
        central = ((area_gradients(x + h * dx, t) - area_gradients(x - h * dx, t))
                   / (2 * h)).reshape(-1, 9)
        # central differences: truncation O(h²) ~ 1e-12, round-off ~1e-10 (measured 1.1e-10)
        assert np.allclose(central, exact, rtol=0, atol=1e-8 * np.abs(exact).max())


def test_area_hessians_respect_rigid_motions(cell):
    """A(x) is invariant under rigid motions: its Hessian annihilates translations, maps the
    infinitesimal rotation ω × x to ω × ∂A/∂x (the gradient rotates along), and follows a finite
    rotation R as R H Rᵀ block by block."""
    x, t = cell.vertices, cell.triangles
    H, g = area_hessians(x, t), area_gradients(x, t)
    scale = np.abs(H).max()
    shift = np.tile([0.3, -1.0, 2.0], 3)
    assert np.allclose(H @ shift, 0.0, rtol=0, atol=1e-12 * scale)
    omega = np.array([0.2, 0.5, -1.0])
    spin = np.cross(omega, x[t]).reshape(-1, 9)
    assert np.allclose(np.einsum("eij,ej->ei", H, spin), np.cross(omega, g).reshape(-1, 9),
                       rtol=0, atol=1e-12 * scale * 1e-5)
    R = _rotation(8)
    blocks = np.kron(np.eye(3), R)
    assert np.allclose(area_hessians(x @ R.T + 2e-6, t), blocks @ H @ blocks.T, rtol=0,
                       atol=1e-12 * scale)


@pytest.fixture(scope="module")
def tense(cell):
    """The shell of the reference cell with a frozen tension of the size of eq. (5) at 2.5 V,
    negative and varying from element to element, at a displaced state."""
    model = ShellModel(cell.vertices, cell.triangles)
    rng = np.random.default_rng(9)
    tension = rng.uniform(-2e-4, -1e-5, len(cell.triangles))
    u = 2e-8 * rng.normal(size=cell.vertices.shape)
    return MembraneTension(model, cell.triangles, tension), u


def test_membrane_tension_energy_force_and_tangent_are_consistent(tense):
    """internal_force is the gradient of energy['total'] and the tangent (with its volume term)
    the derivative of internal_force: central differences along random directions."""
    wrapped, u = tense
    model = wrapped.model
    rng = np.random.default_rng(10)
    h = 1e-11  # m, 1e-5 of the elements: measured errors 1.5e-8 (energy), 4e-9 (force)
    f, K = wrapped.internal_force(u), wrapped.tangent(u)
    for _ in range(3):
        du = rng.normal(size=u.shape)
        de = (wrapped.energy(u + h * du)["total"] - wrapped.energy(u - h * du)["total"]) / (2 * h)
        assert de == pytest.approx(np.sum(f * du), rel=1e-7)
        df = (wrapped.internal_force(u + h * du) - wrapped.internal_force(u - h * du)) / (2 * h)
        Kdu = (K @ du.ravel()).reshape(-1, 3)
        assert np.allclose(df, Kdu, rtol=0, atol=1e-7 * np.abs(Kdu).max())
    # the tension's parts: energy Σ t (A − A0), force −q_t, stiffness Σ t ∂²A/∂x²
    assert wrapped.energy(np.zeros_like(u))["tension"] == 0.0
    e = wrapped.energy(u)
    assert e["total"] == pytest.approx(model.energy(u)["total"] + e["tension"], rel=1e-14)
    assert np.allclose(f, model.internal_force(u) - wrapped.loads(u), rtol=0, atol=0)
    x = wrapped.vertices + u
    assert np.allclose(wrapped.loads(u), tension_nodal_loads(x, wrapped.triangles,
                                                             wrapped.tension), rtol=0, atol=0)
    with pytest.raises(ValueError, match="tension"):
        MembraneTension(model, wrapped.triangles, wrapped.tension[:-1])


def test_membrane_tension_is_invariant_under_rigid_motions(tense):
    """E_t depends on the areas only: a rigid motion of the displaced state changes no energy, and
    its stiffness annihilates the translations (the shell's own tangent does as well)."""
    wrapped, u = tense
    x = wrapped.vertices + u
    R = _rotation(11)
    moved = (x - x.mean(axis=0)) @ R.T + x.mean(axis=0) + 1e-6 - wrapped.vertices
    assert wrapped.energy(moved)["tension"] == pytest.approx(wrapped.energy(u)["tension"],
                                                             rel=1e-12)
    stiffness = wrapped.tangent(u).sparse - wrapped.model.tangent(u).sparse
    shift = np.tile([1.0, -0.5, 0.25], len(x))
    assert np.abs(stiffness @ shift).max() <= 1e-12 * abs(stiffness).max()


def test_volume_area_diameters_of_reference_cell(cell):
    # geometry module: V ≈ 94.1 µm³, A ≈ 134.1 µm²; flat 1 µm facets lose ≈ 1.3 % of the area
    model = ShellModel(cell.vertices, cell.triangles)
    assert model.reference_volume == pytest.approx(94.1e-18, rel=2e-2)
    assert model.reference_area == pytest.approx(134.1e-12, rel=2e-2)
    axial, transverse, polar = diameters(cell.vertices, (1, 0, 0), (0, 0, 1))
    sag = 2 * (1.0e-6) ** 2 / (8 * 3.91e-6)  # vertices on 1 µm chords of the rim: two chord sags
    assert 7.82e-6 - sag <= min(axial, transverse) <= max(axial, transverse) <= 7.82e-6
    thickness = 2 * biconcave_profile(np.linspace(0, 3.91e-6, 2001)).max()  # eq. (58)
    assert thickness - sag <= polar <= thickness


# ---------------------------------------------------------------------------------------------
# mesh motion
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def motion():
    domain = chamber_domain(order=2, membrane_h=1.0e-6)
    surface = membrane_surface(domain.mesh)
    return MeshMotion(domain.mesh, surface.vertex_numbers), surface


def test_zero_displacement_keeps_the_mesh(motion):
    motion, surface = motion
    info = motion.apply(np.zeros_like(surface.vertices))
    assert info["quality"] == pytest.approx(1.0, abs=1e-12)


def test_affine_membrane_motion_is_reproduced_inside_the_cell():
    # on straight (order-1) tets P1 reproduces affine fields, and the membrane closes the cell:
    # inside, the extension is exact (on curved tets the mapped P1 basis is not affine)
    domain = chamber_domain(order=1, membrane_h=1.0e-6)
    surface = membrane_surface(domain.mesh)
    motion = MeshMotion(domain.mesh, surface.vertex_numbers, extension="harmonic")
    A = np.array([[0.10, 0.02, 0.0], [0.0, -0.05, 0.01], [0.0, 0.0, -0.02]])
    d = surface.vertices @ A.T
    info = motion.apply(d)
    assert info["quality"] > 0.5
    mesh = motion.mesh
    values = motion.deformation.vec.FV().NumPy().reshape(3, mesh.nv).T * motion.unit
    assert np.allclose(values[surface.vertex_numbers], d, rtol=0, atol=1e-18)
    els = mesh.ngmesh.Elements3D().NumPy()
    cell_material = 1 + mesh.GetMaterials().index("cell")
    inside = np.unique(np.asarray(els["nodes"])[np.asarray(els["index"]) == cell_material, :4] - 1)
    points = np.asarray(mesh.ngmesh.Coordinates())[inside] * motion.unit
    assert np.allclose(values[inside], points @ A.T, rtol=0, atol=1e-12 * np.abs(d).max())


def test_large_stretch_needs_the_stiffened_extension(motion):
    # the paper's 2.5 V shape: 7.8 → 14.1 µm along the field, → 4.6 µm across (scaled affinely)
    motion, surface = motion
    d = surface.vertices * np.array([0.8, -0.4, -0.06])
    assert motion.apply(d)["quality"] >= motion.min_quality
    harmonic = MeshMotion(motion.mesh, surface.vertex_numbers, extension="harmonic")
    with pytest.raises(MeshQualityError, match="harmonic extension"):
        harmonic.apply(d)


def test_rebase_extends_increments_from_the_current_configuration(motion):
    motion, surface = motion
    d = surface.vertices * np.array([0.8, -0.4, -0.06])
    one_shot = motion.apply(d)["quality"]
    incremental = MeshMotion(motion.mesh, surface.vertex_numbers)
    for k in (1, 2, 3, 4):
        quality = incremental.apply(d * k / 4)["quality"]
        incremental.rebase()
    deformation = incremental.deformation.vec.FV().NumPy().copy()
    # the same displacement again is a zero increment: the mesh does not move
    assert incremental.apply(d)["quality"] == quality
    assert np.array_equal(incremental.deformation.vec.FV().NumPy(), deformation)
    # measured on this mesh: 0.349 in four increments against 0.327 in one
    assert quality > one_shot
    motion.restore(incremental.state())
    assert np.array_equal(motion.deformation.vec.FV().NumPy(), deformation)
    assert motion.apply(d)["quality"] == quality
    motion.restore({"deformation": np.zeros((3, motion.mesh.nv)),
                    "displacement": np.zeros_like(d)})


def _quality_at_every_point(motion, reference):
    """min η of J_def J_ref⁻¹ over every quadrature point of every element (no affine shortcut);
    `reference`: the Jacobians of the reference configuration at the same points."""
    from ngsolve import TET, VOL, IntegrationRule, specialcf

    points = motion.mesh.MapToAllElements(IntegrationRule(TET, 2), VOL)
    J = np.asarray(specialcf.JacobianMatrix(3)(points)).reshape(-1, 3, 3)
    return _mean_ratio(J @ np.linalg.inv(reference)).min()


@pytest.mark.parametrize("chamber", ["netgen", "mirrored"])
def test_quality_of_the_affine_elements_from_their_vertices(chamber):
    # the quality evaluates Jacobians only on the curved elements (CAD-curved, or curved by a
    # deformation on the mirrored mesh); the affine ones from their vertices: the same minimum
    from ngsolve import TET, VOL, IntegrationRule, specialcf

    domain = (chamber_domain(order=2, membrane_h=1.0e-6) if chamber == "netgen"
              else mirrored_chamber_domain(order=2, membrane_h=1.0e-6, far_h=5e-6))
    surface = membrane_surface(domain.mesh)
    motion = MeshMotion(domain.mesh, surface.vertex_numbers, curvature=domain.curvature)
    assert 0 < len(motion._curved) < 0.5 * domain.mesh.ne
    points = motion.mesh.MapToAllElements(IntegrationRule(TET, 2), VOL)
    reference = np.asarray(specialcf.JacobianMatrix(3)(points)).reshape(-1, 3, 3)
    for d in (surface.vertices * np.array([0.3, -0.1, -0.05]),
              1e-7 * np.sin(surface.vertices / 1e-6)):
        quality = motion.apply(d)["quality"]
        assert quality < 1.0
        assert quality == pytest.approx(_quality_at_every_point(motion, reference), rel=1e-12)


def test_impossible_motion_raises(motion):
    motion, surface = motion
    with pytest.raises(MeshQualityError, match="below the threshold"):
        motion.apply(surface.vertices * np.array([2.0, 0.0, 0.0]))  # the cell crosses the electrodes
    assert motion.quality() == pytest.approx(1.0, abs=1e-12)  # the mesh is left undeformed


def _membrane_moments(mesh):
    """∫ 1, ∫ x², ∫ y z over the membrane of the (deformed) mesh."""
    from ngsolve import CoefficientFunction, Integrate, x, y, z

    membrane = mesh.Boundaries("membrane")
    return np.array([Integrate(f, mesh, BND, order=8, definedon=membrane)
                     for f in (CoefficientFunction(1.0), x * x, y * z)])


def test_remesh_keeps_the_curved_membrane(motion):
    # the remeshed mesh has no CAD geometry; its membrane must still be the moved order-p one
    motion, surface = motion
    d = surface.vertices * np.array([0.3, -0.15, -0.05]) + 1e-7 * np.sin(surface.vertices * 1e6)
    motion.apply(d)
    moved = _membrane_moments(motion.mesh)
    domain = chamber_domain(order=2, membrane_h=1.0e-6)  # the fixture's mesh, as a domain
    domain.mesh = motion.mesh
    new = remesh(domain, motion, maxh=5e-6)
    new_surface = membrane_surface(new.mesh)
    assert np.array_equal(new_surface.triangles, surface.triangles)
    assert np.allclose(new_surface.vertices, surface.vertices + d, rtol=0, atol=1e-15)
    new_motion = MeshMotion(new.mesh, new_surface.vertex_numbers, displacement=d,
                            curvature=new.curvature)
    assert new_motion.quality() == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(_membrane_moments(new.mesh), moved, rtol=1e-10, atol=0)
    new.mesh.UnsetDeformation()  # the straight (flat-faceted) membrane differs at O(h²)
    assert abs(_membrane_moments(new.mesh)[0] / moved[0] - 1) > 1e-3
    motion.restore({"deformation": np.zeros((3, motion.mesh.nv)),
                    "displacement": np.zeros_like(d)})


def _one_tetrahedron(scale_z: float):
    """A mesh of the regular unit tetrahedron, its z coordinates scaled by `scale_z`."""
    import netgen.meshing as nm
    from ngsolve import Mesh

    corners = [(0, 0, 0), (1, 0, 0), (0.5, math.sqrt(3) / 2, 0),
               (0.5, math.sqrt(3) / 6, math.sqrt(2 / 3))]
    mesh = nm.Mesh(dim=3)
    ids = [mesh.Add(nm.MeshPoint(nm.Pnt(x, y, z * scale_z))) for x, y, z in corners]
    mesh.Add(nm.FaceDescriptor(surfnr=1, domin=1, domout=0, bc=1))
    mesh.SetMaterial(1, "cell")
    for face in ((0, 2, 1), (0, 1, 3), (1, 2, 3), (2, 0, 3)):  # outward (netgen's orientation)
        mesh.Add(nm.Element2D(1, [ids[i] for i in face]))
    mesh.GenerateVolumeMesh()
    return Mesh(mesh)


def test_shape_quality_of_a_flattened_regular_tetrahedron():
    # the map from the regular tetrahedron is diag(1, 1, s): η = s / ((2 + s²)/3)^{3/2}
    for s in (1.0, 0.3, 0.05):
        mesh = _one_tetrahedron(s)
        assert mesh.ne == 1
        assert shape_quality(mesh) == pytest.approx(s / ((2 + s * s) / 3) ** 1.5, rel=1e-12)


def test_remesh_of_the_stretched_cell_is_valid():
    # the coarse default chamber at the converged 3.13 V shape (axial stretch 1.97; stored from
    # `rbc-ngs electrodeform --resolution coarse --voltage-max 4 --acceleration aitken`). Filled
    # by Delaunay, the remeshed cell had slivers spanning it from membrane to membrane (mean
    # ratio 0.001, curved elements inverted: −0.07, which the remesh now refuses); the advancing
    # front fill measured 0.0014–0.14 over four fills (its input carries the round-off of the
    # mesh motion), each valid
    from pathlib import Path

    u = np.load(Path(__file__).parent / "data" / "electrodeform_coarse_3.13V.npz")["u_m"]
    domain = mirrored_chamber_domain(membrane_h=1.0e-6, far_h=5e-6, order=2)
    surface = membrane_surface(domain.mesh)
    assert surface.vertices.shape == u.shape
    motion = MeshMotion(domain.mesh, surface.vertex_numbers, curvature=domain.curvature)
    for k in (1, 2, 3, 4):  # (in one increment the stiffened extension inverts the medium)
        motion.apply(u * k / 4)
        motion.rebase()
    new = remesh(domain, motion, maxh=5e-6)
    new_surface = membrane_surface(new.mesh)
    assert np.array_equal(new_surface.triangles, surface.triangles)
    assert np.allclose(new_surface.vertices, surface.vertices + u, rtol=0, atol=1e-15)
    assert shape_quality(new.mesh) > 0.0


def test_remesh_keeps_the_moved_medium_where_its_quality_allows():
    # the coarse chamber at the 3.13 V shape (as above): the stretch distorts the cell's interior
    # far more than the medium, so a remesh with keep_quality keeps the medium's moved
    # tetrahedra exactly and fills only the cell
    from pathlib import Path

    u = np.load(Path(__file__).parent / "data" / "electrodeform_coarse_3.13V.npz")["u_m"]
    domain = mirrored_chamber_domain(membrane_h=1.0e-6, far_h=5e-6, order=2)
    surface = membrane_surface(domain.mesh)
    motion = MeshMotion(domain.mesh, surface.vertex_numbers, curvature=domain.curvature)
    for k in (1, 2, 3, 4):
        motion.apply(u * k / 4)
        motion.rebase()
    quality = motion.element_quality()
    assert quality.min() == pytest.approx(motion.quality(), rel=1e-14)
    materials = np.array(domain.mesh.GetMaterials())

    def in_medium(mesh):
        return materials[np.asarray(mesh.ngmesh.Elements3D().NumPy()["index"]) - 1] != "cell"

    medium = in_medium(domain.mesh)
    assert quality[medium].min() > quality[~medium].min()

    def medium_tets(mesh, moved):
        tets = np.asarray(mesh.ngmesh.Elements3D().NumPy()["nodes"])[in_medium(mesh), :4] - 1
        rows = np.round(moved[tets].reshape(-1, 12), 12)
        return rows[np.lexsort(rows.T[::-1])]

    moved = np.asarray(domain.mesh.ngmesh.Coordinates()) + motion._vertex_values(
        motion.deformation).T
    new = remesh(domain, motion, maxh=5e-6, keep_quality=quality[medium].min())
    new_surface = membrane_surface(new.mesh)
    assert np.array_equal(new_surface.triangles, surface.triangles)
    assert np.allclose(new_surface.vertices, surface.vertices + u, rtol=0, atol=1e-15)
    assert shape_quality(new.mesh) > 0.0
    assert np.array_equal(medium_tets(new.mesh, np.asarray(new.mesh.ngmesh.Coordinates())),
                          medium_tets(domain.mesh, moved))
    # above the medium's worst quality the medium is filled anew
    refilled = remesh(domain, motion, maxh=5e-6, keep_quality=quality[medium].min() + 1e-3)
    assert refilled.mesh.ne != new.mesh.ne or not np.array_equal(
        medium_tets(refilled.mesh, np.asarray(refilled.mesh.ngmesh.Coordinates())),
        medium_tets(domain.mesh, moved))


def test_symmetry_planes_let_vertices_slip():
    # one-eighth model: a vertex on the plane x_c = 0 keeps x_c = 0 and moves in the plane
    # (the 3 × 2 × 1.5 µm ellipsoid's octant gets sliver tets at the poles: not used here)
    domain = ellipsoid_domain((7.05e-6, 2.32e-6, 1.22e-6), symmetric=True, order=2,
                              membrane_h=1e-6)
    mesh = domain.mesh
    surface = membrane_surface(mesh)
    motion = MeshMotion(mesh, surface.vertex_numbers)
    assert motion.apply(surface.vertices * np.array([0.15, -0.1, 0.1]))["quality"] > 0.9
    values = motion.deformation.vec.FV().NumPy().reshape(3, mesh.nv)
    points = np.asarray(mesh.ngmesh.Coordinates())
    vertices = {}
    for el in mesh.Elements(BND):
        vertices.setdefault(el.mat, set()).update(v.nr for v in el.vertices)
    fixed = vertices["insulated"] | vertices["electrode_2"] | set(surface.vertex_numbers)
    for c, plane in enumerate(("symmetry_x", "symmetry_y", "symmetry_z")):
        on_plane = sorted(vertices[plane])
        # (netgen's plane points carry round-off ~1e-16 µm)
        assert np.abs(points[on_plane, c]).max() < 1e-12
        assert np.abs(values[c, on_plane]).max() < 1e-12
        free = sorted(vertices[plane] - fixed)
        tangential = np.abs(values[[k for k in range(3) if k != c]][:, free])
        assert tangential.max() > 0.05  # µm: they slip (the old no-slip planes held them)


def test_mesh_motion_bad_input(motion):
    motion, surface = motion
    with pytest.raises(ValueError, match="displacement"):
        motion.apply(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="extension"):
        MeshMotion(motion.mesh, surface.vertex_numbers, extension="spline")


# ---------------------------------------------------------------------------------------------
# fixed point and potential steps
# ---------------------------------------------------------------------------------------------

def _toy_map(n=30, rho=0.9, seed=4):
    """G(x) = A x + b, A symmetric with spectrum in [0.1, rho]: a contraction of rate rho."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    A = Q @ np.diag(np.linspace(0.1, rho, n)) @ Q.T
    b = rng.normal(size=n) * 1e-2
    return (lambda x: A @ x + b), np.linalg.solve(np.eye(n) - A, b)


@pytest.mark.parametrize("acceleration", ["none", "aitken", "anderson"])
def test_fixed_point_reaches_the_fixed_point(acceleration):
    G, exact = _toy_map()
    reference = np.ones(30)
    result = fixed_point(G, np.zeros(30), reference, tol=1e-8, max_iterations=400,
                         acceleration=acceleration)
    # |G(x) − x| < tol |X| and |x − x*| ≤ |G(x) − x|/(1 − ρ) for a contraction of rate ρ = 0.9
    bound = 1e-8 * np.linalg.norm(reference - reference.mean() + result.solution) / (1 - 0.9)
    assert np.linalg.norm(result.solution - exact) <= bound
    assert result.changes[-1] < 1e-8 and len(result.changes) == result.iterations


def test_acceleration_reduces_iterations():
    G, _ = _toy_map()
    iterations = {a: fixed_point(G, np.zeros(30), np.ones(30), tol=1e-8, max_iterations=400,
                                 acceleration=a).iterations for a in ("none", "aitken", "anderson")}
    # spectrum in [0.1, 0.9]: plain iteration needs log(1e-8)/log(0.9) ≈ 170 steps; both
    # accelerations adapt to the spectrum (Aitken: one secant factor, Anderson: a Krylov-like space)
    assert max(iterations["aitken"], iterations["anderson"]) < iterations["none"] / 3


def test_fixed_point_failure_and_bad_acceleration():
    G, _ = _toy_map()
    with pytest.raises(FixedPointError, match="3 iterations"):
        fixed_point(G, np.zeros(30), np.ones(30), tol=1e-8, max_iterations=3)
    with pytest.raises(ValueError, match="acceleration"):
        fixed_point(G, np.zeros(30), np.ones(30), acceleration="magic")


def test_voltage_schedule_is_quadratic():
    v = voltage_schedule(2.5, 8)
    assert v[-1] == 2.5 and np.allclose(v, 2.5 * (np.arange(1, 9) / 8) ** 2, rtol=1e-15)
    for bad, field in [((-1.0, 8), "voltage_max"), ((2.5, 0), "steps"), ((2.5, 2.5), "steps"),
                       ((math.nan, 8), "voltage_max")]:
        with pytest.raises(ValueError, match=field):
            voltage_schedule(*bad)


class _State:
    def __init__(self, voltage):
        self.voltage = voltage


def test_continuation_splits_steps_that_fail():
    # a step "converges" only if its load increment Δ(Ψ²) is at most 0.3 V²
    def step(state, voltage):
        if voltage ** 2 - state.voltage ** 2 > 0.3:
            raise FixedPointError("too large")
        return _State(voltage)

    seen = []
    final = continuation(step, _State(0.0), [0.5, 1.0], on_step=lambda s, sch: seen.append((s.voltage, sch)))
    assert final.voltage == 1.0
    v1 = split_voltage(0.5, 1.0)  # Δ(Ψ²) = 0.75 → two halves of 0.375 → four quarters of 0.1875
    v2 = split_voltage(0.5, v1)
    v3 = split_voltage(v1, 1.0)
    assert [v for v, _ in seen] == pytest.approx([0.5, v2, v1, v3, 1.0], rel=1e-15)
    assert [s for _, s in seen] == [True, False, False, False, True]
    with pytest.raises(FixedPointError):
        continuation(step, _State(0.0), [5.0], max_splits=2)


@pytest.mark.parametrize("degree", [0, 1, 2])
def test_extrapolate_is_exact_for_a_polynomial_path_in_the_load(degree):
    rng = np.random.default_rng(3)
    a = rng.standard_normal((degree + 1, 5, 3))
    path = lambda v: sum(a[k] * v ** (2 * k) for k in range(degree + 1))  # noqa: E731 — in Ψ²
    voltages = [0.5, 1.5, 1.75][:degree + 1]
    np.testing.assert_allclose(extrapolate(2.5, [(v, path(v)) for v in voltages]), path(2.5),
                               rtol=1e-12)
    # a repeated load parameter counts once: the last state
    states = [(0.0, path(0.0)), (0.0, path(0.0)), (-0.5, path(0.5)), (0.5, path(0.5))]
    np.testing.assert_allclose(extrapolate(0.5, states), path(0.5), rtol=1e-12)
    # ... and it is the last one that counts: a single load parameter is a constant prediction
    np.testing.assert_array_equal(extrapolate(3.0, [(-0.5, a[0]), (0.5, 2 * a[0])]), 2 * a[0])


def test_projected_membrane_lies_on_the_target_as_closely_as_a_direct_mesh():
    # an ellipsoid meshed with other semi-axes and moved onto the target: the moved membrane
    # carries the meshed ellipsoid's bumps (an O(h²) error of position); projected onto the
    # target it is as close to it as the target meshed and curved directly, its vertices unmoved
    from rbc_ngs.coupling import project_membrane
    from ngsolve import CF, x, y, z

    from rbc_ngs.electric.fields import membrane_quadrature, vertex_values
    from rbc_ngs.experiments.ellipsoid import ellipsoid_projection
    from rbc_ngs.geometry import ellipsoid_domain

    target, meshed = np.array([5.0e-6, 3.0e-6, 2.0e-6]), np.array([4.4e-6, 3.3e-6, 2.3e-6])

    def distance(mesh):  # |x|_target − 1 at the quadrature points (L2 mean, max)
        _, points, weights = membrane_quadrature(mesh, 6)
        level = np.sqrt(((points / target) ** 2).sum(axis=1)) - 1.0
        return np.sqrt(weights @ level**2 / weights.sum()), np.abs(level).max()

    direct = distance(ellipsoid_domain(tuple(target), symmetric=True, order=2).mesh)
    domain = ellipsoid_domain(tuple(meshed), symmetric=True, order=2)
    surface = membrane_surface(domain.mesh)
    motion = MeshMotion(domain.mesh, surface.vertex_numbers)
    motion.apply(surface.vertices * (target / meshed - 1.0))
    moved, position = distance(domain.mesh), CF((x, y, z)) * domain.unit
    deformation = project_membrane(domain, motion, ellipsoid_projection(target, domain.unit))
    projected = distance(domain.mesh)
    assert deformation.space.globalorder == 2
    assert np.allclose(vertex_values(position, domain.mesh, surface),
                       surface.vertices * target / meshed, rtol=0, atol=1e-18)
    assert projected[0] < moved[0] / 4 and projected[1] < moved[1] / 2
    assert projected[0] < 1.5 * direct[0] and projected[1] < 1.5 * direct[1]
    motion.apply(np.zeros_like(surface.vertices))  # the mesh back as meshed (the mesh is reused)
