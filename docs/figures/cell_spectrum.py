"""The dielectric spectrum of a cell: Re K (dielectrophoresis) and Im K (electrorotation) of the
Clausius–Mossotti factor against frequency, for the erythrocyte (the paper's deformed RBC, the
ellipsoid of §5.1 along its long axis, Table 1) and a nucleated cell (sphere of 5 µm with a
concentric nucleus of 4 µm, the nucleus and envelope of Asami et al. 1989), from the direct solve of
the interface conditions; crossovers of Re K marked (:func:`rbc_ngs.plot.plot_cm_spectrum`)."""
import numpy as np
from matplotlib.figure import Figure

from rbc_ngs import ElectricalParameters
from rbc_ngs.electric import cm_factor_direct, crossover_frequencies
from rbc_ngs.plot import plot_cm_spectrum

CELLS = (("erythrocyte (ellipsoid of §5.1)", (7.05e-6, 2.32e-6, 1.22e-6), None),
         ("nucleated cell (5 µm, nucleus 4 µm)", (5e-6,) * 3, (4e-6,) * 3))


def figure() -> Figure:
    params = ElectricalParameters()
    f = np.geomspace(1e3, 1e10, 400)
    spectra = {name: {"frequency_Hz": f, "cm_factor": cm_factor_direct(axes, params, f, nucleus),
                      "crossovers_Hz": crossover_frequencies(
                          lambda g, axes=axes, nucleus=nucleus: cm_factor_direct(axes, params, g,
                                                                                 nucleus))}
               for name, axes, nucleus in CELLS}
    return plot_cm_spectrum(spectra, title=f"Clausius–Mossotti factor, σ_medium = "
                                           f"{params.sigma_medium:g} S/m")
