"""The linearised (Gauss–Newton) uncertainty of a fit at its optimum: covariance from the SVD of
the column-equilibrated whitened Jacobian, standard errors, 95 % intervals, correlations, χ² and
its p-value, the rank and null space of a rank-deficient JᵀJ (package docstring of
:mod:`rbc_ngs.inverse`, "Uncertainty")."""
from __future__ import annotations

import math

import numpy as np

#: A singular value of the column-equilibrated whitened Jacobian below RANK_RTOL × the largest
#: counts as zero (JᵀJ's condition number above 1e12: the parameters are not identifiable).
RANK_RTOL = 1e-6


def _quantile(dof: int | None) -> float:
    from scipy import stats

    return float(stats.norm.ppf(0.975) if dof is None else stats.t.ppf(0.975, dof))


def _statistics(parameters, x, r, Jw, sigma_given: bool) -> dict:
    """Gauss–Newton uncertainty at the optimum `x` (package docstring) from the SVD of the
    column-equilibrated whitened Jacobian: rank, covariance, standard errors in the fitted and
    the physical variables, 95 % intervals, correlations, the Gauss–Newton step left at `x`, χ²,
    reduced χ² and (σ from the data) its p-value. Rank-deficient: no covariance, the null space."""
    from scipy import stats as distributions

    n, k = Jw.shape
    dof, chi2 = n - k, float(r @ r)
    s2 = 1.0 if sigma_given else chi2 / dof
    norms = np.linalg.norm(Jw, axis=0)
    norms = np.where(norms > 0, norms, 1.0)  # a parameter that changes nothing: a zero singular value
    U, sv, Vt = np.linalg.svd(Jw / norms, full_matrices=False)
    rank = int(np.sum(sv > RANK_RTOL * sv[0])) if sv[0] > 0 else 0
    est = {p.name: p.from_fitted(v) for p, v in zip(parameters, x)}
    out = {"dof": dof, "chi2": chi2, "reduced_chi2": chi2 / dof,
           "p_value": float(distributions.chi2.sf(chi2, dof)) if sigma_given else None,
           "sigma_scale": math.sqrt(s2), "rank": rank, "estimates": est,
           "condition_number": float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf}
    if rank < k:
        null = Vt[rank:] / norms
        return out | {"se_fitted": None, "standard_errors": {name: None for name in est},
                      "intervals": {name: None for name in est}, "correlation": None,
                      "gauss_newton_step": None,
                      "null_space": (null / np.linalg.norm(null, axis=1)[:, None]).tolist()}
    unit = (Vt.T / sv ** 2) @ Vt / np.outer(norms, norms)  # (JᵀJ)⁻¹: Cov(ϑ) = s² (JᵀJ)⁻¹
    se1 = np.sqrt(np.diag(unit))
    se = math.sqrt(s2) * se1
    z = _quantile(None if sigma_given else dof)
    return out | {
        "se_fitted": se, "null_space": None,
        "standard_errors": {p.name: (est[p.name] * s if p.log else s)
                            for p, s in zip(parameters, se)},
        "intervals": {p.name: sorted([p.from_fitted(v - z * s), p.from_fitted(v + z * s)])
                      for p, v, s in zip(parameters, x, se)},
        "correlation": unit / np.outer(se1, se1),  # independent of s² (also of an exact fit)
        "gauss_newton_step": -(Vt.T @ ((U.T @ r) / sv)) / norms}
