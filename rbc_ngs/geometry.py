"""Cell shapes, electric domains and their meshes (netgen OCC), membrane triangulation, diameters.

Meshes are built in micrometres (`LENGTH_UNIT` metres per mesh unit) for conditioning; every public
array returned here is in SI metres. Named regions: materials ``cell`` and ``medium``; boundaries
``membrane`` (cell–medium interface), ``electrode_1``/``electrode_2`` (the two faces normal to the
field axis, electrode_1 on the negative side), ``insulated`` (other outer faces), for the
one-eighth model ``symmetry_x``, ``symmetry_y``, ``symmetry_z`` (the cut planes x = 0, ...) and,
when the cell is split by a plane (``split_axis``), ``cell_interior`` (the cut, inside the cell).
"""
from __future__ import annotations

import collections
import dataclasses
import functools
import math

import numpy as np

from .canonical import identity
from .checks import choice, is_real, real, reals
from .units import LENGTH_UNIT, option


# Table 2: meridional section of the RBC (Evans–Fung)
RBC_RADIUS = 3.91e-6
RBC_COEFFICIENTS = (0.207161, 2.002558, -1.122762)

REGION_NAMES = ("cell", "medium")
BOUNDARY_NAMES = ("membrane", "electrode_1", "electrode_2", "insulated",
                  "symmetry_x", "symmetry_y", "symmetry_z", "cell_interior")


def biconcave_profile(r, radius: float = RBC_RADIUS, coefficients=RBC_COEFFICIENTS):
    """Half thickness f(r) of the biconcave cell, eq. (58) with Table 2 (r and result in m)."""
    c0, c1, c2 = coefficients
    s = np.clip(np.asarray(r, dtype=float) / radius, -1.0, 1.0) ** 2
    return 0.5 * radius * np.sqrt(1.0 - s) * (c0 + c1 * s + c2 * s * s)


def _positive(name: str, values) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"{name} must be finite and > 0, got {values!r}")
    return v


def biconcave_solid(radius: float = RBC_RADIUS, coefficients=RBC_COEFFICIENTS, n_points: int = 61):
    """OCC solid of the RBC (mesh units), symmetry axis z, by revolution of eq. (58).

    One spline runs through the whole meridian, top pole → rim → bottom pole, parametrised by
    r = R sin t, z = (R/2) cos t (C0 + C1 sin²t + C2 sin⁴t): smooth across the rim (where dz/dr is
    infinite) and with points naturally clustered there; a segment on the axis closes it.
    """
    from netgen.occ import Axis, Face, Pnt, Segment, SplineInterpolation, Wire, Z

    R = _positive("radius", radius) / LENGTH_UNIT
    c0, c1, c2 = coefficients
    t = np.linspace(0.0, math.pi, n_points)
    r = R * np.sin(t)
    z = 0.5 * R * np.cos(t) * (c0 + c1 * np.sin(t) ** 2 + c2 * np.sin(t) ** 4)
    r[0] = r[-1] = 0.0
    points = [Pnt(float(a), 0.0, float(b)) for a, b in zip(r, z)]
    wire = Wire([SplineInterpolation(points), Segment(points[-1], points[0])])
    return Face(wire).Revolve(Axis((0, 0, 0), Z), 360)


def ellipsoid_solid(semi_axes):
    """OCC ellipsoid (mesh units) with semi-axes (ax, ay, az) in m along x, y, z.

    It is the unit sphere stretched by diag(ax, ay, az). The sphere's parametrisation has two
    poles (degenerate edges) and a seam (a meridian from pole to pole); they are placed outside
    the closed octant x, y, z ≥ 0 (poles ±(1, −1, 1)/√3, seam through (−1, −1, 0)/√2; the
    stretch maps each octant onto itself), so the cut of the one-eighth model meets a smooth
    patch. With the poles on the coordinate axes and the seam in the plane y = 0 — netgen's
    Ellipsoid along the axes — the cut planes run through both, and netgen fails on the octant
    of e.g. semi-axes (3, 2, 1) µm or (2, 5, 1) µm.
    """
    from netgen.occ import Axes, Dir, Ellipsoid, gp_GTrsf

    ax, ay, az = _positive("semi_axes", semi_axes) / LENGTH_UNIT
    # netgen: Ellipsoid(Axes(p, n, h), r, r, r) is a sphere with poles ±n and its seam towards h
    sphere = Ellipsoid(Axes((0, 0, 0), n=Dir(1, -1, 1), h=Dir(-1, -1, 0)), 1.0, 1.0, 1.0)
    return gp_GTrsf([ax, 0, 0, 0, ay, 0, 0, 0, az])(sphere)


