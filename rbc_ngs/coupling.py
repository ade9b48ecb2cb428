"""Electro-mechanical coupling (paper §4.3, Fig. 4): mesh motion, nodal loads, fixed-point driver.

One membrane, two modules: the shell elements are exactly the membrane triangles of the electric
mesh (:func:`rbc_ngs.geometry.membrane_surface`). Per potential step the fixed point of Fig. 4 is

    Γ  →  electric problem (16) on the domain bounded by Γ  →  tractions f_Γ (7)₂, (10)
       →  consistent nodal loads (42) ∫ f_Γ λ_i dA on the current (curved) membrane
       →  equilibrium (40)  →  Γ_new,

iterated until the relative change of the nodal coordinates is below δ = 1e-3 (§4.3). The loads are
recomputed on the current geometry at every iteration, so the load stiffness (45) is not needed.

Mesh motion. The membrane displacement is extended into the electric volume as an order-1 vector H1
field (Dirichlet data: the membrane displacement, zero on the outer boundary — on a symmetry plane
of the one-eighth model only the normal component, so that its vertices slip in the plane) and
applied with ``mesh.SetDeformation``. The electric mesh is curved to order p (by ``Curve``, or, for a
mesh without CAD geometry — mirrored or remeshed — by an order-p deformation of its straight
elements, :func:`rbc_ngs.geometry.curve_membrane`, to which the extension is added): the deformed
membrane is the reference (curved) surface plus the piecewise linear interpolant of the vertex
displacements, before and after a :func:`remesh`. Its vertices are exactly the shell's vertices; between
them the reference curvature (a bump of size O(h²κ) over each flat shell triangle) is carried along
unrotated — an O(h²) geometric inconsistency, the same order as the flat shell facets themselves.
The extension operator is updated to the converged configuration when a potential step starts
(:meth:`MeshMotion.rebase`).
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import numpy as np

from .geometry import LENGTH_UNIT

ACCELERATIONS = ("none", "aitken", "anderson")
EXTENSIONS = ("harmonic", "stiffened")
# a remeshed cell whose worst curved element has a smaller mean ratio is filled again (remesh)
SLIVER_QUALITY = 0.1


# ---------------------------------------------------------------------------------------------
# mesh motion
# ---------------------------------------------------------------------------------------------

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

    `displacement` (n, 3), m: the membrane displacement the mesh already contains (a mesh made by
    :func:`remesh`); later displacements are measured from the same membrane reference.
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
        increments and :func:`remesh` (between potential steps, from a valid configuration).
        """
        from ngsolve import TaskManager

        start = time.perf_counter()
        d = np.asarray(displacement, dtype=float)
        if d.shape != (len(self.vertex_numbers), 3) or not np.all(np.isfinite(d)):
            raise ValueError(f"displacement must be a finite ({len(self.vertex_numbers)}, 3) array")
        values = np.zeros((3, self.mesh.nv))
        values[:, self.vertex_numbers] = (d - self._base_displacement).T / self.unit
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

    def restore(self, state: dict) -> None:
        """Return to a base configuration saved by :meth:`state` (the mesh is left in it)."""
        self._base.vec.FV().NumPy()[:] = np.asarray(state["deformation"], dtype=float).ravel()
        self.deformation.vec.data = self._base.vec
        self._displacement = np.array(state["displacement"], dtype=float)
        self._base_displacement = self._displacement
        self._assemble()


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
    :func:`remesh` of the re-curved mesh carries the projected membrane over. The next
    ``motion.apply`` (or ``rebase``) returns the mesh to the motion's own deformation.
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
    far-field size): the medium by its Delaunay mesher, the cell (the domains of material
    ``cell``) by its Delaunay mesher and, if that fill's worst curved element
    (:func:`shape_quality`) is a sliver (below SLIVER_QUALITY), also by its advancing front
    (several times slower), keeping the better fill. The cell is thin and, once stretched, its
    membrane triangles are long; from its surface points alone either fill can make slivers
    spanning it from membrane to membrane that the curved membrane or the next mesh motion
    inverts, and neither fill is always the better one: worst curved element Delaunay / advancing
    front −0.07 / 0.0014–0.14 (coarse chamber at the 3.13 V shape, axial stretch 2; the fill is
    decided by the round-off of its input), 0.087 / −0.105 (netgen chamber, stretch 1.3). A new
    mesh with an inverted curved element (:func:`shape_quality` ≤ 0) raises
    :class:`MeshQualityError`.
    Surface points keep their relative order, so :func:`membrane_surface` of the new mesh lists
    the same membrane vertices and triangles: the shell/electric identity holds. The new mesh has
    no CAD geometry; its membrane is curved instead by the deformation ``curvature``
    (:func:`rbc_ngs.geometry.curve_membrane`) carrying the current membrane's high-order part
    over: the new membrane is the old (moved, order-p) membrane exactly.

    `keep_quality`: a remesh only where the quality asks for it. If every element of the medium
    keeps a relative quality (:meth:`MeshMotion.element_quality`) of at least this, its moved
    tetrahedra are kept; the cell (whose interior the stretch distorts) is first its moved
    tetrahedra improved by netgen's volume optimisation (:func:`_fill`), filled as above only if
    that leaves a sliver (the fills are most of a remesh's cost: docs/validation/results/scaling.md).
    """
    from .geometry import membrane_curvature

    curvature = membrane_curvature(domain.mesh, motion.vertex_numbers, domain.order)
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
    interior points) of :func:`_fill`), its membrane curved by `curvature`."""
    import netgen.meshing as nm
    from ngsolve import Mesh

    from .geometry import ElectricDomain, curve_membrane, membrane_surface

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
    vertex_numbers = membrane_surface(mesh).vertex_numbers
    if len(vertex_numbers) != len(motion.vertex_numbers):
        raise RuntimeError("remeshing changed the membrane vertices")
    deformation = curve_membrane(mesh, vertex_numbers, curvature)
    mesh.SetDeformation(deformation)
    return ElectricDomain(mesh=mesh, order=domain.order, field_axis=domain.field_axis,
                          symmetric=domain.symmetric, half_lengths=domain.half_lengths,
                          unit=domain.unit, curvature=deformation,
                          positive_faces=domain.positive_faces)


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


# ---------------------------------------------------------------------------------------------
# loads on the membrane triangulation
# ---------------------------------------------------------------------------------------------

def consistent_nodal_loads(vertices, triangles, traction) -> np.ndarray:
    """Nodal loads work-conjugate to the P1-interpolated traction on the current triangles, eq. (42).

    With f = Σ_j N_j f_j on triangle e of current area A_e, q_i = ∫ N_i f dA = Σ_j M_ij f_j and
    ∫ N_i N_j dA = A_e (1 + δ_ij)/12, i.e. q_i = A_e (f_i + f_a + f_b + f_c)/12. `vertices` (n, 3)
    in m, `traction` (n, 3) in N/m² at the vertices; the result (n, 3) is in N.
    """
    x = np.asarray(vertices, dtype=float)
    tri = np.asarray(triangles, dtype=np.int64)
    f = np.asarray(traction, dtype=float)
    if f.shape != x.shape:
        raise ValueError(f"traction must have the shape of vertices {x.shape}, got {f.shape}")
    area = 0.5 * np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]),
                                axis=1)
    total = f[tri].sum(axis=1)
    loads = np.zeros_like(f)
    for k in range(3):
        np.add.at(loads, tri[:, k], (area / 12.0)[:, None] * (f[tri[:, k]] + total))
    return loads


