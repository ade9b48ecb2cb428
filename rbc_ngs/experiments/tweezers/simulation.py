"""The run: :func:`simulate` sets up the mesh, the shell model and the beads, then follows the
load path (static, :func:`~rbc_ngs.mechanics.newton.solve_load_steps`) or the time path
(:func:`~rbc_ngs.mechanics.dynamics.integrate`), keeping the converged states of a failed or
interrupted run."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ...geometry import MembraneSurface
from ...mechanics.dynamics import TimeOptions, TimePath, integrate, relaxation_time
from ...mechanics.model import ShellModel
from ...mechanics.newton import ConvergenceError, LoadPath, NewtonOptions, solve_load_steps
from ...mechanics.viscosity import MembraneDissipation
from . import files
from .beads import _loading
from .mills import load_mills2004
from .records import _result, step_record, time_record
from .settings import Result, Settings
from .surface import _surface


def load_factors(steps: int, force_max: float, stops=None) -> np.ndarray:
    """F/F_max of the load path: the uniform steps k/steps and the `stops` (N, measured forces;
    default: those of Mills (2004)) below F_max, so that a comparison needs no interpolation."""
    measured = np.asarray(load_mills2004()["force_N"] if stops is None else stops,
                          dtype=float) / force_max
    return np.union1d(np.linspace(0.0, 1.0, steps + 1), measured[(measured > 0) & (measured < 1)])


def simulate(settings: Settings, *, stops=None, on_step=None, out=None, progress: bool = False,
             overwrite: bool = False, surface: MembraneSurface | None = None,
             grid=None, resume: bool = False) -> Result:
    """Stretch the cell by two rigid beads with forces F = F_max k/steps, k = 0..steps (§5.2).

    The membrane mesh has the size `maxh` (from `resolution` unless given): the mirrored eighth
    (:func:`~rbc_ngs.experiments.tweezers.eighth_cell_surface`) for ``symmetry="eighth"``,
    ``cell_surface(cell, maxh)`` for ``"none"``; or it is `surface` (a closed triangulation of
    ``settings.cell``, symmetry axis z, in m; mirror symmetric for ``"eighth"``). With `out`,
    writes the outputs of :func:`~rbc_ngs.experiments.tweezers.write_outputs` there (also of the
    converged steps when a step fails or an interrupt comes, its note saying how far it got).
    Raises :class:`~rbc_ngs.mechanics.newton.ConvergenceError` if a load step cannot be
    completed, its ``solution`` (a :class:`~rbc_ngs.experiments.tweezers.Result`) the converged
    steps. The load path also stops at the `stops` (N, a measurement's forces; default: Mills
    2004's). `on_step(record)` gets the record (:func:`~rbc_ngs.experiments.tweezers.step_record`)
    of every converged state (the start, the steps, the stops). A folder `out` holding an earlier
    run's outputs (:data:`~rbc_ngs.experiments.tweezers.files.OUTPUT_FILES`) is refused
    (ValueError, before any computation) unless `overwrite`. A time-dependent run lands on the
    `stops` as times (s), steps to the `grid` (s) without error control if given
    (:class:`~rbc_ngs.inverse.forwards.recovery.RecoveryForward`) and with `out` checkpoints every state
    (:mod:`~rbc_ngs.experiments.tweezers.files`) for `resume`.
    """
    from ... import config

    s = settings
    if grid is not None and not s.loading.time_dependent:
        raise ValueError("grid: a time grid needs a time-dependent loading (loading.kind)")
    out = None if out is None else Path(out)
    checkpoint = files.prepare(out, s, files.checkpoint_inputs(s, stops, grid), files.OUTPUT_FILES,
                               resume, overwrite)
    surface, mesh, model, beads, constraints, supports, pattern, timings = _problem(s, surface)
    X, tri = surface.vertices, surface.triangles
    echo = dict(config.echo(s), mesh=mesh) | ({"resumed": checkpoint and checkpoint.resumed()}
                                              if s.loading.time_dependent else {})

    def finished(path):
        timings["solve"] = time.perf_counter() - t0
        return Result(_result(s, echo, X, model, constraints, beads, supports, path, timings),
                      surface, model, path, constraints)

    t0 = time.perf_counter()
    try:
        if s.loading.time_dependent:
            path = _evolve(s, model, X, tri, constraints, pattern, (stops, grid), on_step,
                           progress, checkpoint)
        else:
            path = _solve(s, model, X, constraints, pattern,
                          load_factors(s.steps, s.force_max, stops), on_step, progress)
    except (ConvergenceError, KeyboardInterrupt) as exc:  # hand the converged steps back
        if not hasattr(exc, "path"):  # interrupted before the load path started
            raise
        exc.solution = finished(exc.path)
        _keep(exc, s, out, checkpoint)
        raise
    result = finished(path)
    if out is not None:
        files.write_outputs(result, out)
    if checkpoint is not None:
        checkpoint.complete(path)
    return result


def _problem(s: Settings, surface: MembraneSurface | None):
    """(the mesh, its description, the model, bead nodes, constraints, support dofs, load
    pattern, the wall times of meshing and model set-up) of a run (:func:`_loading`)."""
    t0 = time.perf_counter()
    surface, mesh = _surface(s, surface)
    t_mesh = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = ShellModel(surface.vertices, surface.triangles, s.membrane)
    timings = {"mesh": t_mesh, "model_setup": time.perf_counter() - t0}
    return (surface, mesh, model, *_loading(s, surface.vertices, surface.triangles), timings)


def _solve(s: Settings, model, X, constraints, pattern, factors, on_step, progress) -> LoadPath:
    """The load path through the load factors `factors` of the nodal load pattern (eq. 40),
    with a progress bar and `on_step` called with each converged step's record."""
    bar = tqdm(total=factors.size - 1, disable=not progress, desc="load steps", leave=False)

    def report(state):
        if state.load_factor > factors[0]:
            bar.set_postfix(force=f"{state.load_factor * s.force_max:.3g} N",
                            newton=state.newton_iterations, substeps=state.substeps)
            bar.update()
        if on_step is not None:
            on_step(step_record(s.force_max, model, X, state))

    with bar:
        return solve_load_steps(model, lambda lam: lam * pattern, factors, constraints,
                                options=NewtonOptions(residual_tol=s.residual_tol),
                                on_step=report)


def _evolve(s: Settings, model, X, tri, constraints, pattern, times, on_step, progress,
            checkpoint: files.Checkpoint | None) -> TimePath:
    """The time evolution under the force ``loading.envelope(t) F_max`` on each bead (held, then
    released for ``kind = "step"``) with the membrane viscosity (:mod:`rbc_ngs.mechanics.dynamics`),
    landing on the times `stops` (s) of `times` = (stops, grid): adaptive steps, or with a `grid`
    fixed steps to each next time of the grid and the stops; a progress bar and `on_step` with
    each state's record; each accepted state written to the `checkpoint` (if any), whose path
    (``checkpoint.earlier``) the run continues."""
    loading = s.loading
    stops, grid = (np.asarray(() if t is None else t, dtype=float) for t in times)
    dissipation = MembraneDissipation(X, tri, s.membrane.shear_viscosity,
                                      s.membrane.dilatational_viscosity)
    if times[1] is None:
        first = loading.first_step(relaxation_time(s.membrane))
    else:  # a step as long as the longest gap: every step lands on the next time
        stops = np.union1d(stops, grid)
        first = float(np.diff(np.union1d(stops, loading.breakpoints())).max())
    options = TimeOptions(first_step=first, scheme=loading.scheme, fixed=times[1] is not None,
                          tolerance=loading.time_tolerance, measure=loading.error_measure,
                          newton=NewtonOptions(residual_tol=s.residual_tol))
    bar = tqdm(total=loading.duration, disable=not progress, desc="time (s)", leave=False)

    def report(state):
        if checkpoint is not None:
            checkpoint.state(state)
        bar.update(state.time - bar.n)
        bar.set_postfix(force=f"{state.load_factor * s.force_max:.3g} N",
                        newton=state.newton_iterations)
        if on_step is not None:
            on_step(time_record(s.force_max, model, X, state))

    with bar:
        return integrate(model, dissipation, pattern, loading.envelope, loading.breakpoints(),
                         constraints, options, stops=stops, on_step=report,
                         resume=None if checkpoint is None else checkpoint.earlier)


def _keep(exc, s: Settings, out, checkpoint) -> None:
    """The converged steps of a failed or interrupted run (``exc.solution``) written to `out`
    (and to the `checkpoint` of a time-dependent run); an interrupt's note says how far the run
    got."""
    if out is not None:
        files.write_outputs(exc.solution, out)
    if checkpoint is not None:
        checkpoint.complete(exc.path)
    if isinstance(exc, KeyboardInterrupt):
        last = exc.path.steps[-1]
        done = (f"t = {last.time:.4g} s of {s.loading.duration:.4g} s"
                if s.loading.time_dependent else
                f"F = {last.load_factor * s.force_max:.4g} N of {s.force_max:.4g} N")
        exc.add_note(f"interrupted after {done}; "
                     + (f"the converged steps are in {out}" if out is not None
                        else "nothing was saved (no --out)")
                     + ("; continue with --resume" if checkpoint is not None else ""))
