"""Membrane and electric parameters from measured deformation, with uncertainty: ``rbc-ngs fit``.

Generalised nonlinear least squares (``scipy.optimize.least_squares``, trust-region reflective
with bounds) of the diameters predicted by an experiment against measured ones::

    min_ϑ  ½ rᵀr,   r = L⁻¹ (d(ϑ) − d^measured),   C = L Lᵀ

over the fitted variables ϑ (log θ for positive parameters), C the covariance of the observations
(:class:`~rbc_ngs.inverse.optimiser.Whitened`). A data row at zero load is the reference (several:
their mean): it is not fitted (the model's reference cell does not depend on the parameters) and
both the model and the data enter as changes from their reference, d_i = D_i − D_ref, which removes
the offset between the model's and the measured cell size (for Mills (2004) 7.82 vs 7.74 µm). Every
observation of a diameter subtracts the same measured D_ref, so their errors are correlated: C_ij =
σ_i² δ_ij + σ_ref² when i and j are the same diameter
(:meth:`~rbc_ngs.inverse.data.Measurement.covariance`). Without error columns every diameter has one
unknown σ, C = S² (I + blocks of ones / m), in the stated data scale S = rms of the observations (m
reference rows), and σ² is estimated.

Termination. The residuals are dimensionless (in σ, or in S), the variables are scaled by the
Jacobian's columns (``x_scale="jac"``) and the tolerances
(:data:`~rbc_ngs.inverse.optimiser.TOLERANCES`, 1e-10) are relative: χ² no longer falls (ftol),
the step is negligible against ϑ (xtol; in log variables a relative change), or the scaled
gradient vanishes (gtol); with an inexact, finite-difference Jacobian (the forward's
``jacobian_kind``, :data:`~rbc_ngs.inverse.forward.INEXACT`: forward runs computed to solver
tolerances, the coupled and the time-dependent runs, or central differences of a closed form)
also where the Gauss–Newton step left at an accepted point is below
:data:`~rbc_ngs.inverse.optimiser.STEP_IN_SE` of every parameter's standard error (step): the
estimate can then move by nothing a measurement could tell, while the inexact Jacobian makes the
iterates approach the optimum only linearly, and the relative tolerances may take tens of
iterations of coupled runs more (or never be met, χ² fluctuating at the solvers' level). The
result says which one stopped it (:data:`~rbc_ngs.inverse.optimiser.CRITERIA`), with ``nfev``,
``njev``, the optimality and the Gauss–Newton step left at the optimum (in the fitted variables
and in standard errors). The Jacobian is evaluated only at accepted points
(``forward.jacobian`` after ``forward.predict`` at the same point); a rejected trial point costs
one forward evaluation.

Parameters (:func:`~rbc_ngs.inverse.parameters.parameter_names`): every numeric field of
:class:`~rbc_ngs.MembraneParameters` except ``gaussian_modulus`` (by Gauss–Bonnet it adds a constant
energy: no force, not identifiable); ``shear_modulus``, the network's small-strain shear modulus µ0
(:func:`~rbc_ngs.mechanics.constitutive.small_strain_moduli`), imposed by setting the persistence
length p = p_start µ0(p_start)/µ: the WLC and hydrostatic energies (eqs 24, 27, 33) are both ∝ k_B
T/p, so the whole spectrin energy scales exactly with µ0 and the law keeps its shape; and, for
electrodeform, the fields of :class:`~rbc_ngs.ElectricalParameters`.

Jacobian, tweezers (``jacobian = "sensitivities"``). Each measured force is a stop of the load
path, and the equilibrium there, R(u, θ) = Tᵀ[q_ext − q_int(u, θ)] = 0 (eq. 40), is a state
function of (F, θ) (an elastic problem, no history), so by the implicit function theorem::

    du/dθ = −T (Tᵀ K T)⁻¹ Tᵀ ∂q_int/∂θ |_u                              (K: tangent 44–46)

with one factorisation of the tangent at the converged state and one back-substitution per parameter
(:func:`~rbc_ngs.inverse.forwards.tweezers.equilibrium_sensitivities`); ∂q_int/∂θ at fixed u is
:meth:`~rbc_ngs.mechanics.model.ShellModel.internal_force_derivative` along dz/dθ, the derivative of
the model's material constants (closed-form scalars, differentiated by a central difference of
relative step 1e-5: error ~1e-10). A diameter is an extent, max_k x_k·e − min_k x_k·e over the
vertices; its derivative is that of the two extreme vertices
(:func:`~rbc_ngs.inverse.forwards.tweezers.diameter_derivatives`), valid while they stay the extreme
ones — the extent is only piecewise smooth in θ, with kinks where the extreme vertex changes (on
these meshes: the bead contact nodes axially, the rim nodes at ±y transversely).

Jacobian, electrodeform (``jacobian = "finite differences"``): the coupled problem (§4.3) has no
consistent tangent of the electric load, so forward differences, n_params more forward runs per
frequency at each accepted point, run in parallel with ``client.map`` when a dask.distributed
client is given.

Uncertainty (linearised, Gauss–Newton). With J the Jacobian of r in ϑ, Cov(ϑ) = s² (JᵀJ)⁻¹, s² = 1
when the data carry σ and s² = rᵀr/(n − k) when they do not (σ = S s is reported); n ≤ k is refused.
(JᵀJ)⁻¹ comes from the SVD of J with unit columns; a singular value below
:data:`~rbc_ngs.inverse.statistics.RANK_RTOL` × the largest is a rank-deficient JᵀJ: reported with
its null space, and no standard errors. Standard errors of θ by the delta method (θ·se(log θ) for
log parameters); 95 % intervals ϑ̂ ± z se(ϑ) mapped back (asymmetric for log parameters), z the
normal quantile (Student's t with n − k degrees of freedom when s² is estimated); correlations of ϑ;
χ², the reduced χ²/(n − k) and, with σ from the data, its p-value P(χ²_{n−k} ≥ χ²). A parameter on a
bound is flagged (the interval assumes an interior optimum). One-parameter fits also get the profile
of the misfit χ² over ϑ̂ ± 3 se. The coverage of the intervals is measured by
``benchmarks/fits/inverse_coverage.py``.

The package: :mod:`~rbc_ngs.inverse.data` (the measured diameters),
:mod:`~rbc_ngs.inverse.parameters` (the fitted parameters), :mod:`~rbc_ngs.inverse.forward` (the
:class:`~rbc_ngs.inverse.forward.Forward` protocol) and :mod:`~rbc_ngs.inverse.forwards` (its
implementations), :mod:`~rbc_ngs.inverse.cache` (the forward runs kept in a folder),
:mod:`~rbc_ngs.inverse.optimiser` (the least squares, :func:`~rbc_ngs.inverse.optimiser.fit`),
:mod:`~rbc_ngs.inverse.statistics` (the uncertainty), :mod:`~rbc_ngs.inverse.report` (the result,
its summary and files), :mod:`~rbc_ngs.inverse.population` (many cells' fits → the population's
mean, SD and correlation by a random-effects model), :mod:`~rbc_ngs.inverse.cli` (``rbc-ngs fit`` and
:func:`~rbc_ngs.inverse.cli.run_fit`); the names are re-exported here."""
from __future__ import annotations

