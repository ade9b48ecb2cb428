"""§5.1, Appendix B: Maxwell traction and membrane potential jump on the paper's coated ellipsoid
along the meridian y = 0, from the closed-form solution."""
import numpy as np
from matplotlib.figure import Figure

from rbc_ngs import ElectricalParameters
from rbc_ngs.electric import CoatedEllipsoid


def figure() -> Figure:
    exact = CoatedEllipsoid((7.05e-6, 2.32e-6, 1.22e-6), 1.25e5, ElectricalParameters())
    a, _, c = exact.semi_axes
    t = np.linspace(0.0, np.pi / 2, 300)
    points = np.stack([a * np.cos(t), np.zeros_like(t), c * np.sin(t)], axis=1)
    traction, jump = exact.traction(points), exact.jump(points)
    fig = Figure(figsize=(9, 3.4))
    left, right = fig.subplots(1, 2)
    left.plot(np.degrees(t), traction[:, 0], label="$f_x$")
    left.plot(np.degrees(t), traction[:, 2], label="$f_z$")
    left.set_ylabel("traction $f_\\Gamma$ (N/m²), eqs. (7)₂, (10)")
    left.legend()
    right.plot(np.degrees(t), np.abs(jump), "k")
    right.set_ylabel("|[Ψ]| (V), eq. (A.24)")
    for ax in (left, right):
        ax.set_xlabel("t (deg): tip x = a at 0, pole z = c at 90")
        ax.grid(alpha=0.3)
    fig.suptitle("coated ellipsoid, E∞ = 0.125 V/µm, 500 kHz: half-cell force "
                 f"{exact.half_force()[0] * 1e12:.1f} pN", fontsize=10)
    fig.tight_layout()
    return fig
