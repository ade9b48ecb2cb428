"""What a run reports where its potential steps stop (``locate_critical``): the pseudo-arclength
continuation of the coupled equilibrium (:func:`rbc_ngs.coupling.stability.follow`) from the
last converged state towards ``voltage_max``, and in one sentence what it found — a critical
point bracketed by two converged states (the inertia of K − L changes between them: a limit
point or a bifurcation) with its voltage, eigenvalue and mode (``critical_mode.vtu`` in the
run's folder), and the state beyond it where the path reaches one; or that the inertia did not
change (the step's solve lost the path, the cell did not lose its stability); or where the
continuation itself stopped. The path follows the fixed-point form of the residual; where that
stops (the shell under the frozen loads has no equilibrium near the path), it goes on from its
last converged state by the equilibrium's own residual (:class:`~rbc_ngs.coupling.stability.ResidualPath`). Complex pairs of eigenvalues (flutter) are not located.

Where the path reaches ``voltage_max`` its end state is the run's result (:func:`end_state`,
its record's ``coupling_used`` ``"continuation"``). With a folder, every converged state of the
path is checkpointed (:data:`PATH_CHECKPOINT`: its
:class:`~rbc_ngs.coupling.arclength.PathState` — point, tangent, step length, branch, count —,
the shell equilibrium accepted there and the critical points found so far), and a resumed run
whose failed step fails again continues that path from it (:func:`read_path`) instead of
starting anew: the same path as the uninterrupted run's.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

#: Path states the continuation takes at most after a failed step.
MAX_PATH_STATES = 20
#: The path-following's checkpoint in the run's folder.
PATH_CHECKPOINT = "path_state.json"


def write_path(out: Path, start, path_state, seed, critical: list,
               form: str = "fixed-point") -> None:
    """The checkpoint of the path from the converged step `start` (a
    :class:`~rbc_ngs.coupling.problem.State`) at its converged `path_state`, `seed` the shell
    equilibrium accepted there, `critical` the critical points found so far, `form` the
    path's residual there (:data:`~rbc_ngs.coupling.stability.FORMS`)."""
    import dataclasses

    from ...io import write_json

    write_json(Path(out) / PATH_CHECKPOINT, {
        "from_V": start.voltage, "form": form, "state": dataclasses.asdict(path_state),
        "seed": {"voltage_V": seed.voltage, "u_m": seed.u, "load_N": seed.load},
        "critical": [c.to_dict() for c in critical]})


def read_path(out: Path | None, start):
    """(PathState, seed State, critical points, form) of the folder's path checkpoint if it
    continues from the converged step `start` (the same potential), else None (no folder, no
    checkpoint, or one of an earlier failure that a later step got past)."""
    import json

    from ...coupling.arclength import Critical, PathState
    from ...coupling.problem import State

    path = None if out is None else Path(out) / PATH_CHECKPOINT
    if path is None or not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        if data["from_V"] != start.voltage:
            return None
        s = data["seed"]
        seed = State(float(s["voltage_V"]), np.array(s["u_m"], dtype=float),
                     np.array(s["load_N"], dtype=float))
        return (PathState(**data["state"]), seed,
                [Critical.from_dict(c) for c in data["critical"]],
                data.get("form", "fixed-point"))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"--resume: {path} cannot be read ({type(exc).__name__}: {exc}); "
                         "remove it to start the path-following anew") from None


def end_state(problem, system, path):
    """The converged State at the end of `path` (at Ψ_max), the result of the run: the map G of
    Fig. 4 evaluated once more there (its electric solve gives the reported fields), its record
    that of a step reached by continuation (``coupling_used`` ``"continuation"``, the path's
    converged states as its coupled iterations)."""
    from ...coupling import stability
    from ...coupling.problem import State, record

    last = path.states[-1]
    u, load, newton_iterations = system.equilibrium(last.u, last.lam)
    new = State(stability.voltage(system, last.lam), u, load)
    problem.electric.report_fields()
    new.record = record(problem, new, changes=[], iterations=len(path.states) - 1,
                        newton_iterations=newton_iterations, coupling_used="continuation")
    return new


