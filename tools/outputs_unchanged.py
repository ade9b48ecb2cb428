"""The reported numbers of the three experiments and of a study, this code against an earlier commit.

A refactoring must leave every output as it was. This runs, in a separate process per code
version (the earlier one from a temporary ``git worktree`` of REV), the same small cases through
the configuration path both versions have (``rbc_ngs.config.run``, ``rbc_ngs.study.run``):

- ellipsoid at ``coarse`` (the paper's ellipsoid, 500 kHz);
- tweezers at ``coarse``, 4 load steps to 100 pN;
- electrodeform at ``coarse``, 2 steps to 1 V;
- a study of the ellipsoid at ``coarse`` over two frequencies and two medium conductivities,

and compares every number the two JSON results have in common (wall times left out, and the
out-of-balance reactions, which are round-off by construction), printing the largest relative
difference per case and the keys that only one version reports. A component of a vector is
compared relative to the vector's largest component (the zero components of a symmetric problem
are round-off). This code is run twice: the difference between its own two runs (the threaded
factorisations and solves do not sum in a fixed order) is the round-off floor the difference to
REV is held against. Usage::

    python tools/outputs_unchanged.py REV [--factor 10]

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
import json, sys
import numpy as np
from rbc_ngs import config, study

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

out = {
    "ellipsoid": config.run("ellipsoid", {"resolution": "coarse", "frequency": 5e5}),
    "tweezers": config.run("tweezers", {"resolution": "coarse", "steps": 4,
                                        "force_max": 1e-10}),
    "electrodeform": config.run("electrodeform", {"resolution": "coarse", "steps": 2,
                                                  "voltage_max": 1.0}),
}
ds = study.run({"experiment": "ellipsoid", "base": {"resolution": "coarse"},
                "grid": {"frequency": [1e5, 1e7], "electrical.sigma_medium": [0.01, 0.1]}},
               workers=1)
out["study"] = {name: ds[name].values.tolist() for name in ds.data_vars
                if name not in ("status", "error", "seconds")}
json.dump(plain(out), open(sys.argv[1], "w"))
"""

# numbers that measure the machine, not the model, or round-off by construction
SKIP = ("wall_times_s", "seconds", "time", "per_assembly", "per_linear_solve",
        "coupling_overhead", "resumed", "max_reaction")


def run(code_root: Path, path: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(code_root))
    subprocess.run([sys.executable, "-c", CASES, str(path)], env=env, check=True, cwd=code_root)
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
    args = parser.parse_args()
    status = 0
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "before"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), args.rev], cwd=ROOT,
                       check=True, capture_output=True)
        try:
            old = run(tree, Path(tmp) / "before.json")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT,
                           check=True, capture_output=True)
        new = run(ROOT, Path(tmp) / "after.json")
        again = run(ROOT, Path(tmp) / "again.json")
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
