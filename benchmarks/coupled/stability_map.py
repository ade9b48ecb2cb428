"""The stability map: the critical voltage (and field) of the coupled equilibrium against
frequency, from the points of the shipped study ``rbc_ngs/data/studies/stability_map.toml``
(coarse, the defaults — coupling auto, Aitken —, σ_medium = 0.05 S/m, 12 steps to 5 V, six
frequencies 100-300 kHz).

Each point is the run's potential steps (as ``rbc-ngs electrodeform``); a step that fails after
its splits hands over to the path-following of the run (``locate_critical``,
:func:`rbc_ngs.experiments.electrodeform.critical.analyse`), which reports a critical point only
where two converged states bracket a change of the inertia of K − L (where it finds none, the
count at the last converged step is recorded beside). A point whose steps reach
5 V has the inertia counted at its end point: 0 is "no critical point up to 5 V" (the path from
the unloaded, stable cell keeps K − L's count); a positive count is bracketed among the
converged steps (counted backwards to the last stable one) and located by the continuation
from there. Field = Ψ / gap (20 µm); the assay's field, 34 kV/m (eds_34kVm.toml), is the line
of the figure "usable window" (docs/figures/stability_map.py).

Usage: python -m benchmarks.coupled.stability_map [--quick] [--out DIR]

Resumable: each point's record is ``stability_map/<case>.json`` (written when the point is
done; a rerun skips it), the critical modes ``stability_map/<case>/critical_mode.vtu``. Writes
its section of docs/validation/results/eds_stability.md (or DIR/eds_stability.md).
``--quick``: 300 kHz, 2 steps to 1 V.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from benchmarks.common import ROOT, Outputs, add_output_options, relative, write_results_section
from benchmarks.coupled.critical_path import steps

STUDY = ROOT / "rbc_ngs" / "data" / "studies" / "stability_map.toml"
#: The assay's field (V/m): 0.68 V over the 20 µm gap (rbc_ngs/data/studies/eds_34kVm.toml).
ASSAY_FIELD = 34e3
#: A converged state's G(x) − x is below δ (its last iteration's change); another equilibrium of
#: the shell under the frozen loads is far beyond this many δ.
FIXED = 10.0


def case_name(settings) -> str:
    return f"{settings.resolution}_{settings.frequency:g}Hz_{settings.voltage_max:g}V"


def run_point(settings, folder) -> dict:
    """The record of one point (module docstring): how far its steps got, and its critical
    point (``critical``: the numbers of
    :func:`~rbc_ngs.experiments.electrodeform.critical.analyse`) or the end point's inertia."""
    from rbc_ngs.coupling.problem import ElectroDeformation
    from rbc_ngs.experiments.electrodeform.critical import analyse

    problem = ElectroDeformation(settings)
    converged, error, seconds = steps(problem, settings)
    used = [s.record["coupling_used"] for s in converged]
    record = {"frequency_Hz": settings.frequency, "voltage_max_V": settings.voltage_max,
              "gap_m": settings.gap, "steps_s": seconds, "error": error,
              "steps_reached_V": converged[-1].voltage if converged else 0.0,
              "newton_from_V": converged[used.index("newton")].voltage if "newton" in used
              else None}
    t0 = time.perf_counter()
    if error is not None:
        sentence, numbers, _ = analyse(problem, converged[-1], settings.voltage_max, folder)
        record.update(path=sentence, critical=numbers if numbers["kind"] else None,
                      reached_V=numbers["reached_V"])
        if not numbers["kind"]:  # no change bracketed: the count at the last converged step
            counted = _count(problem, converged, len(converged) - 1)
            record["path"] += (f"; the inertia of K − L at the last converged step, Ψ = "
                               f"{converged[-1].voltage:.4g} V: " + (
                                   "not counted (the shell under its loads has no equilibrium "
                                   "at the state from either seed)" if counted is None else
                                   f"{counted[0]} (its eigenvalue nearest zero "
                                   f"{counted[1]:.3g} N/m)"))
            if counted is not None:
                record.update(end_inertia=counted[0], end_eigenvalue_N_per_m=counted[1])
    else:
        record.update(end_point(problem, converged, folder), reached_V=converged[-1].voltage)
    record["analysis_s"] = time.perf_counter() - t0
    return record