def check_rotation(rotation, name: str = "rotation") -> np.ndarray:
    """`rotation` (3 rows of 3 numbers) as a float array if it is a proper rotation matrix
    (orthogonal to 1e-10, determinant +1), else ValueError naming `name`."""
    bad = ValueError(f"{name} must be a proper 3×3 rotation matrix (3 rows of 3 numbers), "
                     f"got {rotation!r}")
    if isinstance(rotation, (str, bytes)) or not hasattr(rotation, "__len__") or len(rotation) != 3:
        raise bad
    rows = []
    for row in rotation:
        if isinstance(row, (str, bytes)) or not hasattr(row, "__len__") or len(row) != 3 \
                or not all(is_real(x) for x in row):
            raise bad
        rows.append([float(x) for x in row])
    R = np.array(rows)
    if not np.all(np.isfinite(R)) or not np.allclose(R @ R.T, np.eye(3), atol=1e-10) \
            or np.linalg.det(R) < 0:
        raise bad
    return R


def rotated(solid, rotation):
    """The solid rotated by a 3×3 rotation matrix about the origin (identity: unchanged)."""
    rotation = check_rotation(rotation)
    if np.allclose(rotation, np.eye(3)):
        return solid
    from netgen.occ import Axis, Dir

    # axis–angle from the matrix
    angle = math.acos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0))
    w = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                  rotation[1, 0] - rotation[0, 1]])
    if np.linalg.norm(w) < 1e-12:  # angle = π: axis from the symmetric part
        vals, vecs = np.linalg.eigh((rotation + np.eye(3)) / 2.0)
        w = vecs[:, np.argmax(vals)]
    axis = w / np.linalg.norm(w)
    return solid.Rotate(Axis((0, 0, 0), Dir(*map(float, axis))), math.degrees(angle))


class MeshingError(RuntimeError):
    """netgen could not mesh a domain; the message names the shape and the sizes used."""


def _generate(geometry, description: str, **options):
    """``geometry.GenerateMesh(**options)`` (sizes in mesh units), netgen's failure as
    :class:`MeshingError` naming `description` and the options in SI."""
    from netgen.libngpy._meshing import NgException

    try:
        return geometry.GenerateMesh(**options)
    except NgException as exc:
        sizes = ", ".join(f"{k}={v * LENGTH_UNIT:.3g} m" if k == "maxh" else f"{k}={v:g}"
                          for k, v in options.items() if k != "perfstepsend")
        raise MeshingError(f"netgen could not mesh {description} ({sizes}): {exc}") from None


CELL_SHAPES = ("biconcave", "ellipsoid", "sphere")


