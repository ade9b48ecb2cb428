"""`rbc-ngs electrodeform`: electro-deformation of a RBC between two electrodes (paper §5.3, Fig. 8–10).

The cell (``[cell]``, :class:`~rbc_ngs.geometry.CellShape`; by default the biconcave cell of
eq. 58) sits at the centre of the chamber of Fig. 8 (two facing square
electrodes, `gap` apart along the field axis x, insulated lateral walls, Table 1 media, double layer
C_e). Its disc plane contains the field axis (`rotation` turns the cell about its centre; only
the difference of the two electrode potentials matters, so Ψ is applied as ±Ψ/2). A voltage Ψ at `frequency` is raised in `steps`
quadratically spaced potential steps to `voltage_max`; each step is solved by the fixed point of
Fig. 4 (:mod:`rbc_ngs.coupling`): electric problem (16) on the current geometry → Maxwell tractions
(7)₂, (10) on the curved membrane → consistent nodal loads (42) ∫ f_Γ λ_i dA
(:func:`rbc_ngs.electric.nodal_loads`) → Newton equilibrium (40) from the previous equilibrium →
new geometry, until the relative change of the nodal coordinates is < δ. With
``electrostatic_tension`` the membrane stress ⟨t_Γ⟩ = −¼ C ``|[Ψ]|²`` of eq. (5) is added (the
paper drops it, §2.1): per fixed-point iteration t_e is evaluated on the current geometry, as the
tractions are, and its work on the area change Σ_e t_e (A_e − A0_e) is part of the potential
energy of the Newton solve (:class:`rbc_ngs.coupling.MembraneTension`), so that its negative
stiffness is in the tangent; as a dead load (its nodal loads alone) the fixed point diverged. With
Table 3's area modulus it grows the area by 16 % at 2.5 V, see docs/validation/results/electrodeform.md.

The shell elements are the membrane triangles of the electric mesh. The full cell is modelled (the
shell model needs a closed surface); the mesh is split by the plane x = 0 so that the half-cell
resultant is integrated over whole elements (the faces of the half are fixed when the mesh is
built, ``ElectricDomain.positive_faces``); ``applied_half_force_x_N`` is the x component of the sum
of the Maxwell nodal loads of that half, which equals the resultant to round-off. Rigid-body
motions are removed by six minimal constraints (:func:`~rbc_ngs.coupling.problem.minimal_constraints`), which leave the
cell centred between the electrodes.

Outputs (``--out DIR``): ``state.json`` (written after every converged step: inputs, the step table
and the displacement and load of the last step — ``--resume`` continues from it), a VTK series
``electrodeform.pvd`` of ``membrane_NNN.vtp`` (displacement, traction, transmembrane potential
[Ψ], nodal_load_N), ``electrodeform.csv`` (the step table) and ``fig10.png`` (diameters and
half-cell force versus Ψ, the paper's Fig. 10), also of the converged steps of a run that fails or
is interrupted. A folder holding the outputs of an earlier run is refused unless ``--resume`` (the
same inputs; the solver controls ``--max-splits``, ``--max-iterations``, ``--acceleration``, ``--coupling`` may
change, e.g. to get through the step that failed) or ``--overwrite`` (removes them, and only them).
After a resume the wall times and counts cover the whole run (``resumed``: the part before it).
A time-dependent run (:mod:`~rbc_ngs.experiments.electrodeform.in_time`) checkpoints every accepted
time state instead (``electrodeform_state.json``, ``electrodeform_state_NNN.npz``,
``electrodeform_electric_NNN.npz``; :mod:`~rbc_ngs.experiments.electrodeform.files`), which
``--resume`` continues in the same way.

Python: ``simulate(Settings(...), *, stops=None, on_step=None, out=None, progress=False,
resume=False, overwrite=False) -> Result``; ``Result.to_dict()`` is the JSON of ``rbc-ngs
electrodeform --json``. The package's modules: :mod:`~rbc_ngs.experiments.electrodeform.settings`
(the settings, the result and the schedule),
:mod:`~rbc_ngs.experiments.electrodeform.simulation` (the run loop,
:func:`~rbc_ngs.experiments.electrodeform.simulation.simulate`),
:mod:`~rbc_ngs.experiments.electrodeform.files` (the checkpoints and output files),
:mod:`~rbc_ngs.experiments.electrodeform.in_time` (the time-dependent path) and
:mod:`~rbc_ngs.experiments.electrodeform.cli` (options and summary); the coupled physics of a
potential step is :mod:`rbc_ngs.coupling.problem`.
"""
from ...coupling.problem import ElectroDeformation, State
from .cli import _error_line  # noqa: F401  (used by the tests)
from .cli import add_arguments, summary
from .simulation import _failed  # noqa: F401  (used by the tests)
from .simulation import estimate_error, simulate
from .settings import (CHAMBER_MESHES, COARSER, COUPLINGS, ESTIMATED, ORDERS, PAPER, RESOLUTIONS,
                       Result, Settings, schedule)

__all__ = [
    "CHAMBER_MESHES", "COARSER", "COUPLINGS", "ESTIMATED", "ORDERS", "PAPER", "RESOLUTIONS",
    "Result", "Settings", "schedule",
    "estimate_error", "simulate",
    "add_arguments", "summary",
    "ElectroDeformation", "State",
]
