"""Electro-deformation spectra: deformation index and signed half-cell force against frequency at
34 kV/m for three medium conductivities, and at 2.5 V (σ_medium = 0.05 S/m), from the stored
study runs (benchmarks/studies/study_runs/{eds_34kVm,eds}/study.csv, benchmarks/studies/eds_spectra.py)."""
import csv
from pathlib import Path

from matplotlib.figure import Figure

RUNS = Path(__file__).resolve().parents[2] / "benchmarks" / "studies" / "study_runs"


def _rows(name):
    with (RUNS / name / "study.csv").open() as fh:
        return [r for r in csv.DictReader(fh) if r["status"] == "ok"]


def figure() -> Figure:
    fig = Figure(figsize=(9, 3.6))
    left, right = fig.subplots(1, 2)
    rows = _rows("eds_34kVm")
    for k, sigma in enumerate(sorted({float(r["electrical.sigma_medium"]) for r in rows})):
        line = sorted((float(r["frequency"]), float(r["deformation_index"]),
                       float(r["half_force_x_N"])) for r in rows
                      if float(r["electrical.sigma_medium"]) == sigma)
        f, index, force = zip(*line)
        label = f"34 kV/m, σ_medium = {sigma:g} S/m"
        left.semilogx(f, index, "o-", ms=3, color=f"C{k}", label=label)
        right.semilogx(f, [1e12 * x for x in force], "o-", ms=3, color=f"C{k}", label=label)
    strong = sorted((float(r["frequency"]), float(r["deformation_index"]),
                     float(r["half_force_x_N"])) for r in _rows("eds"))
    f, index, force = zip(*strong)
    left.semilogx(f, index, "s--", ms=3, color="k", label="2.5 V (125 kV/m), 0.05 S/m")
    right.semilogx(f, [1e11 * x for x in force], "s--", ms=3, color="k",
                   label="2.5 V, 0.05 S/m (× 1/10)")
    right.axhline(0.0, color="0.6", lw=0.8)
    left.set(xlabel="frequency (Hz)", ylabel="deformation index (a − b)/(a + b)")
    right.set(xlabel="frequency (Hz)", ylabel="half-cell force, x (pN)")
    for ax in (left, right):
        ax.grid(alpha=0.3)
    left.legend(fontsize=7)
    fig.tight_layout()
    return fig
