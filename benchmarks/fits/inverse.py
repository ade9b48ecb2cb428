"""Inverse analysis (issue 10): cost of the sensitivity Jacobian and the Mills (2004) fits.

    PYTHONPATH=. python -m benchmarks.fits.inverse [--resolution medium] [--skip-fits]

1. Cost, in one run at the Mills forces: one forward run (load path only) against one forward run
   with the Jacobian by sensitivities, for 1 and 2 parameters (best of `--repeat`); a forward-
   difference Jacobian costs 1 + n_params forward runs.
2. Fits of the shipped Mills et al. (2004) data (σ = half the error bar, changes from the zero-force
   row): `shear_modulus` alone (with its misfit profile) and the two network parameters
   `persistence_length` and `contour_length`. JSON to benchmarks/inverse_*.json.
3. ``--noise-free``: exact tweezers data without error columns (the small load path of the
   tests) at 0.7 µ0, and at 1.25 p and 0.9 L_max, fitted from Table 3: relative errors and the
   stopping criterion (JSON: inverse_noise_free_tweezers.json).
4. ``--electrodeform``: synthetic diameters-vs-voltage data at two frequencies (500 kHz, 2 MHz)
   made by the coupled model at `coarse` (Aitken) with C = 1.2 × Table 1 and µ0 = 0.8 × Table 3,
   fitted for `membrane_capacitance` and `shear_modulus` from the defaults (Jacobian by forward
   differences; in parallel on a dask LocalCluster of `--workers` processes when given).

``--quick``: the cost at `coarse` (one repeat) and the noise-free fits (a smoke run); ``--out
DIR``: the JSON files there. The fits' JSON record their data file relative to the repository.
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from importlib import resources
from pathlib import Path

import numpy as np

from benchmarks.common import Outputs, add_output_options, relative
from rbc_ngs import inverse
from rbc_ngs.experiments import tweezers
from rbc_ngs.io import write_json
from rbc_ngs.params import ElectricalParameters, MembraneParameters

HERE = Path(__file__).resolve().parent
MILLS = resources.files("rbc_ngs").joinpath("data", "mills2004_optical_tweezers.csv")


def cost(resolution: str, repeat: int) -> dict:
    data = inverse.read_data(MILLS, "tweezers")
    M, E = MembraneParameters(), ElectricalParameters()
    out = {"resolution": resolution}
    for names in (["shear_modulus"], ["persistence_length", "contour_length"]):
        pars = inverse.make_parameters("tweezers", names, M, E)
        forward = inverse.TweezersForward(data, pars, tweezers.Settings(
            resolution=resolution, force_max=float(data.load.max())))
        x = np.array([p.to_fitted(p.start) for p in pars])
        forward.predict(x)  # compile / warm caches
        t_fwd, t_jac = [], []
        for _ in range(repeat):  # interleaved, so that a change of the machine's load hits both
            t = time.perf_counter(); forward.predict(x); t_fwd.append(time.perf_counter() - t)
            t = time.perf_counter(); forward.predict(x); forward.jacobian(x)
            t_jac.append(time.perf_counter() - t)
        out[" ".join(names)] = {"forward_s": min(t_fwd), "forward_with_jacobian_s": min(t_jac),
                                "ratio": min(t_jac) / min(t_fwd),
                                "finite_difference_ratio": 1 + len(names),
                                "all_forward_s": t_fwd, "all_with_jacobian_s": t_jac}
        print(f"{resolution} {names}: forward {min(t_fwd):.2f} s, forward + Jacobian "
              f"{min(t_jac):.2f} s, ratio {min(t_jac) / min(t_fwd):.3f} (FD: {1 + len(names)})",
              flush=True)
    return out


# the synthetic spectrum: near the first crossover the force depends strongly on C, at 2 MHz the
# membrane is nearly short-circuited and the deformation measures mostly µ0 (at 100 kHz the
# fixed point converged too slowly for a fit: 29 iterations without acceleration at 1.4 V)
FREQUENCIES = (500e3, 2e6)


def electrodeform(workers: int) -> dict:
    from rbc_ngs import config
    from rbc_ngs.mechanics.constitutive import small_strain_moduli

    E, M = ElectricalParameters(), MembraneParameters()
    mu0 = small_strain_moduli(M)["shear_modulus"]
    truth = {"membrane_capacitance": 1.2 * E.membrane_capacitance, "shear_modulus": 0.8 * mu0}
    pars = inverse.make_parameters("electrodeform", list(truth), M, E)
    m_true, e_true = inverse.apply_parameters(pars, list(truth.values()), M, E)
    options = {"resolution": "coarse", "steps": 4, "tolerance": 1e-6, "max_iterations": 40,
               "acceleration": "aitken"}
    electrical = {k: v for k, v in dataclasses.asdict(e_true).items() if k != "frequency"}
    data = HERE / "inverse_electrodeform_synthetic.csv"  # made once, kept (the costly part)
    if not data.exists():
        rows = ["voltage_V,frequency_Hz,axial_um,transverse_um"]
        for f in FREQUENCIES:
            r = config.run("electrodeform", dict(options, frequency=f, electrical=electrical,
                                                 membrane=dataclasses.asdict(m_true)))
            if not rows[1:]:
                ref = r["reference_diameters_m"]
                rows.append(f"0,{f:g},{ref[0] * 1e6:.9f},{ref[1] * 1e6:.9f}")
            rows += [f"{s['voltage_V']:.9g},{f:g},{s['axial_m'] * 1e6:.9f},"
                     f"{s['transverse_m'] * 1e6:.9f}" for s in r["steps"] if s.get("scheduled", True)]
        data.write_text(f"# synthetic: C = {truth['membrane_capacitance']:g} F/m², µ0 = "
                        f"{truth['shear_modulus']:g} N/m, {options}\n" + "\n".join(rows) + "\n")
    client = None
    if workers:
        from dask.distributed import Client, LocalCluster

        client = Client(LocalCluster(n_workers=workers, threads_per_worker=1, processes=True))
    result = inverse.run_fit("electrodeform", data, list(truth), config=options,
                             client=client).to_dict()
    result["inputs"]["data"] = relative(data)
    result["truth"] = truth
    result["relative_errors"] = {k: result["estimates"][k] / v - 1 for k, v in truth.items()}
    print(inverse.summary(result), "\nrelative errors:", result["relative_errors"], flush=True)
    return result


# the noise-free acceptance of issue 18: the small load path of tests/test_inverse.py
NOISE_FREE = {"force_max": 45e-12, "steps": 3, "maxh": 0.6e-6, "contact_diameter": 1.6e-6}
NOISE_FREE_TRUTH = ({"shear_modulus": 0.7}, {"persistence_length": 1.25, "contour_length": 0.9})


def noise_free() -> dict:
    """Exact tweezers data (15, 30, 45 pN, axial and transverse, no error columns) at factors of
    Table 3, fitted from Table 3: relative errors and why each fit stopped."""
    M, E = MembraneParameters(), ElectricalParameters()
    forces = np.array([15e-12, 30e-12, 45e-12])
    out = {}
    for factors in NOISE_FREE_TRUTH:
        pars = inverse.make_parameters("tweezers", list(factors), M, E)
        values = [p.start * factors[p.name] for p in pars]
        truth, _ = inverse.apply_parameters(pars, values, M, E)
        steps = tweezers.simulate(tweezers.Settings(**NOISE_FREE, membrane=truth),
                                  stops=forces).to_dict()["steps"]
        data = Path(tempfile.mkdtemp()) / "noise_free.csv"
        data.write_text("force_pN,axial_um,transverse_um\n" + "\n".join(
            f"{s['force_N'] * 1e12:.9g},{s['axial_m'] * 1e6:.12f},{s['transverse_m'] * 1e6:.12f}"
            for s in steps) + "\n")
        result = inverse.run_fit("tweezers", data, list(factors), config=dict(NOISE_FREE),
                                 profile=False).to_dict()
        errors = {p.name: result["estimates"][p.name] / v - 1 for p, v in zip(pars, values)}
        out[" ".join(factors)] = {"relative_errors": errors, "convergence": result["convergence"],
                                  "forward_solves": result["forward_solves"]}
        print(inverse.summary(result), "\nrelative errors:", errors, flush=True)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", default="medium")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--steps", type=int, default=16,
                        help="uniform load steps of the fits (the path also stops at every "
                             "measured force; the equilibria there do not depend on it)")
    parser.add_argument("--skip-cost", action="store_true")
    parser.add_argument("--skip-fits", action="store_true")
    parser.add_argument("--electrodeform", action="store_true")
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--noise-free", action="store_true",
                        help="the noise-free tweezers fits without error columns (issue 18)")
    add_output_options(parser, "the cost at coarse (one repeat) and the noise-free fits")
    args = parser.parse_args(argv)
    out = Outputs(__file__, args.out)
    if args.quick:
        write_json(out.data("inverse_cost_coarse.json"), cost("coarse", 1))
        args.noise_free = True
    if args.noise_free:
        write_json(out.data("inverse_noise_free_tweezers.json"), noise_free())
        return
    if args.electrodeform:
        write_json(out.data("inverse_electrodeform_coarse.json"), electrodeform(args.workers))
        return
    if not args.skip_cost:
        write_json(out.data(f"inverse_cost_{args.resolution}.json"),
                   cost(args.resolution, args.repeat))
    if args.skip_fits:
        return
    for names in (["shear_modulus"], ["persistence_length", "contour_length"]):
        result = inverse.run_fit("tweezers", MILLS, names,
                                 config={"resolution": args.resolution, "steps": args.steps}).to_dict()
        result["inputs"]["data"] = relative(MILLS)
        write_json(out.data(f"inverse_mills_{args.resolution}_{'_'.join(names)}.json"), result)
        print(inverse.summary(result), flush=True)


if __name__ == "__main__":
    main()