def area_gradients(vertices, triangles) -> np.ndarray:
    """∂A_e/∂x_k (m) of the flat triangles' areas, shape (m, 3, 3): for triangle (x0, x1, x2) with
    unit normal n̂, ∂A/∂x_k = ½ n̂ × (x_{k+2} − x_{k+1}) (indices mod 3) — half the in-plane
    outward normal of the edge opposite vertex k times its length."""
    x = np.asarray(vertices, dtype=float)[np.asarray(triangles, dtype=np.int64)]
    normal = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    unit = normal / np.linalg.norm(normal, axis=1, keepdims=True)
    opposite = np.roll(x, -2, axis=1) - np.roll(x, -1, axis=1)       # x_{k+2} − x_{k+1}
    return 0.5 * np.cross(unit[:, None, :], opposite)


def tension_nodal_loads(vertices, triangles, tension) -> np.ndarray:
    """Nodal loads (N, shape (n, 3)) of an isotropic in-plane membrane stress t_e (N/m, one value
    per triangle) on the current triangles: q_i = −Σ_e t_e ∂A_e/∂x_i.

    Eqs. (1) and (3): the membrane term of the electric energy varies as
    δE = ∫_Γ t_Γ div_τ δs dA, and div_τ δs dA = δ(dA), so with t frozen (the fixed point
    re-evaluates it on every geometry, as it does the tractions) δE = Σ_e t_e δA_e; by eq. (42)
    −q·δa = δE, i.e. q_i = −Σ_e t_e ∂A_e/∂x_i. A negative t (eq. (5): ⟨t_Γ⟩ = −¼ C ``|[Ψ]|²`` < 0)
    therefore pushes the vertices towards larger area. Each element's loads are those of a
    function of its area, so they have zero resultant and zero moment (rigid-motion invariance);
    on a closed triangulation inscribed in a sphere of radius R with uniform t,
    Σ_i q_i·x_i/R = −2tA/R (A is homogeneous of degree 2 in x): the pressure-equivalent −2t/R.
    """
    t = np.asarray(tension, dtype=float)
    tri = np.asarray(triangles, dtype=np.int64)
    if t.shape != (len(tri),) or not np.all(np.isfinite(t)):
        raise ValueError(f"tension must be a finite array of one value per triangle "
                         f"({len(tri)},) in N/m, got shape {t.shape}")
    element = -t[:, None, None] * area_gradients(vertices, tri)
    loads = np.zeros(np.shape(vertices))
    for k in range(3):
        np.add.at(loads, tri[:, k], element[:, k])
    return loads


