"""The electro-deformation chamber of §5.3 (Fig. 8): two facing electrodes with the cell between."""
from __future__ import annotations

import numpy as np

from .domains import ElectricDomain, _reusable, electric_domain
from .shapes import CellShape, _positive, rotated


@_reusable
def chamber_domain(*, cell: CellShape | None = None, electrode_size: float = 50e-6,
                   gap: float = 20e-6, rotation=None, field_axis: int = 0,
                   **kwargs) -> ElectricDomain:
    """The electro-deformation chamber of §5.3 (Fig. 8) with the cell at its centre.

    Two facing square electrodes (side `electrode_size`, m) `gap` apart along `field_axis`, lateral
    walls insulated. `cell` is a :class:`~rbc_ngs.geometry.CellShape` (default: the biconcave
    cell of eq. (58)). Unrotated, the biconcave cell's symmetry axis is z and its disc plane
    contains the field axis x, so the axial diameter grows along the field. `rotation` (3×3)
    turns the cell (and its nucleus, ``cell.nucleus``, centred) about its centre; remaining
    keyword arguments go to
    :func:`~rbc_ngs.geometry.electric_domain`.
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
    solid, nucleus = cell.solid(), cell.nucleus_solid()
    if rotation is not None:
        solid = rotated(solid, rotation)
        nucleus = None if nucleus is None else rotated(nucleus, rotation)
    shape = f"the {cell.shape} cell" + ("" if nucleus is None else f" with a {cell.nucleus} nucleus")
    return electric_domain(solid, half, field_axis=field_axis, shape=shape, nucleus=nucleus,
                           **kwargs)
