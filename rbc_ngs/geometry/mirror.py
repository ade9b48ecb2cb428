"""Mirrored meshes: an octant x, y, z ≥ 0 reflected about the three coordinate planes, so that
every element has its mirror images in the mesh and a mirror-symmetric problem stays symmetric to
solver tolerance.

:func:`mirror_octant` is the one rule that reflects an octant's points and merges the images that
coincide (those on the planes); the mirrored chamber here and the tweezers' mirrored membrane
(:func:`rbc_ngs.experiments.tweezers.eighth_cell_surface`) are built with it. Each keeps the order
of its reflections (`order`): the order of the copies is that of the mirrored mesh's points and
elements, and so of its assembly and its round-off.
"""
from __future__ import annotations

import numpy as np

from .chamber import chamber_domain
from .curvature import curve_membrane, membrane_curvature
from .domains import ElectricDomain, positive_faces
from .surface import INTERFACES, membrane_surface


def octant_reflections(order: str = "xyz") -> np.ndarray:
    """The eight sign vectors (s_x, s_y, s_z) ∈ {1, −1}³ (integers, shape (8, 3)) of the
    reflections about the coordinate planes, the identity first: each axis takes 1 before −1, the
    axes of `order` (a permutation of ``"xyz"``) varying from the slowest to the fastest
    (``"xyz"``: (1, 1, 1), (1, 1, −1), (1, −1, 1), …)."""
    if sorted(order) != ["x", "y", "z"]:
        raise ValueError(f"order must be a permutation of 'xyz', got {order!r}")
    grid = np.array(np.meshgrid([1, -1], [1, -1], [1, -1], indexing="ij")).reshape(3, -1).T
    signs = np.empty_like(grid)
    signs[:, ["xyz".index(a) for a in order]] = grid
    return signs


def reverses(signs) -> bool:
    """Whether the reflection by `signs` reverses the orientation (an odd number of mirrors)."""
    return np.prod(signs) < 0


def mirror_octant(points, tol: float, order: str = "xyz"):
    """The octant's `points` (n, 3) reflected by the eight :func:`octant_reflections` of `order`,
    coincident images merged.

    A coordinate closer than `tol` to 0 is put on its plane first, so that the images of a point
    on a plane coincide; points that are equal after rounding to multiples of `tol` are one.
    Returns (the signs (8, 3); the merged points (m, 3), sorted; ``merged[k, i]``, the merged
    point of the image of octant point i in copy k; ``origin[j]``, the octant point that merged
    point j is an image of).
    """
    points = np.array(points, dtype=float)
    points[np.abs(points) < tol] = 0.0  # plane points lie on their planes exactly
    signs = octant_reflections(order)
    copies = np.concatenate([points * s for s in signs])
    _, first, merged = np.unique(np.round(copies / tol), axis=0, return_index=True,
                                 return_inverse=True)
    merged = merged.ravel().reshape(len(signs), len(points))   # copy k, octant point i → new
    origin = first % len(points)                                  # new point → octant point
    return signs, copies[first], merged, origin


#: The materials of the mirrored chamber's domains 1, 2, ...: the cell and the nucleus split by
#: the plane normal to the field (x_f > 0 first), the medium one domain.
MIRRORED_MATERIALS = ("cell", "cell", "medium", "nucleus", "nucleus")


def _mirrored_domain(materials, field_axis: int, d: int, s) -> int:
    """The domain number in the mirrored mesh of octant domain `d` reflected by the signs `s`:
    1 cell (x_f > 0), 2 cell (x_f < 0), 3 medium, 4 nucleus (x_f > 0), 5 nucleus (x_f < 0)
    (0: none)."""
    if d == 0 or materials[d] == "medium":
        return 3 * (d != 0)
    return (1 if materials[d] == "cell" else 4) + (s[field_axis] < 0)


def _mirror_faces(new, ngmesh, signs, ids, merged, materials, field_axis: int) -> None:
    """Add the octant's surface elements, reflected by each of `signs`, to the netgen mesh `new`
    (``ids[merged[k, i]]``: the point of octant point i in copy k): the cut planes are interior except
    the one through the cell normal to the field (kept once, as ``cell_interior``), electrode 2
    reflected is electrode 1, and a reflection that reverses orientation permutes the vertices
    so that a membrane triangle's first edge is the mirror image of the original's."""
    import netgen.meshing as nm

    faces = {}

    def face(name, domin, domout):
        if (name, domin, domout) not in faces:
            faces[name, domin, domout] = len(faces) + 1
            new.Add(nm.FaceDescriptor(surfnr=len(faces), domin=domin, domout=domout,
                                      bc=len(faces)))
            new.SetBCName(len(faces) - 1, name)
        return faces[name, domin, domout]

    elements = ngmesh.Elements2D().NumPy()
    triangles = np.asarray(elements["nodes"])[:, :3] - 1
    split = f"symmetry_{'xyz'[field_axis]}"
    for k, s in enumerate(signs):
        odd = reverses(s)
        for index, tri in zip(np.asarray(elements["index"]), triangles):
            fd = ngmesh.FaceDescriptor(int(index))
            name = fd.bcname
            domin = _mirrored_domain(materials, field_axis, fd.domin, s)
            domout = _mirrored_domain(materials, field_axis, fd.domout, s)
            if name.startswith("symmetry_"):
                # a cut plane is interior to the mirrored mesh; only the one through the cell
                # (and the nucleus) normal to the field is kept (once), as the cut between the
                # two half cells (half nuclei)
                if name != split or s[field_axis] < 0 or 3 in (domin, domout):
                    continue
                half = domin or domout  # 1 the cell's, 4 the nucleus's positive half
                name = "cell_interior" if half == 1 else "nucleus_interior"
                domin, domout = domin or half + 1, domout or half + 1
            elif name == "electrode_2" and s[field_axis] < 0:
                name = "electrode_1"
            # membrane_surface reverses the triangles whose domout is the interface's inside
            # (the cell, the nucleus): the permutation keeps its first edge the mirror image of
            # the original's
            if odd:
                inside = INTERFACES.get(name, INTERFACES["membrane"])[0]
                tri = tri[[2, 1, 0]] if materials[fd.domout] == inside else tri[[1, 0, 2]]
            new.Add(nm.Element2D(face(name, domin, domout), [ids[merged[k, i]] for i in tri]))


