"""The forward model of a fit: the declared protocol every forward implements (:class:`Forward`),
how its Jacobian is computed (:data:`JACOBIAN_KINDS`), which kinds add the optimiser's step test
(:func:`uses_step_test`), and the pieces the forwards share: the Jacobian at the last prediction's
point (:class:`LastPoint`) and forward differences from it (:func:`forward_differences`).

The implementations are in :mod:`rbc_ngs.inverse.forwards`: the static tweezers load path
(sensitivities), the tweezers recovery curve and the coupled electro-deformation (forward
differences), the simplified EDS analysis (central differences of a closed form).
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..params import ElectricalParameters, MembraneParameters

#: Exact derivatives of the computed prediction: the implicit function theorem at the converged
#: equilibria (the static tweezers path), or a closed form (a linear map, a test's forward).
SENSITIVITIES = "sensitivities"
ANALYTIC = "analytic"
#: Differences of predictions: one more evaluation per parameter (forward) or two (central).
FORWARD_DIFFERENCES = "forward differences"
CENTRAL_DIFFERENCES = "central differences"
#: The implicit function theorem at coupled equilibria converged to the coupling tolerance, the
#: load stiffness by differences (:mod:`rbc_ngs.coupling.sensitivity`): the predictions carry the
#: coupling's error as the coupled runs of the differences do.
COUPLED_SENSITIVITIES = "coupled sensitivities"
#: The values a forward's ``jacobian_kind`` may take.
JACOBIAN_KINDS = (SENSITIVITIES, ANALYTIC, FORWARD_DIFFERENCES, CENTRAL_DIFFERENCES,
                  COUPLED_SENSITIVITIES)
#: The inexact kinds: a finite-difference Jacobian carries the truncation error of its step and,
#: divided by the step, the error of the predictions (solver tolerances of a coupled or
#: time-dependent run, round-off of a closed form), so the Gauss–Newton iterates approach the
#: optimum only linearly and the relative tolerances (1e-10) may take many iterations more or
#: never be met; so may they where the predictions themselves carry the coupling tolerance (the
#: coupled sensitivities: χ² fluctuates at the solvers' level). Every such Jacobian adds the step test
#: (:data:`~rbc_ngs.inverse.optimiser.STEP_IN_SE`).
INEXACT = (FORWARD_DIFFERENCES, CENTRAL_DIFFERENCES, COUPLED_SENSITIVITIES)


@runtime_checkable
class Forward(Protocol):
    """What :func:`rbc_ngs.inverse.fit` needs of a forward model.

    - :meth:`predict`: the predicted observations (diameter-major, changes from the reference when
      the data have one) at the fitted variables ϑ;
    - :meth:`jacobian`: d(observations)/dϑ (n_obs, n_par) at ϑ; the optimiser asks for it only at
      accepted points, right after :meth:`predict` at the same point;
    - ``jacobian_kind``: how the Jacobian is computed, one of :data:`JACOBIAN_KINDS`; it decides
      whether the step test applies (:func:`uses_step_test`);
    - ``jacobian_method``: the same in words, as the report prints it (``"jacobian"`` of the JSON);
    - the run counters ``solves`` (forward evaluations made) and ``cached`` (found in a cache);
    - ``membrane``, ``electrical``: the parameters the fitted values are substituted into for
      the report (:func:`~rbc_ngs.inverse.parameters.apply_parameters`).
    """

    jacobian_kind: str
    jacobian_method: str
    solves: int
    cached: int
    membrane: MembraneParameters
    electrical: ElectricalParameters

    def predict(self, fitted) -> np.ndarray:
        """The predicted observations at the fitted variables `fitted`."""

    def jacobian(self, fitted) -> np.ndarray:
        """d(observations)/dϑ (n_obs, n_par) at the fitted variables `fitted`."""


def uses_step_test(forward) -> bool:
    """Whether the fit of `forward` adds the step test: its ``jacobian_kind`` is inexact
    (:data:`INEXACT`). A forward without a known ``jacobian_kind`` is a TypeError."""
    kind = getattr(forward, "jacobian_kind", None)
    if kind not in JACOBIAN_KINDS:
        raise TypeError(f"{type(forward).__name__}: jacobian_kind must be one of "
                        f"{', '.join(JACOBIAN_KINDS)} (the Forward protocol), got {kind!r}")
    return kind in INEXACT


def forward_differences(evaluate, fitted: np.ndarray, prediction: np.ndarray,
                        step: float) -> np.ndarray:
    """Forward differences (n_obs, n_par) of step `step` in each fitted variable from the
    `prediction` at `fitted`; `evaluate(points)`: the predictions at the shifted points (a list,
    so that a forward may run them in parallel)."""
    columns = evaluate([fitted + h for h in step * np.eye(fitted.size)])
    return (np.array(columns).T - prediction[:, None]) / step


class LastPoint:
    """The last prediction of a forward (``_last``: a tuple whose first item is the fitted point
    and whose last is the prediction there), from which its Jacobian is computed."""

    _last = None

    def _at(self, fitted) -> tuple[np.ndarray, tuple]:
        """(`fitted` as an array, the last prediction's record there): that of the last
        :meth:`predict` if it was at `fitted`, else of a new one."""
        fitted = np.array(fitted, dtype=float)
        if self._last is None or not np.array_equal(self._last[0], fitted):
            self.predict(fitted)
        return fitted, self._last