@dataclasses.dataclass(frozen=True)
class CellShape:
    """The unloaded cell, centred at the origin, symmetric about the three coordinate planes.

    ``shape``: ``"biconcave"`` (eq. (58), symmetry axis z; `radius` is R, default Table 2's
    3.91 µm, and scales the whole profile), ``"sphere"`` (`radius` required) or ``"ellipsoid"``
    (`semi_axes` (ax, ay, az) along x, y, z required). Lengths in m. The config section ``[cell]``.
    """

    shape: str = "biconcave"
    radius: float | None = option(None, "m", "cell radius")
    semi_axes: tuple | None = option(None, "m", "cell semi-axes")

    def __post_init__(self):
        choice("shape", self.shape, CELL_SHAPES)
        if self.shape == "ellipsoid":
            if self.radius is not None:
                raise ValueError("radius must not be given for shape 'ellipsoid' (use semi_axes)")
            if self.semi_axes is None:
                raise ValueError("semi_axes (m) are required for shape 'ellipsoid'")
            object.__setattr__(self, "semi_axes",
                               reals("semi_axes", self.semi_axes, 3, 0.0, low_open=True))
            return
        if self.semi_axes is not None:
            raise ValueError(f"semi_axes must not be given for shape {self.shape!r} (use radius)")
        if self.radius is None and self.shape == "sphere":
            raise ValueError("radius (m) is required for shape 'sphere'")
        radius = RBC_RADIUS if self.radius is None else self.radius
        object.__setattr__(self, "radius", real("radius", radius, 0.0, low_open=True))

    @property
    def half_extents(self) -> np.ndarray:
        """Half extents (m) of the cell along x, y, z (its bounding box)."""
        if self.shape == "ellipsoid":
            return np.array(self.semi_axes)
        if self.shape == "sphere":
            return np.full(3, self.radius)
        s = np.linspace(0.0, 1.0, 20001)  # eq. (58) in s = (r/R)², its maximum sampled to 1e-8 R
        thickness = biconcave_profile(self.radius * np.sqrt(s), self.radius).max()
        return np.array([self.radius, self.radius, thickness])

    @property
    def diameter(self) -> float:
        """The largest diameter (m): no rotation of the cell makes it longer along any axis."""
        return 2.0 * float(self.half_extents.max())

    @property
    def pole_height(self) -> float:
        """z (m) where the membrane crosses the positive z axis (the biconcave dimple: f(0))."""
        if self.shape == "biconcave":
            return float(biconcave_profile(0.0, self.radius))
        return float(self.half_extents[2])

    def solid(self):
        """The OCC solid (mesh units)."""
        if self.shape == "biconcave":
            return biconcave_solid(self.radius)
        axes = self.semi_axes if self.shape == "ellipsoid" else (self.radius,) * 3
        return ellipsoid_solid(axes)


@dataclasses.dataclass
class ElectricDomain:
    """A meshed electric domain: the NGSolve mesh (in mesh units) and what built it."""

    mesh: object                 # ngsolve.Mesh, curved to `order`
    order: int
    field_axis: int              # axis normal to the electrodes
    symmetric: bool              # one-eighth model (symmetry planes x=y=z=0)
    half_lengths: np.ndarray     # half extents of the box (m)
    unit: float = LENGTH_UNIT    # metres per mesh unit
    # a mesh without CAD geometry (mirrored, remeshed) is curved by this deformation
    # (VectorH1 GridFunction, mesh units, :func:`curve_membrane`) instead of ``Curve``
    curvature: object | None = None
    # face descriptor numbers (1-based) of the membrane faces on the positive side of the plane
    # through the centre normal to the field axis (all of them in the one-eighth model), fixed when
    # the mesh is built; None if a membrane face straddles that plane (see :func:`positive_faces`)
    positive_faces: tuple | None = None


def _outer_box(half_lengths, symmetric: bool, field_axis: int):
    """Box (mesh units) with faces named electrode_1/2 (normal to field_axis), insulated, symmetry_*."""
    from netgen.occ import X, Y, Z, Box, Pnt

    h = np.asarray(half_lengths) / LENGTH_UNIT
    lo = np.zeros(3) if symmetric else -h
    box = Box(Pnt(*lo), Pnt(*h))
    box.faces.name = "insulated"
    for k, axis in enumerate((X, Y, Z)):
        if symmetric:
            box.faces.Min(axis).name = "symmetry_" + "xyz"[k]
        elif k == field_axis:
            box.faces.Min(axis).name = "electrode_1"
        if k == field_axis:
            box.faces.Max(axis).name = "electrode_2"
    return box


