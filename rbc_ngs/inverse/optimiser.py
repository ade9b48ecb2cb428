"""The least squares of a fit (package docstring of :mod:`rbc_ngs.inverse`, "Termination"):
the whitened residuals (:class:`Whitened`), ``scipy.optimize.least_squares`` with the step test
for an inexact Jacobian (:func:`_optimise`), why it stopped (:data:`CRITERIA`), and :func:`fit`,
which runs it on a forward model (:class:`~rbc_ngs.inverse.forward.Forward`) and hands the
optimum to the statistics and the report."""
from __future__ import annotations

import time

import numpy as np

from ..canonical import plain
from .data import Measurement
from .forward import uses_step_test
from .parameters import Parameter
from .report import FitResult, _report
from .statistics import _statistics

#: Points of the misfit profile of a one-parameter fit (:func:`_misfit_profile`).
PROFILE_POINTS = 9
#: The optimiser's tolerances, on dimensionless residuals and log variables (package docstring).
TOLERANCES = {"ftol": 1e-10, "xtol": 1e-10, "gtol": 1e-10}
#: The fit stops where the Gauss–Newton step left is below this many standard errors of every
#: parameter (package docstring).
STEP_IN_SE = 1e-3
#: ``least_squares``' status when its callback, here the step test, stopped it.
STEP_STATUS = -2
#: What each ``least_squares`` status means (`scipy.optimize.least_squares`).
CRITERIA = {STEP_STATUS: f"step: the Gauss–Newton step left is below {STEP_IN_SE:g} standard errors",
            0: "max_nfev: the evaluation budget is exhausted",
            1: "gtol: the scaled gradient ‖Jᵀr‖∞ fell below gtol",
            2: "ftol: the last step lowered χ² by less than ftol × χ²",
            3: "xtol: the last step was shorter than xtol (xtol + ‖ϑ‖)",
            4: "ftol and xtol: χ² stalled and the step was negligible"}


class Whitened:
    """The residuals r = L⁻¹ (d(ϑ) − d_measured) of the observations' covariance C = L Lᵀ
    (:meth:`~rbc_ngs.inverse.data.Measurement.covariance`), so that
    χ² = rᵀr = (d − d_m)ᵀ C⁻¹ (d − d_m) counts the reference row's shared error once;
    dimensionless (in σ, or in the data scale S)."""

    def __init__(self, measurement: Measurement):
        self.observations = measurement.observations
        if measurement.sigma is None and not measurement.scale > 0:
            raise ValueError("data: every observation is zero; give error columns (NAME_err_um)")
        self.L = np.linalg.cholesky(measurement.covariance())

    def residuals(self, prediction) -> np.ndarray:
        from scipy.linalg import solve_triangular

        return solve_triangular(self.L, np.asarray(prediction) - self.observations, lower=True)

    def jacobian(self, J) -> np.ndarray:
        from scipy.linalg import solve_triangular

        return solve_triangular(self.L, np.asarray(J), lower=True)


def check_observations(n_observations: int, n_parameters: int) -> None:
    """ValueError unless there are more observations than parameters (n > k: the residual
    variance, χ²'s degrees of freedom and the t quantile need n − k ≥ 1)."""
    if n_observations <= n_parameters:
        raise ValueError(f"data: {n_observations} observation(s) for {n_parameters} parameter(s): "
                         "a fit needs more observations than parameters")


def fit(forward, measurement: Measurement, parameters: list[Parameter], *, profile: bool = True,
        max_nfev: int = 40) -> FitResult:
    """Generalised least squares of `forward` (:class:`~rbc_ngs.inverse.forward.Forward`:
    ``predict(ϑ)``, ``jacobian(ϑ)`` at the last prediction's point, ``jacobian_kind``, of which
    an inexact one adds the step test, ``jacobian_method`` as reported, the run counters) against
    `measurement` for `parameters`: the optimiser (:func:`_optimise`), the linearised statistics
    (``statistics._statistics``), the report
    (``report._report``) and, for one parameter, the misfit profile
    (:func:`_misfit_profile`)."""
    t0 = time.perf_counter()
    check_observations(measurement.observations.size, len(parameters))
    whitened = Whitened(measurement)
    sigma_given = measurement.sigma is not None
    step_test = uses_step_test(forward)
    sol, pred, bounds = _optimise(forward, whitened, parameters, max_nfev, step_test,
                                  sigma_given)
    r = whitened.residuals(pred)
    stats = _statistics(parameters, sol.x, r, sol.jac, sigma_given)
    result = _report(forward, measurement, parameters, sol, stats, pred, r,
                     _convergence(sol, stats, parameters))
    if profile and len(parameters) == 1 and stats["se_fitted"] is not None:
        result["misfit_profile"] = _misfit_profile(forward, whitened, parameters[0], sol.x[0],
                                                   stats["se_fitted"][0], bounds)
    result["forward_solves"] = forward.solves
    result["forward_runs_from_cache"] = forward.cached
    result["wall_time_s"] = time.perf_counter() - t0
    return FitResult(plain(result))


