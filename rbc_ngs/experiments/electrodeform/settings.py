"""Settings of the electro-deformation experiment (paper §5.3): the mesh presets, the validated
:class:`Settings`, the :class:`Result` and the potential :func:`schedule` of the run
(:mod:`~rbc_ngs.experiments.electrodeform.simulation`); also the paper's reference numbers and
the assumptions of ``--error-estimate``.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ... import checks, coupling, registry
from ...canonical import added_field
from ...geometry import CellShape, check_rotation
from ...loading import Loading
from ...params import ElectricalParameters, MembraneParameters, electrical_at
from ...units import option
from ...coupling.problem import ElectroDeformation
from ...coupling.solves import COUPLINGS

# membrane and far-field mesh sizes (m) and order p of the electric discretisation
RESOLUTIONS = {
    "coarse": dict(membrane_h=1.0e-6, far_h=5e-6, order=2),
    "medium": dict(membrane_h=0.5e-6, far_h=4e-6, order=2),
    "paper": dict(membrane_h=0.26e-6, far_h=2.5e-6, order=2),  # 4,144 triangles ≈ 8 × 524
    # half the paper's membrane h, for convergence studies (cost: docs/validation/results/scaling.md)
    "fine": dict(membrane_h=0.13e-6, far_h=2.5e-6, order=2),
}
#: --error-estimate: the membrane mesh size of the coarser run, relative to the run's (the
#: presets' ratio), the end-point numbers estimated and their orders, assumed: the conservative
#: p = 1 for all. The mesh convergence study (benchmarks/coupled/electrodeform_convergence.py
#: --tolerance 1e-5, docs/validation/results/electrodeform.md) observed 2.53 (axial) and 1.77 (transverse) on
#: 0.5, 0.26, 0.18 µm, but on 0.26, 0.18, 0.13 µm no order (the axial change grew, +0.024 then
#: +0.033 µm; the force and the other diameters changed sign) and on 0.18, 0.13, 0.09 µm an
#: unsteady 5.6 for the axial diameter.
COARSER = 2.0
#: The end-point numbers --error-estimate estimates.
ESTIMATED = ("half_force_x_N", "axial_m", "transverse_m", "polar_m")
#: Their assumed orders of convergence (the conservative p = 1, see above).
ORDERS = {"half_force_x_N": 1.0, "axial_m": 1.0, "transverse_m": 1.0, "polar_m": 1.0}
CHAMBER_MESHES = ("mirrored", "netgen")
PAPER = {"half_force_x_N": 252e-12, "diameters_m": (14.1e-6, 4.64e-6, 2.44e-6),
         "average_fixed_point_iterations": 3.4,
         # §5.1: the paper's COMSOL value for the ellipsoid of the 2.5 V diameters (this package's
         # Appendix B evaluation of the same ellipsoid gives 230.0 pN)
         "section_5_1_ellipsoid_half_force_N": 231e-12}


@dataclasses.dataclass(frozen=True)
class Settings:
    """Inputs of the experiment (SI), validated on construction. `order`, `membrane_h`, `far_h`
    None: from `resolution`. `frequency` is an alias of ``electrical.frequency`` (both given and
    different: ValueError)."""

    voltage_max: float = option(2.5, "V", "Ψ_max")
    steps: int = 8                    # potential steps, quadratic spacing
    frequency: float | None = option(None, "Hz", "frequency")  # alias of electrical.frequency
    resolution: str = "coarse"
    order: int | None = None
    membrane_h: float | None = option(None, "m", "membrane mesh size")
    far_h: float | None = option(None, "m", "far-field mesh size")
    acceleration: str = "none"
    # the solve of a potential step (rbc_ngs.coupling.solves): the fixed point while it
    # contracts, then the coupled Newton solve; or "fixed-point", "newton" throughout
    coupling: str = "auto"
    gap: float = option(20e-6, "m", "electrode gap")
    rotation: tuple | None = None     # 3×3 rotation of the cell about its centre (rows)
    electrode_size: float = option(50e-6, "m", "electrode size")
    tolerance: float = 1e-3           # δ of §4.3
    max_iterations: int = 10          # fixed-point iterations before a step is split
    max_splits: int = 4               # splits of one scheduled step
    # where a step of the coupled Newton solve (auto, newton) still fails after its splits:
    # follow the path from the last converged state and report its critical point
    # (rbc_ngs.experiments.electrodeform.critical)
    locate_critical: bool = added_field(True)
    electrostatic_tension: bool = False  # add the membrane stress of eq. (5) (the paper drops it)
    # "mirrored": the octant meshed and reflected (mirror-symmetric mesh, unrotated cell only);
    # "netgen": the whole chamber meshed by netgen; None: mirrored unless the cell is rotated
    chamber_mesh: str | None = None
    electrical: ElectricalParameters | None = None
    membrane: MembraneParameters = MembraneParameters()
    cell: CellShape = CellShape()
    loading: Loading = Loading()  # time-dependent: rbc_ngs.experiments.electrodeform.in_time

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        put("voltage_max", checks.real("voltage_max", self.voltage_max, 0.0))
        put("steps", checks.integer("steps", self.steps, 1))
        put("max_iterations", checks.integer("max_iterations", self.max_iterations, 1))
        put("max_splits", checks.integer("max_splits", self.max_splits, 0))
        checks.choice("resolution", self.resolution, tuple(RESOLUTIONS))
        checks.choice("acceleration", self.acceleration, coupling.ACCELERATIONS)
        checks.choice("coupling", self.coupling, COUPLINGS)
        if self.order is not None:
            put("order", checks.integer("order", self.order, 1))
        for name in ("membrane_h", "far_h"):
            if getattr(self, name) is not None:
                put(name, checks.real(name, getattr(self, name), 0.0, low_open=True))
        put("tolerance", checks.real("tolerance", self.tolerance, 0.0, 1.0, low_open=True,
                                     high_open=True))
        electrical = electrical_at(self.frequency, self.electrical, ElectricalParameters())
        put("electrical", electrical)
        put("frequency", electrical.frequency)
        registry.check_sections(self)
        electrical.check_nucleus(self.cell.nucleus != "none", "cell.nucleus")
        if self.loading.time_dependent and self.membrane.shear_viscosity == 0.0:
            raise ValueError(f"loading.kind {self.loading.kind!r} needs membrane.shear_viscosity "
                             "> 0 (N s/m; t_c = η_s/µ0 of 0.1–0.3 s is the accepted range): an "
                             "elastic membrane has no time of its own (use kind 'static')")
        put("electrostatic_tension", checks.flag("electrostatic_tension",
                                                 self.electrostatic_tension))
        put("locate_critical", checks.flag("locate_critical", self.locate_critical))
        if self.rotation is not None:
            put("rotation", tuple(map(tuple, check_rotation(self.rotation).tolist())))
        if self.chamber_mesh is not None:
            checks.choice("chamber_mesh", self.chamber_mesh, CHAMBER_MESHES)
        if self.chamber_mesh == "mirrored" and self.rotation is not None:
            raise ValueError("chamber_mesh 'mirrored' needs the unrotated cell (rotation None); "
                             "use 'netgen' for a rotated cell")
        diameter = self.cell.diameter
        for name in ("gap", "electrode_size"):
            put(name, checks.real(name, getattr(self, name), diameter, low_open=True))

    @property
    def chamber(self) -> str:
        """The chamber mesh used: `chamber_mesh`, or its default."""
        if self.chamber_mesh is not None:
            return self.chamber_mesh
        return "mirrored" if self.rotation is None else "netgen"

    @property
    def mesh(self) -> dict:
        preset = dict(RESOLUTIONS[self.resolution])
        for name in ("order", "membrane_h", "far_h"):
            if getattr(self, name) is not None:
                preset[name] = getattr(self, name)
        return preset


@dataclasses.dataclass
class Result(registry.Reported):
    """A finished (or, attached to a failed step's error as ``solution``, partial) run: `data`
    (every reported number, :meth:`to_dict`) and the coupled `problem`
    (:class:`~rbc_ngs.coupling.problem.ElectroDeformation`, on its last mesh)."""

    EXPERIMENT = "electrodeform"
    data: dict
    problem: ElectroDeformation


def schedule(settings: Settings, stops=None) -> np.ndarray:
    """The potentials of the scheduled steps: the quadratic schedule of §5.3
    (:func:`rbc_ngs.coupling.voltage_schedule`) and the `stops` (V, the potentials at which the
    caller wants states: a fit's measured ones) up to ``voltage_max``, in increasing order."""
    voltages = coupling.voltage_schedule(settings.voltage_max, settings.steps)
    if stops is None:
        return voltages
    stops = np.asarray(stops, dtype=float).ravel()
    if not np.all(np.isfinite(stops)) or np.any(stops < 0) or \
            np.any(stops > settings.voltage_max * (1 + 1e-12)):
        raise ValueError(f"stops must be potentials in [0, voltage_max = {settings.voltage_max:g}]"
                         f" V, got {stops.tolist()!r}")
    return np.union1d(voltages, stops[stops > 0])
