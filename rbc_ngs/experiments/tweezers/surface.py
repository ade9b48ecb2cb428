"""The membrane mesh of a run: the one-eighth netgen mesh mirrored to the closed cell
(:func:`eighth_cell_surface`, by :func:`rbc_ngs.geometry.mirror_octant`) or netgen's full cell."""
from __future__ import annotations

import numpy as np

from ...geometry import CellShape, MembraneSurface, cell_surface, membrane_elements
from ...geometry.mirror import mirror_octant, reverses
from ...units import LENGTH_UNIT
from .settings import RESOLUTIONS, Settings


def eighth_cell_surface(maxh: float, cell: CellShape | None = None) -> MembraneSurface:
    """The membrane of `cell` (default: the biconcave cell, eq. 58) meshed by netgen on one eighth
    (x, y, z ≥ 0) and mirrored about the three coordinate planes: a closed, outward,
    mirror-symmetric triangulation (m)."""
    import netgen.meshing as nm
    from netgen.occ import Box, OCCGeometry, Pnt

    cell = cell or CellShape()
    solid = cell.solid()
    for face in solid.faces:
        face.name = "membrane"
    box = Box(Pnt(0, 0, 0), Pnt(*(2 * cell.half_extents / LENGTH_UNIT)))
    tiny = 1e-9 * cell.diameter  # coordinates closer than this coincide
    ngmesh = OCCGeometry(solid * box).GenerateMesh(maxh=maxh / LENGTH_UNIT,
                                                   perfstepsend=nm.MeshingStep.MESHSURFACE)
    _, tris, _ = membrane_elements(ngmesh, "membrane")
    points = np.asarray(ngmesh.Coordinates()) * LENGTH_UNIT
    # the copies' coincident nodes (those on the planes) merged; the reflections in the order
    # z, x, y (slowest first), which fixes the order of the triangles
    signs, merged, image, _ = mirror_octant(points, tiny, "zxy")
    # a mirror reverses the orientation; swapping the first two vertices keeps the first edge
    # (the shell's lattice axis g1, eq. 48) the mirror image of the original's, so that the
    # discrete energy is exactly mirror invariant
    alltris = np.vstack([image[k][tris[:, [1, 0, 2]] if reverses(sign) else tris]
                         for k, sign in enumerate(signs)])
    # drop netgen's unused points
    used, compact = np.unique(alltris, return_inverse=True)
    vertices = merged[used]
    triangles = compact.reshape(alltris.shape)
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    if np.einsum("ij,ij->", a, np.cross(b, c)) < 0:
        triangles = triangles[:, [1, 0, 2]]
    return MembraneSurface(vertices=vertices, triangles=triangles,
                           vertex_numbers=np.arange(len(vertices)))


def _surface(s: Settings, surface: MembraneSurface | None):
    """The membrane mesh of the run (`surface` if given) and its description for the JSON."""
    if surface is not None:
        return surface, {"maxh_m": None, "surface": "given"}
    maxh = RESOLUTIONS[s.resolution] if s.maxh is None else s.maxh
    surface = (eighth_cell_surface(maxh, s.cell) if s.symmetry == "eighth"
               else cell_surface(s.cell, maxh=maxh))
    return surface, {"maxh_m": maxh, "surface": "netgen, " + (
        "mirrored eighth" if s.symmetry == "eighth" else "full cell")}