def _misfit_profile(forward, whitened: Whitened, parameter: Parameter, x, se, bounds) -> dict:
    """χ² of the one fitted `parameter` over ϑ̂ ± 3 se (:data:`PROFILE_POINTS`, within its
    `bounds`), each point one more forward evaluation."""
    grid = x + np.linspace(-3.0, 3.0, PROFILE_POINTS) * se
    grid = np.clip(grid, *(b[0] for b in bounds))
    chi2 = [float(np.sum(whitened.residuals(forward.predict(np.array([g]))) ** 2))
            for g in grid]
    return {"parameter": parameter.name, "values": [parameter.from_fitted(g) for g in grid],
            "chi2": chi2}


def _optimise(forward, whitened: Whitened, parameters, max_nfev, step_test: bool,
              sigma_given: bool):
    """``scipy.optimize.least_squares`` (trust-region reflective, bounds, variables scaled by the
    Jacobian's columns) of the whitened residuals in the fitted variables, the Jacobian evaluated
    only at accepted points (``least_squares`` calls `jac` only there, right after `fun`), stopped
    also by the step test (:data:`STEP_IN_SE`, after each iteration) if `step_test`; returns (its
    solution, the prediction at its optimum, (lower, upper) bounds)."""
    from scipy.optimize import least_squares

    x0 = np.array([p.to_fitted(p.start) for p in parameters])
    lb = np.array([p.to_fitted(p.lower) if p.log else p.lower for p in parameters])
    ub = np.array([p.to_fitted(p.upper) if p.log else p.upper for p in parameters])
    predictions = {}

    def residuals(x):
        predictions[np.asarray(x, dtype=float).tobytes()] = pred = forward.predict(x)
        return whitened.residuals(pred)

    jacobians = {}

    def jacobian(x):
        jacobians[np.asarray(x, dtype=float).tobytes()] = J = whitened.jacobian(forward.jacobian(x))
        return J

    def settled(intermediate_result):  # the step test; scipy passes the iterate by this name
        x, r = intermediate_result.x, intermediate_result.fun
        J = jacobians.get(np.asarray(x, dtype=float).tobytes())
        if J is None:
            return
        stats = _statistics(parameters, x, r, J, sigma_given)
        se = stats["se_fitted"]
        if se is not None and np.all(se > 0) and np.max(
                np.abs(stats["gauss_newton_step"]) / se) < STEP_IN_SE:
            raise StopIteration  # least_squares' way to be stopped by its callback: STEP_STATUS

    sol = least_squares(residuals, x0, jac=jacobian, bounds=(lb, ub), method="trf",
                        x_scale="jac", max_nfev=max_nfev,
                        callback=settled if step_test else None, **TOLERANCES)
    return sol, predictions[np.asarray(sol.x, dtype=float).tobytes()], (lb, ub)


def converged(sol) -> bool:
    """Stopped by a convergence test (:data:`CRITERIA`: not by the evaluation budget)."""
    return sol.status > 0 or sol.status == STEP_STATUS


def _convergence(sol, stats: dict, parameters) -> dict:
    """Why the optimiser stopped, its counts and how far the optimum is from Jᵀr = 0: the
    Gauss–Newton step left (fitted variables: relative for log parameters) and that step in
    standard errors (None for an exact fit without errors, whose standard errors are zero)."""
    step = stats["gauss_newton_step"]
    return {"converged": converged(sol), "status": int(sol.status),
            "criterion": CRITERIA.get(sol.status, sol.message), "message": sol.message,
            "nfev": int(sol.nfev), "njev": int(sol.njev), "optimality": float(sol.optimality),
            "tolerances": dict(TOLERANCES, step_in_se=STEP_IN_SE),
            "gauss_newton_step": None if step is None else
            {p.name: float(s) for p, s in zip(parameters, step)},
            "gauss_newton_step_in_se": None if step is None or stats["sigma_scale"] == 0 else
            float(np.max(np.abs(step) / stats["se_fitted"]))}
