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
from .surface import membrane_surface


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


def _mirrored_domain(materials, field_axis: int, d: int, s) -> int:
    """The domain number in the mirrored mesh of octant domain `d` reflected by the signs `s`:
    1 cell (x_f > 0), 2 cell (x_f < 0), 3 medium (0: none)."""
    return 0 if d == 0 else 3 if materials[d] != "cell" else 1 if s[field_axis] > 0 else 2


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
                # normal to the field is kept (once), as the cut between the two half cells
                if name != split or s[field_axis] < 0 or 3 in (domin, domout):
                    continue
                name, domin, domout = "cell_interior", domin or 2, domout or 2
            elif name == "electrode_2" and s[field_axis] < 0:
                name = "electrode_1"
            # membrane_surface reverses the triangles whose domout is the cell: the permutation
            # keeps its first edge the mirror image of the original's
            if odd:
                tri = tri[[2, 1, 0]] if materials[fd.domout] == "cell" else tri[[1, 0, 2]]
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
    reflected (:func:`~rbc_ngs.geometry.curve_membrane`; order ≤ 3).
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
    for k, name in enumerate(("cell", "cell", "medium")):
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
    source = membrane_surface(octant.mesh)
    local = np.full(len(points), -1)
    local[source.vertex_numbers] = np.arange(len(source.vertex_numbers))
    vertex_numbers = membrane_surface(mesh).vertex_numbers
    curvature = curve_membrane(mesh, vertex_numbers,
                               membrane_curvature(octant.mesh, source.vertex_numbers, order),
                               source=local[origin[vertex_numbers]])
    mesh.SetDeformation(curvature)
    return ElectricDomain(mesh=mesh, order=int(order), field_axis=field_axis, symmetric=False,
                          half_lengths=octant.half_lengths, curvature=curvature,
                          positive_faces=positive_faces(new, field_axis))
