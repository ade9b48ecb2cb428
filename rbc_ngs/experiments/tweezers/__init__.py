"""Optical-tweezers stretching of a RBC (paper §5.2, Fig. 5–7): ``rbc-ngs tweezers``.

The full cell (``[cell]``, :class:`~rbc_ngs.geometry.CellShape`: by default the biconcave cell of
eq. 58, Table 2; symmetry axis z) is discretised with the shell model of
§4.2 and the membrane law of Table 3. Two rigid beads hold the rim at the diametrically opposite
points (±R, 0, 0) (the cell's extreme points along x): the contact nodes of a bead are those within half the contact diameter D (1.1 µm)
of its rim point, and they share one x-displacement (one reduced dof per bead, rigid bead), on which
the bead force ±F acts (distributed over the contact nodes by their lumped areas; with the shared
dof only the total enters the equilibrium (40)). F grows in uniform load steps to F_max, each solved
by Newton's method with adaptive sub-steps (:mod:`rbc_ngs.mechanics.newton`); the load path also
stops at the forces of the measurements, where the diameters are compared with them.

Symmetry (``symmetry``). The loaded problem is symmetric about the planes x = 0, y = 0 and z = 0.

- ``"eighth"`` (default; the paper's one-eighth model): the membrane mesh is one eighth of the cell
  (x, y, z ≥ 0, meshed by netgen) mirrored to the full closed surface, and the displacements are
  restricted to mirror-symmetric fields by ``u = T ũ``: the mirror images of a node share its
  displacement up to the signs of the mirrors, and a node on a symmetry plane does not move across
  it. This removes all six rigid-body motions. By the principle of symmetric criticality a
  symmetric equilibrium of the reduced problem is an equilibrium of the full cell: the constrained
  dofs carry no reaction (reported). Modes that break the symmetry are excluded, as in the paper.
- ``"none"``: any closed mesh (``cell_surface``, which is not mirror symmetric) and no symmetry
  imposed. The rigid beads already forbid rotations about y and z (they would move the contact
  nodes by different amounts along x); the four remaining rigid-body motions are removed by
  supports that the symmetric solution satisfies, at the poles P± (where the membrane crosses the z
  axis; the biconcave cell's (0, 0, ±f(0))): u_x(P+) = 0,
  u_y(P+) = u_y(P−) = 0, u_z(P+) = −u_z(P−). They are minimal and the loads self-equilibrated, so
  their reactions vanish. Without the symmetry, the compressed flanks of the rim (y ≈ ±2.5 µm) can
  buckle out of plane at the larger forces, which the Newton solver may not get through.

The largest reaction at the constrained dofs divided by F is ``max_reaction_relative``.

Diameters (Fig. 5, DESIGN.md): axial = extent of the deformed cell along x (the stretch axis),
transverse = along y, polar = along z (the symmetry axis). They are compared with the optical
tweezers measurements of Mills et al. (2004) shipped in ``rbc_ngs/data``.

Python: ``simulate(Settings(...), *, stops=None, on_step=None, out=None, progress=False,
overwrite=False) -> Result``; ``Result.to_dict()`` is the JSON of ``rbc-ngs tweezers --json``.

The modules, each re-exported here (``from rbc_ngs.experiments.tweezers import simulate``):

- :mod:`~rbc_ngs.experiments.tweezers.settings`: the inputs (``Settings``), the resolutions and
  ``Result``;
- :mod:`~rbc_ngs.experiments.tweezers.surface`: the membrane mesh (the mirrored eighth);
- :mod:`~rbc_ngs.experiments.tweezers.beads`: contact nodes, constraints, the load pattern;
- :mod:`~rbc_ngs.experiments.tweezers.simulation`: ``simulate`` and its load or time path;
- :mod:`~rbc_ngs.experiments.tweezers.records`: the reported numbers;
- :mod:`~rbc_ngs.experiments.tweezers.mills`: the measurements of Mills et al. (2004);
- :mod:`~rbc_ngs.experiments.tweezers.files`: the outputs and the checkpoint;
- :mod:`~rbc_ngs.experiments.tweezers.command`: the command's flags and summary.

The relaxation time η_s/µ0 is :func:`rbc_ngs.mechanics.dynamics.relaxation_time`.
"""
from __future__ import annotations

from ...mechanics.dynamics import relaxation_time
from . import files
from .beads import contact_nodes, symmetric_constraints, tweezers_constraints
from .command import add_arguments, summary
from .files import OUTPUT_FILES, write_outputs
from .mills import MILLS2004, compare_with_mills, load_mills2004
from .records import recovery_time, step_record, time_record
from .settings import RESOLUTIONS, SYMMETRIES, Result, Settings
from .simulation import load_factors, simulate
from .surface import eighth_cell_surface

__all__ = [
    "MILLS2004", "OUTPUT_FILES", "RESOLUTIONS", "SYMMETRIES", "Result", "Settings",
    "add_arguments", "compare_with_mills", "contact_nodes", "eighth_cell_surface", "files",
    "load_factors", "load_mills2004", "recovery_time", "relaxation_time", "simulate",
    "step_record", "summary", "symmetric_constraints", "time_record", "tweezers_constraints",
    "write_outputs",
]
