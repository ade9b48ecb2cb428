"""Cell shapes, electric domains and their meshes (netgen OCC), membrane triangulation, diameters.

Meshes are built in micrometres (`LENGTH_UNIT` metres per mesh unit,
:data:`rbc_ngs.units.LENGTH_UNIT`) for conditioning; every public array returned here is in SI
metres. Named regions: materials ``cell`` and ``medium`` (and ``nucleus``); boundaries
``membrane`` (cell–medium interface), ``envelope`` (nucleus–cell interface),
``electrode_1``/``electrode_2`` (the two faces normal to the field axis, electrode_1 on the
negative side), ``insulated`` (other outer faces), for the one-eighth model ``symmetry_x``,
``symmetry_y``, ``symmetry_z`` (the cut planes x = 0, ...) and, when the cell is split by a plane
(``split_axis``), ``cell_interior`` (the cut, inside the cell).

The modules, each re-exported here (``from rbc_ngs.geometry import chamber_domain``):

- :mod:`~rbc_ngs.geometry.shapes`: the cell (:class:`~rbc_ngs.geometry.CellShape`, eq. (58)
  with Table 2, ellipsoids), its OCC solid and rotations;
- :mod:`~rbc_ngs.geometry.meshing`: netgen's mesh generation, its failure as
  :class:`~rbc_ngs.geometry.MeshingError`;
- :mod:`~rbc_ngs.geometry.domains`: a cell meshed in a box
  (:func:`~rbc_ngs.geometry.electric_domain`, :func:`~rbc_ngs.geometry.ellipsoid_domain`) and
  the per-process cache of built domains (:func:`~rbc_ngs.geometry.reuse_meshes`);
- :mod:`~rbc_ngs.geometry.chamber`: the chamber of §5.3 (:func:`~rbc_ngs.geometry.chamber_domain`);
- :mod:`~rbc_ngs.geometry.mirror`: octant mirroring (:func:`~rbc_ngs.geometry.mirror_octant`)
  and the mirrored chamber;
- :mod:`~rbc_ngs.geometry.surface`: the membrane triangulation
  (:func:`~rbc_ngs.geometry.membrane_surface`, :func:`~rbc_ngs.geometry.cell_surface`) and the
  diameters of Fig. 5;
- :mod:`~rbc_ngs.geometry.curvature`: the curved membrane (and envelope) of meshes without CAD
  geometry;
- :mod:`~rbc_ngs.geometry.testmeshes`: netgen-free meshes for the shell's verification.
"""
from __future__ import annotations

from ..units import LENGTH_UNIT
from .chamber import chamber_domain
from .curvature import (MembraneCurvature, curve_interfaces, curve_membrane, interface_curvatures,
                        membrane_curvature)
from .domains import (BOUNDARY_NAMES, REGION_NAMES, ElectricDomain, electric_domain,
                      ellipsoid_domain, positive_faces, reuse_meshes)
from .meshing import MeshingError
from .mirror import mirror_octant, mirrored_chamber_domain, octant_reflections
from .shapes import (CELL_SHAPES, NUCLEUS_MIN_GAP, NUCLEUS_SHAPES, RBC_COEFFICIENTS, RBC_RADIUS,
                     CellShape, biconcave_profile, biconcave_solid, check_rotation, ellipsoid_solid,
                     nucleus_axes, rotated)
from .surface import (INTERFACES, MembraneSurface, cell_surface, diameters, membrane_elements,
                      membrane_surface)
from .testmeshes import icosphere, icosphere_cell, smooth_displacement

__all__ = [
    "BOUNDARY_NAMES", "CELL_SHAPES", "INTERFACES", "LENGTH_UNIT", "NUCLEUS_MIN_GAP",
    "NUCLEUS_SHAPES", "nucleus_axes", "RBC_COEFFICIENTS", "RBC_RADIUS",
    "REGION_NAMES", "CellShape", "ElectricDomain", "MembraneCurvature", "MembraneSurface",
    "MeshingError", "biconcave_profile", "biconcave_solid", "cell_surface", "chamber_domain",
    "check_rotation", "curve_interfaces", "curve_membrane", "diameters", "electric_domain", "ellipsoid_domain",
    "ellipsoid_solid", "icosphere", "icosphere_cell", "interface_curvatures", "membrane_curvature", "membrane_elements",
    "membrane_surface", "mirror_octant", "mirrored_chamber_domain", "octant_reflections",
    "positive_faces", "reuse_meshes", "rotated", "smooth_displacement",
]
