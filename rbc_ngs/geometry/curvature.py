"""High-order membrane geometry carried by a deformation, for meshes without CAD geometry
(mirrored, remeshed): the curved membrane's element map taken from one mesh
(:func:`membrane_curvature`) and put on another (:func:`curve_membrane`)."""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class MembraneCurvature:
    """The curved membrane of order `order` as the high-order part of its element map.

    On each membrane edge and face, the coefficients (3, k) (mesh units) of the high-order H1
    shape functions of the map x(ξ) — the map minus its vertex interpolant, i.e. the bump of the
    curved triangle over its flat one. Keys are membrane-local vertex indices in ascending NGSolve
    vertex number (the orientation of NGSolve's edge and face shape functions).
    """

    order: int
    vertex_numbers: np.ndarray   # NGSolve vertex numbers of the membrane vertices it was taken on
    edges: dict
    faces: dict


def _membrane_nodes(mesh, bcname):
    """The edge and face NodeIds of the membrane's surface elements (each once)."""
    from ngsolve import BND

    edges, faces = {}, {}
    for el in mesh.Elements(BND):
        if el.mat == bcname:
            for e in el.edges:
                edges[e.nr] = e
            for f in el.faces:
                faces[f.nr] = f
    return list(edges.values()), list(faces.values())


def _node_vertices(mesh, node) -> tuple:
    from ngsolve import EDGE

    vertices = mesh.edges[node.nr].vertices if node.type == EDGE else mesh.faces[node.nr].vertices
    return tuple(sorted(v.nr for v in vertices))


def membrane_curvature(mesh, vertex_numbers, order: int, bcname: str = "membrane"
                       ) -> MembraneCurvature:
    """The high-order membrane geometry of `mesh` as it is now (curved by ``Curve`` and/or a set
    deformation of order ≤ `order`): the element map, a polynomial of degree `order` on each
    curved triangle, is interpolated exactly by H1 of that order."""
    from ngsolve import H1, CoefficientFunction, GridFunction, VectorH1, x, y, z

    space = VectorH1(mesh, order=order)
    gf = GridFunction(space)
    gf.Set(CoefficientFunction((x, y, z)), definedon=mesh.Boundaries(bcname))
    values = gf.vec.FV().NumPy().reshape(3, -1)
    scalar = H1(mesh, order=order)
    local = {int(v): i for i, v in enumerate(vertex_numbers)}
    edges, faces = _membrane_nodes(mesh, bcname)
    curvature = MembraneCurvature(int(order), np.array(vertex_numbers), {}, {})
    for nodes, table in ((edges, curvature.edges), (faces, curvature.faces)):
        for node in nodes:
            dofs = list(scalar.GetDofNrs(node))
            if dofs:
                key = tuple(local[v] for v in _node_vertices(mesh, node))
                table[key] = values[:, dofs].copy()
    return curvature


def curve_membrane(mesh, vertex_numbers, curvature: MembraneCurvature, *, source=None,
                   bcname: str = "membrane"):
    """A deformation (VectorH1 GridFunction of the curvature's order, mesh units) that curves the
    straight membrane of `mesh` by `curvature` — zero at the vertices and off the membrane (the
    adjacent tetrahedra follow through the shape functions' extension, as with ``Curve``).

    Same triangulation, same vertex order (a remesh): `source` None. A mirror image of the
    triangulation `curvature` was taken from (about the coordinate planes): `source[i]` is the
    source vertex of membrane vertex i, and each bump is reflected with its node; reversed edges
    change the sign of the odd edge shape functions, and face functions of a permuted face
    (order ≥ 4) are refused (ValueError).
    """
    from ngsolve import EDGE, H1, GridFunction, VectorH1

    p = curvature.order
    space = VectorH1(mesh, order=p)
    gf = GridFunction(space)
    values = gf.vec.FV().NumPy().reshape(3, -1)
    scalar = H1(mesh, order=p)
    mirror = source is not None
    source = np.arange(len(vertex_numbers)) if source is None else np.asarray(source)
    local = {int(v): i for i, v in enumerate(vertex_numbers)}
    points = np.asarray(mesh.ngmesh.Coordinates())
    edges, faces = _membrane_nodes(mesh, bcname)
    for node in edges + faces:
        dofs = list(scalar.GetDofNrs(node))
        if not dofs:
            continue
        target = _node_vertices(mesh, node)
        image = tuple(int(source[local[v]]) for v in target)
        key = tuple(sorted(image, key=lambda i: curvature.vertex_numbers[i]))
        table = curvature.edges if node.type == EDGE else curvature.faces
        bump = table[key].copy()
        if image != key:
            if node.type != EDGE and bump.shape[1] > 1:
                raise ValueError(f"curve_membrane: a permuted face needs order ≤ 3, got {p}")
            if node.type == EDGE:
                bump[:, 1::2] *= -1.0
        if mirror:  # the reflection taking the node's source to it: its octant's signs
            bump *= np.where(points[list(target)].mean(axis=0) < 0.0, -1.0, 1.0)[:, None]
        values[:, dofs] = bump
    return gf


def interface_curvatures(mesh, order: int) -> dict:
    """The curved geometry (:func:`membrane_curvature`, of order `order`) of each interface of
    `mesh` as it is now, by name: the membrane, and the nuclear envelope of a nucleated cell
    (:data:`~rbc_ngs.geometry.surface.INTERFACES`)."""
    from .surface import membrane_surface

    names = ("membrane", "envelope") if "nucleus" in mesh.GetMaterials() else ("membrane",)
    return {name: membrane_curvature(mesh, membrane_surface(mesh, name).vertex_numbers, order,
                                     name) for name in names}


def curve_interfaces(mesh, curvatures: dict):
    """One deformation curving every interface of `curvatures` (:func:`interface_curvatures` of
    a mesh with the same interface triangulations, vertex order kept: a remesh) on the straight
    `mesh`: the sum of their :func:`curve_membrane` (each zero off its interface)."""
    from .surface import membrane_surface

    total = None
    for name, curvature in curvatures.items():
        gf = curve_membrane(mesh, membrane_surface(mesh, name).vertex_numbers, curvature,
                            bcname=name)
        if total is None:
            total = gf
        else:
            total.vec.data += gf.vec
    return total