def _count(problem, converged, k):
    """(inertia of K − L, eigenvalue nearest zero) at the converged state `k`, the electric mesh
    moved to it first, or None. The map G is evaluated from the state itself as the seed of its
    shell solve, else from the state before (from an exact equilibrium the shell's Newton under
    a load change near round-off can fail where K is indefinite); a count is made only where G
    has the state as its fixed point (its relative change below FIXED × δ: under frozen loads with K
    indefinite the shell may have other equilibria, which another seed can reach)."""
    from rbc_ngs.coupling import stability
    from rbc_ngs.coupling.arclength import StepFailure
    from rbc_ngs.coupling.staggered import centred, relative_change

    state = converged[k]
    for seed in [state] + [converged[k - 1]] * (k > 0):
        problem._prepare_mesh(state.u)
        system = stability.CoupledPath(problem, seed, state.voltage ** 2)
        u = state.u.ravel() / system.size
        try:
            x, g, _, _ = system._map(u, 1.0)
            if relative_change(x.ravel(), g.ravel(), centred(problem.surface.vertices)) \
                    < FIXED * problem.settings.tolerance:
                return system.inertia(u, 1.0), system.mode(u, 1.0)[0].real
        except StepFailure:
            continue
    return None


def end_point(problem, converged, folder) -> dict:
    """The inertia at the last converged state; where it is positive, the last stable state
    (counting backwards) and the continuation from it to the next state, which locates the
    change of the count."""
    from rbc_ngs.coupling import stability

    counted = _count(problem, converged, len(converged) - 1)
    if counted is None:
        return {"end_inertia": None, "critical": None, "path": (
            f"the inertia of K − L at Ψ = {converged[-1].voltage:.4g} V was not counted: the "
            "shell under its loads has no equilibrium at the state from either seed")}
    count, value = counted
    out = {"end_inertia": count, "end_eigenvalue_N_per_m": value, "critical": None}
    if count == 0:
        out["path"] = (f"the inertia of K − L is 0 at Ψ = {converged[-1].voltage:.4g} V: no "
                       "critical point on the path")
        return out
    below = next((k for k in range(len(converged) - 2, -1, -1)
                  if (_count(problem, converged, k) or (None,))[0] == 0), None)
    if below is None:
        out["path"] = "every converged state has a positive inertia: no stable state to start from"
        return out
    state, stop = converged[below], converged[below + 1].voltage
    problem._prepare_mesh(state.u)
    path, system = stability.follow(problem, state, stop, max_steps=20)
    if not path.critical:
        last = path.states[-1]
        u, lam = np.array(last.u), last.lam
        out.update(path_end_V=stability.voltage(system, lam),
                   path_end_inertia=system.inertia(u, lam),
                   path_end_eigenvalue_N_per_m=system.mode(u, lam)[0].real)
        out["path"] = (f"the inertia of K − L is {count} at the steps' end point (its eigenvalue "
                       f"nearest zero {value:.3g} N/m), but the continuation from the last "
                       f"stable step, {state.voltage:.4g} V, to Ψ = {out['path_end_V']:.4g} V "
                       f"found no change of the count (counted {out['path_end_inertia']} at its "
                       f"end, eigenvalue {out['path_end_eigenvalue_N_per_m']:.3g} N/m): no "
                       "critical point bracketed")
        return out
    c = path.critical[0]
    u = c.u.reshape(-1, 3) * system.size
    folder.mkdir(parents=True, exist_ok=True)
    stability.write_mode(folder / "critical_mode.vtu", problem, u, c.mode)
    out["critical"] = {"kind": c.kind, "voltage_V": stability.voltage(system, c.lam),
                       "bracket_V": [stability.voltage(system, lam) for lam in c.bracket],
                       "inertia": list(c.counts), "eigenvalue_N_per_m": c.eigenvalue.real}
    out["path"] = (f"a {c.kind} at Ψ = {out['critical']['voltage_V']:.5g} V, crossed by the "
                   f"potential steps; its mode: {problem.describe_mode(u, c.mode)}")
    return out