def _check_domain_options(half_lengths, field_axis, order, membrane_h, far_h, refinements,
                          split_axis) -> float:
    """ValueError naming an option of :func:`electric_domain` outside its accepted values;
    returns the far-field size (default: a tenth of the largest half length)."""
    if field_axis not in (0, 1, 2):
        raise ValueError(f"field_axis must be 0, 1 or 2, got {field_axis!r}")
    if int(order) != order or order < 1:
        raise ValueError(f"order must be an integer ≥ 1, got {order!r}")
    _positive("membrane_h", membrane_h)
    if int(refinements) != refinements or refinements < 0:
        raise ValueError(f"refinements must be an integer ≥ 0, got {refinements!r}")
    if split_axis not in (None, 0, 1, 2):
        raise ValueError(f"split_axis must be None, 0, 1 or 2, got {split_axis!r}")
    return float(np.max(half_lengths)) / 10.0 if far_h is None else float(_positive("far_h", far_h))


def electric_domain(cell, half_lengths, *, field_axis: int = 0, symmetric: bool = False,
                    order: int = 2, membrane_h: float = 0.5e-6, far_h: float | None = None,
                    grading: float = 0.3, curvaturesafety: float = 2.0,
                    split_axis: int | None = None, refinements: int = 0,
                    shape: str = "the cell") -> ElectricDomain:
    """Mesh the cell (OCC solid in mesh units, centred at the origin) inside a box.

    `half_lengths` (m) are the box half extents; `membrane_h` (m) is the mesh size on the membrane,
    independent of `far_h` (m, default: a tenth of the largest half length). With `symmetric`, only
    the octant x, y, z ≥ 0 is meshed (the cell must be symmetric about the three coordinate planes).
    `grading` and `curvaturesafety` are netgen's (a larger `curvaturesafety` refines where the
    membrane is strongly curved). `split_axis` (full model only) cuts the cell by the plane through
    the origin normal to that axis, so that no membrane element straddles it (half-cell resultants
    are then integrated exactly); the cut is the interior boundary ``cell_interior``.
    `refinements` uniform refinements (each splits every tetrahedron into 8, new boundary points on
    the geometry) follow the generation — an exact h-family for convergence studies. Raises
    :class:`MeshingError` if netgen fails, its message naming `shape` (words) and the sizes.
    """
    from netgen.occ import Box, Glue, OCCGeometry, Pnt
    from ngsolve import Mesh

    half_lengths = _positive("half_lengths", half_lengths)
    far_h = _check_domain_options(half_lengths, field_axis, order, membrane_h, far_h, refinements,
                                  split_axis)
    description = (f"the {'one-eighth' if symmetric else 'full'} domain of {shape} in a box of "
                   f"half lengths {', '.join(f'{v:.3g}' for v in half_lengths)} m, "
                   f"membrane_h={membrane_h:.3g} m")
    box = _outer_box(half_lengths, symmetric, field_axis)
    scale = np.max(half_lengths / LENGTH_UNIT)
    cut_axes = (0, 1, 2) if symmetric else () if split_axis is None else (split_axis,)
    if symmetric:
        cell = cell * Box(Pnt(0, 0, 0), Pnt(*(half_lengths / LENGTH_UNIT)))
    elif split_axis is not None:
        lo = -half_lengths / LENGTH_UNIT
        lo[split_axis] = 0.0
        positive = Box(Pnt(*lo), Pnt(*(half_lengths / LENGTH_UNIT)))
        cell = Glue([cell * positive, cell - positive])
    cell.mat("cell")
    for face in cell.faces:
        face.name = "membrane"
        face.maxh = membrane_h / LENGTH_UNIT
    medium = box - cell
    medium.mat("medium")
    # the cut faces of the cell (plane faces through the origin) are not membrane
    for face in cell.faces:
        c = face.center
        for k in cut_axes:
            if abs((c.x, c.y, c.z)[k]) < 1e-9 * scale:
                face.name = f"symmetry_{'xyz'[k]}" if symmetric else "cell_interior"
                face.maxh = 1e99
    geo = OCCGeometry(Glue([cell, medium]))
    ngmesh = _generate(geo, description, maxh=far_h / LENGTH_UNIT, grading=grading,
                       curvaturesafety=curvaturesafety)
    for _ in range(refinements):
        ngmesh.Refine()
    mesh = Mesh(ngmesh)
    mesh.Curve(int(order))
    return ElectricDomain(mesh=mesh, order=int(order), field_axis=field_axis, symmetric=symmetric,
                          half_lengths=half_lengths,
                          positive_faces=positive_faces(ngmesh, field_axis))


