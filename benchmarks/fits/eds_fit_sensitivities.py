"""The full-model EDS fit by warm starts and sensitivities (issue 30): warm starts and the sensitivities of the coupled
equilibrium (``rbc-ngs fit --method sensitivities``) against the finite-difference fit of
``benchmarks/fits/eds_fit.py`` on the same synthetic spectrum.

    PYTHONPATH=. python -m benchmarks.fits.eds_fit_sensitivities --check      # Jacobian check
    PYTHONPATH=. python -m benchmarks.fits.eds_fit_sensitivities --fit --workers 2 --repeat 2
    PYTHONPATH=. python -m benchmarks.fits.eds_fit_sensitivities              # the report only

1. ``--check``: at the truth, at :data:`CHECK_FREQUENCIES`, d(axial, transverse)/dϑ of the three
   fitted variables (log C, log µ0, log σ_cell) by the implicit function theorem
   (:class:`rbc_ngs.inverse.forwards.coupled_sensitivities.FrequencyModel`) against central
   differences of whole coupled runs from 0 V (:func:`rbc_ngs.experiments.electrodeform.simulate`,
   step :data:`CHECK_STEP`, truncation ~h²/6 of the third derivative's scale); stored in
   ``eds_fit_sensitivity_check.json``.
2. ``--fit``: ``rbc-ngs fit electrodeform ... --method sensitivities --workers N`` on
   ``eds_fit_spectrum.csv`` from the defaults, `--repeat` times in fresh processes (the process
   wall times kept, the first fit's JSON stored as ``eds_fit_sensitivities.json``).

The report: the section "Cost of the full-model fit" of ``docs/validation/results/eds_fit.md``:
the methods side by side (coupled ramps, warm solves, electric and shell solves, wall time),
the optimum against the finite-difference fit's in its standard errors, the truth inside the
intervals, and the check's largest relative errors. ``--quick``: the check at one frequency
and the report (no fit); ``--out DIR``: everything there.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, Outputs, add_output_options, relative, write_results_section
from benchmarks.fits import eds_fit

HERE = Path(__file__).resolve().parent
CHECK_FREQUENCIES = (1e5, 1e6, 1.5e7)
CHECK_STEP = 5e-2        # in the log parameters
#: The finite-difference fit's cost, measured on 8b268db from an empty cache with 2 workers (the
#: stored eds_fit.json replays its runs from the cache, so its own wall time is not the cost).
DIFFERENCES_COST = {"runs": 416, "wall_s": 19.5 * 60, "workers": 2}


def _settings(frequency: float):
    from rbc_ngs import config
    from rbc_ngs.inverse.forwards.electrodeform import RUN_DEFAULTS

    base = config.normalise(dict(eds_fit.CONFIG, **RUN_DEFAULTS), "electrodeform")
    settings = config.make_settings("electrodeform", base)
    return dataclasses.replace(settings, frequency=None, voltage_max=eds_fit.VOLTAGE,
                               electrical=dataclasses.replace(settings.electrical,
                                                              frequency=frequency))


def check(frequencies) -> dict:
    """The sensitivities at the truth against central differences of coupled runs from 0 V."""
    from rbc_ngs import inverse
    from rbc_ngs.experiments import electrodeform
    from rbc_ngs.inverse.forwards.coupled_sensitivities import FrequencyModel, directions

    out = {"step": CHECK_STEP, "frequencies": {}}
    for f in frequencies:
        settings = _settings(f)
        pars = inverse.make_parameters("electrodeform", eds_fit.NAMES, settings.membrane,
                                       settings.electrical)
        truth = np.array([p.to_fitted(eds_fit.TRUTH[p.name]) for p in pars])

        def at(fitted):
            values = [p.from_fitted(v) for p, v in zip(pars, fitted)]
            m, e = inverse.apply_parameters(pars, values, settings.membrane, settings.electrical)
            return dataclasses.replace(settings, membrane=m, electrical=e)

        model = FrequencyModel(settings, [eds_fit.VOLTAGE])
        s = at(truth)
        model.observe(truth, s.membrane, s.electrical)
        along = directions(pars, truth, settings.membrane, settings.electrical)
        t0 = time.perf_counter()
        J = model.sensitivities(truth, along)[0]
        seconds = time.perf_counter() - t0

        def diameters(fitted):
            step = electrodeform.simulate(at(fitted), stops=[eds_fit.VOLTAGE]).data["steps"][-1]
            return np.array([step["axial_m"], step["transverse_m"]])

        central = np.column_stack([(diameters(truth + CHECK_STEP * e)
                                    - diameters(truth - CHECK_STEP * e)) / (2 * CHECK_STEP)
                                   for e in np.eye(truth.size)])
        error = np.abs(J - central) / np.abs(central)
        out["frequencies"][f"{f:g}"] = {"sensitivities": J, "central": central,
                                        "relative_error": error, "seconds": seconds}
        print(f"check {f:g} Hz: largest relative error {error.max():.2e} ({seconds:.1f} s)")
    return out


def run_fit(workers: int, repeat: int, outputs: Outputs) -> dict:
    """The fit with ``--method sensitivities`` `repeat` times in fresh processes."""
    walls = []
    for k in range(repeat):
        target = outputs.data(f"eds_fit_sensitivities{'' if k == 0 else f'_{k}'}.json")
        command = [sys.executable, "-m", "rbc_ngs.cli", "fit", "electrodeform", "--data",
                   relative(eds_fit.SPECTRUM), "--parameters", *eds_fit.NAMES, *eds_fit.CLI_SETS,
                   "--method", "sensitivities", "--workers", str(workers), "--json", str(target)]
        t0 = time.perf_counter()
        done = subprocess.run(command, stdout=subprocess.PIPE, text=True, cwd=ROOT)
        walls.append(time.perf_counter() - t0)
        print(done.stdout)
        if done.returncode != 0:
            raise SystemExit(f"fit failed with exit status {done.returncode}")
        if k > 0:
            target.unlink()
    return {"workers": workers, "process_wall_s": walls}


def _se_distance(fast: dict, reference: dict) -> dict:
    """|ϑ_fast − ϑ_differences| in the differences fit's standard errors of log θ."""
    out = {}
    for name in eds_fit.NAMES:
        a, b = fast["estimates"][name], reference["estimates"][name]
        se_log = reference["standard_errors"][name] / b
        out[name] = abs(np.log(a) - np.log(b)) / se_log
    return out


