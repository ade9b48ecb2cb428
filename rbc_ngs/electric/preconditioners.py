"""Preconditioners of the potential problem (16) for the conjugate gradients of
:class:`~rbc_ngs.electric.solver.PotentialSolver`: a two-level additive Schwarz method whose
coarse space is the P1 space of the vertex dofs and whose local solves are Jacobi or block
Jacobi on the vertex patches.
"""
from __future__ import annotations


def vertex_dofs(fes):
    """BitArray of the vertex (P1) dofs of a (compound) H1 space.

    In NGSolve's hierarchical H1 basis the vertex functions are the barycentric hat functions and
    every higher-order function vanishes at the vertices, so these dofs span P1 exactly.
    """
    from ngsolve import VERTEX, BitArray, NodeId

    mask = BitArray(fes.ndof)
    mask.Clear()
    for v in range(fes.mesh.nv):
        for dof in fes.GetDofNrs(NodeId(VERTEX, v)):
            if dof >= 0:
                mask.Set(dof)
    return mask


def vertex_patches(fes, free) -> list:
    """The free dofs of each vertex patch of an H1 space: the vertex's own dofs and those of the
    edges at it (every dof of p = 2; for p ≥ 3 the face and cell dofs are left out), one list
    per vertex that has any."""
    from ngsolve import VERTEX, NodeId

    mesh = fes.mesh
    patches = [[d for d in fes.GetDofNrs(NodeId(VERTEX, v)) if d >= 0 and free[d]]
               for v in range(mesh.nv)]
    for edge in mesh.edges:
        dofs = [d for d in fes.GetDofNrs(edge) if d >= 0 and free[d]]
        for v in edge.vertices:
            patches[v.nr].extend(dofs)
    return [sorted(set(patch)) for patch in patches if patch]


def two_level_preconditioner(a, fes, free, patches=None):
    """Two-level additive Schwarz preconditioner for the assembled (condensed) form `a`.

    C = R₀ᵀ A₀⁻¹ R₀ + Σ_j R_jᵀ A_j⁻¹ R_j: the coarse space is the P1 space of the vertex dofs
    (A₀ is the sub-matrix of A on them, factorised once); the local spaces are the single free
    dofs (Jacobi) or, given `patches` (lists of free dofs, e.g. :func:`vertex_patches`), those
    blocks (block Jacobi, each block inverted once). The coarse solve removes the h-dependence of
    the local solves; the vertex patches couple the higher-order dofs of an edge with its
    vertices, which Jacobi leaves to the iteration (on the chamber mesh at p = 2 they cut the CG
    iterations about three-fold).
    """
    coarse = a.mat.Inverse(free & vertex_dofs(fes), inverse="sparsecholesky")
    local = a.mat.CreateSmoother(free) if patches is None else a.mat.CreateBlockSmoother(patches)
    return coarse + local