def positive_faces(ngmesh, axis: int, bcname: str = "membrane") -> tuple | None:
    """Face descriptor numbers (1-based) of the `bcname` faces with x_axis ≥ 0 on the mesh as it
    stands (call it on the mesh as built, centred at the origin); None if a face has vertices on
    both sides of the plane x_axis = 0 (tolerance 1e-9 × the membrane's extent).

    The half of the membrane is then a set of faces: it is what the half-cell resultant
    (:func:`rbc_ngs.electric.half_cell_force`) integrates, whatever the membrane's later motion,
    and it survives a remesh (which keeps the face descriptors).
    """
    _, tris, face = membrane_elements(ngmesh, bcname)
    coordinate = np.asarray(ngmesh.Coordinates())[:, axis][tris]
    tol = 1e-9 * np.ptp(coordinate)
    faces = np.unique(face)
    low = np.array([coordinate[face == f].min() for f in faces])
    high = np.array([coordinate[face == f].max() for f in faces])
    if np.any((low < -tol) & (high > tol)):
        return None
    return tuple(int(f) for f in faces[low >= -tol])


# Mesh reuse within one process (parameter studies): points that differ only in electrical
# parameters or frequency mesh the same domain; ngsolve.Mesh objects are not sent between processes
# (an unpickled curved mesh can lose its geometry), so each worker keeps its own.
_reuse = {"size": 0, "domains": collections.OrderedDict()}


def reuse_meshes(size: int = 4) -> None:
    """Keep the last `size` domains built by :func:`ellipsoid_domain` and :func:`chamber_domain`
    in this process and return them again for identical arguments, undeformed
    (``UnsetDeformation``: a caller may have moved the mesh). ``size = 0`` turns reuse off and
    empties the cache (the default: every call meshes anew). A reused domain shares its mesh
    with earlier callers: they must not keep using it, as a parameter-study worker does not."""
    if int(size) != size or size < 0:
        raise ValueError(f"size must be an integer ≥ 0, got {size!r}")
    _reuse["size"] = int(size)
    domains = _reuse["domains"]
    while len(domains) > size:
        domains.popitem(last=False)


def _reusable(build):
    """`build` (returns an ElectricDomain) served from the cache of :func:`reuse_meshes`."""
    @functools.wraps(build)
    def cached(*args, **kwargs):
        if _reuse["size"] == 0:
            return build(*args, **kwargs)

        key = identity(build.__name__, args, kwargs)
        domains = _reuse["domains"]
        if key in domains:
            domains.move_to_end(key)
        else:
            domains[key] = build(*args, **kwargs)
            if len(domains) > _reuse["size"]:
                domains.popitem(last=False)
        domain = domains[key]
        domain.mesh.UnsetDeformation()
        return dataclasses.replace(domain)  # callers may rebind its fields, not the cache's
    return cached


@_reusable
def ellipsoid_domain(semi_axes, *, box_factor: float = 80.0, **kwargs) -> ElectricDomain:
    """Ellipsoid (semi-axes in m along x, y, z) in a box whose sides are `box_factor` × the semi-axes."""
    semi_axes = _positive("semi_axes", semi_axes)
    box_factor = float(_positive("box_factor", box_factor))
    if box_factor <= 2.0:
        raise ValueError(f"box_factor must be > 2 (the box must enclose the cell), got {box_factor}")
    shape = f"the ellipsoid of semi-axes {', '.join(f'{a:.3g}' for a in semi_axes)} m"
    return electric_domain(ellipsoid_solid(semi_axes), 0.5 * box_factor * semi_axes, shape=shape,
                           **kwargs)


