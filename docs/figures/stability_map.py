"""The usable window: the critical field of the coupled equilibrium against frequency (coarse,
σ_medium = 0.05 S/m), a bracketed critical point as a point with its bracket, "none
bracketed" as a lower bound (a triangle where the path ended), with the assay's 34 kV/m, from
the stored records of benchmarks/coupled/stability_map.py (benchmarks/coupled/stability_map/)."""
import json
from pathlib import Path

from matplotlib.figure import Figure

RECORDS = Path(__file__).resolve().parents[2] / "benchmarks" / "coupled" / "stability_map"
ASSAY_FIELD_KV_M = 34.0


def figure() -> Figure:
    records = sorted((json.loads(p.read_text()) for p in RECORDS.glob("*Hz_*V.json")),
                     key=lambda r: r["frequency_Hz"])
    fig = Figure(figsize=(6, 3.6))
    ax = fig.subplots()
    for r in records:
        f, kv = r["frequency_Hz"] / 1e3, 1e-3 / r["gap_m"]
        c = r.get("critical")
        if c:
            low, high = (v * kv for v in c["bracket_V"])
            ax.errorbar([f], [c["voltage_V"] * kv], yerr=[[c["voltage_V"] * kv - low],
                                                          [high - c["voltage_V"] * kv]],
                        fmt="o", color="C3", capsize=3)
        else:  # hollow: the steps' end point counted ≥ 1, the path's states 0 (up to its end)
            doubt = bool(r.get("end_inertia"))
            ax.plot([f], [r.get("path_end_V", r["reached_V"]) * kv], "^", color="C2",
                    ms=8, mfc="none" if doubt else "C2")
        cap = r["voltage_max_V"] * kv
    ax.fill_between([90, 310], 0, cap, color="C2", alpha=0.08)
    ax.axhline(ASSAY_FIELD_KV_M, color="k", lw=1, ls="--")
    ax.text(95, ASSAY_FIELD_KV_M * 1.05, "assay: 34 kV/m (eds_34kVm.toml)", fontsize=7)
    ax.axhline(cap, color="0.5", lw=0.8)
    ax.text(95, cap * 0.95, f"cap of the map: {cap:g} kV/m", fontsize=7, va="top")
    ax.plot([], [], "^", color="C2", label="no critical point bracketed up to here (lower bound)")
    ax.plot([], [], "^", color="C2", mfc="none",
            label="the path's last state counted 0; the steps' 5 V end point ≥ 1")
    ax.plot([], [], "o", color="C3", label="critical point (bracket)")
    ax.set(xlabel="frequency (kHz)", ylabel="critical field Ψ_c / gap (kV/m)", xlim=(90, 310),
           ylim=(0, cap * 1.15), title="usable window (coarse, σ_medium = 0.05 S/m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right", bbox_to_anchor=(1.0, 0.18))
    fig.tight_layout()
    return fig
