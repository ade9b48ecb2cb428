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
motions are removed by six minimal constraints (:func:`~rbc_ngs.experiments.electrodeform_step.minimal_constraints`), which leave the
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
A time-dependent run (:mod:`~rbc_ngs.experiments.electrodeform_time`) checkpoints every accepted
time state instead (``electrodeform_state.json``, ``electrodeform_state_NNN.npz``,
``electrodeform_electric_NNN.npz``; :mod:`~rbc_ngs.experiments.electrodeform_files`), which
``--resume`` continues in the same way.

Python: ``simulate(Settings(...), *, stops=None, on_step=None, out=None, progress=False,
resume=False, overwrite=False) -> Result``; ``Result.to_dict()`` is the JSON of ``rbc-ngs
electrodeform --json``. This module holds the settings, the schedule and the run loop; the coupled
physics of a potential step is :mod:`rbc_ngs.experiments.electrodeform_step`, the checkpoints and
output files :mod:`rbc_ngs.experiments.electrodeform_files`.
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from .. import checks, coupling, registry
from ..geometry import CellShape, check_rotation, diameters
from ..loading import Loading
from ..mechanics.dynamics import TimeState
from ..params import ElectricalParameters, MembraneParameters, electrical_at
from ..units import option
from . import electrodeform_files as files
from . import electrodeform_time as timed
from .electrodeform_step import ElectroDeformation, State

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
ESTIMATED = ("half_force_x_N", "axial_m", "transverse_m", "polar_m")
ORDERS = {"half_force_x_N": 1.0, "axial_m": 1.0, "transverse_m": 1.0, "polar_m": 1.0}
CHAMBER_MESHES = ("mirrored", "netgen")
COUPLINGS = ("fixed-point", "newton")  # the solve of a potential step (electrodeform_step)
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
    coupling: str = "fixed-point"     # or "newton": the coupled solve of rbc_ngs.coupled
    gap: float = option(20e-6, "m", "electrode gap")
    rotation: tuple | None = None     # 3×3 rotation of the cell about its centre (rows)
    electrode_size: float = option(50e-6, "m", "electrode size")
    tolerance: float = 1e-3           # δ of §4.3
    max_iterations: int = 10          # fixed-point iterations before a step is split
    max_splits: int = 4               # splits of one scheduled step
    electrostatic_tension: bool = False  # add the membrane stress of eq. (5) (the paper drops it)
    # "mirrored": the octant meshed and reflected (mirror-symmetric mesh, unrotated cell only);
    # "netgen": the whole chamber meshed by netgen; None: mirrored unless the cell is rotated
    chamber_mesh: str | None = None
    electrical: ElectricalParameters | None = None
    membrane: MembraneParameters = MembraneParameters()
    cell: CellShape = CellShape()
    loading: Loading = Loading()  # time-dependent: :mod:`~rbc_ngs.experiments.electrodeform_time`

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
        if self.loading.time_dependent and self.membrane.shear_viscosity == 0.0:
            raise ValueError(f"loading.kind {self.loading.kind!r} needs membrane.shear_viscosity "
                             "> 0 (N s/m; t_c = η_s/µ0 of 0.1–0.3 s is the accepted range): an "
                             "elastic membrane has no time of its own (use kind 'static')")
        put("electrostatic_tension", checks.flag("electrostatic_tension",
                                                 self.electrostatic_tension))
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
    (every reported number, :meth:`to_dict`) and the coupled `problem` (:class:`ElectroDeformation`,
    on its last mesh)."""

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


class _Run:
    """The state of one run of :func:`simulate`: the problem, the converged steps (resumed ones
    first), the checkpoint last written, the wall times and counts of the run so far; of a
    resumed time-dependent run the accepted time states it continues (`path`)."""

    def __init__(self, settings: Settings, inputs: dict, out: Path | None,
                 checkpoint: files.Checkpoint | None, on_step=None):
        self.wall = time.perf_counter()
        self.settings, self.inputs, self.out, self.on_step = settings, inputs, out, on_step
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
        self.problem = ElectroDeformation(settings)
        zero = np.zeros_like(self.problem.surface.vertices)
        self.steps, self.state = [], State(0.0, zero, zero)
        self.earlier, self.written = None, {}  # the run before this resume; the last checkpoint
        self.attempt, self.bar = {}, None       # the potential step being solved; progress
        self.path = None
        if checkpoint is not None:
            self._resume(checkpoint)

    def _resume(self, checkpoint: files.Checkpoint) -> None:
        problem, written = self.problem, checkpoint.data
        self.written, self.state, self.steps = written, checkpoint.state, list(written["steps"])
        self.path = checkpoint.path
        files.restore(self.out, checkpoint, problem)
        last = self.steps[-1]
        self.earlier = {"converged_steps": len(self.steps), "voltage_V": self.state.voltage,
                        **({"time_s": last["time_s"]} if "time_s" in last else {}),
                        "wall_times_s": written["wall_times_s"], "counts": written["counts"]}
        for key, value in self.earlier["counts"].items():
            problem.counts[key] = problem.counts.get(key, 0) + value
        for key, value in self.earlier["wall_times_s"].items():
            if key != "total":
                problem.timings[key] = problem.timings.get(key, 0.0) + value

    @property
    def scheduled_done(self) -> int:
        return sum(s["scheduled"] for s in self.steps)

    def wall_times(self) -> dict:
        before = 0.0 if self.earlier is None else self.earlier["wall_times_s"].get("total", 0.0)
        return dict(self.problem.timings, total=before + time.perf_counter() - self.wall)

    def step(self, current: State, voltage: float) -> State:
        self.attempt.update(start=current.voltage, voltage=voltage)
        return self.problem.step(current, voltage, self.bar)

    def converged(self, new: State, scheduled: bool, accepted: TimeState | None = None) -> None:
        """Record the converged `new` (of a time-dependent run: the electric State of the
        accepted TimeState `accepted`) and write it and its checkpoint to `out`."""
        record = new.record
        record["scheduled"] = scheduled
        if self.out is not None:
            record["vtk"] = files.write_vtk(self.out, self.problem, new, len(self.steps))
        self.steps.append(record)
        if self.out is not None:
            self.written.update(self._checkpoint(new, accepted))
        if scheduled and self.bar is not None:
            self.bar.update()
        if self.on_step is not None:
            self.on_step(dict(record))  # a copy: the run keeps its own records

    def _checkpoint(self, new: State, accepted) -> dict:
        """Write the checkpoint of the converged `new`: a static run's, or with the TimeState
        `accepted`, a time-dependent run's. Returns its JSON's data."""
        if accepted is None:
            return files.write_checkpoint(self.out, self.inputs, self.steps, new, self.problem,
                                          self.wall_times())
        return files.write_time_checkpoint(self.out, self.inputs, self.steps, accepted, new,
                                           self.problem, self.wall_times())

    def finish(self) -> Result | None:
        """The Result of the converged steps (None if none), written to `out`; the checkpoint's
        wall times and counts brought up to now (they include the work on a failed step)."""
        from .. import config
        from ..io import write_json

        if not self.steps:
            return None
        result = Result(_result(self.problem, config.echo(self.settings), self.steps,
                                self.wall_times(), self.earlier), self.problem)
        if self.out is not None:
            name = (files.TIME_CHECKPOINT if self.settings.loading.time_dependent
                    else files.CHECKPOINT)
            if self.written:  # (an interrupt may come between a step and its checkpoint)
                write_json(self.out / name, dict(
                    self.written, inputs=self.inputs, wall_times_s=result.data["wall_times_s"],
                    counts=result.data["counts"]))
            files.write_outputs(self.out, result.data)
        return result

    def interruption(self, scheduled: int = 0) -> str:
        """How far an interrupted run got (of `scheduled` potential steps, or in time), and what
        was kept."""
        if not self.steps:
            return "interrupted before the first step converged"
        last = self.steps[-1]
        where = (f"t = {last['time_s']:.4g} s of {self.settings.loading.duration:.4g} s"
                 if "time_s" in last else
                 f"step {self.scheduled_done} of {scheduled} (Ψ = {last['voltage_V']:.4g} V)")
        return (f"interrupted after {where}; " + ("continue with --resume" if self.out is not None
                                                  else "nothing was saved (no --out)"))


def simulate(settings: Settings, *, stops=None, on_step=None, out=None, progress: bool = False,
             resume: bool = False, overwrite: bool = False, error_estimate: bool = False) -> Result:
    """Run the experiment; with `out`, checkpoint every converged step to ``out/state.json``
    (a time-dependent run: every accepted time state, :func:`_simulate_in_time`); with
    `error_estimate`, then the run one level coarser (:func:`estimate_error`).

    The scheduled potentials are :func:`schedule` (`stops`: potentials, V, at which states are
    wanted besides the quadratic schedule); `on_step(record)` is called with the record of every
    converged step (a dict of :data:`~rbc_ngs.experiments.electrodeform_files.CSV_COLUMNS`, SI),
    the split ones included.

    A folder `out` holding an earlier run's outputs is refused (ValueError) unless `resume`
    (from its checkpoint: the same inputs but ``SOLVER_CONTROLS``) or `overwrite` (its
    ``OUTPUT_FILES`` removed first; :mod:`~rbc_ngs.experiments.electrodeform_files`), checked
    before any computation. After a resume the wall times and counts cover the whole run;
    ``resumed`` tells the part before it.

    A time-dependent ``loading`` runs in time instead (:func:`_simulate_in_time`, `stops` in s).

    A step that still fails after ``max_splits`` splits raises its error
    (:class:`~rbc_ngs.coupling.FixedPointError`, :class:`~rbc_ngs.coupling.MeshQualityError`,
    :class:`~rbc_ngs.mechanics.newton.ConvergenceError`) with a message naming the potential at
    which it failed, and ``.solution``, the :class:`Result` of the converged steps (None if none),
    whose outputs are written to `out`; so does an interrupt (KeyboardInterrupt, its note saying
    how far the run got).
    """
    from tqdm.auto import tqdm

    from ..mechanics.newton import ConvergenceError

    if settings.loading.time_dependent:
        if error_estimate:
            raise ValueError("--error-estimate: only for a static run")
        return _simulate_in_time(settings, stops, on_step, out, progress, resume, overwrite)
    voltages = schedule(settings, stops)
    inputs = files.checkpoint_inputs(settings, None if stops is None else voltages)
    out = None if out is None else Path(out)
    checkpoint = files.prepare_folder(out, inputs, resume, overwrite)
    run = _Run(settings, inputs, out, checkpoint, on_step)
    done = run.scheduled_done
    failures = (coupling.FixedPointError, coupling.MeshQualityError, ConvergenceError)
    try:
        with tqdm(total=len(voltages), initial=done, desc="potential steps",
                  disable=not progress) as run.bar:
            coupling.continuation(run.step, run.state, voltages[done:],
                                  max_splits=settings.max_splits, on_step=run.converged,
                                  failures=failures)
    except failures as exc:
        partial = run.finish()
        error = _failed(exc, settings, run.attempt, voltages, run.steps, out)
        error.solution = partial
        raise error from exc
    except KeyboardInterrupt as exc:
        run.finish()
        exc.add_note(run.interruption(len(voltages)))
        raise
    result = run.finish()
    if error_estimate:
        result.data["error_estimate"] = estimate_error(settings, result.data, stops, progress)
    return result


def estimate_error(settings: Settings, result: dict, stops=None, progress: bool = False) -> dict:
    """The discretisation error of the end point of `result` (the run of `settings`): the same
    run with the membrane mesh size × :data:`COARSER`, then for each number of
    :data:`ESTIMATED` Roache's estimate from the two levels with the order of :data:`ORDERS`
    assumed (:func:`rbc_ngs.convergence.estimate`, safety factor 3), the levels' sizes N^(−1/2)
    of their membrane triangle counts N: ``{"coarser_membrane_h_m", "coarser_wall_s",
    key: Estimate.to_dict()}``."""
    from ..convergence import estimate

    h = COARSER * settings.mesh["membrane_h"]
    t0 = time.perf_counter()
    other = simulate(dataclasses.replace(settings, membrane_h=h), stops=stops,
                     progress=progress).data
    sizes = [r["mesh"]["membrane_triangles"] ** -0.5 for r in (other, result)]
    if sizes[0] <= sizes[1]:
        raise ValueError(f"--error-estimate: the run at membrane_h = {h:.3g} m has no fewer "
                         "membrane triangles than this one; nothing to compare")
    out = {"coarser_membrane_h_m": h, "coarser_wall_s": time.perf_counter() - t0}
    for key in ESTIMATED:
        values = (other["steps"][-1][key], result["steps"][-1][key])
        out[key] = estimate(sizes, values, order=ORDERS[key]).to_dict()
    return out


def _simulate_in_time(settings: Settings, stops, on_step, out, progress: bool, resume: bool,
                      overwrite: bool) -> Result:
    """:func:`simulate` of a time-dependent loading: every accepted time state of
    :func:`~rbc_ngs.experiments.electrodeform_time.evolve` is a converged step of the run (its
    record, carrying ``time_s``, and VTK file) and, with `out`, is checkpointed as it is accepted
    (:func:`~rbc_ngs.experiments.electrodeform_files.write_time_checkpoint`); the outputs are
    written at the end (also of a failed or interrupted run). `stops` are times (s), part of the
    inputs a resume must match. `resume` continues the checkpoint's time path from its last
    state; the electric solver starts cold there (the uninterrupted run warm starts it from the
    step before within a phase of constant Ψ), so the resumed path agrees with the uninterrupted
    one to the coupling and solver tolerances, not bit for bit. A step rejected too often raises
    ConvergenceError with ``.solution``, as :func:`simulate`."""
    from tqdm.auto import tqdm

    from ..mechanics.newton import ConvergenceError

    stops = timed.check_stops(settings.loading, stops)
    inputs = files.checkpoint_inputs(settings, times=stops)
    out = None if out is None else Path(out)
    checkpoint = files.prepare_folder(out, inputs, resume, overwrite, timed=True)
    run = _Run(settings, inputs, out, checkpoint, on_step)
    earlier = None if run.path is None else (run.state, run.path)
    try:
        with tqdm(total=settings.loading.duration, desc="time (s)", disable=not progress,
                  initial=0.0 if earlier is None else run.path.steps[-1].time) as bar:
            run.bar = bar
            timed.evolve(run.problem, settings, stops=stops, bar=bar, resume=earlier,
                         on_state=lambda state, accepted: run.converged(state, True, accepted))
    except ConvergenceError as exc:
        partial = run.finish()
        reached = exc.path.steps[-1].time
        kept = ("" if out is None else f"; the accepted steps are kept in {out}: continue with "
                "--resume, e.g. with a larger --max-iterations")
        error = ConvergenceError(f"no time step beyond t = {reached:.6g} s of "
                                 f"{settings.loading.duration:g} s: {' '.join(str(exc).split())}"
                                 + kept, exc.path, exc.load_factor)
        error.solution = partial
        raise error from exc
    except KeyboardInterrupt as exc:
        run.finish()
        exc.add_note(run.interruption())
        raise
    return run.finish()


def _failed(exc: RuntimeError, settings: Settings, attempt: dict, schedule, steps: list,
            out: Path | None) -> RuntimeError:
    """`exc`, the error of a step that failed after all splits, again (same class), its message in
    the terms of the options: the potential, why, what was kept and what to do."""
    from ..mechanics.newton import ConvergenceError

    if isinstance(exc, ConvergenceError):
        reached = exc.path.steps[-1].load_factor
        cause = exc.__context__  # Newton's own reason (its error is raised from it)
        why = ("no mechanical equilibrium: Newton's method got through "
               f"{reached:.0%} of the load change of a fixed-point iteration"
               + (f" ({cause})" if cause is not None else ""))
    else:
        why = " ".join(str(exc).split())
    k = sum(s["scheduled"] for s in steps)
    target, voltage = float(schedule[k]), attempt["voltage"]
    where = f"Ψ = {voltage:.4g} V (step {k + 1} of {len(schedule)}"
    if voltage != target:
        where += f", a split of the step from {attempt['start']:.4g} V to {target:.4g} V"
    message = f"no equilibrium at {where}, after {settings.max_splits} splits): {why}; "
    if not steps:
        message += "no step converged"
    else:
        message += (f"{len(steps)} converged step{'s' * (len(steps) > 1)} (to Ψ = "
                    f"{steps[-1]['voltage_V']:.4g} V) "
                    + (f"kept in {out}: continue with --resume, e.g. with a larger --max-splits "
                       "or --max-iterations" if out is not None else "not saved (no --out)"))
    if isinstance(exc, ConvergenceError):
        return ConvergenceError(message, exc.path, exc.load_factor)
    return type(exc)(message)


def _result(problem: ElectroDeformation, echo: dict, steps: list, wall_times: dict,
            earlier: dict | None) -> dict:
    from ..electric import CoatedEllipsoid
    from ..io import peak_rss_bytes

    last = steps[-1]
    in_time = problem.settings.loading.time_dependent
    overhead = (wall_times["motion"] + wall_times["transfer"]) / wall_times["total"]
    coupled = [s for s in steps if s["voltage_V"] > 0] if in_time else steps
    result = {
        **echo,
        "mesh": {"chamber": problem.settings.chamber,
                 "membrane_triangles": len(problem.surface.triangles),
                 "membrane_vertices": len(problem.surface.vertices),
                 "tetrahedra": problem.domain.mesh.ne, "order": problem.domain.order,
                 "electric_ndof": last["electric_ndof"]},
        "reference_diameters_m": diameters(problem.surface.vertices,
                                           np.eye(3)[problem.domain.field_axis],
                                           problem.polar_axis),
        "steps": steps,
        "area_change": last["area_change"], "volume_change": last["volume_change"],
        "max_abs_area_change": max(abs(s["area_change"]) for s in steps),
        "max_abs_volume_change": max(abs(s["volume_change"]) for s in steps),
        "average_fixed_point_iterations": float(np.mean([s["fixed_point_iterations"]
                                                         for s in coupled])) if coupled else 0.0,
        "converged_steps": len(steps),
        # of the whole run, also the part before a resume (`resumed`: that part; None: no resume)
        "wall_times_s": wall_times, "counts": dict(problem.counts), "coupling_overhead": overhead,
        "peak_rss_bytes": peak_rss_bytes(),
        "resumed": earlier,
        "paper": PAPER,
        **(timed.time_numbers(steps, problem.settings) if in_time else {}),
    }
    if last["voltage_V"] > 0:  # Appendix B force on the ellipsoid of the final diameters
        axes = 0.5 * np.array([last["axial_m"], last["transverse_m"], last["polar_m"]])
        field = last["voltage_V"] / problem.settings.gap
        result["analytic_ellipsoid_half_force_x_N"] = float(
            CoatedEllipsoid(axes, field, problem.electrical).half_force()[0])
    return result


# ---------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = Settings()
    parser.add_argument("--voltage-max", type=float, default=d.voltage_max, help="Ψ_max (V)")
    parser.add_argument("--steps", type=int, default=d.steps,
                        help="potential steps, quadratic spacing Ψ_k = Ψ_max (k/N)²")
    parser.add_argument("--frequency", type=float, default=d.frequency,
                        help="frequency (Hz), alias of electrical.frequency")
    parser.add_argument("--order", type=int, help="order p of the electric problem")
    parser.add_argument("--resolution", choices=tuple(RESOLUTIONS), default=d.resolution,
                        help="membrane mesh preset (paper: 0.26 µm, 4,144 triangles ≈ 8 × 524; "
                             "fine: 0.13 µm)")
    parser.add_argument("--membrane-h", type=float, help="membrane mesh size (m), overrides the preset")
    parser.add_argument("--far-h", type=float, help="far-field mesh size (m), overrides the preset")
    parser.add_argument("--acceleration", choices=coupling.ACCELERATIONS, default=d.acceleration,
                        help="fixed-point acceleration of the displacement map")
    parser.add_argument("--coupling", choices=COUPLINGS, default=d.coupling,
                        help="the solve of a potential step: fixed-point (the staggered scheme "
                             "of Fig. 4) or newton (Newton on the coupled residual, with the "
                             "load stiffness)")
    parser.add_argument("--gap", type=float, default=d.gap, help="electrode distance (m)")
    parser.add_argument("--electrode-size", type=float, default=d.electrode_size,
                        help="electrode side (m)")
    parser.add_argument("--rotation", type=float, nargs=9, metavar="R", action=_RowsOf3,
                        help="3×3 rotation of the cell (row by row); the config takes a nested list")
    parser.add_argument("--tolerance", type=float, default=d.tolerance,
                        help="δ: relative change of the nodal coordinates (§4.3)")
    parser.add_argument("--max-iterations", type=int, default=d.max_iterations,
                        help="fixed-point iterations before a step is split")
    parser.add_argument("--max-splits", type=int, default=d.max_splits,
                        help="splits allowed per scheduled step")
    parser.add_argument("--electrostatic-tension", action="store_true",
                        help="add the membrane stress <t> = -C|[psi]|^2/4 of eq. (5) to the loads "
                             "(default off, as in the paper)")
    parser.add_argument("--chamber-mesh", choices=CHAMBER_MESHES,
                        help="mirrored: the octant meshed and reflected (mirror-symmetric; the "
                             "default for the unrotated cell); netgen: the whole chamber meshed "
                             "by netgen (the default for a rotated cell)")
    parser.add_argument("--resume", action="store_true",
                        help="continue from the checkpoint in --out: the last converged step, "
                             "of a time-dependent loading the last accepted time state (the same "
                             "inputs; --max-splits, --max-iterations, --acceleration, --coupling "
                             "may change)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the outputs of an earlier run in --out (removes them first)")
    parser.add_argument("--error-estimate", action="store_true",
                        help="then the run with the membrane mesh size doubled, and the end "
                             "point's discretisation error estimated from the two (value ± "
                             "estimate)")


class _RowsOf3(argparse.Action):
    """Stores 9 numbers as 3 rows of 3 (a matrix, as the config gives it)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, [list(values[i:i + 3]) for i in (0, 3, 6)])