def _cross_matrices(a) -> np.ndarray:
    """S(a) with S(a) b = a × b, for a of shape (..., 3): shape (..., 3, 3)."""
    z = np.zeros(a.shape[:-1])
    return np.stack([np.stack([z, -a[..., 2], a[..., 1]], axis=-1),
                     np.stack([a[..., 2], z, -a[..., 0]], axis=-1),
                     np.stack([-a[..., 1], a[..., 0], z], axis=-1)], axis=-2)


# c[k, j] = ∂e_k/∂x_j for the edge e_k = x_{k+2} − x_{k+1} opposite vertex k
_EDGE_SIGNS = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])


def area_hessians(vertices, triangles) -> np.ndarray:
    """∂²A_e/∂x_k∂x_j (dimensionless) of the flat triangles' areas, shape (m, 9, 9), rows and
    columns (vertex k, component a) as 3 k + a.

    With n = (x1 − x0) × (x2 − x0) = 2A n̂, ∂n/∂x_j = S(e_j) (S(a) b = a × b, e_j the edge
    x_{j+2} − x_{j+1} opposite vertex j) and ∂A/∂x_k = −½ S(e_k) n̂ (:func:`area_gradients`):
    ∂²A/∂x_k∂x_j = −S(e_k) (I − n̂ n̂ᵀ) S(e_j) / (4A) + ½ c_kj S(n̂), c_kj = ∂e_k/∂x_j = ±1, 0.
    """
    x = np.asarray(vertices, dtype=float)[np.asarray(triangles, dtype=np.int64)]
    normal = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    twice_area = np.linalg.norm(normal, axis=1)
    unit = normal / twice_area[:, None]
    edges = _cross_matrices(np.roll(x, -2, axis=1) - np.roll(x, -1, axis=1))   # S(e_k)
    projector = np.eye(3) - unit[:, :, None] * unit[:, None, :]
    hessian = -np.einsum("ekab,ebc,ejcd->ekajd", edges, projector, edges) \
        / (2.0 * twice_area)[:, None, None, None, None]
    hessian += 0.5 * _EDGE_SIGNS[None, :, None, :, None] \
        * _cross_matrices(unit)[:, None, :, None, :]
    return hessian.reshape(len(x), 9, 9)


