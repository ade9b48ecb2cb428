"""The EDS fit (issue 18): membrane capacitance, shear modulus and cytoplasm conductivity from a
synthetic 34 kV/m electro-deformation spectrum, and what the simplified analysis makes of it.

    PYTHONPATH=. python -m benchmarks.fits.eds_fit --data --fit --simplified   # everything (slow)
    PYTHONPATH=. python -m benchmarks.fits.eds_fit                             # the report only

1. ``--data``: the spectrum. The 13 frequencies of ``rbc_ngs/data/studies/eds_34kVm.toml``
   (100 kHz–15 MHz, log-spaced) at 0.68 V (34 kV/m over the 20 µm gap), σ_medium 0.05 S/m, the
   biconcave cell at ``coarse``, the coupled Newton solve (:data:`CONFIG`), made by the fit's own
   forward model (:class:`rbc_ngs.inverse.ElectrodeformForward`) at :data:`TRUTH`; one zero-field
   reference row; Gaussian noise of σ = 0.05 µm on every diameter (seed :data:`SEED`) and error
   columns of 0.05 µm. Written to ``eds_fit_spectrum.csv`` (the noise-free diameters to
   ``eds_fit_truth.json``).
2. ``--fit [--workers N]``: ``rbc-ngs fit electrodeform --data benchmarks/fits/eds_fit_spectrum.csv
   --parameters membrane_capacitance shear_modulus sigma_cell --resolution coarse --set
   coupling=newton --set steps=2 --workers N --cache benchmarks/fits/eds_fit_runs --json
   benchmarks/fits/eds_fit.json`` from the defaults (Table 1, Table 3), its printed summary to
   ``eds_fit_summary.txt``; stopped and run again, it resumes from the cached runs.
3. ``--simplified``: the comparison model (:mod:`rbc_ngs.simplified_eds`) fitted to the same CSV;
   ``eds_fit_simplified.json``.

The report (``docs/validation/results/eds_fit.md``) is made from the stored JSON. ``--out DIR``:
the committed files copied to DIR and everything read and written there; ``--quick``: the fit
replayed from the (copied) cache of forward runs and the simplified fit (a smoke run; no data).
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, Outputs, add_output_options, relative

HERE = Path(__file__).resolve().parent
SPECTRUM = HERE / "eds_fit_spectrum.csv"
TRUTH_JSON = HERE / "eds_fit_truth.json"
FIT_JSON = HERE / "eds_fit.json"
SUMMARY = HERE / "eds_fit_summary.txt"
SIMPLIFIED_JSON = HERE / "eds_fit_simplified.json"
RUNS = HERE / "eds_fit_runs"      # the fit's forward runs (rbc-ngs fit --cache)
NAMES = ("membrane_capacitance", "shear_modulus", "sigma_cell")
VOLTAGE = 0.68          # V: 34 kV/m over the 20 µm gap
NOISE = 0.05e-6         # m, σ of every diameter
SEED = 18
THICKNESS = 4.5e-9      # m (rbc_ngs.inverse.MEMBRANE_THICKNESS)
#: ε_mem 4.5 (C = ε₀ ε_mem/d), µ 2.5 µN/m, σ_cell 0.65 S/m: inside the EDS ranges
#: (ε_mem 3.6–5.8, µ 2.2–2.8 µN/m, σ_cell 0.47–0.81 S/m).
TRUTH = {"membrane_capacitance": 4.5 * 8.8541878128e-12 / THICKNESS, "shear_modulus": 2.5e-6,
         "sigma_cell": 0.65}
#: The experiment's configuration of the data and of the fit (the CLI's --resolution/--set).
CONFIG = {"resolution": "coarse", "coupling": "newton", "steps": 2}
CLI_SETS = ["--resolution", "coarse", "--set", "coupling=newton", "--set", "steps=2"]


def frequencies() -> np.ndarray:
    study = resources.files("rbc_ngs").joinpath("data", "studies", "eds_34kVm.toml")
    return np.array(tomllib.loads(study.read_text())["grid"]["frequency"], dtype=float)


def truth_runs(truth: dict, config: dict) -> list[dict]:
    """The coupled run of each frequency at VOLTAGE (``to_dict``) with the fitted parameters at
    `truth` (SI, by NAMES) in the experiment's configuration `config`, as the fit's forward
    model (:class:`rbc_ngs.inverse.ElectrodeformForward`) runs them."""
    from rbc_ngs import config as configuration, inverse
    from rbc_ngs.experiments import electrodeform

    f = frequencies()
    base = configuration.normalise(dict(config), "electrodeform")
    settings = configuration.make_settings("electrodeform", base)
    zeros = np.zeros(f.size)
    layout = inverse.Measurement("electrodeform", np.full(f.size, VOLTAGE), f,
                                 {"axial": zeros, "transverse": zeros}, None,
                                 {"axial": 0.0, "transverse": 0.0}, None, 1)
    pars = inverse.make_parameters("electrodeform", NAMES, settings.membrane, settings.electrical)
    forward = inverse.ElectrodeformForward(layout, pars, settings.membrane, settings.electrical,
                                           base)
    x = np.array([p.to_fitted(truth[p.name]) for p in pars])
    return [electrodeform.simulate(s, stops=v).to_dict() for s, v in forward.runs(x)]


def make_data() -> None:
    """The noise-free spectrum by the fit's forward model at TRUTH, then the noisy CSV."""
    from rbc_ngs.io import write_json

    f = frequencies()
    t0 = time.perf_counter()
    runs = truth_runs(TRUTH, CONFIG)
    seconds = time.perf_counter() - t0
    reference = np.array(runs[0]["reference_diameters_m"][:2])
    exact = np.array([[next(s for s in r["steps"] if np.isclose(s["voltage_V"], VOLTAGE))[k]
                       for k in ("axial_m", "transverse_m")] for r in runs])
    rng = np.random.default_rng(SEED)
    noisy_reference = reference + rng.normal(0.0, NOISE, 2)
    noisy = exact + rng.normal(0.0, NOISE, exact.shape)
    rows = [(f[0], 0.0, *noisy_reference)] + [(fk, VOLTAGE, *d) for fk, d in zip(f, noisy)]
    lines = [f"# Synthetic 34 kV/m EDS spectrum (benchmarks/fits/eds_fit.py): truth {TRUTH}, "
             f"noise σ = {NOISE * 1e6:g} µm, seed {SEED}; {CONFIG}",
             "frequency_Hz,voltage_V,axial_um,axial_err_um,transverse_um,transverse_err_um"]
    lines += [f"{fk:.6g},{v:g},{a * 1e6:.6f},{NOISE * 1e6:g},{t * 1e6:.6f},{NOISE * 1e6:g}"
              for fk, v, a, t in rows]
    SPECTRUM.write_text("\n".join(lines) + "\n")
    write_json(TRUTH_JSON, {"truth": TRUTH, "thickness_m": THICKNESS, "seed": SEED,
                            "noise_m": NOISE, "config": CONFIG, "voltage_V": VOLTAGE,
                            "frequency_Hz": f, "reference_m": reference,
                            "axial_m": exact[:, 0], "transverse_m": exact[:, 1],
                            "half_force_x_N": [next(s for s in r["steps"] if np.isclose(
                                s["voltage_V"], VOLTAGE)).get("half_force_x_N") for r in runs],
                            "seconds": seconds})
    print(f"data: {f.size} frequencies in {seconds:.1f} s -> {SPECTRUM}")


