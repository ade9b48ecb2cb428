"""Run every benchmark: ``python -m benchmarks`` in full (hours; ``make bench``), ``python -m
benchmarks --smoke`` each script's quick mode with its outputs in a temporary folder (``make
bench-smoke``), the committed pages and data left as they are.

Each script runs in its own process (``python -m benchmarks.TOPIC.NAME``), one after the other;
the first failure stops the run. :data:`SCRIPTS` says which arguments make a script's full run
(its default, unless it needs flags to do its work) and which its smoke run adds to ``--quick
--out DIR``.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import ROOT

#: module → (arguments of the full run, arguments of the smoke run besides --quick --out DIR)
SCRIPTS = {
    "electric.ellipsoid_convergence": ([], []),
    "electric.electric_reuse": (["--write"], ["--write"]),
    "electric.load_transfer": ([], []),
    "electric.nucleus_convergence": ([], []),
    "mechanics.shell_assembly": ([], []),
    "mechanics.shell_verification": ([], []),
    "mechanics.tweezers": ([], []),
    "mechanics.membrane_laws": (["--fresh"], []),
    "mechanics.network_heterogeneity": ([], []),
    "coupled.auto_cost": ([], []),
    "coupled.coupling_compare": ([], []),
    "coupled.critical_path": ([], []),
    "coupled.eds_stability": ([], []),
    "coupled.inertia_reference": (["--modes", "1068"], []),
    "coupled.electrodeform": ([], []),
    "coupled.electrodeform_convergence": ([], []),
    "coupled.electrodeform_symmetry": ([], []),
    "coupled.electrodeform_tension": ([], []),
    "coupled.load_derivative_step": ([], []),
    "coupled.stability_map": ([], []),
    "studies.eds_spectra": (["--run"], []),
    "studies.study": (["--write"], ["--write"]),
    "studies.study_spectrum": (["--run"], []),
    "fits.eds_fit": (["--data", "--fit", "--simplified"], []),
    "fits.eds_fit_sensitivities": (["--check", "--fit", "--workers", "2", "--repeat", "2"], []),
    "fits.eds_sample": ([], []),
    "fits.inverse": ([], []),
    "fits.inverse_coverage": ([], []),
    "fits.population_coverage": ([], []),
    "fits.recovery_fit": ([], []),
    "fits.law_comparison": (["--fresh"], []),
    "dynamics.dynamics": ([], []),
    "dynamics.ask": ([], []),
    "scale.scaling": ([], []),
    "scale.memory_limit": ([], []),
}


def scripts() -> list[str]:
    """The benchmark modules on disk (every one must be in :data:`SCRIPTS`)."""
    found = sorted(".".join(p.relative_to(ROOT / "benchmarks").with_suffix("").parts)
                   for p in (ROOT / "benchmarks").glob("*/*.py") if p.name != "__init__.py")
    missing = [name for name in found if name not in SCRIPTS]
    if missing:
        raise SystemExit(f"benchmarks not in benchmarks/__main__.py's SCRIPTS: {missing}")
    return [name for name in SCRIPTS if name in found]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true",
                        help="each script's --quick mode, outputs in a temporary folder")
    parser.add_argument("--only", nargs="+", metavar="TOPIC.NAME", help="these scripts only")
    parser.add_argument("--keep", action="store_true", help="--smoke: keep the folder")
    args = parser.parse_args(argv)
    names = args.only or scripts()
    folder = Path(tempfile.mkdtemp(prefix="rbc_ngs_bench_")) if args.smoke else None
    times = {}
    try:
        for name in names:
            full, smoke = SCRIPTS[name]
            extra = ([*smoke, "--quick", "--out", str(folder / name)] if args.smoke else full)
            command = [sys.executable, "-m", f"benchmarks.{name}", *extra]
            print(f"== {' '.join(command[1:])}", flush=True)
            start = time.perf_counter()
            done = subprocess.run(command, cwd=ROOT)
            times[name] = time.perf_counter() - start
            print(f"== {name}: {times[name]:.1f} s", flush=True)
            if done.returncode:
                print(f"== {name} failed (exit status {done.returncode})", flush=True)
                return 1
    finally:
        if times:
            print("\n".join(["", "| benchmark | wall (s) |", "|---|---|"]
                            + [f"| {name} | {t:.1f} |" for name, t in times.items()]
                            + [f"| all | {sum(times.values()):.1f} |"]))
        if folder is not None:
            if args.keep:
                print(f"outputs in {folder}")
            else:
                shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
