"""Coverage of the fits' 95 % intervals (issue 18): the fraction of synthetic noisy replicates
whose interval contains the truth.

    python -m benchmarks.fits.inverse_coverage [--replicates 1000] [--seed 0] [--quick] [--out DIR]

The fit is a cheap tweezers one: resolution `coarse`, six stops 10–60 pN (six load steps), axial
and transverse diameters, Table 3 as the truth; one parameter (`shear_modulus`) and two
(`persistence_length`, `contour_length`, correlated ≈ −0.999). Every replicate adds independent
Gaussian noise of σ = 0.05 µm to every diameter, the zero-load reference row's included, so every
observation (a change from the reference) carries the reference's error too.

The forward map is **linearised around the truth** — d(ϑ) = d(ϑ*) + J(ϑ*)(ϑ − ϑ*), one load path
and its sensitivity Jacobian — because a full refit costs ≈ 10 load paths per replicate.
Each replicate is then fitted by the package's own `inverse.fit` (same optimiser, whitening,
statistics) from a start 30 % (one parameter) or 25 %/−5 % (two) off the truth. The benchmark also
measures how far the real map is from the linear one at ϑ* ± 3 se along each parameter, in σ,
which bounds what the linearisation leaves out.

Cases: σ given (error columns; normal quantile), σ not given (estimated from the residuals;
Student's t with n − k dof), and — for comparison — σ given but the reference row's σ dropped
from the covariance (the fit before issue 18). Output: a table (stdout) and
benchmarks/fits/inverse_coverage.json.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from benchmarks.common import Linearised, Outputs, add_output_options
from rbc_ngs import inverse
from rbc_ngs.experiments import tweezers
from rbc_ngs.params import ElectricalParameters, MembraneParameters

FORCES = np.arange(1, 7) * 10e-12
SETTINGS = dict(resolution="coarse", force_max=60e-12, steps=6)
SIGMA = 0.05e-6
FITS = {"shear_modulus": {"shear_modulus": 1.3},
        "persistence_length contour_length": {"persistence_length": 1.25, "contour_length": 0.95}}


def replicate(lin, names, rng, sigma_given: bool, reference_sigma: bool) -> inverse.Measurement:
    """Noisy synthetic diameters of the linear map at the truth, the reference row's noise in
    every observation."""
    n = len(FORCES)
    e = SIGMA * rng.standard_normal((len(names), n + 1))     # column 0: the reference row
    obs = (lin.d.reshape(len(names), n) + e[:, 1:] - e[:, :1])
    sig = {d: np.full(n, SIGMA) for d in names} if sigma_given else None
    ref_sig = {d: (SIGMA if reference_sigma else 0.0) for d in names} if sigma_given else None
    return inverse.Measurement("tweezers", FORCES, None, dict(zip(names, obs)), sig,
                               {d: 0.0 for d in names}, ref_sig, 1)


def coverage(fit_names, factors, replicates, seed) -> dict:
    """Coverage of one fit in the three cases, and the linearisation check."""
    P, E = MembraneParameters(), ElectricalParameters()
    true_pars = inverse.make_parameters("tweezers", fit_names, P, E)
    x_true = np.array([p.to_fitted(p.start) for p in true_pars])
    start, _ = inverse.apply_parameters(true_pars, [p.start * factors[p.name] for p in true_pars],
                                        P, E)
    pars = inverse.make_parameters("tweezers", fit_names, start, E)
    names = list(inverse.DIAMETERS)
    template = inverse.Measurement("tweezers", FORCES, None, {d: np.zeros(len(FORCES)) for d in names},
                                   None, {d: 0.0 for d in names})
    forward = inverse.TweezersForward(template, true_pars, tweezers.Settings(**SETTINGS, membrane=P))
    t0 = time.perf_counter()
    lin = Linearised(forward, x_true)
    truth = {p.name: p.start for p in true_pars}
    out = {"parameters": fit_names, "truth": truth, "start": {p.name: p.start for p in pars}}
    cases = {"sigma given": (True, True), "sigma estimated": (False, True),
             "sigma given, reference sigma dropped": (True, False)}
    for case, (given, with_ref) in cases.items():
        rng = np.random.default_rng(seed)
        hits = {name: 0 for name in truth}
        ses = {name: [] for name in truth}
        for _ in range(replicates):
            m = replicate(lin, names, rng, given, with_ref)
            r = inverse.fit(lin, m, pars, profile=False).to_dict()
            assert r["converged"], r["convergence"]
            for name, value in truth.items():
                lo, hi = r["confidence_intervals_95"][name]
                hits[name] += lo <= value <= hi
                ses[name].append(r["standard_errors"][name] / value)
        out[case] = {name: {"coverage": hits[name] / replicates,
                            "median_relative_se": float(np.median(ses[name]))} for name in truth}
        print(f"{' '.join(fit_names)} | {case}: " + ", ".join(
            f"{name} {hits[name] / replicates:.3f}" for name in truth), flush=True)
    reference = replicate(lin, names, np.random.default_rng(seed), True, True)  # its covariance
    out["linearisation"] = linearisation(forward, lin, x_true, inverse.Whitened(reference))
    out["forward_seconds"] = time.perf_counter() - t0
    return out


def linearisation(forward, lin, x_true, whitened) -> dict:
    """max |d(ϑ) − d_lin(ϑ)| / σ at ϑ* ± 3 se_j along each parameter (se of the σ-given fit, the
    reference row's σ in the covariance)."""
    Jw = whitened.jacobian(lin.J)
    se = np.sqrt(np.diag(np.linalg.inv(Jw.T @ Jw)))
    worst = 0.0
    for j in range(len(x_true)):
        for s in (-3.0, 3.0):
            x = x_true + s * se[j] * np.eye(len(x_true))[j]
            worst = max(worst, float(np.abs(forward.predict(x) - lin.predict(x)).max() / SIGMA))
    return {"se_fitted_sigma_given": se.tolist(), "max_deviation_in_sigma_at_3se": worst}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--replicates", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    add_output_options(parser, "10 replicates")
    args = parser.parse_args()
    if args.quick:
        args.replicates = 10
    results = {"forward_map": "linearised around the truth (see the module docstring)",
               "settings": SETTINGS, "forces_N": FORCES.tolist(), "sigma_m": SIGMA,
               "replicates": args.replicates, "seed": args.seed}
    for key, factors in FITS.items():
        results[key] = coverage(key.split(), factors, args.replicates, args.seed)
    # a binomial 95 % range of the coverage of exact 95 % intervals, for reading the table
    half = 1.96 * np.sqrt(0.95 * 0.05 / args.replicates)
    results["binomial_range_of_exact_coverage"] = [0.95 - half, 0.95 + half]
    Outputs(__file__, args.out).data("inverse_coverage.json").write_text(json.dumps(results, indent=1) + "\n")
    print(f"exact 95 % intervals would give {0.95 - half:.3f}–{0.95 + half:.3f} in "
          f"{args.replicates} replicates")


if __name__ == "__main__":
    main()