def run_fit(workers: int) -> None:
    """``rbc-ngs fit electrodeform`` on the spectrum (the CLI on `workers` processes), its forward
    runs kept in :data:`RUNS` (a stopped fit run again resumes from them), its summary kept."""
    command = [sys.executable, "-m", "rbc_ngs.cli", "fit", "electrodeform", "--data",
               relative(SPECTRUM), "--parameters", *NAMES, *CLI_SETS, "--workers", str(workers),
               "--cache", str(RUNS), "--json", str(FIT_JSON)]
    t0 = time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.PIPE, text=True, cwd=ROOT)  # progress: stderr
    seconds = time.perf_counter() - t0
    print(done.stdout)
    if done.returncode != 0:  # the runs made so far are in RUNS: run --fit again to go on
        raise SystemExit(f"fit failed with exit status {done.returncode}")
    SUMMARY.write_text(done.stdout + f"\n(process wall time {seconds:.1f} s, {workers} workers; "
                       f"forward runs cached in {relative(RUNS)})\n")


def run_simplified() -> None:
    from rbc_ngs import simplified_eds
    from rbc_ngs.io import write_json

    result = simplified_eds.fit_spectrum(SPECTRUM, gap=20e-6)
    write_json(SIMPLIFIED_JSON, result)
    print(json.dumps(result["estimates"], indent=1))


PRETTY = {"membrane_capacitance": ("C (F/m²)", 1.0, ".4g"), "shear_modulus": ("µ0 (µN/m)", 1e6, ".3f"),
          "sigma_cell": ("σ_cell (S/m)", 1.0, ".3f")}