class MembraneTension:
    """`model` plus the work of a frozen isotropic membrane stress t_e (N/m, one value per
    triangle) on the area change, E_t(u) = Σ_e t_e (A_e(x) − A_e(X)), x = X + u: the energy of the
    stress of eq. (5), δE_t = ∫_Γ t_Γ div_τ δs dA (eq. (3)), whose force −∂E_t/∂x is
    :func:`tension_nodal_loads`.

    As a dead load those forces miss their stiffness ∂²E_t/∂x² = Σ_e t_e ∂²A_e/∂x²
    (:func:`area_hessians`), which for t < 0 is negative (the stress grows the area; with it
    frozen, an in-plane compression); here it is part of the tangent, so Newton and its line
    search see the total potential energy. The fixed point re-evaluates t_e on each new geometry,
    as it does the tractions. Provides the interface of
    :func:`rbc_ngs.mechanics.newton.solve_load_steps`: ``vertices``, ``energy(u)`` (the model's
    terms, ``'tension'`` and ``'total'``), ``internal_force(u)``, ``tangent(u)`` (the model's
    tangent with the tension's Hessian added to its sparse part); ``loads(u)`` are the tension's
    nodal loads q_t (N), so that internal_force = model.internal_force − q_t.
    """

    def __init__(self, model, triangles, tension):
        self.model = model
        self.vertices = model.vertices
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.tension = np.asarray(tension, dtype=float)
        if self.tension.shape != (len(self.triangles),) or not np.all(np.isfinite(self.tension)):
            raise ValueError(f"tension must be a finite array of one value per triangle "
                             f"({len(self.triangles)},) in N/m, got shape {self.tension.shape}")
        self._reference_areas = self._areas(np.zeros_like(self.vertices))
        dofs = (3 * self.triangles[:, :, None] + np.arange(3)).reshape(-1, 9)
        self._rows = np.repeat(dofs, 9, axis=1).ravel()
        self._cols = np.tile(dofs, (1, 9)).ravel()

    def _areas(self, u):
        x = (self.vertices + u)[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)

    def loads(self, u) -> np.ndarray:
        """The tension's nodal loads q_t = −∂E_t/∂x (N, (n, 3)) at u."""
        return tension_nodal_loads(self.vertices + u, self.triangles, self.tension)

    def energy(self, u) -> dict:
        energies = dict(self.model.energy(u))
        energies["tension"] = float(self.tension @ (self._areas(u) - self._reference_areas))
        energies["total"] += energies["tension"]
        return energies

    def internal_force(self, u) -> np.ndarray:
        return self.model.internal_force(u) - self.loads(u)

    def tangent(self, u):
        import scipy.sparse as sp

        from .mechanics.model import ShellTangent

        K = self.model.tangent(u)
        values = self.tension[:, None, None] * area_hessians(self.vertices + u, self.triangles)
        n = K.sparse.shape[0]
        stiffness = sp.csr_matrix((values.ravel(), (self._rows, self._cols)), shape=(n, n))
        # the stiffness's pattern lies in the shell's (a triangle's vertices are in its patch):
        # the model's factorisation, which reuses that pattern, serves the sum as well
        return ShellTangent(K.sparse + stiffness, K.volume_coefficient, K.volume_gradient,
                            K.factorisation)


# ---------------------------------------------------------------------------------------------
# fixed point
# ---------------------------------------------------------------------------------------------

class _Plain:
    """No acceleration: x_{k+1} = G(x_k)."""

    def __call__(self, x, g):
        return g


class _Aitken:
    """Aitken's dynamic relaxation (Irons & Tuck 1969; Küttler & Wall 2008): with r_k = G(x_k) − x_k,
    ω_k = −ω_{k−1} r_{k−1}·(r_k − r_{k−1}) / |r_k − r_{k−1}|², x_{k+1} = x_k + ω_k r_k (ω_0 = 1).
    """

    def __init__(self):
        self.omega, self.previous = 1.0, None

    def __call__(self, x, g):
        r = g - x
        if self.previous is not None:
            dr = r - self.previous
            self.omega = -self.omega * float(self.previous @ dr) / float(dr @ dr)
        self.previous = r
        return x + self.omega * r


class _Anderson:
    """Anderson acceleration (type II, depth m, no damping; Walker & Ni 2011): with the last m
    differences ΔR of residuals r = G(x) − x and ΔG of the values G(x), γ = argmin |r_k − ΔR γ| and
    x_{k+1} = G(x_k) − ΔG γ.
    """

    def __init__(self, depth: int = 5):
        self.depth, self.r, self.g = depth, [], []

    def __call__(self, x, g):
        self.r.append(g - x)
        self.g.append(g)
        self.r, self.g = self.r[-self.depth - 1:], self.g[-self.depth - 1:]
        if len(self.r) == 1:
            return g
        dR = np.column_stack(np.diff(self.r, axis=0))
        dG = np.column_stack(np.diff(self.g, axis=0))
        gamma = np.linalg.lstsq(dR, self.r[-1], rcond=None)[0]
        return g - dG @ gamma


def accelerator(name: str):
    """A fresh fixed-point update rule: ``"none"``, ``"aitken"`` or ``"anderson"``."""
    if name not in ACCELERATIONS:
        raise ValueError(f"acceleration must be one of {', '.join(ACCELERATIONS)}, got {name!r}")
    return {"none": _Plain, "aitken": _Aitken, "anderson": _Anderson}[name]()


class FixedPointError(RuntimeError):
    """The fixed-point iteration did not converge within the allowed number of iterations."""


@dataclasses.dataclass
class FixedPointResult:
    solution: np.ndarray     # G(x_k) at the accepted iterate
    iterations: int          # number of evaluations of G
    changes: list            # relative change of each iteration


def centred(reference) -> np.ndarray:
    """The reference vertices (n, 3) about their centroid, flat: X_ref of :func:`relative_change`."""
    reference = np.asarray(reference, dtype=float)
    return (reference - reference.mean(axis=0)).ravel()


