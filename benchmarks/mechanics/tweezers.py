"""Optical-tweezers benchmark (paper §5.2): cost and mesh convergence of `rbc-ngs tweezers`.

For each resolution: elements, Newton iterations per load step, mean time of one assembly (internal
force + tangent) and of one linear solve (reduced LU + Sherman–Morrison), total solve time, and the
goal total ≤ 3 × iterations × (solve + assembly); then the diameters at the Mills (2004) forces per
resolution (convergence table) and the comparison with the data. Writes docs/validation/results/tweezers.md
and one JSON per resolution next to it.

    .venv/bin/python -m benchmarks.mechanics.tweezers [--resolutions coarse medium fine] [--from-json]
        [--quick] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import os

import numpy as np

from benchmarks.common import Outputs, add_output_options
from rbc_ngs.experiments import tweezers
from rbc_ngs.io import write_json

TABLE_FORCES_PN = (0.0, 50.0, 100.0, 150.0, 200.0)


def cost_table(results: dict) -> list[str]:
    lines = ["| resolution | elements | dofs | Newton iterations per step | assembly (s) | linear solve (s) "
             "| total solve (s) | 3 × its × (solve + assembly) (s) | goal met |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        t = r["wall_times_s"]
        its = r["newton_iterations"]
        bound = 3 * its * (t["per_linear_solve"] + t["per_assembly"])
        per_step = " ".join(str(s["newton_iterations"]) for s in r["steps"][1:])
        lines.append(f"| {name} | {r['elements']} | {r['ndof']} | {per_step} (Σ {its}) | "
                     f"{t['per_assembly']:.3f} | {t['per_linear_solve']:.3f} | {t['solve']:.1f} | "
                     f"{bound:.1f} | {'yes' if t['solve'] <= bound else 'no'} |")
    return lines


def convergence_table(results: dict) -> list[str]:
    names = list(results)
    lines = ["| F (pN) | " + " | ".join(f"{n}: axial / transverse / polar (µm)" for n in names) + " |",
             "|---" * (len(names) + 1) + "|"]
    for f in TABLE_FORCES_PN:
        cells = []
        for n in names:
            steps = results[n]["steps"]
            force = np.array([s["force_N"] for s in steps]) * 1e12
            if f > force[-1] + 1e-9:
                cells.append("–")
                continue
            d = [np.interp(f, force, [s[f"{k}_m"] for s in steps]) * 1e6
                 for k in ("axial", "transverse", "polar")]
            cells.append(" / ".join(f"{v:.3f}" for v in d))
        lines.append(f"| {f:.1f} | " + " | ".join(cells) + " |")
    return lines


def mills_table(results: dict) -> list[str]:
    data = tweezers.load_mills2004()
    names = list(results)
    lines = ["| F (pN) | axial Mills (lo–hi) | " + " | ".join(f"axial {n}" for n in names)
             + " | transverse Mills (lo–hi) | " + " | ".join(f"transverse {n}" for n in names) + " |",
             "|---" * (2 * len(names) + 3) + "|"]
    comps = {n: r["mills2004"] for n, r in results.items()}
    for i, f in enumerate(data["force_N"]):
        row = [f"{f * 1e12:.1f}"]
        for k in ("axial", "transverse"):
            row.append(f"{data[f'{k}_m'][i] * 1e6:.2f} ({data[f'{k}_lo_m'][i] * 1e6:.2f}–"
                       f"{data[f'{k}_hi_m'][i] * 1e6:.2f})")
            for n in names:
                m = comps[n]
                if i >= len(m["force_N"]):
                    row.append("–")
                    continue
                inside = m[f"{k}_inside_error_bar"][i]
                row.append(f"{m[f'{k}_simulated_m'][i] * 1e6:.2f}{'' if inside else ' (outside)'}")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    for n, m in comps.items():
        r = results[n]
        lines.append(f"- {n}: axial RMS deviation {m['axial_rms_deviation_m'] * 1e6:.3f} µm, transverse RMS "
                     f"{m['transverse_rms_deviation_m'] * 1e6:.3f} µm; inside the error bars: axial "
                     f"{int(np.sum(m['axial_inside_error_bar']))}/{len(m['force_N'])}, transverse "
                     f"{int(np.sum(m['transverse_inside_error_bar']))}/{len(m['force_N'])}; at "
                     f"{r['steps'][-1]['force_N'] * 1e12:.0f} pN area change {r['area_change']:+.3%}, "
                     f"volume change {r['volume_change']:+.3%}; max support reaction / F "
                     f"{r['max_reaction_relative']:.1e}")
    return lines


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolutions", nargs="+", default=list(tweezers.RESOLUTIONS),
                        choices=list(tweezers.RESOLUTIONS))
    parser.add_argument("--from-json", action="store_true",
                        help="rebuild the report from the saved JSON files instead of running")
    add_output_options(parser, "coarse only, in 4 load steps")
    args = parser.parse_args(argv)
    out = Outputs(__file__, args.out)
    if args.quick:
        args.resolutions = ["coarse"]
    results = {}
    for name in args.resolutions:
        if args.from_json:
            results[name] = json.loads(out.stored(f"tweezers_{name}.json").read_text())
            continue
        path = out.data(f"tweezers_{name}.json")
        results[name] = tweezers.simulate(tweezers.Settings(
            resolution=name, **({"steps": 4} if args.quick else {}))).to_dict()
        write_json(path, results[name])
        results[name] = json.loads(path.read_text())
        print("\n".join(cost_table({name: results[name]})), flush=True)
    text = ["# Optical tweezers (paper §5.2): cost and mesh convergence", "",
            "Produced by `benchmarks/mechanics/tweezers.py` (16 load steps to 200 pN, contact diameter 1.1 µm, "
            f"Table 3 parameters) on a machine with {os.cpu_count()} cores shared with other jobs "
            f"(load average {os.getloadavg()[0]:.1f} at the end), so wall times are upper bounds.", "",
            "## Cost", ""] + cost_table(results) + [
            "", "## Diameters under refinement", ""] + convergence_table(results) + [
            "", "## Comparison with Mills et al. (2004)", ""] + mills_table(results) + [""]
    out.page("tweezers").write_text("\n".join(text))
    print("\n".join(text))


if __name__ == "__main__":
    main()