def analyse(problem, state, voltage_max: float, out: Path | None) -> tuple[str, dict, object]:
    """(the sentence, its numbers, the end State at `voltage_max` or None) of the continuation
    from the converged `state` of `problem` towards `voltage_max` (module docstring)."""
    from ...coupling import stability
    from ...coupling.arclength import ContinuationError

    resumed = read_path(out, state)
    seed, resume, critical, form = (state, None, [], "fixed-point") if resumed is None else (
        resumed[1], resumed[0], resumed[2], resumed[3])
    start = f"path-following from Ψ = {state.voltage:.4g} V" + (
        "" if resumed is None else f" (resumed at Ψ = {voltage_max * resume.lam ** 0.5:.4g} V)")
    latest = {}

    def converged(path_state, accepted):
        latest.update(state=path_state, seed=accepted)
        if out is not None:
            write_path(out, state, path_state, accepted, critical, form)

    while True:
        try:
            path, system = stability.follow(problem, seed, voltage_max, resume=resume,
                                            max_steps=MAX_PATH_STATES, critical=critical,
                                            on_state=converged, form=form)
            break
        except (ContinuationError, ArithmeticError, RuntimeError, ValueError) as exc:
            # (StepFailure is an ArithmeticError; a failed inner solve ends the path there)
            if form == "fixed-point":   # the frozen-load shell found no equilibrium: go on
                form = "residual"       # from the last converged state by the residual itself
                if latest:
                    resume, seed = latest["state"], latest["seed"]
                start += f"; by the residual form from Ψ = {seed.voltage:.4g} V"
                continue
            stopped = getattr(exc, "state", None)
            reached = state.voltage if stopped is None else \
                voltage_max * max(stopped.lam, 0.0) ** 0.5
            return (f"{start}: no critical point bracketed before it stopped at Ψ = "
                    f"{reached:.4g} V ({exc})", {"kind": None, "reached_V": reached}, None)
    end = end_state(problem, system, path) if path.states[-1].lam == 1.0 else None
    return (*_finding(problem, system, path, start, out), end)


def _finding(problem, system, path, start: str, out: Path | None) -> tuple[str, dict]:
    """The sentence and numbers of a `path` that ended without an error."""
    from ...coupling import stability

    last = stability.voltage(system, path.states[-1].lam)
    if not path.critical:
        return (f"{start}: the inertia of K − L does not change up to Ψ = {last:.4g} V "
                f"({len(path.states)} states): no critical point — the step's solve lost the "
                "path", {"kind": None, "reached_V": last})
    c = path.critical[0]
    u = c.u.reshape(-1, 3) * system.size
    written = ""
    if out is not None:
        stability.write_mode(Path(out) / "critical_mode.vtu", problem, u, c.mode)
        written = f", {Path(out) / 'critical_mode.vtu'}"
    bracket = [stability.voltage(system, lam) for lam in c.bracket]
    critical = stability.voltage(system, c.lam)
    beyond = [s for s in path.states if s.branch > c.branch]
    after = (f"; beyond it the crossing branch to Ψ = {last:.4g} V" if beyond else
             f"; the path goes on to Ψ = {last:.4g} V" if last > critical else
             f"; no equilibrium beyond it nearby: the path turns back (to Ψ = {last:.4g} V)")
    numbers = {"kind": c.kind, "voltage_V": critical, "bracket_V": bracket,
               "inertia": list(c.counts), "eigenvalue_N_per_m": c.eigenvalue.real,
               "reached_V": last}
    return (f"{start}: a {c.kind} at Ψ = {critical:.5g} V (bracketed by the converged states "
            f"at {bracket[0]:.5g} and {bracket[1]:.5g} V, the inertia of K − L {c.counts[0]} → "
            f"{c.counts[1]}), the eigenvalue of K − L nearest zero {c.eigenvalue.real:.3g} N/m, "
            f"its mode: {problem.describe_mode(u, c.mode)}{written}{after}", numbers)
