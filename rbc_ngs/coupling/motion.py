"""Mesh motion of the electric domain with the membrane (paper §4.3, Fig. 4).

One membrane, two modules: the shell elements are exactly the membrane triangles of the electric
mesh (:func:`rbc_ngs.geometry.membrane_surface`), and the electric domain follows the membrane.
The membrane displacement is extended into the electric volume as an order-1 vector H1
field (Dirichlet data: the membrane displacement, zero on the outer boundary — on a symmetry plane
of the one-eighth model only the normal component, so that its vertices slip in the plane) and
applied with ``mesh.SetDeformation``; a nucleus translates with the cell's centre
(:func:`centre_displacement`). The electric mesh is curved to order p (by ``Curve``, or, for a
mesh without CAD geometry — mirrored or remeshed — by an order-p deformation of its straight
elements, :func:`rbc_ngs.geometry.curve_membrane`, to which the extension is added): the deformed
membrane is the reference (curved) surface plus the piecewise linear interpolant of the vertex
displacements, before and after a remesh (:func:`rbc_ngs.coupling.remeshing.remesh`). Its vertices
are exactly the shell's vertices; between
them the reference curvature (a bump of size O(h²κ) over each flat shell triangle) is carried along
unrotated — an O(h²) geometric inconsistency, the same order as the flat shell facets themselves.
The extension operator is updated to the converged configuration when a potential step starts
(:meth:`MeshMotion.rebase`).
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..units import LENGTH_UNIT

EXTENSIONS = ("harmonic", "stiffened")


def centre_displacement(displacement) -> np.ndarray:
    """The displacement (3,) of the cell's centre: the mean of the membrane vertices'
    `displacement` (n, 3) — by which a nucleus, not yet deformable, moves rigidly."""
    return np.asarray(displacement, dtype=float).mean(axis=0)


def _envelope_vertices(mesh) -> np.ndarray | None:
    """The NGSolve vertex numbers of the nuclear envelope of `mesh`; None without a nucleus."""
    from ..geometry import membrane_elements

    if "nucleus" not in mesh.GetMaterials():
        return None
    return np.unique(membrane_elements(mesh.ngmesh, "envelope")[1])


class MeshQualityError(RuntimeError):
    """The extended displacement degrades an element of the electric mesh beyond the threshold."""


def _mean_ratio(F) -> np.ndarray:
    """Mean ratio ``η = det F / (|F|²_F / 3)^{3/2}`` of maps F (..., 3, 3): 1 for a rotation and
    scaling, → 0 as the image degenerates (flattening, shear, needle), < 0 where it is inverted."""
    # the determinant written out: np.linalg.det's LU per 3 × 3 matrix is several times slower
    det = (F[..., 0, 0] * (F[..., 1, 1] * F[..., 2, 2] - F[..., 1, 2] * F[..., 2, 1])
           - F[..., 0, 1] * (F[..., 1, 0] * F[..., 2, 2] - F[..., 1, 2] * F[..., 2, 0])
           + F[..., 0, 2] * (F[..., 1, 0] * F[..., 2, 1] - F[..., 1, 1] * F[..., 2, 0]))
    return det / (np.einsum("...ij,...ij->...", F, F) / 3.0) ** 1.5


# the regular tetrahedron of unit edge: its edge vectors from vertex 0 (columns)
_REGULAR = np.array([[1.0, 0.5, 0.5], [0.0, 0.5 * math.sqrt(3), math.sqrt(3) / 6],
                     [0.0, 0.0, math.sqrt(2.0 / 3.0)]])


def shape_quality(mesh, quadrature_order: int = 2) -> float:
    """Minimum mean ratio of the (curved, deformed) elements of `mesh` against the regular
    tetrahedron, over the quadrature points: η of J R⁻¹ (J the Jacobian of the element map from
    NGSolve's reference tetrahedron, whose edges from its vertex (0,0,0) are the unit vectors;
    R the edges of the regular one, so J R⁻¹ maps the regular tetrahedron onto the element).
    1 for a regular tetrahedron, < 0 if an element is inverted somewhere. Unlike
    :meth:`MeshMotion.quality` (the distortion by the motion) it measures the mesh itself, e.g. a
    remeshed one."""
    from ngsolve import TET, VOL, IntegrationRule, specialcf

    points = mesh.MapToAllElements(IntegrationRule(TET, quadrature_order), VOL)
    J = np.asarray(specialcf.JacobianMatrix(3)(points)).reshape(-1, 3, 3)
    return float(_mean_ratio(J @ np.linalg.inv(_REGULAR)).min())


class MeshMotion:
    """Moves the (curved) electric mesh with the membrane: extension + ``SetDeformation``.

    `vertex_numbers[i]` is the NGSolve vertex number of membrane vertex i (as in
    :class:`rbc_ngs.geometry.MembraneSurface`). Dirichlet data: the membrane displacement on
    `bcname`, zero on the outer faces (on ``symmetry_x|y|z`` the normal component only: vertices
    slip in the symmetry planes); interior faces other than the membrane (e.g. the cut
    ``cell_interior`` of a split cell) move freely. `extension`:

    - ``"harmonic"``: componentwise Laplace problem, −Δd = 0;
    - ``"stiffened"`` (default): linear elasticity (λ = μ) whose stiffness on element K is
      ``|K|_min/|K|``, so small elements (those near the membrane) move almost rigidly
      (Jacobian-based stiffening, Stein, Tezduyar & Benney 2003). On the chamber mesh it keeps
      every element valid at the paper's 2.5 V shape (axial stretch 1.8, applied affinely), where
      the harmonic extension inverts elements of the medium.

    A nucleus (the region ``nucleus`` of a nucleated cell) moves rigidly with the cell: its
    envelope is Dirichlet data too, the translation by the cell's :func:`centre_displacement`, so
    that the extension inside it, of constant data, is that translation (to round-off: a
    constant field has no energy in either extension); the nucleus does not deform.

    `displacement` (n, 3), m: the membrane displacement the mesh already contains (a mesh made by
    :func:`~rbc_ngs.coupling.remeshing.remesh`); later displacements are measured from the same
    membrane reference.
    `curvature`: the deformation that curves a mesh without CAD geometry (``domain.curvature``);
    the mesh's deformation is then that curvature plus the extension.

    Updated reference: the extension operator is assembled on a *base* configuration, initially
    the reference mesh; :meth:`rebase` (called when a potential step starts) re-assembles
    it on the current configuration, and later displacements are extended as increments from
    the base. Large deformations are thus reached in small, nearly linear increments, while within
    one potential step the operator is fixed and the fixed-point map stays continuous (for the
    same reason one extension is used throughout, with no fallback chain). A mesh update is a pair
    of triangular solves with the factorised operator.
    """

    def __init__(self, mesh, vertex_numbers, *, displacement=None, extension: str = "stiffened",
                 min_quality: float = 0.1, unit: float = LENGTH_UNIT, bcname: str = "membrane",
                 quadrature_order: int = 2, curvature=None):
        from ngsolve import TET, VOL, GridFunction, IntegrationRule, VectorH1, specialcf

        if extension not in EXTENSIONS:
            raise ValueError(f"extension must be one of {', '.join(EXTENSIONS)}, got {extension!r}")
        if not 0.0 < min_quality < 1.0:
            raise ValueError(f"min_quality must lie in (0, 1), got {min_quality!r}")
        self.mesh = mesh
        self.vertex_numbers = np.asarray(vertex_numbers, dtype=np.int64)
        self.extension = extension
        self.min_quality = float(min_quality)
        self.unit = float(unit)  # metres per mesh unit
        mesh.UnsetDeformation()
        if bcname not in mesh.GetBoundaries():
            raise ValueError(f"boundary {bcname!r} not in the mesh; available: "
                             f"{sorted(set(mesh.GetBoundaries()))}")
        ngmesh = mesh.ngmesh
        faces = [ngmesh.FaceDescriptor(i + 1) for i in range(ngmesh.GetNFaceDescriptors())]
        outer = {f.bcname for f in faces if f.domin == 0 or f.domout == 0}  # not interior cuts
        # a symmetry plane x_c = 0 fixes the normal component only: its vertices slip in-plane
        fixed = (outer | {bcname}) - {f"symmetry_{c}" for c in "xyz"}
        self._envelope = _envelope_vertices(mesh)  # Dirichlet data too: the nucleus is rigid
        if self._envelope is not None:
            fixed |= {"envelope"}
        self.space = VectorH1(mesh, order=1, **{
            f"dirichlet{c}": "|".join(sorted(fixed | ({f"symmetry_{c}"} & outer))) for c in "xyz"})
        # the mesh's deformation: the extension's P1 field, plus the curvature of a mesh without
        # CAD geometry (its high-order membrane, in the curvature's space)
        self.curvature = curvature
        space = self.space if curvature is None else curvature.space
        self.deformation = GridFunction(space)        # current deformation (mesh units)
        self._base = GridFunction(space)              # deformation of the base configuration
        self._increment = GridFunction(self.space)    # the extension of an increment
        if curvature is not None:
            self.deformation.vec.data = curvature.vec
            self._base.vec.data = curvature.vec
            mesh.SetDeformation(self.deformation)
        n = len(self.vertex_numbers)
        self._base_displacement = (np.zeros((n, 3)) if displacement is None
                                   else np.array(displacement, dtype=float).reshape(n, 3))
        self._displacement = self._base_displacement
        self._tets = np.asarray(ngmesh.Elements3D().NumPy()["nodes"])[:, :4].astype(np.int64) - 1
        self._vertices = np.asarray(ngmesh.Coordinates())
        rule = IntegrationRule(TET, quadrature_order)
        points = mesh.MapToAllElements(rule, VOL).reshape(len(self._tets), len(rule))
        self._jacobian = specialcf.JacobianMatrix(3)
        J = self._jacobians(points.ravel()).reshape(len(self._tets), len(rule), 3, 3)
        # an element whose Jacobian is the same at all its points is affine, and stays so (the
        # motion is P1): its F is that of its vertices; only the curved ones need their points
        size = np.abs(J).max(axis=(1, 2, 3))[:, None, None, None]
        curved = np.any(np.abs(J - J[:, :1]) > 1e-12 * size, axis=(1, 2, 3))
        self._curved, self._straight_tets = np.flatnonzero(curved), self._tets[~curved]
        self._points = points[self._curved].ravel()
        self._reference_inverse = np.linalg.inv(J[self._curved].reshape(-1, 3, 3))
        self._reference_edges_inverse = np.linalg.inv(self._straight_edges())
        self._assemble()
        self.last = None

    def _vertex_values(self, gf) -> np.ndarray:
        """The vertex values (3, nv) of a deformation (the first nv dofs of each component)."""
        return gf.vec.FV().NumPy().reshape(3, -1)[:, :self.mesh.nv]

    def _assemble(self):
        """Assemble and factorise the extension operator on the base configuration."""
        from ngsolve import (BilinearForm, GridFunction, InnerProduct, L2, Grad, Sym, TaskManager,
                             div, dx)

        u, v = self.space.TnT()
        if self.extension == "harmonic":
            form = InnerProduct(Grad(u), Grad(v))
        else:  # stiffness |K|_min/|K| from the volumes of the straight base tets
            points = self._vertices + self._vertex_values(self._base).T
            edges = points[self._tets[:, 1:]] - points[self._tets[:, :1]]
            volume = np.abs(np.linalg.det(edges)) / 6.0
            stiffness = GridFunction(L2(self.mesh, order=0))
            stiffness.vec.FV().NumPy()[:] = volume.min() / volume
            form = stiffness * (2.0 * InnerProduct(Sym(Grad(u)), Sym(Grad(v))) + div(u) * div(v))
        self.mesh.SetDeformation(self._base)
        a = BilinearForm(self.space, symmetric=True)
        a += form * dx
        with TaskManager():
            a.Assemble()
            self._inverse = a.mat.Inverse(self.space.FreeDofs(), inverse="sparsecholesky")
        self.mesh.SetDeformation(self.deformation)
        self._matrix = a.mat

    def _jacobians(self, points) -> np.ndarray:
        """Jacobian matrices of the (possibly deformed) element maps at mapped `points`."""
        from ngsolve import TaskManager

        with TaskManager():
            return np.asarray(self._jacobian(points)).reshape(-1, 3, 3)

    def _straight_edges(self) -> np.ndarray:
        """Edge matrices (columns x_k − x_0, k = 1, 2, 3) of the affine elements through the
        currently deformed vertices, (elements, 3, 3)."""
        x = self._vertices + self._vertex_values(self.deformation).T
        tets = self._straight_tets
        return (x[tets[:, 1:]] - x[tets[:, :1]]).transpose(0, 2, 1)

    def quality(self) -> float:
        """Minimum relative element quality of the currently deformed mesh (against the reference).

        At every quadrature point F = J_def J_ref⁻¹ is the gradient of the mesh motion; its mean
        ratio ``η = det F / (|F|²_F / 3)^{3/2}`` is 1 for a rotation-and-scaling, tends to 0 as the
        element degenerates (flattening, shear, needle) and is negative where it is inverted. On
        an affine element F is constant: that of its vertex edges, D_def D_ref⁻¹.
        """
        return float(self.element_quality().min())

    def element_quality(self) -> np.ndarray:
        """The relative quality of :meth:`quality` per element of the mesh (its minimum over the
        element's quadrature points), in the order of the mesh's elements."""
        curved = _mean_ratio(self._jacobians(self._points) @ self._reference_inverse)
        quality = np.empty(len(self._tets))
        quality[self._curved] = curved.reshape(len(self._curved), -1).min(axis=1) \
            if len(self._curved) else curved
        straight = np.ones(len(self._tets), dtype=bool)
        straight[self._curved] = False
        quality[straight] = _mean_ratio(self._straight_edges() @ self._reference_edges_inverse)
        return quality

    def apply(self, displacement) -> dict:
        """Deform the mesh so that membrane vertex i moves by ``displacement[i]`` (m).

        Returns ``{"quality", "seconds"}``. Raises :class:`MeshQualityError` (leaving the mesh in
        its base configuration) if the quality falls below `min_quality`; the remedies are smaller
        increments and :func:`~rbc_ngs.coupling.remeshing.remesh` (between potential steps, from a
        valid configuration).
        """
        from ngsolve import TaskManager

        start = time.perf_counter()
        d = np.asarray(displacement, dtype=float)
        if d.shape != (len(self.vertex_numbers), 3) or not np.all(np.isfinite(d)):
            raise ValueError(f"displacement must be a finite ({len(self.vertex_numbers)}, 3) array")
        values = np.zeros((3, self.mesh.nv))
        values[:, self.vertex_numbers] = (d - self._base_displacement).T / self.unit
        if self._envelope is not None:
            values[:, self._envelope] = centre_displacement(d - self._base_displacement)[:, None] \
                / self.unit
        increment = self._increment
        increment.vec.FV().NumPy()[:] = values.ravel()
        residual = increment.vec.CreateVector()
        with TaskManager():
            residual.data = -(self._matrix * increment.vec)
            increment.vec.data += self._inverse * residual
        gf = self.deformation
        gf.vec.data = self._base.vec
        self._vertex_values(gf)[:] += increment.vec.FV().NumPy().reshape(3, -1)
        self.mesh.SetDeformation(gf)
        q = self.quality()
        if q < self.min_quality:
            gf.vec.data = self._base.vec
            self.mesh.SetDeformation(gf)
            raise MeshQualityError(
                f"mesh motion ({self.extension} extension): element quality {q:.3g} below the "
                f"threshold {self.min_quality}; the displacement increment is too large for this "
                f"electric mesh — take a smaller step from the base configuration or remesh")
        self._displacement = d.copy()
        self.last = {"quality": q, "seconds": time.perf_counter() - start}
        return self.last

    def rebase(self) -> None:
        """Make the current configuration the base of later extensions (re-assemble, factorise)."""
        self._base.vec.data = self.deformation.vec
        self._base_displacement = self._displacement
        self._assemble()

    @property
    def base_displacement(self) -> np.ndarray:
        """The membrane displacement (n, 3), m, of the base configuration."""
        return self._base_displacement

    def state(self) -> dict:
        """The base configuration: ``{"deformation": (3, ndof) mesh units, "displacement": (n, 3) m}``
        (ndof: the dofs per component of the deformation's space, nv at order 1)."""
        return {"deformation": self._base.vec.FV().NumPy().reshape(3, -1).copy(),
                "displacement": self._base_displacement.copy()}

    def operator(self) -> tuple:
        """The extension operator of the current base and its factorisation, for
        :meth:`restore` of this base's :meth:`state`."""
        return self._matrix, self._inverse

    def restore(self, state: dict, operator: tuple | None = None) -> None:
        """Return to a base configuration saved by :meth:`state` (the mesh is left in it);
        `operator`: that base's :meth:`operator` (else it is assembled and factorised anew)."""
        self._base.vec.FV().NumPy()[:] = np.asarray(state["deformation"], dtype=float).ravel()
        self.deformation.vec.data = self._base.vec
        self._displacement = np.array(state["displacement"], dtype=float)
        self._base_displacement = self._displacement
        if operator is None:
            self._assemble()
        else:
            self._matrix, self._inverse = operator
            self.mesh.SetDeformation(self.deformation)


def project_membrane(domain, motion: MeshMotion, projection, *, bcname: str = "membrane"):
    """Re-curve the moved membrane onto a known surface: after ``motion.apply``, the membrane of
    ``domain.mesh`` becomes the order-p interpolant (p = ``domain.order``) of its image under
    `projection`, its vertices staying where the motion put them.

    `projection` is a 3-vector CoefficientFunction of the current coordinates ``(x, y, z)`` (mesh
    units) onto the target surface (e.g. the radial projection onto an ellipsoid; it must keep a
    symmetry plane's points in the plane). The moved membrane is the reference membrane's curved
    geometry plus the P1 interpolant of the vertex displacements: its bumps over the flat
    triangles are those of the reference shape, carried along unrotated and unstretched — an O(h²)
    error of position where the target's curvature differs from the reference's (see the module
    docstring). Projected, the bumps are the target's, with the interpolation error O(h^(p+1)) of a
    directly meshed and curved target.

    The correction (projection − position on the membrane, order p, its vertex values set to 0:
    the shell's vertices are kept exactly) is added to the motion's deformation in a VectorH1 space
    of order p, which is set on the mesh and returned (mesh units); off the membrane it is 0, the
    adjacent elements following through the shape functions' extension as with ``Curve``.
    :func:`~rbc_ngs.coupling.remeshing.remesh` of the re-curved mesh carries the projected
    membrane over. The next ``motion.apply`` (or ``rebase``) returns the mesh to the motion's own
    deformation.
    """
    from ngsolve import CF, GridFunction, VectorH1, x, y, z

    mesh, p = domain.mesh, int(domain.order)
    space = VectorH1(mesh, order=p)
    total, correction = GridFunction(space), GridFunction(space)
    own = motion.deformation.vec.FV().NumPy().reshape(3, -1)
    combined = total.vec.FV().NumPy().reshape(3, -1)
    if own.shape == combined.shape:     # the motion's deformation has order p (a curvature)
        combined[:] = own
    else:                               # order 1: its vertex values (the first nv dofs)
        combined[:, :mesh.nv] = own[:, :mesh.nv]
    mesh.SetDeformation(total)          # the moved mesh, now in the space of order p
    correction.Set(projection - CF((x, y, z)), definedon=mesh.Boundaries(bcname))
    values = correction.vec.FV().NumPy().reshape(3, -1)
    values[:, :mesh.nv] = 0.0
    combined += values
    mesh.SetDeformation(total)
    return total