def relative_change(x, g, reference) -> float:
    """The fixed point's test quantity, ‖G(x) − x‖ / ‖X_ref + G(x)‖ (flat vectors, `reference`
    from :func:`centred`)."""
    return float(np.linalg.norm(g - x) / np.linalg.norm(reference + g))


def fixed_point(G: Callable, x0, reference, *, tol: float = 1e-3, max_iterations: int = 12,
                acceleration: str = "none") -> FixedPointResult:
    """Solve x = G(x) for a displacement x of the membrane vertices (§4.3, Fig. 4).

    Convergence (the paper's test): the relative change of the nodal coordinates X = X_ref + x,

        ``|X_new − X| / |X_new| = |G(x_k) − x_k| / |X_ref + G(x_k)| < tol``,

    Euclidean norms over all vertex coordinates, X_ref measured from the reference centroid. The
    accepted state is G(x_k), the equilibrium under the loads of Γ_k. `acceleration` updates the
    displacement map (the accelerated iterate x_{k+1} replaces G(x_k) only as the next argument).
    Raises :class:`FixedPointError` after `max_iterations` evaluations of G.
    """
    reference = centred(reference)
    shape = np.shape(x0)
    x = np.asarray(x0, dtype=float).ravel()
    update = accelerator(acceleration)
    changes = []
    for k in range(1, max_iterations + 1):
        g = np.asarray(G(x.reshape(shape)), dtype=float).ravel()
        change = relative_change(x, g, reference)
        changes.append(change)
        if not math.isfinite(change):
            break
        if change < tol:
            return FixedPointResult(g.reshape(shape), k, changes)
        x = update(x, g)
    raise FixedPointError(f"fixed point not converged in {len(changes)} iterations "
                          f"(relative changes {', '.join(f'{c:.2e}' for c in changes)})")


# ---------------------------------------------------------------------------------------------
# potential steps
# ---------------------------------------------------------------------------------------------

def voltage_schedule(voltage_max: float, steps: int) -> np.ndarray:
    """Applied potentials of the steps, quadratic spacing Ψ_k = Ψ_max (k/N)², k = 1..N (§5.3)."""
    if not (isinstance(steps, (int, np.integer)) and steps > 0):
        raise ValueError(f"steps must be an integer > 0, got {steps!r}")
    if not (math.isfinite(voltage_max) and voltage_max >= 0.0):
        raise ValueError(f"voltage_max must be finite and ≥ 0 V, got {voltage_max!r}")
    k = np.arange(1, steps + 1)
    return voltage_max * (k / steps) ** 2


def extrapolate(voltage: float, states) -> np.ndarray:
    """Predicted displacement at potential `voltage` from converged states ``[(Ψ_i, u_i)]``: the
    polynomial through them in the load parameter λ = Ψ² (Lagrange form; the Maxwell tractions (10)
    scale with Ψ²), of degree len(states) − 1. A repeated λ counts once (its last state). The
    fixed point of a new step starts there, so that it iterates only on the prediction's error."""
    by_load = {float(v) ** 2: np.asarray(u, dtype=float) for v, u in states}
    loads, target = list(by_load), float(voltage) ** 2
    prediction = np.zeros_like(next(iter(by_load.values())))
    for i, (load, u) in enumerate(by_load.items()):
        weight = math.prod((target - other) / (load - other)
                           for j, other in enumerate(loads) if j != i)
        prediction += weight * u
    return prediction


def split_voltage(previous: float, target: float) -> float:
    """Potential halving the load increment of a step (the load scales with Ψ², eq. 10)."""
    return math.sqrt(0.5 * (previous ** 2 + target ** 2))


def continuation(step: Callable, state, voltages, *, max_splits: int = 4,
                 on_step: Callable | None = None, failures=(FixedPointError,)):
    """Advance `state` through the potentials `voltages`, splitting steps that fail (§4.3).

    ``step(state, voltage) -> state`` solves one potential step from the converged `state`
    (``state.voltage`` is its potential) or raises one of `failures`; a failed step is split at
    :func:`split_voltage` and the halves are attempted in turn, at most `max_splits` times per
    scheduled potential.
    ``on_step(state, scheduled)`` is called after every converged step (`scheduled`: the step is one
    of `voltages`, not an intermediate one). Returns the final state; a step that still fails after
    `max_splits` splits re-raises its error (the last converged state has been passed to `on_step`).
    """
    for target in voltages:
        pending = [float(target)]
        depth = 0
        while pending:
            voltage = pending[-1]
            try:
                state = step(state, voltage)
            except failures:
                if depth >= max_splits:
                    raise
                depth += 1
                pending.append(split_voltage(state.voltage, voltage))
                continue
            pending.pop()
            if on_step is not None:
                on_step(state, not pending)
    return state
