"""The reported numbers of the three experiments, a study and two fits, this code against an
earlier commit.

A refactoring must leave every output as it was. This runs, in a separate process per code
version (the earlier one from a temporary ``git worktree`` of REV), the same small cases through
the paths both versions have (``rbc_ngs.config.run``, ``rbc_ngs.study.run``,
``rbc_ngs.inverse.run_fit``):

- ellipsoid at ``coarse`` (the paper's ellipsoid, 500 kHz);
- tweezers at ``coarse``, 4 load steps to 100 pN;
- electrodeform at ``coarse``, 2 steps to 1 V;
- a study of the ellipsoid at ``coarse`` over two frequencies and two medium conductivities;
- a tweezers fit of ``shear_modulus`` to the shipped Mills et al. (2004) data at ``coarse``
  (one load step and the measured forces), started at the stored optimum
  (``benchmarks/fits/inverse_mills_coarse_shear_modulus.json``), without the misfit profile;
- an electrodeform fit of ``membrane_capacitance`` and ``shear_modulus`` to the rows up to
  0.625 V of the committed synthetic data (``benchmarks/fits/inverse_electrodeform_synthetic.csv``:
  500 kHz and 2 MHz; two potential steps, which are the measured voltages) with error columns of
  0.05 µm (without them the noise-free data's standard errors vanish and the optimiser iterates
  on the forward runs' round-off), started at the stored optimum
  (``benchmarks/fits/inverse_electrodeform_coarse.json``);

and compares every number the two JSON results have in common (wall times and peak memory left
out, and the out-of-balance reactions and a fit's gradient and Gauss-Newton step at its optimum,
which are round-off by construction: :data:`SKIP`), printing the largest relative
difference per case and the keys that only one version reports. A component of a vector is
compared relative to the vector's largest component (the zero components of a symmetric problem
are round-off). This code is run twice: the difference between its own two runs (the threaded
factorisations and solves do not sum in a fixed order) is the round-off floor the difference to
REV is held against. Usage::

    python tools/outputs_unchanged.py REV [--factor 10] [--cases NAME ...]

Exit status 1 if, in a case, the largest difference to REV exceeds `factor` × max(the repeat's
largest difference, 1e-14).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CASES = r"""
import dataclasses, json, sys, tempfile, time
from pathlib import Path
import numpy as np
from rbc_ngs import config, inverse, study
from rbc_ngs.params import ElectricalParameters, MembraneParameters

root, cases = Path(sys.argv[2]), sys.argv[3].split(",")  # the data: this repository's files

def plain(x):
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return plain(x.tolist())
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x

def run_study():
    ds = study.run({"experiment": "ellipsoid", "base": {"resolution": "coarse"},
                    "grid": {"frequency": [1e5, 1e7], "electrical.sigma_medium": [0.01, 0.1]}},
                   workers=1)
    return {name: ds[name].values.tolist() for name in ds.data_vars
            if name not in ("status", "error", "seconds")}

def run_fit(experiment, data, stored, base):
    # started at the stored optimum: the membrane (and electrical parameters) that have it
    stored = json.loads((root / stored).read_text())
    names, M, E = list(stored["estimates"]), MembraneParameters(), ElectricalParameters()
    pars = inverse.make_parameters(experiment, names, M, E)
    m, e = inverse.apply_parameters(pars, [stored["estimates"][n] for n in names], M, E)
    start = dict(base, membrane=dataclasses.asdict(m))
    if experiment == "electrodeform":
        start["electrical"] = {k: v for k, v in dataclasses.asdict(e).items() if k != "frequency"}
    result = inverse.run_fit(experiment, data, names, config=start, profile=False).to_dict()
    result.pop("inputs")  # the data file's path: a temporary one
    return result

def electrodeform_data():
    # the rows up to 0.625 V, with error columns (0.05 µm): the step test stops the fit at once
    rows = (root / "benchmarks/fits/inverse_electrodeform_synthetic.csv").read_text().splitlines()
    path = Path(tempfile.mkdtemp()) / "synthetic.csv"
    kept = [r.split(",") for r in rows[2:] if float(r.split(",")[0]) <= 0.625]
    path.write_text("\n".join(rows[:1] + [
        "voltage_V,frequency_Hz,axial_um,axial_err_um,transverse_um,transverse_err_um"] + [
        f"{v},{f},{a},0.05,{t},0.05" for v, f, a, t in kept]) + "\n")
    return path

