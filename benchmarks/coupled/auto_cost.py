"""What ``coupling = "auto"`` costs where the fixed point converges: paired runs of the packaged
default configuration (500 kHz, 8 steps to 2.5 V, Aitken) with ``auto`` and ``fixed-point``,
alternating (auto first, then fixed-point, `--repeats` times, each in a fresh process so that
neither inherits the other's warm caches), the median wall time of each, and the largest relative
difference of the end point (half-cell force and diameters) between the two.

With ``--frequency F``: instead, what the defaults cost at F against 500 kHz — paired runs of
the packaged config (coupling auto) at F and at 500 kHz, alternating (F first), fresh processes,
the median wall time of each and their ratio (acceptance of issue 33 at 120 kHz: ≤ 4), with
each run's steps by solve (fixed point or Newton, from which potential) and its coupled
iterations.

Usage: python -m benchmarks.coupled.auto_cost [--resolution coarse] [--repeats 3]
       [--frequency F] [--quick] [--out DIR]

Writes its section of docs/validation/results/coupling.md (or DIR/coupling.md).
``--quick``: one pair at 1 V in 2 steps.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, Outputs, add_output_options, write_results_section

KEYS = ("half_force_x_N", "axial_m", "transverse_m", "polar_m")


def run(coupling: str, resolution: str, voltage: float, steps: int, *options: str) -> dict:
    """One `rbc-ngs electrodeform` run of the packaged config in a fresh process (`options`:
    more of its options): its JSON."""
    with tempfile.TemporaryDirectory() as folder:
        report = Path(folder) / "run.json"
        subprocess.run([sys.executable, "-m", "rbc_ngs.cli", "electrodeform", "--config",
                        str(ROOT / "rbc_ngs" / "data" / "electrodeform_default.toml"),
                        "--coupling", coupling, "--resolution", resolution, "--voltage-max",
                        str(voltage), "--steps", str(steps), *options, "--quiet", "--json",
                        str(report)], check=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
        return json.loads(report.read_text())


def _solves(data: dict) -> str:
    """A run's steps by solve: how many by the fixed point, from which potential by Newton,
    and its coupled iterations per step."""
    steps = data["steps"]
    used = [s["coupling_used"] for s in steps]
    newton = used.index("newton") if "newton" in used else None
    return (f"{used.count('fixed-point')} fixed point"
            + ("" if newton is None else
               f", Newton from {steps[newton]['voltage_V']:.3g} V ({used.count('newton')})")
            + "; iterations " + " ".join(str(s["fixed_point_iterations"]) for s in steps))


def against(frequency: float, resolution: str, voltage: float, steps: int, repeats: int,
            quick: bool = False) -> list:
    """The results page's section of the paired runs at `frequency` and 500 kHz (module
    docstring)."""
    times, solves = {frequency: [], 5e5: []}, {}
    for _ in range(repeats):
        for f in times:
            data = run("auto", resolution, voltage, steps, "--frequency", repr(f))
            times[f].append(data["wall_times_s"]["total"])
            solves[f] = _solves(data)
    median = {f: float(np.median(t)) for f, t in times.items()}
    lines = [f"## {frequency / 1e3:g} kHz against 500 kHz with the defaults ({resolution}, "
             f"{steps} steps to {voltage:g} V, coupling auto, Aitken)", "",
             f"`python -m benchmarks.coupled.auto_cost --frequency {frequency:g} --resolution "
             f"{resolution} --repeats {repeats}`" + (" (--quick)" if quick else ""), "",
             f"Paired runs of the packaged config in fresh processes, alternating "
             f"({frequency / 1e3:g} kHz first).", "",
             "| f (kHz) | wall times (s) | median (s) | steps by solve (last run) |",
             "|---|---|---|---|"]
    for f in times:
        lines.append(f"| {f / 1e3:g} | {', '.join(f'{t:.1f}' for t in times[f])} | "
                     f"{median[f]:.1f} | {solves[f]} |")
    lines += ["", f"{frequency / 1e3:g} kHz / 500 kHz: {median[frequency] / median[5e5]:.2f} "
              "(medians; acceptance ≤ 4)."]
    return lines


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", default="coarse")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--frequency", type=float,
                        help="pair the defaults at this frequency with 500 kHz instead")
    add_output_options(parser, "one pair at 1 V in 2 steps")
    args = parser.parse_args(argv)
    voltage, steps = (1.0, 2) if args.quick else (2.5, 8)
    repeats = 1 if args.quick else args.repeats
    if args.frequency is not None:
        lines = against(args.frequency, args.resolution, voltage, steps, repeats, args.quick)
        write_results_section(Outputs(__file__, args.out).page("coupling"), lines)
        print("\n".join(lines))
        return
    times, ends = {"auto": [], "fixed-point": []}, {}
    for _ in range(repeats):
        for coupling in ("auto", "fixed-point"):
            data = run(coupling, args.resolution, voltage, steps)
            assert all(s["coupling_used"] == "fixed-point" for s in data["steps"]), coupling
            times[coupling].append(data["wall_times_s"]["total"])
            ends[coupling] = np.array([data["steps"][-1][k] for k in KEYS])
    median = {c: float(np.median(t)) for c, t in times.items()}
    difference = float(np.max(np.abs(ends["auto"] - ends["fixed-point"])
                              / np.abs(ends["fixed-point"])))
    lines = [f"## auto against the fixed point ({args.resolution}, 500 kHz, {steps} steps to "
             f"{voltage:g} V, Aitken)", "",
             f"`python -m benchmarks.coupled.auto_cost --resolution {args.resolution} "
             f"--repeats {repeats}`" + (" (--quick)" if args.quick else ""), "",
             "Paired runs of the packaged config in fresh processes, alternating (auto first); "
             "every step of both by the fixed point.", "",
             "| coupling | wall times (s) | median (s) |", "|---|---|---|"]
    for c in ("auto", "fixed-point"):
        lines.append(f"| {c} | {', '.join(f'{t:.1f}' for t in times[c])} | {median[c]:.1f} |")
    lines += ["", f"auto / fixed-point: {median['auto'] / median['fixed-point']:.3f} (medians); "
              f"largest relative difference of the end point ({', '.join(KEYS)}): "
              f"{difference:.1e}."]
    write_results_section(Outputs(__file__, args.out).page("coupling"), lines)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