def icosphere(level: int, radius: float = 1.0):
    """Icosahedron refined `level` times (edge midpoints projected on the sphere): vertices (n, 3)
    (units of `radius`) and outward triangles; 20 · 4^level triangles, no netgen."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
                  (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)], float)
    f = np.array([(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
                  (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
                  (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)])
    v /= np.linalg.norm(v, axis=1)[:, None]
    for _ in range(level):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        mid = v[uniq].mean(axis=1)
        v = np.vstack([v, mid / np.linalg.norm(mid, axis=1)[:, None]])
        ab, bc, ca = (len(v) - len(uniq) + inv.reshape(3, -1)).tolist()
        a, b, c = f.T.tolist()
        f = np.array([[a, ab, ca], [ab, b, bc], [ca, bc, c],
                      [ab, bc, ca]]).transpose(0, 2, 1).reshape(-1, 3)
    return v * radius, f


def icosphere_cell(level: int):
    """Biconcave cell of eq. (58) meshed without netgen (verification meshes of the shell): the
    unit-sphere point (x, y, z) of :func:`icosphere` maps to (R x, R y, z R/2 (C0 + C1 r² + C2 r⁴)),
    r² = x² + y² (the profile with r/R = sin(polar angle), smooth at the rim). Vertices in m."""
    v, f = icosphere(level)
    r2 = v[:, 0] ** 2 + v[:, 1] ** 2
    c0, c1, c2 = RBC_COEFFICIENTS
    h = 0.5 * (c0 + c1 * r2 + c2 * r2 ** 2)
    return np.column_stack([v[:, 0], v[:, 1], v[:, 2] * h]) * RBC_RADIUS, f


def smooth_displacement(vertices, amplitude: float, seed: int):
    """A smooth random field on `vertices` (verification of the shell): the sum of three plane
    waves of wavelength = the cell diameter with random directions, phases and polarisations,
    scaled so that its largest component is `amplitude`."""
    rng = np.random.default_rng(seed)
    u = np.zeros_like(vertices)
    for _ in range(3):
        k = rng.standard_normal(3)
        k *= 2 * np.pi / (2 * RBC_RADIUS * np.linalg.norm(k))
        u += np.sin(vertices @ k + rng.uniform(0, 2 * np.pi))[:, None] * rng.standard_normal(3)
    return amplitude * u / np.abs(u).max()


@dataclasses.dataclass
class MembraneSurface:
    """Triangulation of the membrane: vertices (m), triangles oriented outward (cell → medium).

    `vertex_numbers[i]` is the NGSolve vertex number of vertex i.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    vertex_numbers: np.ndarray


def membrane_elements(ngmesh, bcname: str = "membrane"):
    """The surface elements of boundary `bcname` of a netgen mesh: the one place that reads them.

    Returns (element indices into ``ngmesh.Elements2D()`` — NGSolve's BND element numbers —,
    triangles as 0-based netgen point indices = NGSolve vertex numbers, 1-based face descriptor
    number of each element). Vectorised over the elements; ValueError naming `bcname` if absent.
    """
    names = np.array([ngmesh.FaceDescriptor(i + 1).bcname
                      for i in range(ngmesh.GetNFaceDescriptors())])
    if bcname not in names:
        raise ValueError(f"boundary name {bcname!r} not in the mesh; available: "
                         f"{', '.join(sorted(set(names)))}")
    els = ngmesh.Elements2D().NumPy()
    face = np.asarray(els["index"]).astype(np.int64)
    elements = np.flatnonzero(names[face - 1] == bcname)
    tris = np.asarray(els["nodes"])[elements, :3].astype(np.int64) - 1
    return elements, tris, face[elements]