def table(records) -> list:
    """The results page's lines of the map."""
    lines = ["| f (kHz) | steps reached (V) | Newton from (V) | critical point | Ψ_c (V) | "
             "E_c (kV/m) | bracket (V) | inertia | eigenvalue (N/m) | s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        if "failed" in r:
            lines.append(f"| {r['frequency_Hz'] / 1e3:g} | " + " | ".join(["—"] * 9) + " |")
            continue
        c = r.get("critical")
        newton = "—" if r["newton_from_V"] is None else f"{r['newton_from_V']:.3g}"
        head = f"| {r['frequency_Hz'] / 1e3:g} | {r['steps_reached_V']:.3g} | {newton} |"
        seconds = f"{r['steps_s'] + r['analysis_s']:.0f}"
        if c:
            lines.append(f"{head} {c['kind']} | {c['voltage_V']:.4g} | "
                         f"{c['voltage_V'] / r['gap_m'] / 1e3:.4g} | "
                         f"{c['bracket_V'][0]:.4g}–{c['bracket_V'][1]:.4g} | "
                         f"{c['inertia'][0]} → {c['inertia'][1]} | "
                         f"{c['eigenvalue_N_per_m']:.3g} | {seconds} |")
        else:  # where the steps' end counted ≥ 1, the bound is the continuation's last state
            top = r.get("path_end_V", r["reached_V"])
            lines.append(f"{head} none bracketed up to {top:.3g} V | — | ≥ "
                         f"{top / r['gap_m'] / 1e3:.4g} | — | "
                         f"{r.get('end_inertia', '—')} | — | {seconds} |")
    return lines


def main(argv=None) -> None:
    import dataclasses

    from rbc_ngs.config import make_settings
    from rbc_ngs.study.definition import expand, load

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_options(parser, "300 kHz, 2 steps to 1 V")
    args = parser.parse_args(argv)
    study = load(STUDY)
    points = [make_settings("electrodeform", p["config"]) for p in expand(study)]
    if args.quick:
        points = [dataclasses.replace(points[-1], voltage_max=1.0, steps=2)]
    outputs = Outputs(__file__, args.out)
    records = []
    for settings in points:
        data = outputs.data(f"stability_map/{case_name(settings)}.json")
        if not data.exists():
            try:
                record = run_point(settings, outputs.data(f"stability_map/{case_name(settings)}"))
            except Exception as exc:  # recorded beside, not as the point's result: run again
                record = {"frequency_Hz": settings.frequency, "failed": f"{type(exc).__name__}: "
                          f"{' '.join(str(exc).split())}", "path": "the analysis failed"}
                data = data.with_suffix(".failed.json")
            data.parent.mkdir(parents=True, exist_ok=True)
            data.write_text(json.dumps(record, indent=1, default=float))
            print(f"{settings.frequency:g} Hz: {record['path']}", flush=True)
        records.append(json.loads(data.read_text()))
    lines = ["## Stability map: critical voltage against frequency (coarse, defaults, "
             "σ_medium = 0.05 S/m)", "",
             "`python -m benchmarks.coupled.stability_map" + (" --quick" if args.quick else "")
             + f"` (the points of `{relative(STUDY)}`)", "",
             f"Field E = Ψ / gap; the assay runs at {ASSAY_FIELD / 1e3:g} kV/m. A frequency is "
             "usable up to its critical field.", ""] + table(records) + [""]
    for r in records:
        lines.append(f"- {r['frequency_Hz'] / 1e3:g} kHz: {r['path']}"
                     + (f" (the steps stopped: {r['error']})" if r.get("error") else "")
                     + (f" ({r['failed']})" if "failed" in r else "") + ".")
    lines.append(f"\nData: `{relative(outputs.data('stability_map'))}/`.")
    write_results_section(outputs.page("eds_stability"), lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
