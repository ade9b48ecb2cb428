"""The tweezers recovery forward: the diameters of a time-dependent run at the measured times on
a fixed grid, their Jacobian by forward differences (the time path has a history, so the static
sensitivities do not apply)."""
from __future__ import annotations

import numpy as np

from ..data import Measurement
from ..forward import FORWARD_DIFFERENCES, forward_differences
from .tweezers import TweezersForward

#: Times per phase of the fixed grid of a recovery fit's runs (:meth:`rbc_ngs.loading.Loading.grid`).
GRID_POINTS = 16


class RecoveryForward(TweezersForward):
    """Diameters of the time-dependent tweezers run (``[loading]``: e.g. ``kind = "step"``, held at
    ``force_max``, then released) at the measured times, and their Jacobian by forward
    differences of step `step` in the fitted variables (log η_s): n_par more runs at each
    accepted point.

    The time path has a history: the state at t depends on the whole path before it through the
    viscous law (the incremental potential of :mod:`rbc_ngs.mechanics.viscosity`), not only on
    the load and θ, so the implicit function theorem on eq. (40) that gives the static
    sensitivities does not apply. Each run steps on a fixed grid, the loading's
    :meth:`~rbc_ngs.loading.Loading.grid` of `points` (default :data:`GRID_POINTS`) times per
    phase and the measured times (``simulate(..., grid=...)``, BDF2 or backward Euler as
    ``loading.scheme``), so that the
    predictions are smooth in θ and land on the measured times exactly (no interpolation); with
    adaptive steps they would jump where the step sequence changes. The rows at time 0 (the
    unloaded cell, a(0) = 0) are the reference, as the zero-load rows of a load path."""

    jacobian_kind = FORWARD_DIFFERENCES
    jacobian_method = "finite differences (forward, one time-dependent run per parameter, accepted points)"

    def __init__(self, measurement: Measurement, parameters, settings, step=1e-3,
                 points: int | None = None):
        super().__init__(measurement, parameters, settings)
        self.grid = settings.loading.grid(GRID_POINTS if points is None else points)
        self.step = float(step)

    def _run(self, fitted, **options):
        return super()._run(fitted, grid=self.grid, **options)

    def jacobian(self, fitted) -> np.ndarray:
        """Forward differences (n_obs, n_par) from the prediction at `fitted` (that of the last
        :meth:`predict`, else a new one)."""
        fitted, last = self._at(fitted)
        return forward_differences(lambda points: [self._run(x)[2] for x in points], fitted,
                                   last[3], self.step)
