"""The static tweezers forward (``jacobian = "sensitivities"``): the diameters at the measured
forces of one load path and their Jacobian by the implicit function theorem at each converged
equilibrium (package docstring of :mod:`rbc_ngs.inverse`, eq. 40, tangent 44–46)."""
from __future__ import annotations

import dataclasses

import numpy as np

from ...geometry import diameters
from ...params import ElectricalParameters
from ..data import DIAMETERS, Measurement
from ..forward import SENSITIVITIES, LastPoint
from ..parameters import apply_parameters


def equilibrium_sensitivities(model, constraints, u, directions) -> np.ndarray:
    """du/dt_j (n_dir, n, 3) of the converged equilibrium u (n, 3) for material directions
    dz/dt_j (n_dir, N_MATERIAL): du/dt = −T (Tᵀ K T)⁻¹ Tᵀ ∂q_int/∂t|_u (implicit function theorem
    on eq. 40), one factorisation of the tangent (44)–(46) at u and a back-substitution per t."""
    solve = model.tangent(u).solver(transform=constraints.T)
    return np.array([-solve(model.internal_force_derivative(u, d).ravel()).reshape(-1, 3)
                     for d in directions])


def diameter_derivatives(x, du, axes) -> np.ndarray:
    """d(extent along e)/dt = du[k_max]·e − du[k_min]·e for each axis e (rows of `axes`) and
    direction (du (n_dir, n, 3)); k_max, k_min the extreme vertices of the positions x (n, 3).
    The extent is piecewise smooth: this is its derivative while the extreme vertices stay."""
    axes = np.asarray(axes, dtype=float)
    proj = x @ axes.T                         # (n, n_axes)
    kmax, kmin = proj.argmax(axis=0), proj.argmin(axis=0)
    return np.einsum("dak,ak->da", du[:, kmax, :] - du[:, kmin, :], axes)   # (n_dir, n_axes)


def material_directions(parameters, fitted, membrane, electrical, step=1e-5):
    """dz/dϑ_j (n_par, N_MATERIAL), ϑ the fitted variables, by central differences of the closed-form
    material constants (:func:`~rbc_ngs.mechanics.model.material_vector`)."""
    from ...mechanics.model import material_vector

    out = []
    for j in range(len(parameters)):
        z = []
        for s in (1.0, -1.0):
            v = np.array(fitted, dtype=float)
            h = step * (1.0 if parameters[j].log else max(abs(v[j]), 1.0))
            v[j] += s * h
            values = [p.from_fitted(x) for p, x in zip(parameters, v)]
            z.append(material_vector(apply_parameters(parameters, values, membrane, electrical)[0]))
        out.append((z[0] - z[1]) / (2.0 * h))
    return np.array(out)


class TweezersForward(LastPoint):
    """Diameters at the measured forces as a function of the fitted variables
    (:meth:`predict`), and their Jacobian by sensitivities (:meth:`jacobian`, from the load path
    of the last prediction). `settings`: the experiment's
    :class:`~rbc_ngs.experiments.tweezers.Settings` (its membrane is the start); the membrane mesh
    is built once."""

    jacobian_kind = SENSITIVITIES
    jacobian_method = "sensitivities (implicit function theorem at each measured force)"

    def __init__(self, measurement: Measurement, parameters, settings):
        from ...experiments import tweezers
        from ...geometry import cell_surface

        if not measurement.timed and settings.force_max < measurement.load.max() * (1 - 1e-12):
            raise ValueError(f"force_max must be ≥ the largest measured force "
                             f"{measurement.load.max():g} N, got {settings.force_max!r}")
        self.tw = tweezers
        self.measurement = measurement
        self.parameters = parameters
        self.settings = settings
        self.membrane, self.electrical = settings.membrane, ElectricalParameters()
        maxh = tweezers.RESOLUTIONS[settings.resolution] if settings.maxh is None else settings.maxh
        self.surface = (tweezers.eighth_cell_surface(maxh, settings.cell)
                        if settings.symmetry == "eighth" else cell_surface(settings.cell, maxh=maxh))
        names = list(measurement.diameters)
        axes = {"axial": (1.0, 0.0, 0.0), "transverse": (0.0, 1.0, 0.0)}
        self.axes = np.array([axes[n] for n in names])
        self.which = [DIAMETERS.index(n) for n in names]
        self.solves = self.cached = 0   # runs made; runs found in a cache (none: no cache)
        self._last = None   # (fitted, solution, the measured rows' states, prediction)

    def _diameters(self, x):
        """The measured diameters of positions x; the stretch axis x, the symmetry axis z (Fig. 5)."""
        return np.asarray(diameters(x, (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)))[self.which]

    def _run(self, fitted, **options):
        """(solution, the states at the measured rows, the predicted observations) of one run
        at the fitted variables `fitted`, stopping at the measured loads (or times); `options`
        of :func:`~rbc_ngs.experiments.tweezers.simulate`."""
        values = [p.from_fitted(v) for p, v in zip(self.parameters, fitted)]
        membrane, _ = apply_parameters(self.parameters, values, self.membrane, self.electrical)
        solution = self.tw.simulate(dataclasses.replace(self.settings, membrane=membrane),
                                    surface=self.surface, stops=self.measurement.load, **options)
        self.solves += 1
        states = solution.states_at(self.measurement.load)
        X = self.surface.vertices
        pred = np.array([self._diameters(X + state.u) for state in states])
        if self.measurement.reference:
            pred = pred - self._diameters(X)
        return solution, states, pred.T.ravel()

    def predict(self, fitted) -> np.ndarray:
        """The predicted observations at the fitted variables `fitted` (one load path)."""
        fitted = np.array(fitted, dtype=float)
        self._last = (fitted, *self._run(fitted))
        return self._last[3]

    def jacobian(self, fitted) -> np.ndarray:
        """d(observations)/dϑ (n_obs, n_par) by sensitivities at the converged states of the load
        path at `fitted` (that of the last :meth:`predict`, else a new one)."""
        fitted, (_, solution, states, _) = self._at(fitted)
        dz = material_directions(self.parameters, fitted, self.membrane, self.electrical)
        X = self.surface.vertices
        J = np.empty((len(states), len(self.which), len(self.parameters)))
        for row, state in enumerate(states):
            du = equilibrium_sensitivities(solution.model, solution.constraints, state.u, dz)
            J[row] = diameter_derivatives(X + state.u, du, self.axes).T
        return J.transpose(1, 0, 2).reshape(-1, len(self.parameters))