def _load(path: Path):
    return json.loads(path.read_text()) if path.exists() else None


def _row(truth, scale, form, result, name) -> str:
    """One table cell group: estimate, 95 % interval, truth inside, relative error."""
    if result is None:
        return " no stored result | | | |"
    value, ci = result["estimates"][name], result["confidence_intervals_95"][name]
    inside = "n/a" if ci is None else ("yes" if ci[0] <= truth <= ci[1] else "**no**")
    ci_text = "n/a" if ci is None else f"{ci[0] * scale:{form}}–{ci[1] * scale:{form}}"
    return (f" {value * scale:{form}} | {ci_text} | {inside} | {value / truth - 1:+.1%} |")


def _permittivity_row(truth_eps, results) -> str:
    cells = []
    for result in results:
        eps = None if result is None else result.get("membrane_permittivity")
        if not eps:
            cells.append(" no stored result | | | |")
            continue
        ci = eps["confidence_interval_95"]
        inside = "yes" if ci[0] <= truth_eps <= ci[1] else "**no**"
        cells.append(f" {eps['value']:.3f} | {ci[0]:.3f}–{ci[1]:.3f} | {inside} | "
                     f"{eps['value'] / truth_eps - 1:+.1%} |")
    return f"| ε_mem = C d/ε₀, d = {THICKNESS * 1e9:g} nm | {truth_eps:.3f} |" + "".join(cells)


def _quality(label: str, result) -> str:
    if result is None:
        return f"- {label}: no stored result (`benchmarks/fits/eds_fit.json`; `--fit` makes it)"
    c = result["convergence"]
    p = "" if result["p_value"] is None else f", p = {result['p_value']:.3g}"
    return (f"- {label}: χ² {result['chi2']:.1f} for {result['degrees_of_freedom']} dof, reduced "
            f"χ² {result['reduced_chi2']:.3g}{p}; stopped by {c['criterion']} "
            f"({c['nfev']} evaluations, {c['njev']} Jacobians, optimality {c['optimality']:.2e}); "
            f"{result['forward_solves']} forward solves, {result['wall_time_s']:.1f} s "
            f"(one process)" + _cached(result))


def _cached(result) -> str:
    """The forward runs the fit replayed from its cache (made by earlier, stopped invocations)."""
    cached = result.get("forward_runs_from_cache", 0)
    return "" if not cached else (
        f", and {cached} coupled runs replayed from `{relative(RUNS)}`, made by "
        "earlier invocations of the same fit that were stopped")


def diagnosis(truth_data: dict) -> list:
    """Where the simplified analysis departs from the model at the truth, frequency by frequency:
    the single-shell force in V/gap against the coupled model's signed half-cell force, and the
    coupled model's axial change against the linear-elastic F/(π µ) of its own force."""
    from rbc_ngs import simplified_eds
    from rbc_ngs.params import ElectricalParameters

    electrical = ElectricalParameters(sigma_cell=TRUTH["sigma_cell"],
                                      membrane_capacitance=TRUTH["membrane_capacitance"])
    mu = TRUTH["shear_modulus"]
    lines = ["", "At the truth, frequency by frequency: the coupled model's half-cell force F "
             "(signed x component at 0.68 V), the single-shell force of the simplified analysis, "
             "the coupled model's axial change Δd and the linear-elastic cell's F/(π µ) of the "
             "coupled model's own F (`diagnosis` in `benchmarks/fits/eds_fit.py`):", "",
             "| f (Hz) | F, coupled (pN) | F, single shell (pN) | ratio | Δd axial, coupled (µm) "
             "| F/(π µ) (µm) | π µ Δd / F |", "|---|---|---|---|---|---|---|"]
    for f, force, axial in zip(truth_data["frequency_Hz"], truth_data["half_force_x_N"],
                               truth_data["axial_m"]):
        shell = simplified_eds.stretching_force(f, VOLTAGE / 20e-6, electrical)
        change = axial - truth_data["reference_m"][0]
        lines.append(f"| {f:.4g} | {force * 1e12:.2f} | {shell * 1e12:.2f} | {shell / force:.3f} | "
                     f"{change * 1e6:.3f} | {force / (math.pi * mu) * 1e6:.3f} | "
                     f"{math.pi * mu * change / force:.3f} |")
    return lines + ["", "Below the crossover of F the coupled cell elongates although the resultant "
                    "is compressive or nearly zero: the deformation follows the distribution of the "
                    "traction over the membrane, not its resultant, which a deformation ∝ force law "
                    "cannot represent. Above it, the ratio column is the single-shell force's error "
                    "and the last column the linear-elastic law's (the prediction is (c/µ) F, so a "
                    "different geometric factor c would change the simplified µ in proportion and "
                    "leave its C and σ_cell unchanged)."]


