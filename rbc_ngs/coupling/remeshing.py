"""Remeshing the moved electric domain (paper §4.3): a new volume mesh from the deformed surface
mesh of the current configuration, its surface elements (membrane, outer faces, interior cuts)
kept, so that the membrane triangulation — the shell's — is unchanged and the shell/electric
identity holds. A nucleus (the domains of material ``nucleus``) is filled with the medium, its
envelope kept at its moved place and curved by its moved order-p geometry as the membrane is
(:func:`~rbc_ngs.geometry.curvature.interface_curvatures`).
"""
from __future__ import annotations

import numpy as np

from .motion import MeshMotion, MeshQualityError, shape_quality

# a remeshed cell whose worst curved element has a smaller mean ratio is filled again (remesh)
SLIVER_QUALITY = 0.1


def _moved_surface(domain, motion: MeshMotion):
    """The surface mesh of `domain` at its moved positions: (points used by surface elements, in
    their order; face descriptors {number: (domin, domout, bcname)}; each triangle's face
    number; triangles numbered into those points)."""
    old = domain.mesh.ngmesh
    points = np.asarray(old.Coordinates()) + motion._vertex_values(motion.deformation).T
    elements = old.Elements2D().NumPy()
    index = np.asarray(elements["index"])
    nodes = np.asarray(elements["nodes"])[:, :3] - 1
    used = np.unique(nodes)
    surface = np.full(len(points), -1)
    surface[used] = np.arange(len(used))
    faces = {k + 1: (old.FaceDescriptor(k + 1).domin, old.FaceDescriptor(k + 1).domout,
                     old.FaceDescriptor(k + 1).bcname) for k in range(old.GetNFaceDescriptors())}
    return points[used], faces, index, surface[nodes]


def remesh(domain, motion: MeshMotion, *, maxh: float, grading: float = 0.3,
           keep_quality: float | None = None):
    """A new electric domain meshed from the currently deformed surface mesh of `domain`.

    Every surface element (membrane, outer faces, interior cuts) is kept, its vertices at their
    current positions (mesh moved by `motion`), and netgen fills the volume anew (`maxh`, m, the
    far-field size): the medium by its Delaunay mesher, the cell (the domains of material ``cell``)
    by its Delaunay mesher and, if that fill's worst curved element
    (:func:`~rbc_ngs.coupling.motion.shape_quality`) is a sliver (below SLIVER_QUALITY), also by its
    advancing front (several times slower), keeping the better fill. The cell is thin and, once
    stretched, its membrane triangles are long; from its surface points alone either fill can make
    slivers spanning it from membrane to membrane that the curved membrane or the next mesh motion
    inverts, and neither fill is always the better one: worst curved element Delaunay / advancing
    front −0.07 / 0.0014–0.14 (coarse chamber at the 3.13 V shape, axial stretch 2; the fill is
    decided by the round-off of its input), 0.087 / −0.105 (netgen chamber, stretch 1.3). A new mesh
    with an inverted curved element (:func:`~rbc_ngs.coupling.motion.shape_quality` ≤ 0) raises
    :class:`~rbc_ngs.coupling.motion.MeshQualityError`.
    Surface points keep their relative order, so :func:`membrane_surface` of the new mesh lists the
    same membrane vertices and triangles: the shell/electric identity holds. The new mesh has no CAD
    geometry; its membrane is curved instead by the deformation ``curvature``
    (:func:`rbc_ngs.geometry.curve_membrane`) carrying the current membrane's high-order part over:
    the new membrane is the old (moved, order-p) membrane exactly.

    `keep_quality`: a remesh only where the quality asks for it. If every element of the medium
    keeps a relative quality (:meth:`~rbc_ngs.coupling.motion.MeshMotion.element_quality`) of at
    least this, its moved tetrahedra are kept; the cell (whose interior the stretch distorts) is
    first its moved tetrahedra improved by netgen's volume optimisation (:func:`_fill`), filled as
    above only if that leaves a sliver (the fills cost most of a remesh: docs/validation/results/scaling.md).
    """
    from ..geometry import interface_curvatures

    curvature = interface_curvatures(domain.mesh, domain.order)
    points, faces, index, triangles = _moved_surface(domain, motion)
    materials = domain.mesh.GetMaterials()
    cell = {k + 1 for k, name in enumerate(materials) if name == "cell"}
    fill = _filler(domain, faces, index, triangles, maxh, grading)
    # the parts' interior points are numbered after the surface's and the medium's; the surface
    # points are kept exact
    others = set(range(1, len(materials) + 1)) - cell
    if keep_quality is not None and _worst_in(motion, domain.mesh, others) >= keep_quality:
        medium = _moved_part(domain, motion, others, len(points))
    else:
        medium = fill(others, True, points)
    points = np.concatenate([points, medium[2]])
    fills = [lambda: fill(cell, True, points), lambda: fill(cell, False, points)]
    if keep_quality is not None:  # first the moved cell, improved where its quality asks
        fills.insert(0, lambda: fill(cell, True, points,
                                     _moved_part(domain, motion, cell, len(points))))
    candidates = []
    for cell_part in fills:
        new = _assemble(domain, motion, curvature, faces, index, triangles, materials, points,
                        [medium, cell_part()])
        candidates.append((shape_quality(new.mesh), new))
        if candidates[-1][0] >= SLIVER_QUALITY:
            break
    quality, new = max(candidates, key=lambda c: c[0])
    if quality <= 0.0:  # a bump of the curved membrane larger than its tetrahedron's height
        raise MeshQualityError(f"remeshing made an inverted curved element (mean ratio "
                               f"{quality:.3g}); take a smaller step from the last remesh")
    return new


