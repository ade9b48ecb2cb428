import numpy as np
import pytest

from rbc_ngs import geometry


def _volume_area(vertices, triangles):
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()
    return volume, area


def test_biconcave_solid_volume_and_area():
    solid = geometry.biconcave_solid()  # µm
    assert solid.mass == pytest.approx(94.1, abs=0.05)
    assert sum(f.mass for f in solid.faces) == pytest.approx(134.1, abs=0.05)


def test_biconcave_profile_table2():
    r = np.array([0.0, 3.91e-6])
    f = geometry.biconcave_profile(r)
    assert f[0] == pytest.approx(0.5 * 3.91e-6 * 0.207161)
    assert f[1] == 0.0


def test_cell_surface_closed_outward_and_converging():
    errors = []
    for h in (0.6e-6, 0.3e-6):
        s = geometry.cell_surface(maxh=h)
        edges = np.sort(np.concatenate([s.triangles[:, [0, 1]], s.triangles[:, [1, 2]],
                                        s.triangles[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2)  # closed 2-manifold
        volume, area = _volume_area(s.vertices, s.triangles)
        assert volume > 0  # outward orientation
        errors.append(abs(volume * 1e18 - 94.09))
    assert errors[1] < errors[0] / 2  # flat facets: volume error O(h²)


def test_ellipsoid_domain_regions_and_membrane_orientation():
    semi = np.array([3.0e-6, 2.0e-6, 1.5e-6])
    d = geometry.ellipsoid_domain(semi, box_factor=8, membrane_h=0.6e-6, order=1)
    assert set(d.mesh.GetMaterials()) == {"cell", "medium"}
    assert set(d.mesh.GetBoundaries()) == {"membrane", "electrode_1", "electrode_2", "insulated"}
    s = geometry.membrane_surface(d.mesh)
    volume, _ = _volume_area(s.vertices, s.triangles)
    assert volume == pytest.approx(4 / 3 * np.pi * semi.prod(), rel=0.1)
    # electrodes are the faces normal to the field axis x
    coords = np.array(d.mesh.ngmesh.Coordinates())
    assert coords[:, 0].max() == pytest.approx(4 * 3.0, rel=1e-9)


def test_symmetric_domain_has_cut_planes():
    d = geometry.ellipsoid_domain([3e-6, 2e-6, 1.5e-6], box_factor=8, membrane_h=0.8e-6,
                                  order=1, symmetric=True)
    assert {"symmetry_x", "symmetry_y", "symmetry_z", "electrode_2", "membrane"} <= \
        set(d.mesh.GetBoundaries())
    s = geometry.membrane_surface(d.mesh)
    assert np.all(s.vertices >= -1e-12)
    # the outward normal of every membrane triangle points away from the centre
    p = s.vertices[s.triangles]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(np.einsum("ij,ij->i", n, p.mean(axis=1)) > 0)


@pytest.mark.parametrize("kwargs, field", [
    (dict(semi_axes=[1e-6, -1e-6, 1e-6]), "semi_axes"),
    (dict(semi_axes=[1e-6, 1e-6, 1e-6], box_factor=1.5), "box_factor"),
    (dict(semi_axes=[1e-6, 1e-6, 1e-6], order=0), "order"),
    (dict(semi_axes=[1e-6, 1e-6, 1e-6], field_axis=3), "field_axis"),
])
def test_bad_domain_inputs(kwargs, field):
    with pytest.raises(ValueError, match=field):
        geometry.ellipsoid_domain(**kwargs)


def test_unknown_boundary_name():
    d = geometry.ellipsoid_domain([3e-6, 2e-6, 1.5e-6], box_factor=8, membrane_h=1e-6, order=1)
    with pytest.raises(ValueError, match="membrane_x"):
        geometry.membrane_surface(d.mesh, "membrane_x")


def test_chamber_rejects_small_gap():
    with pytest.raises(ValueError, match="gap"):
        geometry.chamber_domain(gap=5e-6)


@pytest.mark.parametrize("semi_axes", [(3e-6, 2e-6, 1e-6), (2e-6, 5e-6, 1e-6)])
def test_one_eighth_model_meshes_ellipsoids_with_cut_planes_through_the_axes(semi_axes):
    """With netgen's Ellipsoid along the axes (poles and seam on the cut planes) these octants
    fail to mesh for every size; the sphere stretched from a generic orientation meshes them,
    and its membrane vertices lie on the exact ellipsoid."""
    d = geometry.ellipsoid_domain(semi_axes, membrane_h=0.5e-6, order=2, symmetric=True)
    s = geometry.membrane_surface(d.mesh)
    assert np.all(s.vertices >= -1e-12)
    np.testing.assert_allclose(((s.vertices / np.array(semi_axes)) ** 2).sum(axis=1), 1.0,
                               atol=1e-7)
    assert {"symmetry_x", "symmetry_y", "symmetry_z"} <= set(d.mesh.GetBoundaries())


def aligned_ellipsoid(semi_axes):
    """netgen's Ellipsoid along the axes, the construction that fails on the (3, 2, 1) octant."""
    from netgen.occ import X, Z, Axes, Ellipsoid

    ax, ay, az = np.asarray(semi_axes) / geometry.LENGTH_UNIT
    return Ellipsoid(Axes((0, 0, 0), n=Z, h=X), az, ax, ay)


def test_mesher_failure_is_a_meshing_error_naming_shape_and_sizes():
    with pytest.raises(geometry.MeshingError) as info:
        geometry.electric_domain(aligned_ellipsoid((3e-6, 2e-6, 1e-6)), (120e-6, 80e-6, 40e-6),
                                 symmetric=True, membrane_h=0.5e-6, shape="the test ellipsoid")
    message = str(info.value)
    assert isinstance(info.value, RuntimeError)
    for part in ("one-eighth domain of the test ellipsoid", "0.00012, 8e-05, 4e-05 m",
                 "membrane_h=5e-07 m", "maxh=1.2e-05 m", "grading=0.3", "Meshing failed"):
        assert part in message, (part, message)


def _mirror_partners(points, signs):
    """Index of the mirror image (points * signs) of every point (KeyError if one is missing)."""
    key = {tuple(k): i for i, k in enumerate(np.round(points / 1e-15).astype(np.int64))}
    return np.array([key[tuple(k)] for k in np.round(points * signs / 1e-15).astype(np.int64)])


def test_mirrored_chamber_mesh_is_mirror_symmetric():
    from ngsolve import BND, CoefficientFunction, Integrate, x, y, z

    domain = geometry.mirrored_chamber_domain(order=2, membrane_h=1.5e-6, far_h=8e-6)
    mesh = domain.mesh
    assert sorted(set(mesh.GetBoundaries())) == ["cell_interior", "electrode_1", "electrode_2",
                                                 "insulated", "membrane"]
    surface = geometry.membrane_surface(mesh)
    v, t = surface.vertices, surface.triangles
    for signs in ([-1, 1, 1], [1, -1, 1], [1, 1, -1]):
        partner = _mirror_partners(v, np.array(signs))
        # each triangle's mirror image is a triangle, listed from its first edge's image
        triangles = {tuple(sorted(tri)) for tri in t}
        assert all(tuple(sorted(partner[tri])) in triangles for tri in t)
        first = {frozenset(tri[:2]) for tri in t}
        assert all(frozenset(partner[tri[:2]]) in first for tri in t)
    # outward orientation of the mirrored triangles (the enclosed volume is positive)
    a, b, c = (v[t[:, i]] for i in range(3))
    assert np.einsum("ij,ij->", a, np.cross(b, c)) > 0
    # the curved membrane is the octant's, reflected: 8 × its area, odd moments vanish
    octant = geometry.chamber_domain(order=2, membrane_h=1.5e-6, far_h=8e-6, symmetric=True)

    def moments(m):
        region = m.Boundaries("membrane")
        return np.array([Integrate(f, m, BND, order=8, definedon=region)
                         for f in (CoefficientFunction(1.0), x * x, x, y * z)])

    full, eighth = moments(mesh), moments(octant.mesh)
    assert np.allclose(full[:2], 8 * eighth[:2], rtol=1e-10, atol=0)  # round-off: 1e-12 seen
    assert np.all(np.abs(full[2:]) < 1e-12 * full[1])
    with pytest.raises(ValueError, match="rotation"):
        geometry.mirrored_chamber_domain(rotation=np.eye(3))