def report() -> str:
    truth_data, full, simple = _load(TRUTH_JSON), _load(FIT_JSON), _load(SIMPLIFIED_JSON)
    eps = TRUTH["membrane_capacitance"] * THICKNESS / 8.8541878128e-12
    f = truth_data["frequency_Hz"]
    lines = ["# The EDS fit (benchmarks/fits/eds_fit.py)", "",
             f"Synthetic spectrum: {len(f)} frequencies {f[0] / 1e3:g} kHz–{f[-1] / 1e6:g} MHz "
             f"(those of `eds_34kVm.toml`), {VOLTAGE} V (34 kV/m), σ_medium 0.05 S/m, "
             f"`coarse`, coupled Newton, one zero-field reference row; noise σ = "
             f"{NOISE * 1e6:g} µm on every diameter (seed {SEED}), error columns 0.05 µm "
             f"(`benchmarks/fits/eds_fit_spectrum.csv`, made in {truth_data['seconds']:.0f} s by "
             "`python -m benchmarks.fits.eds_fit --data`). Fitted from Table 1/Table 3 "
             "(C 0.01 F/m², µ0 6.254 µN/m, σ_cell 0.5 S/m) by",
             "", "    " + " ".join(["rbc-ngs fit electrodeform --data benchmarks/fits/eds_fit_spectrum.csv"
                                    " --parameters", *NAMES, *CLI_SETS]), "",
             "(`python -m benchmarks.fits.eds_fit --fit`), and the simplified analysis "
             "(`rbc_ngs.simplified_eds`: single-shell ellipsoid forces in the nominal field V/gap, "
             "linear-elastic cell Δd_axial = F/(π µ), fitted to the axial diameters, the elongation EDS measures) on the same CSV (`--simplified`).", "",
             "| parameter | truth | full model | 95 % interval | truth inside | error "
             "| simplified | 95 % interval | truth inside | error |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name in NAMES:
        label, scale, form = PRETTY[name]
        truth = TRUTH[name]
        lines.append(f"| {label} | {truth * scale:{form}} |" + _row(truth, scale, form, full, name)
                     + _row(truth, scale, form, simple, name))
    lines += [_permittivity_row(eps, (full, simple)), "",
              _quality("full model", full), _quality("simplified analysis", simple)]
    lines += diagnosis(truth_data)
    return "\n".join(lines)


def _redirect(out: Path) -> None:
    """Every file of the benchmark under `out`, the committed ones copied there first."""
    outputs = Outputs(__file__, out)
    for name in ("SPECTRUM", "TRUTH_JSON", "FIT_JSON", "SUMMARY", "SIMPLIFIED_JSON", "RUNS"):
        committed = globals()[name]
        target = outputs.data(committed.name)
        if committed.is_dir() and not target.exists():
            shutil.copytree(committed, target)
        elif committed.is_file() and not target.exists():
            shutil.copyfile(committed, target)
        globals()[name] = target


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", action="store_true", help="make the synthetic spectrum")
    parser.add_argument("--fit", action="store_true", help="run rbc-ngs fit on it")
    parser.add_argument("--workers", type=int, default=1, help="worker processes of --fit")
    parser.add_argument("--simplified", action="store_true", help="fit the comparison model")
    add_output_options(parser, "the fit replayed from the cache of forward runs, the simplified "
                               "fit, the report (no --data)")
    args = parser.parse_args(argv)
    if args.out is not None:
        _redirect(args.out)
    if args.quick:
        args.data, args.fit, args.simplified = False, True, True
    if args.data:
        make_data()
    if args.fit:
        run_fit(args.workers)
    if args.simplified:
        run_simplified()
    text = report()
    print(text)
    page = Outputs(__file__, args.out).page("eds_fit")
    # the page's text before its first section is this report; the sections are other scripts'
    # (eds_fit_sensitivities, eds_sample)
    old = page.read_text().split("\n") if page.exists() else []
    sections = next((i for i, line in enumerate(old) if line.startswith("## ")), len(old))
    page.write_text("\n".join([text, "", *old[sections:]]).rstrip("\n") + "\n")


if __name__ == "__main__":
    main()