def _filler(domain, faces, index, triangles, maxh: float, grading: float):
    """``fill(domains, delaunay, points, volume=None)``: :func:`_fill` of the surface of
    :func:`remesh` with its mesh size and grading, its input on a grid of 1e-12 mesh units."""
    import netgen.meshing as nm

    def fill(domains, delaunay, points, volume=None):
        # netgen's fill is decided by the round-off of its input: on the grid, the same geometry
        # (a run and its resume) is filled alike
        if volume is not None:
            volume = (*volume[:2], np.round(volume[2], 12))
        return _fill(np.round(points, 12), faces, index, triangles, domains,
                     nm.MeshingParameters(maxh=maxh / domain.unit, grading=grading,
                                          delaunay=delaunay), volume)

    return fill


def _worst_in(motion: MeshMotion, mesh, domains) -> float:
    """The worst relative quality of the moved elements of the netgen `domains` (numbers)."""
    index = np.asarray(mesh.ngmesh.Elements3D().NumPy()["index"])
    quality = motion.element_quality()[np.isin(index, list(domains))]
    return float(quality.min()) if quality.size else 1.0


def _moved_part(domain, motion: MeshMotion, domains, n_surface: int):
    """The moved tetrahedra of the netgen `domains` as a part of :func:`remesh` (the result of
    :func:`_fill`): surface vertices numbered as :func:`_moved_surface` numbers them, the
    others (interior to the part) after the `n_surface` surface points, at their moved
    positions."""
    ngmesh = domain.mesh.ngmesh
    elements = ngmesh.Elements3D().NumPy()
    index = np.asarray(elements["index"])
    mine = np.isin(index, list(domains))
    tets = np.asarray(elements["nodes"])[mine, :4].astype(np.int64) - 1
    on_surface = np.unique(np.asarray(ngmesh.Elements2D().NumPy()["nodes"])[:, :3] - 1)
    number = np.full(len(motion._vertices), -1)
    number[on_surface] = np.arange(len(on_surface))
    interior = np.setdiff1d(np.unique(tets), on_surface)
    number[interior] = n_surface + np.arange(len(interior))
    moved = motion._vertices + motion._vertex_values(motion.deformation).T
    return number[tets], index[mine], moved[interior]