def membrane_surface(mesh, bcname: str = "membrane", unit: float = LENGTH_UNIT) -> MembraneSurface:
    """Membrane triangulation of an NGSolve mesh (vertices in m, outward orientation).

    netgen orients the triangles of a face so that their normal (right-handed in the vertex
    order) points from the face's ``domin`` into its ``domout``; the triangles of faces whose
    ``domout`` is the cell are reversed. (A geometric test — locating a point just behind each
    triangle — fails on curved meshes, where the flat triangle lies inside the curved cell, and on
    deformed ones; tests/test_electric.py checks the rule on meshes of both orientations.)
    """
    ngmesh = mesh.ngmesh
    _, tris, face_number = membrane_elements(ngmesh, bcname)
    materials = ("",) + tuple(mesh.GetMaterials())  # netgen domain numbers are 1-based
    reverse = np.zeros(len(tris), dtype=bool)
    for f in np.unique(face_number):
        fd = ngmesh.FaceDescriptor(int(f))
        inner, outer = materials[fd.domin], materials[fd.domout]
        if "cell" not in (inner, outer) or inner == outer:
            raise ValueError(f"boundary {bcname!r} must separate the cell from another region; "
                             f"face {f} lies between {inner!r} and {outer!r}")
        reverse[face_number == f] = outer == "cell"
    points = np.asarray(ngmesh.Coordinates())
    used, compact = np.unique(tris, return_inverse=True)
    compact = compact.reshape(tris.shape)
    compact[reverse] = compact[reverse][:, [0, 2, 1]]
    # netgen point i (0-based) is NGSolve vertex i
    return MembraneSurface(vertices=points[used] * unit, triangles=compact, vertex_numbers=used)


def cell_surface(cell: CellShape | str | None = None, *, maxh: float = 0.27e-6) -> MembraneSurface:
    """Closed surface triangulation of a cell alone (for the mechanics), vertices in m, outward.

    `cell`: a :class:`CellShape` or a shape name with its default size (default: the biconcave
    cell of eq. (58)).
    """
    import netgen.meshing as nm
    from netgen.occ import OCCGeometry

    _positive("maxh", maxh)
    cell = CellShape(shape=cell) if isinstance(cell, str) else cell or CellShape()
    solid = cell.solid()
    for face in solid.faces:
        face.name = "membrane"
    ngmesh = _generate(OCCGeometry(solid), f"the {cell.shape} membrane", maxh=maxh / LENGTH_UNIT,
                       perfstepsend=nm.MeshingStep.MESHSURFACE)
    _, tris, _ = membrane_elements(ngmesh, "membrane")
    points = np.asarray(ngmesh.Coordinates())
    used, compact = np.unique(tris, return_inverse=True)
    compact = compact.reshape(tris.shape)
    vertices = points[used]
    # closed surface: the signed enclosed volume fixes the orientation
    a, b, c = (vertices[compact[:, i]] for i in range(3))
    if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() < 0:
        compact = compact[:, [0, 2, 1]]
    return MembraneSurface(vertices=vertices * LENGTH_UNIT, triangles=compact, vertex_numbers=used)


def diameters(vertices, axial_axis, polar_axis) -> tuple[float, float, float]:
    """Axial, transverse and polar diameters (m) of the points `vertices` (n, 3), Fig. 5 / DESIGN.md:
    extents along `axial_axis` (the stretch or field axis), along the in-plane axis perpendicular
    to it and to the cell's symmetry axis (polar × axial), and along `polar_axis` (the symmetry
    axis). The axes need not be unit vectors; they must not be parallel (ValueError).
    """
    a = np.asarray(axial_axis, dtype=float)
    p = np.asarray(polar_axis, dtype=float)
    a, p = a / np.linalg.norm(a), p / np.linalg.norm(p)
    t = np.cross(p, a)
    if np.linalg.norm(t) < 1e-8:
        raise ValueError("axial_axis and polar_axis must not be parallel")
    t /= np.linalg.norm(t)
    x = np.asarray(vertices)
    return tuple(float(np.ptp(x @ e)) for e in (a, t, p))