RUNS = {
    "ellipsoid": lambda: config.run("ellipsoid", {"resolution": "coarse", "frequency": 5e5}),
    "tweezers": lambda: config.run("tweezers", {"resolution": "coarse", "steps": 4,
                                                "force_max": 1e-10}),
    "electrodeform": lambda: config.run("electrodeform", {"resolution": "coarse", "steps": 2,
                                                          "voltage_max": 1.0}),
    "study": run_study,
    "tweezers fit": lambda: run_fit(
        "tweezers", root / "rbc_ngs/data/mills2004_optical_tweezers.csv",
        "benchmarks/fits/inverse_mills_coarse_shear_modulus.json",
        {"resolution": "coarse", "steps": 1}),
    "electrodeform fit": lambda: run_fit(
        "electrodeform", electrodeform_data(), "benchmarks/fits/inverse_electrodeform_coarse.json",
        {"resolution": "coarse", "steps": 2, "tolerance": 1e-6, "max_iterations": 40,
         "acceleration": "aitken"}),
}
out = {}
for case in cases:
    start = time.perf_counter()
    out[case] = RUNS[case]()
    print(f"{case}: {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
json.dump(plain(out), open(sys.argv[1], "w"))
"""
NAMES = ("ellipsoid", "tweezers", "electrodeform", "study", "tweezers fit", "electrodeform fit")

# numbers that measure the machine, not the model (the peak memory counts what the process did
# before, e.g. compiling the kernels), or round-off by construction: the out-of-balance
# reactions, and at a fit's optimum the scaled gradient and the Gauss-Newton step (zero in exact
# arithmetic; a finite-difference Jacobian magnifies the forward runs' round-off in them)
SKIP = ("wall_times_s", "seconds", "time", "per_assembly", "per_linear_solve",
        "coupling_overhead", "resumed", "max_reaction", "peak_rss", "optimality",
        "gauss_newton_step")


def run(code_root: Path, path: Path, cases) -> dict:
    """The `cases` run by the code of `code_root` in a fresh process (its numbers from `path`)."""
    env = dict(os.environ, PYTHONPATH=str(code_root))
    print(f"running the code of {code_root} ...", file=sys.stderr, flush=True)
    subprocess.run([sys.executable, "-c", CASES, str(path), str(ROOT), ",".join(cases)], env=env,
                   check=True, cwd=code_root)
    return json.loads(path.read_text())


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def leaves(obj, prefix="", scale=0.0):
    """(dotted path, (value, scale)) of every number in nested dicts and lists; the scale of a
    vector's component is the vector's largest magnitude."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not any(s in k for s in SKIP):
                yield from leaves(v, f"{prefix}{k}.")
    elif isinstance(obj, list):
        numbers = [abs(float(v)) for v in obj if _number(v) and math.isfinite(float(v))]
        vector_scale = max(numbers, default=0.0) if len(numbers) == len(obj) else 0.0
        for i, v in enumerate(obj):
            yield from leaves(v, f"{prefix}{i}.", vector_scale)
    elif _number(obj):
        yield prefix.rstrip("."), (float(obj), scale)


def compare(old: dict, new: dict) -> tuple[float, str, list, list]:
    a, b = dict(leaves(old)), dict(leaves(new))
    worst, where = 0.0, ""
    for key in a.keys() & b.keys():
        (x, sx), (y, sy) = a[key], b[key]
        if math.isnan(x) and math.isnan(y):
            continue
        scale = max(abs(x), abs(y), sx, sy)
        d = 0.0 if x == y else (abs(x - y) / scale if scale > 1e-30 else abs(x - y))
        if d > worst:
            worst, where = d, key
    return worst, where, sorted(a.keys() - b.keys()), sorted(b.keys() - a.keys())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev", help="the earlier commit")
    parser.add_argument("--factor", type=float, default=10.0)
    parser.add_argument("--cases", nargs="+", choices=NAMES, default=list(NAMES),
                        help="these cases only (default: all)")
    args = parser.parse_args()
    status = 0
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "before"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), args.rev], cwd=ROOT,
                       check=True, capture_output=True)
        try:
            old = run(tree, Path(tmp) / "before.json", args.cases)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT,
                           check=True, capture_output=True)
        new = run(ROOT, Path(tmp) / "after.json", args.cases)
        again = run(ROOT, Path(tmp) / "again.json", args.cases)
    print(f"| case | largest relative difference to {args.rev} | at | this code run twice | "
          "at | only before | only after |")
    print("|---|---|---|---|---|---|---|")
    for case in old:
        worst, where, only_old, only_new = compare(old[case], new[case])
        floor, at, _, _ = compare(new[case], again[case])
        status |= worst > args.factor * max(floor, 1e-14)
        print(f"| {case} | {worst:.2e} | {where or '-'} | {floor:.2e} | {at or '-'} | "
              f"{', '.join(only_old[:6]) or '-'} | {', '.join(only_new[:6]) or '-'} |")
    return int(status)


if __name__ == "__main__":
    sys.exit(main())