def mirrored_chamber_domain(*, electrode_size: float = 50e-6, gap: float = 20e-6,
                            field_axis: int = 0, order: int = 2, **kwargs) -> ElectricDomain:
    """The chamber of :func:`~rbc_ngs.geometry.chamber_domain` (unrotated cell) with a
    mirror-symmetric mesh.

    The octant x, y, z ≥ 0 is meshed by netgen (`kwargs`: the mesh sizes of
    :func:`~rbc_ngs.geometry.electric_domain`) and reflected about the three coordinate planes
    (:func:`mirror_octant`): every tetrahedron, membrane triangle and outer face has its mirror
    images in the mesh, so a mirror-symmetric problem stays mirror-symmetric to solver tolerance
    (a netgen mesh of the whole chamber is not symmetric). The cell is split by the plane normal
    to the field axis (``cell_interior``), as with ``split_axis=field_axis``. Mirrored triangles
    list their vertices so that the first edge (the shell's lattice axis, eq. 48) is the mirror
    image of the original's. The membrane is curved to `order` by the octant's curved geometry,
    reflected (:func:`~rbc_ngs.geometry.curve_membrane`; order ≤ 3). A nucleus (``cell.nucleus``)
    is split and curved likewise (``nucleus_interior``, the envelope).
    """
    import netgen.meshing as nm
    from ngsolve import Mesh

    if "rotation" in kwargs or "split_axis" in kwargs or "symmetric" in kwargs:
        raise ValueError("mirrored_chamber_domain: the unrotated cell only, split normal to "
                         "the field axis (no rotation, split_axis or symmetric)")
    if int(order) != order or not 1 <= order <= 3:
        raise ValueError(f"order must be 1, 2 or 3 for a mirrored mesh, got {order!r}")
    octant = chamber_domain(electrode_size=electrode_size, gap=gap, field_axis=field_axis,
                            symmetric=True, order=order, **kwargs)
    ngmesh = octant.mesh.ngmesh
    materials = ("",) + tuple(octant.mesh.GetMaterials())
    points = np.asarray(ngmesh.Coordinates())
    signs, images, merged, origin = mirror_octant(points, 1e-9 * np.abs(points).max(), "xyz")

    new = nm.Mesh(dim=3)
    ids = [new.Add(nm.MeshPoint(nm.Pnt(*p))) for p in images]
    for k, name in enumerate(MIRRORED_MATERIALS[:5 if octant.has_nucleus else 3]):
        new.SetMaterial(k + 1, name)
    _mirror_faces(new, ngmesh, signs, ids, merged, materials, field_axis)
    volume = ngmesh.Elements3D().NumPy()
    for k, s in enumerate(signs):
        odd = reverses(s)
        for index, tet in zip(np.asarray(volume["index"]), np.asarray(volume["nodes"])[:, :4] - 1):
            tet = tet[[1, 0, 2, 3]] if odd else tet
            new.Add(nm.Element3D(_mirrored_domain(materials, field_axis, int(index), s),
                                 [ids[merged[k, i]] for i in tet]))
    mesh = Mesh(new)
    curvature = _mirrored_curvature(octant.mesh, mesh, origin, order, "membrane")
    if octant.has_nucleus:
        curvature.vec.data += _mirrored_curvature(octant.mesh, mesh, origin, order,
                                                  "envelope").vec
    mesh.SetDeformation(curvature)
    return ElectricDomain(mesh=mesh, order=int(order), field_axis=field_axis, symmetric=False,
                          half_lengths=octant.half_lengths, curvature=curvature,
                          positive_faces=positive_faces(new, field_axis),
                          nucleus_positive_faces=(positive_faces(new, field_axis, "envelope")
                                                  if octant.has_nucleus else None))


def _mirrored_curvature(octant_mesh, mesh, origin, order: int, bcname: str):
    """The deformation curving the interface `bcname` of the mirrored `mesh` by the octant's
    curved geometry, reflected (`origin[j]`: the octant point that point j is an image of)."""
    source = membrane_surface(octant_mesh, bcname)
    local = np.full(len(octant_mesh.ngmesh.Coordinates()), -1)
    local[source.vertex_numbers] = np.arange(len(source.vertex_numbers))
    vertex_numbers = membrane_surface(mesh, bcname).vertex_numbers
    return curve_membrane(mesh, vertex_numbers,
                          membrane_curvature(octant_mesh, source.vertex_numbers, order, bcname),
                          source=local[origin[vertex_numbers]], bcname=bcname)
