"""Time-dependent electro-deformation (``[loading] kind = step | ask | sine``): the viscous membrane
(:mod:`rbc_ngs.mechanics.viscosity`) under an AC field whose amplitude is modulated slowly.

The carrier (`frequency`, kHz to MHz) is fast against the membrane's relaxation time t_c = η_s/µ0
(0.1–0.3 s), so the membrane feels the carrier's time average of the Maxwell stress, the
tractions (7)₂, (10) of §2 at the amplitude Ψ(t) of the moment. They scale with Ψ², and the
loading's envelope a(t) (:class:`rbc_ngs.loading.Loading`) is the fraction of the maximum load, as
for every experiment (``low``: the fraction of the maximum load in the off phase), so

    Ψ(t) = Ψ_max √a(t),      f_Γ(t) = a(t) f_Γ(Ψ_max) on a given geometry.

Each time step of :func:`rbc_ngs.mechanics.dynamics.integrate` (backward Euler or BDF2, adaptive,
landing on the jumps of a(t)) is a coupled step of Fig. 4 at Ψ(t_{n+1}) whose mechanical solve is
the step's incremental potential W(u) + h φ((E(u) − E*)/h) − q·u instead of the static
equilibrium (40): :meth:`~rbc_ngs.coupling.problem.ElectroDeformation.step` with
``mechanics=`` the step's :class:`~rbc_ngs.mechanics.viscosity.IncrementalPotential`, by the
settings' `coupling` (the fixed point to δ, or Newton). The electric problem (16) is re-solved on
the current shape at every fixed-point iteration, warm started from the previous solve within a
phase of constant Ψ (a new Ψ restarts the solver). The coupled solve of a step stops at the
relative change min(δ, COUPLING_SHARE · time_tolerance · s/‖X_ref‖) (s the largest nodal
displacement so far, ‖X_ref‖ the Euclidean norm of the centred reference coordinates): the time
error control measures the local error in the max norm against time_tolerance · s, and a
coupling error left at δ (a change up to δ ‖X_ref‖ = 62 nm on the coarse cell, against about
3 nm at 2.5 V) would read as a local error. (Measured on the ASK benchmark: the rejections of the on
phases' steps stayed — 366 of 652 steps against 388 of 679 stopped at δ — so they have another
cause, not yet found.) The first geometry of a step is the linear
extrapolation in time of the phase's last two states, and its Newton solves start there; the
mesh motion keeps its base while the moved mesh's quality stays above REBASE_QUALITY (a static
potential step rebases it at every step). A step at Ψ = 0 (the off phase for
``low = 0``) needs no electric solve: the load is zero on every geometry
(:meth:`~rbc_ngs.coupling.problem.ElectroDeformation.unloaded`; the electric
mesh still follows the cell, so that the next loaded step starts from a nearby base). A step whose
coupled solve fails (fixed point not converged, mesh degraded beyond a remesh, Newton) is rejected
and retried a quarter as long.

With ``--out`` every accepted time state is checkpointed as it is accepted
(:func:`~rbc_ngs.experiments.electrodeform.files.write_time_checkpoint`: its TimeState, the
electric State, the mesh motion's base, the remeshed electric mesh, the step records), and a
resume (:func:`evolve` with `resume`, :meth:`CoupledTimeStep.resume`) continues the path from
the last one as the uninterrupted run would, but for the electric solver's warm start: the
resumed run's first solves start cold with a fresh preconditioner, so its states agree with the
uninterrupted run's within the solvers' tolerances (CG's residual, the coupling tolerance
above), not bit for bit.

A time-dependent loading needs ``membrane.shear_viscosity > 0``: without viscosity the jumps of
an ASK envelope would be static solves from zero to Ψ_max in one step (the static path
`steps` exists for that).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ... import coupling
from ...mechanics.dynamics import TimeOptions, TimePath, integrate
from ...mechanics.newton import ConvergenceError
from ...mechanics.viscosity import MembraneDissipation
from ...coupling.mesh import REBASE_QUALITY
from ...coupling.problem import ElectroDeformation, State
from ...mechanics.dynamics import relaxation_time

#: The share of the time step's error tolerance that the coupled solve may leave (below).
COUPLING_SHARE = 0.2
#: The failures of a coupled time step that make it a rejected (shortened) one.
FAILURES = (coupling.FixedPointError, coupling.MeshQualityError, ConvergenceError)
DIAMETER_KEYS = ("axial_m", "transverse_m", "polar_m")


def amplitude(loading, voltage_max: float, t: float) -> float:
    """Ψ(t) = Ψ_max √a(t) (V), a(t) the envelope: the fraction of the maximum Maxwell stress (10),
    which scales with Ψ² (module docstring)."""
    return voltage_max * math.sqrt(loading.envelope(t))


def predict(states, t: float) -> np.ndarray:
    """The displacement at time t extrapolated linearly in time from the last two accepted
    states of the phase `states` (the last one alone at the phase's start)."""
    last = states[-1]
    if len(states) < 2:
        return last.u
    before = states[-2]
    return last.u + (t - last.time) / (last.time - before.time) * (last.u - before.u)


class CoupledTimeStep:
    """The `step` of :func:`~rbc_ngs.mechanics.dynamics.integrate` for the electro-deformation
    (module docstring): ``step(model, t, states)`` solves the coupled step to t with the
    incremental potential `model` from the electric :class:`State` of the last accepted time
    state; :meth:`accept` makes the last attempt the accepted one and completes its record."""

    def __init__(self, problem: ElectroDeformation, settings, bar=None):
        self.problem, self.loading, self.bar = problem, settings.loading, bar
        problem.rebase_quality = REBASE_QUALITY  # the steps are short: rebase the motion seldom
        self.voltage_max, self.delta = settings.voltage_max, settings.tolerance
        self.share = COUPLING_SHARE * self.loading.time_tolerance / float(
            np.linalg.norm(coupling.centred(problem.surface.vertices)))
        self.scale = 0.0  # the largest nodal displacement (m) of the accepted states
        zero = np.zeros_like(problem.surface.vertices)
        self.state = State(0.0, zero, zero)  # of the last accepted time state
        self.attempt = None

    def resume(self, state: State, path: TimePath) -> None:
        """Continue after the accepted states `path` (from a checkpoint), `state` the electric
        State of the last: the coupling tolerance's scale from the stored displacements, as the
        uninterrupted run has it."""
        self.state = state
        self.scale = max(float(np.abs(s.u).max()) for s in path.steps)

    def __call__(self, model, t: float, states):
        voltage = amplitude(self.loading, self.voltage_max, t)
        if voltage == 0.0:
            self.attempt = self.problem.unloaded(self.state, model, predict(states, t))
        else:
            tolerance = min(self.delta, self.share * self.scale) if self.scale > 0 else None
            self.attempt = self.problem.step(self.state, voltage, self.bar, mechanics=model,
                                             predicted=predict(states, t), tolerance=tolerance)
        return self.attempt.u, self.attempt.record["newton_iterations"]

    def accept(self, accepted) -> State:
        """The electric State of the accepted TimeState `accepted` (the last attempt; the start
        of the run: the unloaded reference), its record with ``time_s``, the step's dissipated
        energy (J) and its rejected attempts."""
        if self.attempt is None:  # the start: the reference cell, no load
            self.attempt = self.problem.unloaded(self.state)
        self.state = dataclasses.replace(self.attempt, history=())
        self.attempt = None
        self.scale = max(self.scale, float(np.abs(self.state.u).max()))
        self.state.record = {"time_s": accepted.time, **self.state.record,
                             "dissipated_J": accepted.dissipated,
                             "rejected_steps": accepted.rejected}
        return self.state


def time_options(settings) -> TimeOptions:
    """The scheme, tolerance and first step (:meth:`~rbc_ngs.loading.Loading.first_step` of
    t_c = η_s/µ0) of the settings' loading."""
    loading = settings.loading
    return TimeOptions(first_step=loading.first_step(relaxation_time(settings.membrane)),
                       scheme=loading.scheme, tolerance=loading.time_tolerance,
                       measure=loading.error_measure)


def evolve(problem: ElectroDeformation, settings, *, stops=(), on_state=None, bar=None,
           resume: tuple[State, TimePath] | None = None) -> TimePath:
    """The time evolution of `problem` under the settings' loading (module docstring), landing
    on the times `stops` (s); `on_state(state, accepted)` is called with the electric
    :class:`State` (its record carrying ``time_s``) and the
    :class:`~rbc_ngs.mechanics.dynamics.TimeState` of every accepted time state (the start
    first, unless resumed). `resume`: (the electric State of the last accepted state, the
    accepted states) of a checkpoint, `problem` restored to it; the path continues as the
    uninterrupted run's. Raises ConvergenceError (its ``path`` the accepted states) when a step
    is rejected too often."""
    membrane, loading = settings.membrane, settings.loading
    dissipation = MembraneDissipation(problem.surface.vertices, problem.surface.triangles,
                                      membrane.shear_viscosity, membrane.dilatational_viscosity)
    step = CoupledTimeStep(problem, settings, bar)
    if resume is not None:
        step.resume(*resume)

    def report(accepted):
        state = step.accept(accepted)
        if bar is not None:
            bar.update(accepted.time - bar.n)
        if on_state is not None:
            on_state(state, accepted)

    return integrate(problem.model, dissipation, None, loading.envelope, loading.breakpoints(),
                     problem.constraints, time_options(settings), stops=stops, on_step=report,
                     step=step, failures=FAILURES, resume=None if resume is None else resume[1])


def check_stops(loading, stops) -> np.ndarray:
    """The times (s) at which states are wanted, checked to lie in [0, duration]."""
    stops = np.asarray([] if stops is None else stops, dtype=float).ravel()
    if not np.all(np.isfinite(stops)) or np.any(stops < 0) or \
            np.any(stops > loading.duration * (1 + 1e-12)):
        raise ValueError(f"stops must be times in [0, loading.duration = {loading.duration:g}] s, "
                         f"got {stops.tolist()!r}")
    return stops


def cycles(steps: list, loading) -> list:
    """Per period of an ``ask`` or ``sine`` loading (none for the others): the peak and the
    trough (``peak_``, ``trough_``; ask: the states at the ends of the on and the off phase;
    sine: the state of the largest axial diameter and the one of the smallest after it), their
    times and diameters; ``peak_axial_change_m`` and ``trough_axial_change_m``: the changes
    from the cycle before (None for the first)."""
    if loading.kind not in ("ask", "sine"):
        return []
    t = np.array([s["time_s"] for s in steps])
    axial = np.array([s["axial_m"] for s in steps])
    rows = []
    for k in range(loading.cycles):
        period = np.flatnonzero((t > k * loading.period_s)
                                & (t <= (k + 1) * loading.period_s * (1 + 1e-12)))
        if period.size == 0:  # a run that failed before this cycle
            break
        if loading.kind == "ask":  # the ends of the phases (landed on)
            ends = ((k + loading.duty) * loading.period_s, (k + 1) * loading.period_s)
            peak, trough = (int(period[np.argmin(np.abs(t[period] - end))]) for end in ends)
        else:
            peak = int(period[np.argmax(axial[period])])
            after = period[period >= peak]
            trough = int(after[np.argmin(axial[after])])
        row = {"cycle": k + 1}
        for name, at in (("peak", peak), ("trough", trough)):
            row.update({f"{name}_{key}": steps[at][key] for key in ("time_s", *DIAMETER_KEYS)})
            row[f"{name}_axial_change_m"] = (None if not rows else
                                             row[f"{name}_axial_m"] - rows[-1][f"{name}_axial_m"])
        rows.append(row)
    return rows


def time_numbers(steps: list, settings) -> dict:
    """The time-dependent run's own entries of the result: t_c, the time steps and their
    rejections, the dissipated energy (J) and the smallest of a time step (≥ 0), the
    :func:`cycles`."""
    return {"relaxation_time_s": relaxation_time(settings.membrane),
            "time_steps": len(steps) - 1,
            "rejected_time_steps": int(sum(s["rejected_steps"] for s in steps)),
            "unloaded_time_steps": int(sum(s["voltage_V"] == 0.0 for s in steps[1:])),
            "dissipated_J": float(sum(s["dissipated_J"] for s in steps)),
            "min_step_dissipated_J": float(min(s["dissipated_J"] for s in steps[1:])),
            "cycles": cycles(steps, settings.loading)}


def summary_lines(result: dict) -> list:
    """The summary of a time-dependent run: about 12 of its states, the cycles' peaks and
    troughs (µm) and their changes from cycle to cycle."""
    loading, steps = result["loading"], result["steps"]
    lines = [f"{loading['kind']} loading ({loading['scheme']}, time_tolerance "
             f"{loading['time_tolerance']:g}), t_c = η_s/µ0 = {result['relaxation_time_s']:.4g} s: "
             f"{result['time_steps']} time steps ({result['rejected_time_steps']} rejected, "
             f"{result['unloaded_time_steps']} at Ψ = 0), dissipated "
             f"{result['dissipated_J']:.3e} J",
             f"{'t (s)':>8} {'Ψ (V)':>7} {'F½,x (pN)':>9} {'axial':>7} {'transv':>7} "
             f"{'polar':>7} (µm) {'coupled':>8} {'Newton':>6}"]
    shown = steps[::max(1, len(steps) // 12)] + ([steps[-1]] if len(steps) > 12 else [])
    for s in shown:
        lines.append(f"{s['time_s']:8.4f} {s['voltage_V']:7.4f} {s['half_force_x_N'] * 1e12:9.2f} "
                     f"{s['axial_m'] * 1e6:7.3f} {s['transverse_m'] * 1e6:7.3f} "
                     f"{s['polar_m'] * 1e6:7.3f}      {s['fixed_point_iterations']:8d} "
                     f"{s['newton_iterations']:6d}")
    for c in result["cycles"]:
        change = ("" if c["peak_axial_change_m"] is None else
                  f" (change {c['peak_axial_change_m'] * 1e6:+.2e} / "
                  f"{c['trough_axial_change_m'] * 1e6:+.2e} µm)")
        lines.append(f"cycle {c['cycle']}: peak at {c['peak_time_s']:.3f} s axial/transverse/polar "
                     f"{c['peak_axial_m'] * 1e6:.4f}/{c['peak_transverse_m'] * 1e6:.4f}/"
                     f"{c['peak_polar_m'] * 1e6:.4f} µm, trough at {c['trough_time_s']:.3f} s "
                     f"{c['trough_axial_m'] * 1e6:.4f}/{c['trough_transverse_m'] * 1e6:.4f}/"
                     f"{c['trough_polar_m'] * 1e6:.4f} µm" + change)
    return lines
