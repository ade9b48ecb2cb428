"""The unloaded cell: the biconcave profile of eq. (58) with Table 2, ellipsoids and spheres, their
OCC solids (mesh units) and rotations of them.

:class:`CellShape` is the configuration section ``[cell]``; everything that meshes a cell starts
from its :meth:`CellShape.solid`.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..canonical import added_field
from ..checks import choice, is_real, real, reals
from ..units import LENGTH_UNIT, option

# Table 2: meridional section of the RBC (Evans–Fung)
RBC_RADIUS = 3.91e-6
RBC_COEFFICIENTS = (0.207161, 2.002558, -1.122762)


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


CELL_SHAPES = ("biconcave", "ellipsoid", "sphere")
#: Shapes of a nucleus (``[cell] nucleus``); ``"none"``: the cell has none.
NUCLEUS_SHAPES = ("none", "sphere", "ellipsoid")
#: Smallest gap (m) between a nucleus and the membrane, along each axis: each semi-axis of the
#: nucleus is at most the cell's minus this (room for the cytoplasm's elements).
NUCLEUS_MIN_GAP = 0.2e-6


def nucleus_axes(nucleus: str, radius, semi_axes, cell_shape: str, cell_half_extents):
    """The semi-axes (m, array of 3) of a centred nucleus, or None for ``nucleus = "none"``.

    `nucleus` is one of :data:`NUCLEUS_SHAPES`; ``"sphere"`` needs `radius`, ``"ellipsoid"``
    `semi_axes` (along x, y, z), and the other size must be None (as must both without a
    nucleus). A nucleus is allowed in sphere and ellipsoid cells (a biconcave cell is 0.8 µm thick
    at its centre) and must fit inside with :data:`NUCLEUS_MIN_GAP` to spare on every axis.
    ValueError naming the offending option otherwise.
    """
    choice("nucleus", nucleus, NUCLEUS_SHAPES)
    given = {"nucleus_radius": radius, "nucleus_semi_axes": semi_axes}
    wanted = {"none": None, "sphere": "nucleus_radius", "ellipsoid": "nucleus_semi_axes"}[nucleus]
    for name, value in given.items():
        if value is not None and name != wanted:
            raise ValueError(f"{name} must not be given for nucleus = {nucleus!r}"
                             + (" (no nucleus)" if nucleus == "none" else ""))
    if nucleus == "none":
        return None
    if given[wanted] is None:
        raise ValueError(f"{wanted} (m) is required for nucleus = {nucleus!r}")
    if cell_shape == "biconcave":
        raise ValueError("nucleus must be 'none' for the biconcave cell (0.8 µm thick at its "
                         f"centre); accepted in shapes 'sphere' and 'ellipsoid', got {nucleus!r}")
    axes = (np.full(3, real("nucleus_radius", radius, 0.0, low_open=True)) if nucleus == "sphere"
            else np.array(reals("nucleus_semi_axes", semi_axes, 3, 0.0, low_open=True)))
    room = np.asarray(cell_half_extents, dtype=float) - NUCLEUS_MIN_GAP
    if np.any(axes > room):
        raise ValueError(f"{wanted} must fit inside the cell with a gap of {NUCLEUS_MIN_GAP:g} m: "
                         f"each semi-axis at most {', '.join(f'{v:.4g}' for v in room)} m "
                         f"(x, y, z), got {', '.join(f'{v:.4g}' for v in axes)} m")
    return axes


@dataclasses.dataclass(frozen=True)
class CellShape:
    """The unloaded cell, centred at the origin, symmetric about the three coordinate planes.

    ``shape``: ``"biconcave"`` (eq. (58), symmetry axis z; `radius` is R, default Table 2's
    3.91 µm, and scales the whole profile), ``"sphere"`` (`radius` required) or ``"ellipsoid"``
    (`semi_axes` (ax, ay, az) along x, y, z required). Lengths in m. The config section ``[cell]``.

    `nucleus`: ``"none"`` (default), ``"sphere"`` (`nucleus_radius`) or ``"ellipsoid"``
    (`nucleus_semi_axes`), centred, in sphere and ellipsoid cells only (:func:`nucleus_axes`).
    """

    shape: str = "biconcave"
    radius: float | None = option(None, "m", "cell radius")
    semi_axes: tuple | None = option(None, "m", "cell semi-axes")
    nucleus: str = added_field("none")
    nucleus_radius: float | None = option(None, "m", "nucleus radius", added=True)
    nucleus_semi_axes: tuple | None = option(None, "m", "nucleus semi-axes", added=True)

    def __post_init__(self):
        self._check_shape()
        axes = nucleus_axes(self.nucleus, self.nucleus_radius, self.nucleus_semi_axes, self.shape,
                            self.half_extents if self.shape != "biconcave" else np.zeros(3))
        if axes is not None:
            name = "nucleus_radius" if self.nucleus == "sphere" else "nucleus_semi_axes"
            object.__setattr__(self, name, float(axes[0]) if self.nucleus == "sphere"
                               else tuple(float(v) for v in axes))

    @property
    def nucleus_semi_axis_values(self) -> np.ndarray | None:
        """Semi-axes (m) of the nucleus along x, y, z; None without one."""
        if self.nucleus == "none":
            return None
        if self.nucleus == "sphere":
            return np.full(3, self.nucleus_radius)
        return np.array(self.nucleus_semi_axes)

    def _check_shape(self):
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

    def check_no_nucleus(self, experiment: str) -> None:
        """ValueError unless the cell has no nucleus: `experiment` does not model one."""
        if self.nucleus != "none":
            raise ValueError(f"cell.nucleus must be 'none': {experiment} does not model a nucleus "
                             f"(the ellipsoid and electrodeform experiments do), got {self.nucleus!r}")

    def nucleus_solid(self):
        """The OCC solid of the nucleus (mesh units), None without one."""
        axes = self.nucleus_semi_axis_values
        return None if axes is None else ellipsoid_solid(axes)
