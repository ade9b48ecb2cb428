"""Inverse analysis (issue 10): cost of the sensitivity Jacobian and the Mills (2004) fits.

    PYTHONPATH=. python benchmarks/inverse.py [--resolution medium] [--skip-fits]

1. Cost, in one run at the Mills forces: one forward run (load path only) against one forward run
   with the Jacobian by sensitivities, for 1 and 2 parameters (best of `--repeat`); a forward-
   difference Jacobian costs 1 + n_params forward runs.
2. Fits of the shipped Mills et al. (2004) data (σ = half the error bar, changes from the zero-force
   row): `shear_modulus` alone (with its misfit profile) and the two network parameters
   `persistence_length` and `contour_length`. JSON to benchmarks/inverse_*.json.
"""
from __future__ import annotations

import argparse
import json
import time
from importlib import resources
from pathlib import Path

import numpy as np

from rbc_ngs import inverse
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
        forward = inverse.TweezersForward(data, pars, M, E, {"resolution": resolution})
        x = np.array([p.to_fitted(p.start) for p in pars])
        forward(x, False)  # compile / warm caches
        t_fwd, t_jac = [], []
        for _ in range(repeat):  # interleaved, so that a change of the machine's load hits both
            t = time.perf_counter(); forward(x, False); t_fwd.append(time.perf_counter() - t)
            t = time.perf_counter(); forward(x, True); t_jac.append(time.perf_counter() - t)
        out[" ".join(names)] = {"forward_s": min(t_fwd), "forward_with_jacobian_s": min(t_jac),
                                "ratio": min(t_jac) / min(t_fwd),
                                "finite_difference_ratio": 1 + len(names),
                                "all_forward_s": t_fwd, "all_with_jacobian_s": t_jac}
        print(f"{resolution} {names}: forward {min(t_fwd):.2f} s, forward + Jacobian "
              f"{min(t_jac):.2f} s, ratio {min(t_jac) / min(t_fwd):.3f} (FD: {1 + len(names)})",
              flush=True)
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--resolution", default="medium")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--skip-cost", action="store_true")
    parser.add_argument("--skip-fits", action="store_true")
    args = parser.parse_args()
    if not args.skip_cost:
        write_json(HERE / f"inverse_cost_{args.resolution}.json", cost(args.resolution, args.repeat))
    if args.skip_fits:
        return
    for names in (["shear_modulus"], ["persistence_length", "contour_length"]):
        result = inverse.run_fit("tweezers", MILLS, names, resolution=args.resolution)
        write_json(HERE / f"inverse_mills_{args.resolution}_{'_'.join(names)}.json", result)
        print(inverse.summary(result), flush=True)


if __name__ == "__main__":
    main()