def report(outputs: Outputs) -> list[str]:
    stored = {name: outputs.data(name) for name in (
        "eds_fit_sensitivities.json", "eds_fit_sensitivities_timing.json",
        "eds_fit_sensitivity_check.json")}
    fast, timing, checked = (json.loads(p.read_text()) if p.exists() else None
                             for p in stored.values())
    reference = json.loads(eds_fit.FIT_JSON.read_text())
    lines = ["## Cost of the full-model fit", "",
             "The fit above by finite differences against the fit by warm starts and the "
             "sensitivities of the coupled equilibrium (`--method sensitivities`, "
             "`rbc_ngs.inverse.forwards.coupled_sensitivities`), same spectrum, start, "
             "configuration and stopping rule (`python -m benchmarks.fits.eds_fit_sensitivities "
             "--fit --workers 2 --repeat 2`):", "",
             "| method | coupled ramps from 0 V | warm solves | electric solves | shell solves "
             "| evaluations / Jacobians | wall (2 workers) |", "|---|---|---|---|---|---|---|",
             f"| finite differences | {DIFFERENCES_COST['runs']} | 0 | — | — | "
             f"{reference['convergence']['nfev']} / {reference['convergence']['njev']} | "
             f"{DIFFERENCES_COST['wall_s'] / 60:.1f} min (8b268db, empty cache) |"]
    if fast is None or timing is None:
        return lines + ["", "No stored fit by sensitivities (`--fit` makes it)."]
    c, walls = fast["forward_counts"], timing["process_wall_s"]
    lines.append(f"| sensitivities | {c['ramps']} | {c['warm_solves']} ({c['warm_failures']} "
                 f"failed) | {c['electric_solves']} (of them {c['load_derivatives']} for L) | "
                 f"{c['mechanical_solves']} | {fast['convergence']['nfev']} / "
                 f"{fast['convergence']['njev']} | {np.median(walls):.0f} s (median of "
                 f"{len(walls)}: {', '.join(f'{w:.0f}' for w in walls)} s) |")
    distance = _se_distance(fast, reference)
    inside = {n: fast["confidence_intervals_95"][n][0] <= eds_fit.TRUTH[n]
              <= fast["confidence_intervals_95"][n][1] for n in eds_fit.NAMES}
    lines += ["", f"Stopped by {fast['convergence']['criterion']}. Its optimum is "
              + ", ".join(f"{n} {distance[n]:.3f}" for n in eds_fit.NAMES)
              + " standard errors of the finite-difference fit's away from it; the truth is "
              + ("inside every 95 % interval." if all(inside.values()) else
                 "**outside** the interval of " + ", ".join(n for n in inside if not inside[n]))]
    if checked is not None:
        lines += ["", f"The sensitivities at the truth against central differences of whole "
                  f"coupled runs from 0 V (step {checked['step']:g} in the log parameters; "
                  "`--check`): largest relative error of the (axial, transverse) × (C, µ0, "
                  "σ_cell) entries per frequency: " + ", ".join(
                      f"{f} Hz {np.max(v['relative_error']):.1e}"
                      for f, v in checked["frequencies"].items()) + "."]
    return lines


def main(argv=None) -> None:
    from rbc_ngs.io import write_json

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="the Jacobian check")
    parser.add_argument("--fit", action="store_true", help="run the fit")
    parser.add_argument("--workers", type=int, default=2, help="worker processes of --fit")
    parser.add_argument("--repeat", type=int, default=1, help="fits in fresh processes")
    add_output_options(parser, "the check at one frequency and the report (no fit)")
    args = parser.parse_args(argv)
    outputs = Outputs(__file__, args.out)
    if args.check or args.quick:
        result = check(CHECK_FREQUENCIES[:1] if args.quick else CHECK_FREQUENCIES)
        write_json(outputs.data("eds_fit_sensitivity_check.json"), result)
    if args.fit:
        write_json(outputs.data("eds_fit_sensitivities_timing.json"),
                   run_fit(args.workers, args.repeat, outputs))
    lines = report(outputs)
    print("\n".join(lines))
    write_results_section(outputs.page("eds_fit"), lines)


if __name__ == "__main__":
    main()
