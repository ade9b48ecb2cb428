"""The reported numbers of a run: the record of each state (:func:`step_record`,
:func:`time_record`), the recovery time, and the JSON result of a load path or a time path."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...geometry import diameters
from ...mechanics.dynamics import TimePath, relaxation_time
from ...mechanics.model import ShellModel
from .mills import compare_with_mills
from .settings import Settings


def step_record(force_max: float, model: ShellModel, X, state) -> dict:
    """The reported numbers of one converged state (an Equilibrium of the load path): the force
    on each bead, the diameters (Fig. 5: the stretch along x, the symmetry axis z), the area and
    volume changes."""
    axial, transverse, polar = diameters(X + state.u, (1, 0, 0), (0, 0, 1))
    return {"force_N": state.load_factor * force_max, "axial_m": axial,
            "transverse_m": transverse, "polar_m": polar,
            "area_change": model.area(state.u) / model.reference_area - 1.0,
            "volume_change": model.volume(state.u) / model.reference_volume - 1.0}


def time_record(force_max: float, model: ShellModel, X, state) -> dict:
    """The reported numbers of one state of a time-dependent run (a TimeState): its time, those
    of :func:`step_record`, the energy dissipated over the time step that ended there, its
    Newton iterations and rejected attempts."""
    return {"time_s": state.time, **step_record(force_max, model, X, state),
            "dissipated_J": state.dissipated, "newton_iterations": state.newton_iterations,
            "rejected_steps": state.rejected}


def recovery_time(rows: list[dict], release: float) -> float | None:
    """The 1/e time (s) of the recovery after the release at `release` (s): the first time at
    which the deformation index (axial - transverse)/(axial + transverse) — Hochmuth & Hampel's
    (lambda - 1)/(lambda + 1) of the aspect ratio lambda, which recovers as exp(-t/t_c) for a
    Kelvin–Voigt membrane — has fallen to 1/e of its value at the release, relative to the
    reference's (log-linear interpolation between states); None if it does not within the run."""
    t = np.array([r["time_s"] for r in rows])
    index = np.array([(r["axial_m"] - r["transverse_m"]) / (r["axial_m"] + r["transverse_m"])
                      for r in rows])
    index = index - index[0]
    after = t >= release
    t, index = t[after], index[after]
    if index.size == 0 or index[0] <= 0.0:  # (an interrupted run may end before the release)
        return None
    below = np.flatnonzero(index <= index[0] / math.e)
    if below.size == 0:
        return None
    k = below[0]
    a, b = np.log(index[k - 1:k + 1] / index[0])
    return float(t[k - 1] + (t[k] - t[k - 1]) * (-1.0 - a) / (b - a) - release)


def _mesh_numbers(X, model, constraints, beads) -> dict:
    return {"elements": len(model.triangles), "vertices": len(X), "ndof": 3 * len(X),
            "ndof_reduced": constraints.n_reduced, "contact_nodes": [len(b) for b in beads],
            "reference_area_m2": model.reference_area,
            "reference_volume_m3": model.reference_volume}


def _solver_numbers(statistics, timings) -> dict:
    stats = dataclasses.asdict(statistics)
    return {"solver": stats, "wall_times_s": dict(
        timings, per_assembly=stats["assembly_time"] / max(stats["assemblies"], 1),
        per_linear_solve=stats["linear_solve_time"] / max(stats["linear_solves"], 1))}


def _result(settings: Settings, echo: dict, X, model, constraints, beads, supports, path,
            timings) -> dict:
    """The JSON result of :func:`~rbc_ngs.experiments.tweezers.simulate` from its load path
    (reference vertices `X`): `steps` lists the uniform load steps (Newton iterations and
    sub-steps counted since the previous one, including the path's stops at the measured forces);
    the Mills comparison uses every state. A time-dependent run's (a TimePath):
    :func:`_time_result`."""
    if isinstance(path, TimePath):
        return _time_result(settings, echo, X, model, constraints, beads, path, timings)
    force_max, steps = settings.force_max, settings.steps
    rows, states, pending = [], [], np.zeros(2, int)
    for state in path.steps:
        pending += (state.newton_iterations, state.substeps)
        row = dict(step_record(force_max, model, X, state), newton_iterations=int(pending[0]),
                   substeps=int(pending[1]))
        states.append(row)
        if abs(state.load_factor * steps - round(state.load_factor * steps)) < 1e-9:  # uniform step
            rows.append(row)
            pending[:] = 0
    reactions = max(np.abs(s.out_of_balance.ravel()[supports]).max() for s in path.steps)
    return {
        **echo, **_mesh_numbers(X, model, constraints, beads),
        "steps": rows,
        "area_change": rows[-1]["area_change"], "volume_change": rows[-1]["volume_change"],
        "max_reaction_relative": float(reactions / force_max),
        "newton_iterations": int(sum(r["newton_iterations"] for r in rows)),
        "mills2004": compare_with_mills(states),
        **_solver_numbers(path.statistics, timings),
    }


def _time_result(settings: Settings, echo: dict, X, model, constraints, beads, path: TimePath,
                 timings) -> dict:
    """The JSON result of a time-dependent run: `steps` lists every accepted time step
    (:func:`time_record`), with the relaxation time eta_s/mu0 and, for a creep and recovery from
    zero to zero load (``kind = "step"``, ``low = 0``), the measured 1/e recovery time."""
    rows = [time_record(settings.force_max, model, X, state) for state in path.steps]
    loading = settings.loading
    recovery = (recovery_time(rows, loading.hold_s) if loading.kind == "step"
                and loading.release_s > 0 and loading.low == 0 else None)
    return {
        **echo, **_mesh_numbers(X, model, constraints, beads),
        "relaxation_time_s": relaxation_time(settings.membrane),
        "steps": rows,
        "area_change": rows[-1]["area_change"], "volume_change": rows[-1]["volume_change"],
        "time_steps": len(rows) - 1,
        "rejected_time_steps": int(sum(r["rejected_steps"] for r in rows)),
        "newton_iterations": int(sum(r["newton_iterations"] for r in rows)),
        "dissipated_J": float(sum(r["dissipated_J"] for r in rows)),
        **({} if recovery is None else {"recovery_time_s": recovery}),
        **_solver_numbers(path.statistics, timings),
    }