@_reusable
def chamber_domain(*, cell: CellShape | None = None, electrode_size: float = 50e-6,
                   gap: float = 20e-6, rotation=None, field_axis: int = 0,
                   **kwargs) -> ElectricDomain:
    """The electro-deformation chamber of §5.3 (Fig. 8) with the cell at its centre.

    Two facing square electrodes (side `electrode_size`, m) `gap` apart along `field_axis`, lateral
    walls insulated. `cell` is a :class:`CellShape` (default: the biconcave cell of eq. (58)).
    Unrotated, the biconcave cell's symmetry axis is z and its disc plane contains the field
    axis x, so the axial diameter grows along the field. `rotation` (3×3) turns the cell about its
    centre; remaining keyword arguments go to :func:`electric_domain`.
    """
    cell = cell or CellShape()
    electrode_size = float(_positive("electrode_size", electrode_size))
    gap = float(_positive("gap", gap))
    if gap <= cell.diameter or electrode_size <= cell.diameter:
        raise ValueError(f"gap and electrode_size must exceed the cell diameter "
                         f"{cell.diameter:.3g} m, got gap={gap:.3g} m, "
                         f"electrode_size={electrode_size:.3g} m")
    half = np.full(3, 0.5 * electrode_size)
    half[field_axis] = 0.5 * gap
    solid = cell.solid() if rotation is None else rotated(cell.solid(), rotation)
    return electric_domain(solid, half, field_axis=field_axis, shape=f"the {cell.shape} cell",
                           **kwargs)


# ---------------------------------------------------------------------------------------------
# high-order membrane geometry carried by a deformation (meshes without CAD geometry)
# ---------------------------------------------------------------------------------------------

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
        odd = np.prod(s) < 0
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
    """The chamber of :func:`chamber_domain` (unrotated cell) with a mirror-symmetric mesh.

    The octant x, y, z ≥ 0 is meshed by netgen (`kwargs`: :func:`electric_domain`'s mesh sizes)
    and reflected about the three coordinate planes: every tetrahedron, membrane triangle and
    outer face has its mirror images in the mesh, so a mirror-symmetric problem stays
    mirror-symmetric to solver tolerance (a netgen mesh of the whole chamber is not symmetric).
    The cell is split by the plane normal to the field axis (``cell_interior``), as with
    ``split_axis=field_axis``. Mirrored triangles list their vertices so that the first edge
    (the shell's lattice axis, eq. 48) is the mirror image of the original's. The membrane is
    curved to `order` by the octant's curved geometry, reflected (:func:`curve_membrane`;
    order ≤ 3).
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
    points = np.asarray(ngmesh.Coordinates()).copy()
    scale = np.abs(points).max()
    points[np.abs(points) < 1e-9 * scale] = 0.0  # plane points lie on their planes exactly
    signs = np.array(np.meshgrid([1, -1], [1, -1], [1, -1], indexing="ij")).reshape(3, -1).T
    copies = np.concatenate([points * s for s in signs])
    _, first, merged = np.unique(np.round(copies / (1e-9 * scale)), axis=0, return_index=True,
                                 return_inverse=True)
    merged = merged.ravel().reshape(len(signs), len(points))   # copy k, octant point i → new
    origin = first % len(points)                                  # new point → octant point

    new = nm.Mesh(dim=3)
    ids = [new.Add(nm.MeshPoint(nm.Pnt(*p))) for p in copies[first]]
    for k, name in enumerate(("cell", "cell", "medium")):
        new.SetMaterial(k + 1, name)
    _mirror_faces(new, ngmesh, signs, ids, merged, materials, field_axis)
    volume = ngmesh.Elements3D().NumPy()
    for k, s in enumerate(signs):
        odd = np.prod(s) < 0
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
