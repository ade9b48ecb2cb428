"""Electric module: imperfect-interface solver (eq. 16), membrane fields (eqs. 35-36), Maxwell
traction (eqs. 7, 10), the analytic coated-ellipsoid solution of Appendix B (`analytic`), its
generalisation to several interfaces — the nucleated cell — (`shells`) and the cell's dielectric
spectrum (`spectrum`).

Typical use::

    domain = rbc_ngs.geometry.ellipsoid_domain(semi_axes, symmetric=True, order=3)
    solution = solve_potential(domain, params, {"electrode_1": V / 2, "electrode_2": -V / 2})
    fields = MembraneFields(solution)
    f = vertex_values(fields.traction(), domain.mesh)      # N/m² at the membrane vertices
    q = nodal_loads(fields.traction(), domain.mesh)        # N, ∫ f λ_i dA on the vertices
"""
from .analytic import CoatedEllipsoid, depolarization, ellipsoidal_xi
from .shells import ConfocalShells
from .spectrum import cm_factor_direct, cm_factor_smeared, crossover_frequencies
from .fields import (MembraneFields, MembraneSample, element_means, evaluate, half_cell_force,
                     maxwell_traction, membrane_points, membrane_quadrature, membrane_sample,
                     nodal_loads, outward_normal, resultant, vertex_values, volume_quadrature)
from .preconditioners import two_level_preconditioner
from .solver import (LinearSolverError, PotentialSolution, PotentialSolver, si_coordinates,
                     solve_potential)

__all__ = [
    "CoatedEllipsoid", "depolarization", "ellipsoidal_xi",
    "ConfocalShells", "cm_factor_direct", "cm_factor_smeared", "crossover_frequencies",
    "MembraneFields", "MembraneSample", "element_means", "evaluate", "half_cell_force",
    "maxwell_traction", "membrane_points", "membrane_quadrature", "membrane_sample",
    "nodal_loads", "outward_normal", "resultant", "vertex_values", "volume_quadrature",
    "LinearSolverError", "PotentialSolution", "PotentialSolver", "si_coordinates",
    "solve_potential",
    "two_level_preconditioner",
]
