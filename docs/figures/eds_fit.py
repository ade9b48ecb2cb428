"""The EDS fit: the synthetic 34 kV/m spectrum (changes of the axial and transverse diameters
from the zero-field reference, σ = 0.05 µm), the noise-free truth, the full model at the fitted
values and the simplified analysis at its own estimates, from the stored results of
benchmarks/fits/eds_fit.py (eds_fit_spectrum.csv, eds_fit_truth.json, eds_fit.json,
eds_fit_simplified.json)."""
import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "fits"
NAMES = ("axial", "transverse")


def _load(name):
    path = BENCH / name
    return json.loads(path.read_text()) if path.exists() else None


def _simplified_curves(result, f):
    """The comparison model's diameter changes (µm) at its estimates on the frequencies `f`."""
    from rbc_ngs import inverse, simplified_eds
    from rbc_ngs.params import ElectricalParameters, MembraneParameters

    pars = [inverse.Parameter(**p) for p in result["parameters"]]
    values = [result["estimates"][p.name] for p in pars]
    _, electrical = inverse.apply_parameters(pars, values, MembraneParameters(),
                                             ElectricalParameters())
    change = simplified_eds.diameter_changes(f, np.full(f.size, 0.68),
                                             result["estimates"]["shear_modulus"], electrical,
                                             result["gap_m"])
    return {n: 1e6 * change[n] for n in NAMES}


def figure() -> Figure:
    from rbc_ngs import inverse

    data = inverse.read_data(BENCH / "eds_fit_spectrum.csv", "electrodeform")
    truth, full, simple = (_load(n) for n in ("eds_fit_truth.json", "eds_fit.json",
                                              "eds_fit_simplified.json"))
    f = data.frequency
    fig = Figure(figsize=(9, 3.6))
    axes = fig.subplots(1, 2)
    fine = np.geomspace(f.min(), f.max(), 60)
    curves = _simplified_curves(simple, fine) if simple else None
    for k, (ax, name) in enumerate(zip(axes, NAMES)):
        observed = 1e6 * (data.diameters[name] - data.reference[name])
        ax.errorbar(f, observed, yerr=1e6 * data.sigma[name], fmt="o", ms=3, color="k",
                    capsize=2, label="synthetic data (σ = 0.05 µm)")
        exact = 1e6 * (np.array(truth[f"{name}_m"]) - truth["reference_m"][k])
        ax.semilogx(f, exact, "-", color="0.6", lw=1.5, label="model at the truth (no noise)")
        if full:
            n = f.size
            ax.semilogx(f, 1e6 * np.array(full["prediction"][k * n:(k + 1) * n]), "s--", ms=3,
                        color="C0", label="full model, fitted")
        if curves:
            ax.semilogx(fine, curves[name], ":", color="C3", lw=1.8,
                        label="simplified analysis, fitted")
        ax.set(xlabel="frequency (Hz)", ylabel=f"{name} diameter change (µm)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig
