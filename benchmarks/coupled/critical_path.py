"""What happens where the potential steps stop: the default run (``coupling = "auto"``, Aitken as
in the packaged config) to Ψ_max, and, if a step fails after its splits, the pseudo-arclength
continuation of the coupled equilibrium (rbc_ngs.coupling.stability.follow) from the last
converged state towards Ψ_max, the inertia of K − L counted where its test function changes
sign, a critical point reported only where two converged states bracket a change of the count.
At the end point (converged run) or at every path state: the inertia count and the test value.

Usage: python -m benchmarks.coupled.critical_path [--frequency 1.518e5] [--voltage-max 2.5]
       [--resolution coarse] [--step 0.05] [--max-path 30] [--quick] [--out DIR]

Writes its section of docs/validation/results/eds_stability.md (or DIR/eds_stability.md), the
path's states as JSON (``critical_path/<case>.json``, the PathState of each, from which the
continuation can be resumed) and, at a critical point, its mode (``<case>_mode.vtu``).
``--quick``: 500 kHz to 1 V in 2 steps, then the inertia count at the end point.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from benchmarks.common import Outputs, add_output_options, relative, write_results_section


def steps(problem, settings):
    """The potential steps of `settings` by the run's continuation: (converged states, the
    error of the failed step or None, seconds)."""
    from rbc_ngs import coupling
    from rbc_ngs.coupling.problem import State
    from rbc_ngs.mechanics.newton import ConvergenceError

    zero = np.zeros_like(problem.surface.vertices)
    states, t0 = [State(0.0, zero, zero)], time.perf_counter()
    failures = (coupling.FixedPointError, coupling.MeshQualityError, ConvergenceError)
    try:
        coupling.continuation(problem.step, states[0], coupling.voltage_schedule(
            settings.voltage_max, settings.steps), max_splits=settings.max_splits,
            on_step=lambda s, scheduled: states.append(s), failures=failures)
        error = None
    except failures as exc:
        error = " ".join(str(exc).split())
    return states[1:], error, time.perf_counter() - t0


def main(argv=None) -> None:
    from rbc_ngs.coupling import stability
    from rbc_ngs.coupling.problem import ElectroDeformation
    from rbc_ngs.experiments.electrodeform import Settings

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frequency", type=float, default=1.518e5)
    parser.add_argument("--voltage-max", type=float, default=2.5)
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--resolution", default="coarse")
    parser.add_argument("--step", type=float, default=0.05, help="first arclength step (scaled)")
    parser.add_argument("--max-path", type=int, default=30, help="path states at most")
    parser.add_argument("--follow-from", type=float, metavar="V",
                        help="the potential steps only to V, then the continuation to "
                             "--voltage-max (default: the continuation only after a failure)")
    parser.add_argument("--form", choices=stability.FORMS, default=stability.FORMS[0],
                        help="the path's residual (rbc_ngs.coupling.stability.FORMS)")
    add_output_options(parser, "500 kHz, 2 steps to 0.6 V, then 3 path states towards 1 V")
    args = parser.parse_args(argv)
    if args.quick:
        args.frequency, args.voltage_max, args.steps = 5e5, 1.0, 2
        args.follow_from, args.max_path, args.step = 0.6, 3, 0.1
    top = args.voltage_max if args.follow_from is None else args.follow_from
    settings = Settings(frequency=args.frequency, voltage_max=top, steps=args.steps,
                        resolution=args.resolution, acceleration="aitken")
    case = f"{args.resolution}_{args.frequency:g}Hz_{args.voltage_max:g}V" + (
        "" if args.follow_from is None else f"_from_{args.follow_from:g}V") + (
        "" if args.form == "fixed-point" else f"_{args.form}")
    outputs = Outputs(__file__, args.out)
    problem = ElectroDeformation(settings)
    converged, error, seconds = steps(problem, settings)
    used = [s.record["coupling_used"] for s in converged]
    last = converged[-1]
    lines = [f"## Critical path: {args.resolution}, {args.frequency:g} Hz, to "
             f"{args.voltage_max:g} V (coupling auto, Aitken)"
             + ("" if args.follow_from is None else
                f", path-following from {args.follow_from:g} V")
             + ("" if args.form == "fixed-point" else f", {args.form} form"), "",
             f"`python -m benchmarks.coupled.critical_path --frequency {args.frequency:g} "
             f"--voltage-max {args.voltage_max:g} --steps {args.steps} --resolution "
             f"{args.resolution} --step {args.step:g} --max-path {args.max_path}"
             + ("" if args.follow_from is None else f" --follow-from {args.follow_from:g}")
             + ("" if args.form == "fixed-point" else f" --form {args.form}") + "`", "",
             f"Potential steps: {len(converged)} converged to Ψ = {last.voltage:.4g} V in "
             f"{seconds:.1f} s ({used.count('fixed-point')} by the fixed point, "
             f"{used.count('newton')} by Newton"
             + (f", Newton from Ψ = {converged[used.index('newton')].voltage:.4g} V"
                if "newton" in used else "") + ")"
             + (f"; then failed: {error}" if error else "") + ".", ""]
    record = {"case": case, "steps_s": seconds, "error": error, "coupling_used": used,
              "voltages_V": [s.voltage for s in converged]}
    t0 = time.perf_counter()
    if error is None and args.follow_from is None:
        system = stability.CoupledPath(problem, last, last.voltage ** 2)
        u, lam = last.u.ravel() / system.size, 1.0
        count, test = system.inertia(u, lam), system.test(u, lam)
        value, mode = system.mode(u, lam)
        lines.append(f"At the end point Ψ = {last.voltage:.4g} V: inertia of K − L (negative "
                     f"eigenvalues) {count}, test value {test:+.3e}, eigenvalue nearest zero "
                     f"{value.real:.4g} N/m; its mode: {problem.describe_mode(last.u, mode)} "
                     f"({time.perf_counter() - t0:.1f} s).")
        record.update(end_inertia=count, end_test=test, end_eigenvalue=value.real)
    else:
        states = []
        try:
            path, system = stability.follow(problem, last, args.voltage_max, step=args.step,
                                            max_steps=args.max_path, form=args.form,
                                            on_state=lambda s, seed: states.append(s.to_json()))
            stopped = None
        except Exception as exc:  # the path's own failure is a result, recorded
            path, stopped = None, f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            system = None
        record.update(path_states=states, path_s=time.perf_counter() - t0, path_stopped=stopped)
        lines += _path_lines(problem, path, system, states, stopped, outputs, case, record,
                             args.voltage_max)
    lines.append(f"\nContinuation and analysis {time.perf_counter() - t0:.1f} s.")
    data = outputs.data(f"critical_path/{case}.json")
    data.parent.mkdir(parents=True, exist_ok=True)
    data.write_text(json.dumps(record, indent=1, default=float))
    lines.append(f"Data: `{relative(data)}`.")
    write_results_section(outputs.page("eds_stability"), lines)
    print("\n".join(lines))


def _path_lines(problem, path, system, states, stopped, outputs, case, record,
                voltage_max) -> list:
    """The results page's lines of the continuation: its states, its critical points (each
    mode written as ``<case>_mode.vtu``), or why it stopped."""
    from rbc_ngs.coupling import stability
    from rbc_ngs.coupling.arclength import PathState

    lines = ["", "| Ψ (V) | branch | inertia of K − L | test value | next step |",
             "|---|---|---|---|---|"]
    parsed = [PathState.from_json(s) for s in states]
    lam_ref = voltage_max ** 2
    for s in parsed:
        lines.append(f"| {np.sqrt(max(s.lam, 0) * lam_ref):.4f} | {s.branch} | {s.count} | "
                     f"{s.test:+.3e} | {s.step:.3g} |")
    if stopped:
        lines.append(f"\nThe continuation stopped: {stopped}.")
    if path is None:
        return lines
    if not path.critical:
        lines.append(f"\nNo critical point: the inertia of K − L did not change along the path "
                     f"({path.inertia_evaluations} counts).")
    for k, c in enumerate(path.critical):
        u = c.u.reshape(-1, 3) * system.size
        name = outputs.data(f"{case}_mode.vtu" if k == 0 else f"{case}_{k}_mode.vtu")
        stability.write_mode(name, problem, u, c.mode)
        bracket = [stability.voltage(system, lam) for lam in c.bracket]
        lines.append(f"\nCritical point: {c.kind} at Ψ = {stability.voltage(system, c.lam):.5g} V "
                     f"(bracketed by the converged states at {bracket[0]:.5g} and "
                     f"{bracket[1]:.5g} V, inertia {c.counts[0]} → {c.counts[1]}); eigenvalue "
                     f"of K − L nearest zero {c.eigenvalue.real:.4g} N/m; mode "
                     f"`{relative(name)}`: {problem.describe_mode(u, c.mode)}.")
        record.setdefault("critical", []).append(
            {"kind": c.kind, "voltage_V": stability.voltage(system, c.lam),
             "bracket_V": bracket, "counts": list(c.counts), "eigenvalue": c.eigenvalue.real})
    return lines


if __name__ == "__main__":
    main()