from .. import __version__  # the version a kept forward run records (cache)
from ..params import ElectricalParameters, MembraneParameters  # importable from here before
from .cache import RunCache
from .cli import CELL_SIZES, METHODS, add_arguments, check_time_series, run_fit, size_cell
from .data import DIAMETERS, EXPERIMENTS, LOAD_COLUMN, TIME_COLUMN, Measurement, read_data
from .forward import (ANALYTIC, CENTRAL_DIFFERENCES, COUPLED_SENSITIVITIES,
                      FORWARD_DIFFERENCES, INEXACT, JACOBIAN_KINDS, SENSITIVITIES, Forward,
                      forward_differences, uses_step_test)
from .forwards import (GRID_POINTS, CoupledSensitivityForward, ElectrodeformForward,
                       RecoveryForward, SingleShellForward, TweezersForward,
                       diameter_derivatives, equilibrium_sensitivities)
from .optimiser import (CRITERIA, PROFILE_POINTS, STEP_IN_SE, STEP_STATUS, TOLERANCES, Whitened,
                        check_observations, converged, fit)
from .parameters import (VISCOSITIES, Parameter, apply_parameters, make_parameters,
                         parameter_names)
from .report import (MEMBRANE_THICKNESS, FitResult, _permittivity_report, membrane_permittivity,
                     write_outputs)
from .sample import CELL_COLUMN, run_from_arguments, run_sample, summary
from .statistics import RANK_RTOL

#: ``rbc-ngs fit`` under its earlier name (the CLI calls :func:`run_from_arguments`).
run = run_from_arguments

__all__ = [
    "ANALYTIC", "CELL_COLUMN", "CELL_SIZES", "CENTRAL_DIFFERENCES", "COUPLED_SENSITIVITIES",
    "CRITERIA", "DIAMETERS", "EXPERIMENTS",
    "FORWARD_DIFFERENCES", "GRID_POINTS", "INEXACT", "JACOBIAN_KINDS", "LOAD_COLUMN",
    "MEMBRANE_THICKNESS", "METHODS", "PROFILE_POINTS", "RANK_RTOL", "SENSITIVITIES", "STEP_IN_SE",
    "STEP_STATUS", "TIME_COLUMN", "TOLERANCES", "VISCOSITIES", "CoupledSensitivityForward",
    "ElectrodeformForward",
    "FitResult", "Forward", "Measurement", "Parameter", "RecoveryForward", "RunCache",
    "SingleShellForward", "TweezersForward", "Whitened", "_permittivity_report", "add_arguments",
    "apply_parameters", "check_observations", "check_time_series", "converged",
    "diameter_derivatives", "equilibrium_sensitivities", "fit", "forward_differences",
    "make_parameters", "membrane_permittivity", "parameter_names", "read_data", "run",
    "run_fit", "run_from_arguments", "run_sample", "size_cell", "summary", "uses_step_test",
    "write_outputs",
    "ElectricalParameters", "MembraneParameters", "__version__",
]