def _assemble(domain, motion, curvature, faces, index, triangles, materials, points, parts):
    """The ElectricDomain of the surface elements and the volume `parts` ((tetrahedra, domains,
    interior points) of :func:`_fill`), its interfaces curved by `curvature`
    (:func:`~rbc_ngs.geometry.curvature.interface_curvatures`)."""
    import netgen.meshing as nm
    from ngsolve import Mesh

    from ..geometry import ElectricDomain, curve_interfaces, membrane_surface

    new = nm.Mesh(dim=3)
    ids = [new.Add(nm.MeshPoint(nm.Pnt(*p))) for p in np.concatenate([points, parts[-1][2]])]
    for k, (domin, domout, name) in faces.items():
        new.Add(nm.FaceDescriptor(surfnr=k, domin=domin, domout=domout, bc=k))
        new.SetBCName(k - 1, name)
    for k, name in enumerate(materials):
        new.SetMaterial(k + 1, name)
    for k, (a, b, c) in zip(index, triangles):
        new.Add(nm.Element2D(int(k), [ids[a], ids[b], ids[c]]))
    for tets, domains, _ in parts:
        for k, tet in zip(domains, tets):
            new.Add(nm.Element3D(int(k), [ids[i] for i in tet]))
    mesh = Mesh(new)
    if len(membrane_surface(mesh).vertex_numbers) != len(motion.vertex_numbers):
        raise RuntimeError("remeshing changed the membrane vertices")
    deformation = curve_interfaces(mesh, curvature)
    mesh.SetDeformation(deformation)
    return ElectricDomain(mesh=mesh, order=domain.order, field_axis=domain.field_axis,
                          symmetric=domain.symmetric, half_lengths=domain.half_lengths,
                          unit=domain.unit, curvature=deformation,
                          positive_faces=domain.positive_faces,
                          nucleus_positive_faces=domain.nucleus_positive_faces)


def _fill(points, faces, index, triangles, domains, parameters, volume=None):
    """netgen's volume mesh of the `domains` (netgen domain numbers) alone, bounded by their
    surface triangles (`triangles`: rows of indices into `points`; `index`: their face
    descriptors, `faces` maps one to its (domin, domout, bcname)). Returns the tetrahedra (rows of
    indices: into `points`, then ``len(points) + i`` for the new interior point i), their domain
    numbers and the new interior points. `volume`: the tetrahedra of a mesh of the domains
    (:func:`_moved_part`: rows of indices into `points`, then ``len(points) + i`` for its interior
    point i; its domains; its interior points), improved by netgen's volume optimisation (swaps,
    point removals and smoothing of the elements its quality measure asks for; the surface
    stays) instead of a fill."""
    import netgen.meshing as nm

    part = nm.Mesh(dim=3)
    numbers = {}  # face descriptor → the part's (the other side's domain dropped)
    for k, (domin, domout, name) in faces.items():
        inside, outside = (d if d in domains else 0 for d in (domin, domout))
        if inside or outside:
            numbers[k] = len(numbers) + 1
            part.Add(nm.FaceDescriptor(surfnr=numbers[k], domin=inside, domout=outside,
                                       bc=numbers[k]))
            part.SetBCName(numbers[k] - 1, name)
    mine = np.isin(index, list(numbers))
    used = np.unique(triangles[mine])
    ids = {int(i): part.Add(nm.MeshPoint(nm.Pnt(*points[i]))) for i in used}
    for k, (a, b, c) in zip(index[mine], triangles[mine]):
        part.Add(nm.Element2D(numbers[int(k)], [ids[int(a)], ids[int(b)], ids[int(c)]]))
    if volume is None:
        part.GenerateVolumeMesh(parameters)
    else:
        tets, tet_domains, interior = volume
        local = np.zeros(len(points) + len(interior), dtype=np.int64)
        local[used] = np.arange(1, len(used) + 1)
        local[len(points):] = len(used) + 1 + np.arange(len(interior))
        part.AddPoints(np.ascontiguousarray(interior, dtype=float))
        for k in np.unique(tet_domains):
            part.AddElements(dim=3, index=int(k), base=1, data=np.ascontiguousarray(
                local[tets[tet_domains == k]], dtype=np.int32))
        part.OptimizeVolumeMesh(parameters)
    coordinates = np.asarray(part.Coordinates())
    if not np.array_equal(coordinates[:len(used)], points[used]):
        raise RuntimeError("netgen moved or renumbered the surface points of a remesh")
    elements = part.Elements3D().NumPy()
    nodes = np.asarray(elements["nodes"])[:, :4] - 1
    # interior points that the optimisation left without an element are dropped
    kept = np.union1d(np.arange(len(used)), nodes.ravel())
    number = np.full(len(coordinates), -1)
    number[kept] = np.concatenate([used, len(points) + np.arange(len(kept) - len(used))])
    return number[nodes], np.asarray(elements["index"]), coordinates[kept[len(used):]]
