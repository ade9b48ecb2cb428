"""The optical-tweezers measurements of Mills et al. (2004) shipped in ``rbc_ngs/data`` and the
comparison of a run's diameters with them."""
from __future__ import annotations

import csv
import io
from importlib import resources

import numpy as np

MILLS2004 = "mills2004_optical_tweezers.csv"


def load_mills2004() -> dict[str, np.ndarray]:
    """Mills et al. (2004) optical-tweezers diameters (SI): force_N, axial_m, axial_lo_m, ... ."""
    text = resources.files("rbc_ngs").joinpath("data", MILLS2004).read_text()
    rows = [line for line in text.splitlines() if line and not line.startswith("#")]
    table = list(csv.reader(io.StringIO("\n".join(rows))))
    data = np.array(table[1:], dtype=float)
    out = {}
    for name, column in zip(table[0], data.T):
        unit = name.rsplit("_", 1)[1]
        out[name.replace("_pN", "_N").replace("_um", "_m")] = column * {"pN": 1e-12, "um": 1e-6}[unit]
    return out


def compare_with_mills(steps: list[dict]) -> dict:
    """Simulated diameters at the measured forces ≤ the largest simulated one (linear interpolation
    in F, exact where the load path stops at the measured forces, see
    :func:`~rbc_ngs.experiments.tweezers.load_factors`); whether each lies within the error bar;
    RMS deviation from the means (m)."""
    data = load_mills2004()
    force = np.array([s["force_N"] for s in steps])
    keep = data["force_N"] <= force[-1] * (1 + 1e-12)
    out = {"force_N": data["force_N"][keep]}
    for name in ("axial", "transverse"):
        sim = np.interp(out["force_N"], force, [s[f"{name}_m"] for s in steps])
        lo, mean, hi = (data[f"{name}{k}_m"][keep] for k in ("_lo", "", "_hi"))
        out[f"{name}_simulated_m"] = sim
        out[f"{name}_measured_m"] = mean
        out[f"{name}_inside_error_bar"] = (lo <= sim) & (sim <= hi)
        out[f"{name}_rms_deviation_m"] = float(np.sqrt(np.mean((sim - mean) ** 2)))
    out["all_inside_error_bars"] = bool(out["axial_inside_error_bar"].all()
                                        and out["transverse_inside_error_bar"].all())
    return out
