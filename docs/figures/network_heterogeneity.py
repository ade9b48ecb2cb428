"""The heterogeneity of a random spectrin network: the tweezers diameters against the bead force
of the regular network and, per coefficient of variation of the link contour length, the mean ±
one standard deviation over 8 seeds (left); the deformation index at 34 kV/m, 500 kHz of every
seed and the regular network's (right). From the stored results of
benchmarks/mechanics/network_heterogeneity.py."""
import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "mechanics"


def figure() -> Figure:
    summary = json.loads((BENCH / "network_heterogeneity.json").read_text())
    tw, eds = summary["network_tweezers"], summary["network_eds"]
    fig = Figure(figsize=(8.0, 3.6))
    left, right = fig.subplots(1, 2, width_ratios=(1.6, 1.0))
    reg = tw["regular"]
    for k, name in enumerate(("axial", "transverse")):
        left.plot(np.asarray(reg["force_N"]) * 1e12, np.asarray(reg[f"{name}_m"]) * 1e6, "k",
                  ls="-" if k == 0 else "--", lw=1.2, label="regular network" if k == 0 else None)
    force = np.asarray(tw["force_N"]) * 1e12
    for i, (cv, row) in enumerate(tw["cv"].items()):
        for k, name in enumerate(("axial", "transverse")):
            d = np.asarray(row[f"{name}_m"], dtype=float) * 1e6     # (seeds, steps)
            mean, sd = np.nanmean(d, axis=0), np.nanstd(d, axis=0, ddof=1)
            left.fill_between(force, mean - sd, mean + sd, color=f"C{i}", alpha=0.3, lw=0,
                              label=f"random, CV {cv} (mean ± SD)" if k == 0 else None)
            left.plot(force, mean, color=f"C{i}", lw=0.8, ls="-" if k == 0 else "--")
    left.set(xlabel="force on each bead (pN)", ylabel="diameter (µm)",
             title="tweezers: axial (—), transverse (- -)")
    left.legend(fontsize=7)
    left.grid(alpha=0.3)
    right.axhline(eds["regular"]["deformation_index"], color="k", lw=1.2, label="regular network")
    for i, (cv, row) in enumerate(eds["cv"].items()):
        values = np.asarray(row["deformation_index"]["seeds"], dtype=float)
        right.plot(np.full(values.size, i) + np.linspace(-0.15, 0.15, values.size), values, "o",
                   color=f"C{i}", ms=4)
        right.errorbar(i + 0.3, row["deformation_index"]["mean"],
                       yerr=row["deformation_index"]["sd"], fmt="s", color=f"C{i}", capsize=3)
    right.set_xticks(range(len(eds["cv"])), [f"CV {cv}" for cv in eds["cv"]])
    right.set(ylabel="deformation index", title="34 kV/m, 500 kHz", xlim=(-0.6, len(eds["cv"]) - 0.4))
    right.legend(fontsize=7)
    right.grid(alpha=0.3)
    fig.tight_layout()
    return fig
