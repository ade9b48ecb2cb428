"""The staggered fixed point (Aitken) against the coupled Newton solve, per frequency.

Runs ``rbc-ngs electrodeform --resolution R --frequency F --coupling C`` for each frequency and
each solve, the two solves of one frequency one after the other (alternating which goes first),
each as its own process with a wall-time limit, and tabulates: converged or the failure's first
words, the end point (force, axial diameter), the coupled iterations per potential step, the
electric solves (of them: the load-stiffness directions), the shell solves (evaluations of the
map) and the wall time.

Usage: python -m benchmarks.coupled.coupling_compare [--resolution coarse]
       [--frequencies 5e5 2.305e5 1.518e5 1e5] [--limit 900] [--quick] [--out DIR]

Appends its section to docs/validation/results/coupling.md (or DIR/coupling.md). ``--quick``:
500 kHz only, two steps to 1 V (a smoke run).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import Outputs, add_output_options

SOLVES = {"fixed-point": ["--coupling", "fixed-point", "--acceleration", "aitken"],
          "newton": ["--coupling", "newton"]}


def run(resolution: str, frequency: float, solve: str, limit: float, extra=()) -> str:
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "run.json"
        command = [sys.executable, "-m", "rbc_ngs.cli", "electrodeform", "--resolution",
                   resolution, "--frequency", str(frequency), *SOLVES[solve], *extra, "--json", str(out)]
        t0 = time.perf_counter()
        try:
            done = subprocess.run(command, capture_output=True, text=True, timeout=limit)
        except subprocess.TimeoutExpired:
            return f"| {frequency / 1e3:.1f} | {solve} | timed out after {limit:.0f} s |||||| "
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            reason = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else "?"
            return (f"| {frequency / 1e3:.1f} | {solve} | failed: {reason[:160]} |||||"
                    f" {wall:.1f} |")
        r = json.loads(out.read_text())
    last, counts = r["steps"][-1], r["counts"]
    return (f"| {frequency / 1e3:.1f} | {solve} | converged | {last['half_force_x_N'] * 1e12:+.2f} "
            f"| {last['axial_m'] * 1e6:.3f} | {r['average_fixed_point_iterations']:.2f} | "
            f"{counts['electric_solves']} ({counts.get('load_derivatives', 0)}) | "
            f"{counts['mechanical_solves']} | {wall:.1f} |")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", default="coarse")
    parser.add_argument("--frequencies", type=float, nargs="+",
                        default=[5e5, 2.305e5, 1.518e5, 1e5])
    parser.add_argument("--limit", type=float, default=900.0, help="wall-time limit per run (s)")
    add_output_options(parser, "500 kHz only, two steps to 1 V")
    args = parser.parse_args(argv)
    extra = ["--steps", "2", "--voltage-max", "1"] if args.quick else []
    if args.quick:
        args.frequencies = args.frequencies[:1]
    rows = []
    for k, frequency in enumerate(args.frequencies):
        order = list(SOLVES) if k % 2 == 0 else list(SOLVES)[::-1]
        for solve in order:
            rows.append(run(args.resolution, frequency, solve, args.limit, extra))
            print(rows[-1], flush=True)
    text = (f"\n## {args.resolution}, 2.5 V, 8 steps\n\n`python -m benchmarks.coupled.coupling_compare "
            f"--resolution {args.resolution} --frequencies "
            f"{' '.join(f'{f:g}' for f in args.frequencies)} --limit {args.limit:g}`\n\n"
            "| f (kHz) | solve | outcome | F½,x (pN) | axial (µm) | coupled iterations per step "
            "| electric solves (load-stiffness directions) | shell solves | wall (s) |\n"
            "|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n")
    out = Outputs(__file__, args.out).page("coupling")
    if not out.exists():
        out.write_text("# Fixed point against coupled Newton (benchmarks/coupled/coupling_compare.py)\n")
    with out.open("a") as fh:
        fh.write(text)


if __name__ == "__main__":
    main()
