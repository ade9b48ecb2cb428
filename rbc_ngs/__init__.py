"""rbc_ngs — in-silico erythrocyte electro-deformation with NGSolve.

Public parameters (and the cell shape) live at the top level, the configuration vocabulary in
`config`; solvers in the sub-packages `electric` and `mechanics`,
experiments in `experiments`.
"""
from .geometry import CellShape
from .params import ElectricalParameters, MembraneParameters

__all__ = ["CellShape", "ElectricalParameters", "MembraneParameters"]
__version__ = "0.1.0"