def _step_table(steps: list) -> list:
    """The summary's table of the potential steps."""
    lines = [f"{'Ψ (V)':>8} {'F½,x (pN)':>9} {'axial':>7} {'transv':>7} {'polar':>7} (µm) "
             f"{'coupled':>8} {'Newton':>6}"]
    for s in steps:
        lines.append(f"{s['voltage_V']:8.4f} {s['half_force_x_N'] * 1e12:9.2f} {s['axial_m'] * 1e6:7.3f} "
                     f"{s['transverse_m'] * 1e6:7.3f} {s['polar_m'] * 1e6:7.3f}      "
                     f"{s['fixed_point_iterations']:8d} {s['newton_iterations']:6d}")
    return lines


def summary(result: dict) -> str:
    m = result["mesh"]
    lines = [f"electro-deformation (§5.3): {m['chamber']} chamber mesh, "
             f"{m['membrane_triangles']} membrane triangles, "
             f"{m['tetrahedra']} tetrahedra, p = {m['order']}, {m['electric_ndof']} electric dofs, "
             f"coupling {result['inputs']['coupling']}"
             + (f", acceleration {result['inputs']['acceleration']}"
                if result["inputs"]["coupling"] == "fixed-point" else "")]
    lines += (timed.summary_lines(result) if "time_s" in result["steps"][0]
              else _step_table(result["steps"]))
    p = result["paper"]
    last = result["steps"][-1]
    lines.append(f"applied half-cell load (sum of the nodal loads of the half, x) "
                 f"{last['applied_half_force_x_N'] * 1e12:.2f} pN"
                 + ("; electrostatic tension of eq. (5) on"
                    if result["inputs"]["electrostatic_tension"] else ""))
    lines.append(f"area change {result['area_change']:+.2e}, volume change "
                 f"{result['volume_change']:+.2e}; average fixed-point iterations "
                 f"{result['average_fixed_point_iterations']:.2f} (paper {p['average_fixed_point_iterations']})")
    if "analytic_ellipsoid_half_force_x_N" in result:
        lines.append(f"analytic force (x) on the ellipsoid of these diameters in the uniform field "
                     f"Ψ/gap: {result['analytic_ellipsoid_half_force_x_N'] * 1e12:.1f} pN "
                     f"(paper at 2.5 V: 252 pN computed; §5.1 ellipsoid 231 pN, COMSOL)")
    negative = [st for st in result["steps"] if (st.get("coupled_stability") or 0.0) < 0.0]
    if negative:
        lines.append(f"coupled tangent: a Ritz value of I − K⁻¹L below zero from Ψ = "
                     f"{negative[0]['voltage_V']:.4g} V ({negative[0]['coupled_stability']:.3g}; "
                     f"{len(negative)} of {len(result['steps'])} steps): the shell under the frozen "
                     "loads or the coupled equilibrium is past a critical point "
                     "(benchmarks/coupled/eds_stability.py tells which)")
    t = result["wall_times_s"]
    lines.append(f"wall time {t['total']:.1f} s: mesh {t['mesh']:.1f}, electric "
                 f"{t['electric']:.1f}, mechanics {t['mechanics']:.1f}, mesh motion "
                 f"{t['motion']:.1f}, transfer {t['transfer']:.1f}, reported fields {t['post']:.1f} "
                 f"(coupling overhead {100 * result['coupling_overhead']:.1f} %)")
    if "error_estimate" in result:
        lines.append(_error_line(result["error_estimate"]))
    if result["resumed"] is not None:
        r = result["resumed"]
        at = f"t = {r['time_s']:.4g} s, " if "time_s" in r else ""
        lines.append(f"resumed after {r['converged_steps']} converged steps ({at}Ψ = "
                     f"{r['voltage_V']:.4g} V): the wall times and counts include the "
                     f"{r['wall_times_s']['total']:.1f} s before")
    return "\n".join(lines)


def _error_line(estimates: dict) -> str:
    """The summary's line of --error-estimate: each end-point number ± its estimate."""
    units = {"half_force_x_N": ("F½,x", 1e12, "pN", ".2f"), "axial_m": ("axial", 1e6, "µm", ".4f"),
             "transverse_m": ("transverse", 1e6, "µm", ".4f"), "polar_m": ("polar", 1e6, "µm", ".4f")}
    parts = [f"{label} {estimates[k]['value'] * s:{form}} ± {estimates[k]['error'] * s:{form}} {unit}"
             for k, (label, s, unit, form) in units.items()]
    return (f"discretisation error estimate (the run at membrane_h = "
            f"{estimates['coarser_membrane_h_m'] * 1e6:.3g} µm, "
            f"{estimates['coarser_wall_s']:.0f} s; assumed orders): " + ", ".join(parts))
