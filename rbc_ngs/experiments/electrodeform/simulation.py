"""The run loop of the electro-deformation (:func:`simulate`): the potential steps of the schedule
solved one after another by the continuation of :mod:`rbc_ngs.coupling` (a failed step is split),
or of a time-dependent loading the accepted time states of
:func:`~rbc_ngs.experiments.electrodeform.in_time.evolve`; every converged step checkpointed
(:mod:`~rbc_ngs.experiments.electrodeform.files`), the result assembled, the messages of a
failed or interrupted run; ``--error-estimate`` (:func:`estimate_error`).
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from ... import coupling
from ...timelimit import TimeLimitExceeded
from ...geometry import diameters
from ...mechanics.dynamics import TimeState
from ...coupling.problem import ElectroDeformation, State
from . import files
from . import in_time as timed
from .settings import COARSER, ESTIMATED, ORDERS, PAPER, Result, Settings, schedule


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
        problem.solve.resume(last)  # auto: Newton again if the last step used it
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
        self.state = new  # the last converged state (where a failed run's path-following starts)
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
        from ... import config
        from ...io import write_json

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
            files.write_outputs(result, self.out)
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

    The scheduled potentials are :func:`~rbc_ngs.experiments.electrodeform.settings.schedule`
    (`stops`: potentials, V, at which states are wanted besides the quadratic schedule);
    `on_step(record)` is called with the record of every converged step (a dict of
    :data:`~rbc_ngs.experiments.electrodeform.files.CSV_COLUMNS`, SI), the split ones included.

    A folder `out` holding an earlier run's outputs is refused (ValueError) unless `resume`
    (from its checkpoint: the same inputs but ``SOLVER_CONTROLS``) or `overwrite` (its
    ``OUTPUT_FILES`` removed first; :mod:`~rbc_ngs.experiments.electrodeform.files`), checked
    before any computation. After a resume the wall times and counts cover the whole run;
    ``resumed`` tells the part before it.

    A time-dependent ``loading`` runs in time instead (:func:`_simulate_in_time`, `stops` in s).

    A step that still fails after ``max_splits`` splits raises its error
    (:class:`~rbc_ngs.coupling.FixedPointError`, :class:`~rbc_ngs.coupling.MeshQualityError`,
    :class:`~rbc_ngs.mechanics.newton.ConvergenceError`) with a message naming the potential at
    which it failed, and ``.solution``, the
    :class:`~rbc_ngs.experiments.electrodeform.settings.Result` of the converged steps (None if
    none), whose outputs are written to `out`; so does an interrupt (KeyboardInterrupt, its note
    saying how far the run got).
    """
    if settings.loading.time_dependent:
        if error_estimate:
            raise ValueError("--error-estimate: only for a static run")
        return _simulate_in_time(settings, stops, on_step, out, progress, resume, overwrite)
    result = _simulate_steps(settings, stops, on_step, out, progress, resume, overwrite)
    if error_estimate:
        result.data["error_estimate"] = estimate_error(settings, result.data, stops, progress)
    return result


def _simulate_steps(settings: Settings, stops, on_step, out, progress: bool, resume: bool,
                    overwrite: bool) -> Result:
    """:func:`simulate` of a static loading: the potential steps of
    :func:`~rbc_ngs.experiments.electrodeform.settings.schedule`, each solved by the continuation
    (a failed step split), converged steps checkpointed."""
    from tqdm.auto import tqdm

    from ...mechanics.newton import ConvergenceError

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
            # (a resumed run that reached Ψ_max by the path-following has no step left)
            coupling.continuation(run.step, run.state,
                                  [v for v in voltages[done:]
                                   if not run.steps or v > run.state.voltage],
                                  max_splits=settings.max_splits, on_step=run.converged,
                                  failures=failures)
    except failures as exc:
        note = None
        if settings.locate_critical and run.problem.solve.used == "newton" and run.steps \
                and not settings.electrostatic_tension:
            from .critical import analyse

            note, numbers, end = analyse(run.problem, run.state, settings.voltage_max, out)
            if end is not None:  # the path reached Ψ_max: its end state is the result
                run.converged(end, True)
                result = run.finish()
                result.data.update(critical_point=numbers, path_following=note)
                return result
        partial = run.finish()
        if note is not None and partial is not None:
            partial.data["critical_point"] = numbers
        error = _failed(exc, settings, run.attempt, voltages, run.steps, out, note)
        error.solution = partial
        raise error from exc
    except TimeLimitExceeded as exc:  # not a step's failure: no split, no path-following
        partial = run.finish()
        error = TimeLimitExceeded(
            f"{exc}, in the step to Ψ = {run.attempt.get('voltage', 0.0):.4g} V; no critical "
            "point was looked for (the path-following starts where a step fails after its "
            "splits); " + run.interruption(len(voltages)).replace("interrupted", "stopped", 1))
        error.solution = partial
        raise error from exc
    except KeyboardInterrupt as exc:
        run.finish()
        exc.add_note(run.interruption(len(voltages)))
        raise
    return run.finish()


def estimate_error(settings: Settings, result: dict, stops=None, progress: bool = False) -> dict:
    """The discretisation error of the end point of `result` (the run of `settings`): the same
    run with the membrane mesh size × :data:`~rbc_ngs.experiments.electrodeform.settings.COARSER`,
    then for each number of :data:`~rbc_ngs.experiments.electrodeform.settings.ESTIMATED`
    Roache's estimate from the two levels with the order of
    :data:`~rbc_ngs.experiments.electrodeform.settings.ORDERS` assumed
    (:func:`rbc_ngs.convergence.estimate`, safety factor 3), the levels' sizes N^(−1/2) of their
    membrane triangle counts N: ``{"coarser_membrane_h_m", "coarser_wall_s",
    key: Estimate.to_dict()}``."""
    from ...convergence import estimate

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
    :func:`~rbc_ngs.experiments.electrodeform.in_time.evolve` is a converged step of the run (its
    record, carrying ``time_s``, and VTK file) and, with `out`, is checkpointed as it is accepted
    (:func:`~rbc_ngs.experiments.electrodeform.files.write_time_checkpoint`); the outputs are
    written at the end (also of a failed or interrupted run). `stops` are times (s), part of the
    inputs a resume must match. `resume` continues the checkpoint's time path from its last
    state; the electric solver starts cold there (the uninterrupted run warm starts it from the
    step before within a phase of constant Ψ), so the resumed path agrees with the uninterrupted
    one to the coupling and solver tolerances, not bit for bit. A step rejected too often raises
    ConvergenceError with ``.solution``, as :func:`simulate`."""
    from tqdm.auto import tqdm

    from ...mechanics.newton import ConvergenceError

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
            out: Path | None, note: str | None = None) -> RuntimeError:
    """`exc`, the error of a step that failed after all splits, again (same class), its message in
    the terms of the options: the potential, why, what was kept and what to do; then `note`
    (the path-following's finding, :mod:`~rbc_ngs.experiments.electrodeform.critical`)."""
    from ...mechanics.newton import ConvergenceError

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
    if note is not None:
        message += f"; {note}"
    if isinstance(exc, ConvergenceError):
        return ConvergenceError(message, exc.path, exc.load_factor)
    return type(exc)(message)


def _result(problem: ElectroDeformation, echo: dict, steps: list, wall_times: dict,
            earlier: dict | None) -> dict:
    from ...electric import CoatedEllipsoid
    from ...io import peak_rss_bytes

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
