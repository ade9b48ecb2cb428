"""Membrane and electric parameters from measured deformation, with uncertainty: ``rbc-ngs fit``.

Generalised nonlinear least squares (``scipy.optimize.least_squares``, trust-region reflective
with bounds) of the diameters predicted by an experiment against measured ones::

    min_ϑ  ½ rᵀr,   r = L⁻¹ (d(ϑ) − d^measured),   C = L Lᵀ

over the fitted variables ϑ (log θ for positive parameters), C the covariance of the
observations (:class:`Whitened`). A data row at zero load is the reference (several: their
mean): it is not fitted (the model's reference cell does not depend on the parameters) and both
the model and the data enter as changes from their reference, d_i = D_i − D_ref, which removes the
offset between the model's and the measured cell size (for Mills (2004) 7.82 vs 7.74 µm). Every
observation of a diameter subtracts the same measured D_ref, so their errors are correlated:
C_ij = σ_i² δ_ij + σ_ref² when i and j are the same diameter (:meth:`Measurement.covariance`).
Without error columns every diameter has one unknown σ, C = S² (I + blocks of ones / m), in the
stated data scale S = rms of the observations (m reference rows), and σ² is estimated.

Termination. The residuals are dimensionless (in σ, or in S), the variables are scaled by the
Jacobian's columns (``x_scale="jac"``) and the tolerances (:data:`TOLERANCES`, 1e-10) are
relative: χ² no longer falls (ftol), the step is negligible against ϑ (xtol; in log variables a
relative change), or the scaled gradient vanishes (gtol); with a finite-difference Jacobian
(forward runs computed to solver tolerances: the coupled and the time-dependent runs) also where
the Gauss–Newton step left at an accepted point is below :data:`STEP_IN_SE` of every parameter's
standard error (step): the estimate can then move by nothing a measurement could tell, while
the inexact Jacobian makes the iterates approach the optimum only linearly, and the relative
tolerances may take tens of iterations of coupled runs more (or never be met, χ² fluctuating
at the solvers' level). The result says which one stopped it
(:data:`CRITERIA`), with ``nfev``, ``njev``, the optimality and the Gauss–Newton step left at the
optimum (in the fitted variables and in standard errors). The Jacobian is evaluated only at
accepted points (``forward.jacobian`` after ``forward.predict`` at the same point); a rejected
trial point costs one forward evaluation.

Parameters (:func:`parameter_names`): every numeric field of :class:`~rbc_ngs.MembraneParameters`
except ``gaussian_modulus`` (by Gauss–Bonnet it adds a constant energy: no force, not identifiable);
``shear_modulus``, the network's small-strain shear modulus µ0
(:func:`~rbc_ngs.mechanics.constitutive.small_strain_moduli`), imposed by setting the persistence
length p = p_start µ0(p_start)/µ: the WLC and hydrostatic energies (eqs 24, 27, 33) are both
∝ k_B T/p, so the whole spectrin energy scales exactly with µ0 and the law keeps its shape; and,
for electrodeform, the fields of :class:`~rbc_ngs.ElectricalParameters`.

Jacobian, tweezers (``jacobian = "sensitivities"``). Each measured force is a stop of the load
path, and the equilibrium there, R(u, θ) = Tᵀ[q_ext − q_int(u, θ)] = 0 (eq. 40), is a state
function of (F, θ) (an elastic problem, no history), so by the implicit function theorem::

    du/dθ = −T (Tᵀ K T)⁻¹ Tᵀ ∂q_int/∂θ |_u                              (K: tangent 44–46)

with one factorisation of the tangent at the converged state and one back-substitution per
parameter (:func:`equilibrium_sensitivities`); ∂q_int/∂θ at fixed u is
:meth:`~rbc_ngs.mechanics.model.ShellModel.internal_force_derivative` along dz/dθ, the derivative
of the model's material constants (closed-form scalars, differentiated by a central difference
of relative step 1e-5: error ~1e-10). A diameter is an extent, max_k x_k·e − min_k x_k·e over the
vertices; its derivative is that of the two extreme vertices (:func:`diameter_derivatives`), valid
while they stay the extreme ones — the extent is only piecewise smooth in θ, with kinks where the
extreme vertex changes (on these meshes: the bead contact nodes axially, the rim nodes at ±y
transversely).

Jacobian, electrodeform (``jacobian = "finite differences"``): the coupled problem (§4.3) has no
consistent tangent of the electric load, so forward differences, n_params more forward runs per
frequency at each accepted point, run in parallel with ``client.map`` when a dask.distributed
client is given.

Uncertainty (linearised, Gauss–Newton). With J the Jacobian of r in ϑ, Cov(ϑ) = s² (JᵀJ)⁻¹,
s² = 1 when the data carry σ and s² = rᵀr/(n − k) when they do not (σ = S s is reported); n ≤ k
is refused. (JᵀJ)⁻¹ comes from the SVD of J with unit columns; a singular value below
:data:`RANK_RTOL` × the largest is a rank-deficient JᵀJ: reported with its null space, and no
standard errors. Standard errors of θ by the delta method (θ·se(log θ) for log parameters); 95 %
intervals ϑ̂ ± z se(ϑ) mapped back (asymmetric for log parameters), z the normal quantile
(Student's t with n − k degrees of freedom when s² is estimated); correlations of ϑ; χ², the
reduced χ²/(n − k) and, with σ from the data, its p-value P(χ²_{n−k} ≥ χ²). A parameter on a
bound is flagged (the interval assumes an interior optimum). One-parameter fits also get the
profile of the misfit χ² over ϑ̂ ± 3 se. The coverage of the intervals is measured by
``benchmarks/inverse_coverage.py``.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .geometry import diameters
from .params import ElectricalParameters, MembraneParameters

#: The load column of the data of each experiment a fit reads, and its scale to SI.
LOAD_COLUMN = {"tweezers": ("force_pN", 1e-12), "electrodeform": ("voltage_V", 1.0)}
#: The column of a time series (tweezers: a recovery curve, fitted by :class:`RecoveryForward`).
TIME_COLUMN = "time_s"
#: Parameters that act only in time (:mod:`rbc_ngs.mechanics.viscosity`): fitted to time series.
VISCOSITIES = ("shear_viscosity", "dilatational_viscosity")
#: Times per phase of the fixed grid of a recovery fit's runs (:meth:`rbc_ngs.loading.Loading.grid`).
GRID_POINTS = 16
EXPERIMENTS = tuple(LOAD_COLUMN)  # the registered experiments a fit can read data of
DIAMETERS = ("axial", "transverse")
PROFILE_POINTS = 9
_NOT_IDENTIFIABLE = {"gaussian_modulus": "it adds the constant 2π χ k_g to the energy of a closed "
                                         "membrane (Gauss–Bonnet) and no force"}


# ------------------------------------------------------------------------------------------ data
@dataclasses.dataclass(frozen=True)
class Measurement:
    """Measured diameters (m) at loads (N or V), SI; `sigma` None where the file gives no errors.
    `timed` (a recovery curve, a ``time_s`` column): `load` holds the rows' times (s) instead.

    `reference`: the diameters at zero load, or at time 0 when `timed` (the mean of those rows;
    None if the file has none), `reference_rows` their number and `reference_sigma` the σ of that
    mean (None without errors); the other rows are the fitted ones.
    """

    experiment: str
    load: np.ndarray
    frequency: np.ndarray | None
    diameters: dict          # name -> (rows,) m, for the names of DIAMETERS present
    sigma: dict | None       # name -> (rows,) m, or None
    reference: dict | None   # name -> m
    reference_sigma: dict | None = None   # name -> m
    reference_rows: int = 0
    timed: bool = False

    @property
    def observations(self) -> np.ndarray:
        """The fitted numbers: each diameter (minus its reference) at every row, diameter-major."""
        return np.concatenate([self.diameters[n] - (self.reference[n] if self.reference else 0.0)
                               for n in self.diameters])

    @property
    def scale(self) -> float:
        """The data scale S (m) of data without errors: the root mean square of the observations
        (the residuals are measured in it, so that the optimiser's tolerances are relative)."""
        return float(np.sqrt(np.mean(self.observations ** 2)))

    def covariance(self) -> np.ndarray:
        """Covariance of the observations (m²). Every observation of a diameter subtracts the same
        reference, so its σ_ref² is added to the whole block of that diameter:
        C = diag σ_i² + Σ_n σ_ref,n² 1_n 1_nᵀ. Without errors every diameter, the reference rows'
        too, has the same unknown σ, measured in the data scale S: C = S² (I + Σ_n 1_n 1_nᵀ / m),
        m the number of reference rows; the fit estimates σ² from the residuals."""
        names = list(self.diameters)
        if self.sigma is None:
            own = np.full(self.load.size * len(names), self.scale ** 2)
            shared = {n: self.scale ** 2 / self.reference_rows if self.reference else 0.0
                      for n in names}
        else:
            own = np.concatenate([self.sigma[n] ** 2 for n in names])
            shared = {n: self.reference_sigma[n] ** 2 if self.reference else 0.0 for n in names}
        block = np.repeat(np.arange(len(names)), self.load.size)
        same = block[:, None] == block[None, :]
        return np.diag(own) + same * np.array([shared[n] for n in names])[block][:, None]


def read_data(path, experiment: str) -> Measurement:
    """Read a CSV of measured diameters (module docstring of :mod:`rbc_ngs.inverse`; `#` lines are
    comments). Tweezers: ``force_pN``, or ``time_s`` for a recovery curve (:data:`TIME_COLUMN`:
    the load is the configuration's ``[loading]``; the rows at time 0, the unloaded cell before
    the load, are the reference); electrodeform: ``voltage_V`` (and optional ``frequency_Hz``);
    both ``axial_um`` (required), ``transverse_um`` (optional) and per diameter either
    ``NAME_err_um`` (one standard deviation) or ``NAME_lo_um``/``NAME_hi_um`` (σ = half the bar).
    """
    if experiment not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {', '.join(EXPERIMENTS)}, got {experiment!r}")
    col, header = _read_columns(path)
    timed = experiment == "tweezers" and TIME_COLUMN in col
    if timed and LOAD_COLUMN[experiment][0] in col:
        raise ValueError(f"data: {path} has both {LOAD_COLUMN[experiment][0]!r} and "
                         f"{TIME_COLUMN!r}: give a load path or a time series, not both")
    load_name, load_scale = (TIME_COLUMN, 1.0) if timed else LOAD_COLUMN[experiment]
    for required in (load_name, "axial_um"):
        if required not in col:
            raise ValueError(f"data: {path} has no column {required!r} (columns: {', '.join(header)})")
    load = col[load_name] * load_scale
    frequency = col["frequency_Hz"] if experiment == "electrodeform" and "frequency_Hz" in col else None
    points = load[:, None] if frequency is None else np.column_stack([frequency, load])
    zero = load == 0.0
    # the zero-load rows are one reference whatever their frequency column says
    if np.any(load < 0) or np.unique(points[~zero], axis=0).shape[0] != (~zero).sum():
        raise ValueError(f"data: {load_name} must be distinct values ≥ 0"
                         + ("" if frequency is None else " at each frequency_Hz"))
    names = [n for n in DIAMETERS if f"{n}_um" in col]
    diam = {n: col[f"{n}_um"] * 1e-6 for n in names}
    sigma = _errors(col, names)
    if not (~zero).any():
        raise ValueError(f"data: {path} has no row with a {load_name} > 0")
    m = int(zero.sum())
    reference = {n: float(diam[n][zero].mean()) for n in names} if m else None
    reference_sigma = ({n: float(np.sqrt(np.sum(sigma[n][zero] ** 2)) / m) for n in names}
                       if m and sigma else None)
    keep = ~zero
    return Measurement(experiment, load[keep], None if frequency is None else frequency[keep],
                       {n: d[keep] for n, d in diam.items()},
                       {n: s[keep] for n, s in sigma.items()} if sigma else None, reference,
                       reference_sigma, m, timed)


def _read_columns(path) -> tuple[dict, list]:
    """The columns (name -> values) and the header of the CSV at `path`."""
    try:
        lines = [line for line in Path(path).read_text().splitlines()
                 if line.strip() and not line.lstrip().startswith("#")]
    except OSError as exc:
        raise ValueError(f"data: cannot read {path}: {exc}") from None
    table = list(csv.reader(lines))
    header = [h.strip() for h in table[0]] if table else []
    try:
        values = np.array([[float(v) for v in row] for row in table[1:]], dtype=float)
    except ValueError as exc:
        raise ValueError(f"data: {path}: a value is not a number ({exc})") from None
    if values.ndim != 2 or values.shape[0] == 0 or values.shape[1] != len(header):
        raise ValueError(f"data: {path}: expected a header and rows of {len(header)} numbers")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"data: {path}: every value must be finite")
    return dict(zip(header, values.T)), header


def _errors(col: dict, names) -> dict:
    """σ (m) per diameter from ``NAME_err_um`` or ``NAME_lo_um``/``NAME_hi_um``; {} if none."""
    sigma = {}
    for n in names:
        if f"{n}_err_um" in col:
            sigma[n] = col[f"{n}_err_um"] * 1e-6
        elif f"{n}_lo_um" in col and f"{n}_hi_um" in col:
            sigma[n] = 0.5 * (col[f"{n}_hi_um"] - col[f"{n}_lo_um"]) * 1e-6
    if sigma and len(sigma) != len(names):
        raise ValueError(f"data: give errors for all of {', '.join(names)} or for none")
    if sigma and not all(np.all(s > 0) for s in sigma.values()):
        raise ValueError("data: every error (σ, or hi − lo) must be > 0")
    return sigma


# ------------------------------------------------------------------------------------ parameters
def parameter_names(experiment: str) -> list[str]:
    """The parameters `experiment` can fit."""
    membrane = [f.name for f in dataclasses.fields(MembraneParameters) if f.name not in _NOT_IDENTIFIABLE]
    electrical = [f.name for f in dataclasses.fields(ElectricalParameters)]
    return membrane + ["shear_modulus"] + (electrical if experiment == "electrodeform" else [])


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A fitted parameter: `section` 'membrane', 'electrical' or 'shear'; fitted as log θ when
    `log`; bounds (SI) `lower`, `upper`; `start` (SI)."""

    name: str
    section: str
    start: float
    log: bool
    lower: float
    upper: float

    def to_fitted(self, value):
        return np.log(value) if self.log else value

    def from_fitted(self, value):
        return float(np.exp(value)) if self.log else float(value)


def _section(name: str) -> str:
    if name == "shear_modulus":
        return "shear"
    return "membrane" if name in {f.name for f in dataclasses.fields(MembraneParameters)} else "electrical"


def make_parameters(experiment: str, names, membrane: MembraneParameters,
                    electrical: ElectricalParameters, bounds: dict | None = None) -> list[Parameter]:
    """The fitted parameters `names`, started at the values of `membrane`/`electrical`, with the
    given `bounds` (name -> (lo, hi), SI) or defaults: a factor 10 either side of the start for log
    parameters (the contour length kept above and the rest length below 1.02 × the other)."""
    from .mechanics.constitutive import small_strain_moduli

    names = list(names)
    bounds = dict(bounds or {})
    accepted = parameter_names(experiment)
    for name in names + list(bounds):
        if name in _NOT_IDENTIFIABLE:
            raise ValueError(f"parameters: {name} cannot be fitted: {_NOT_IDENTIFIABLE[name]}")
        if name not in accepted:
            raise ValueError(f"parameters: unknown {name!r} for {experiment}; accepted: "
                             f"{', '.join(accepted)}")
    if not names or len(set(names)) != len(names):
        raise ValueError("parameters: give one or more distinct names")
    if set(bounds) - set(names):
        raise ValueError(f"bounds: {', '.join(sorted(set(bounds) - set(names)))} is not fitted")
    if "shear_modulus" in names and "persistence_length" in names:
        raise ValueError("parameters: shear_modulus is set through persistence_length; fit one of them")
    if "spontaneous_curvature" in names and membrane.spontaneous_curvature == "reference":
        raise ValueError("parameters: spontaneous_curvature can be fitted only from a number (1/m), "
                         "not from 'reference'")
    out = []
    for name in names:
        section = _section(name)
        if section == "shear":
            start = small_strain_moduli(membrane)["shear_modulus"]
        else:
            start = float(getattr(membrane if section == "membrane" else electrical, name))
        log = start > 0 and name not in ("spontaneous_curvature",)
        if name in bounds:
            lo, hi = (float(b) for b in bounds[name])
            if not (lo < hi and lo <= start <= hi and (not log or lo > 0)):
                raise ValueError(f"bounds: {name} = {lo:g}:{hi:g} must satisfy lo < hi, contain the "
                                 f"start {start:g}" + (" and have lo > 0" if log else ""))
        elif log:
            lo, hi = start / 10.0, start * 10.0
            if name == "contour_length":
                lo = max(lo, 1.02 * membrane.rest_length)
            if name == "rest_length":
                hi = min(hi, membrane.contour_length / 1.02)
        else:
            lo, hi = -math.inf, math.inf
        out.append(Parameter(name, section, start, log, lo, hi))
    return out


def apply_parameters(parameters: list[Parameter], values, membrane: MembraneParameters,
                     electrical: ElectricalParameters):
    """(membrane, electrical) with the fitted `values` (SI) of `parameters` substituted."""
    from .mechanics.constitutive import small_strain_moduli

    m = {p.name: v for p, v in zip(parameters, values) if p.section == "membrane"}
    e = {p.name: v for p, v in zip(parameters, values) if p.section == "electrical"}
    membrane = dataclasses.replace(membrane, **m)
    for p, v in zip(parameters, values):
        if p.section == "shear":  # µ0 ∝ 1/p exactly (module docstring)
            mu = small_strain_moduli(membrane)["shear_modulus"]
            membrane = dataclasses.replace(membrane,
                                           persistence_length=membrane.persistence_length * mu / v)
    return membrane, dataclasses.replace(electrical, **e)


# ------------------------------------------------------------------------- tweezers sensitivities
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


def _material_directions(parameters, fitted, membrane, electrical, step=1e-5):
    """dz/dϑ_j (n_par, N_MATERIAL), ϑ the fitted variables, by central differences of the closed-form
    material constants (:func:`~rbc_ngs.mechanics.model.material_vector`)."""
    from .mechanics.model import material_vector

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


class TweezersForward:
    """Diameters at the measured forces as a function of the fitted variables
    (:meth:`predict`), and their Jacobian by sensitivities (:meth:`jacobian`, from the load path
    of the last prediction). `settings`: the experiment's
    :class:`~rbc_ngs.experiments.tweezers.Settings` (its membrane is the start); the membrane mesh
    is built once."""

    jacobian_method = "sensitivities (implicit function theorem at each measured force)"

    def __init__(self, measurement: Measurement, parameters, settings):
        from .experiments import tweezers
        from .geometry import cell_surface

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
        self.solves = 0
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
        fitted = np.array(fitted, dtype=float)
        if self._last is None or not np.array_equal(self._last[0], fitted):
            self.predict(fitted)
        _, solution, states, _ = self._last
        dz = _material_directions(self.parameters, fitted, self.membrane, self.electrical)
        X = self.surface.vertices
        J = np.empty((len(states), len(self.which), len(self.parameters)))
        for row, state in enumerate(states):
            du = equilibrium_sensitivities(solution.model, solution.constraints, state.u, dz)
            J[row] = diameter_derivatives(X + state.u, du, self.axes).T
        return J.transpose(1, 0, 2).reshape(-1, len(self.parameters))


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
        fitted = np.array(fitted, dtype=float)
        if self._last is None or not np.array_equal(self._last[0], fitted):
            self.predict(fitted)
        columns = [self._run(fitted + h)[2] for h in self.step * np.eye(fitted.size)]
        return (np.array(columns).T - self._last[3][:, None]) / self.step
# ---------------------------------------------------------------------------- derived quantities
#: Membrane thickness d (m) of the reported relative permittivity ε_mem = C d/ε₀: the paper
#: gives C only (Table 1, 1 µF/cm²); 4.5 nm is the hydrophobic core of a phospholipid bilayer.
MEMBRANE_THICKNESS = 4.5e-9


def membrane_permittivity(capacitance, thickness: float = MEMBRANE_THICKNESS):
    """The membrane's relative permittivity ε_mem = C d/ε₀ from its capacitance per unit area C
    (F/m²) and thickness d (m): §2.1 takes C as the bilayer's permittivity divided by its
    thickness, C = ε₀ ε_mem/d (a parallel-plate capacitor). Linear in C, so an interval of C
    maps to one of ε_mem (and a standard error scales) by the same factor d/ε₀."""
    from .params import VACUUM_PERMITTIVITY

    if not thickness > 0:
        raise ValueError(f"thickness must be > 0 m, got {thickness!r}")
    return np.asarray(capacitance, dtype=float) * thickness / VACUUM_PERMITTIVITY


def _permittivity_report(stats: dict, thickness: float = MEMBRANE_THICKNESS) -> dict | None:
    """ε_mem (:func:`membrane_permittivity`) of a fitted membrane_capacitance with its standard
    error and 95 % interval propagated (exactly: ε_mem ∝ C); None if C is not fitted."""
    name = "membrane_capacitance"
    if name not in stats["estimates"]:
        return None
    se, ci = stats["standard_errors"][name], stats["intervals"][name]
    return {"thickness_m": thickness,
            "value": float(membrane_permittivity(stats["estimates"][name], thickness)),
            "standard_error": None if se is None else float(membrane_permittivity(se, thickness)),
            "confidence_interval_95": None if ci is None else
            membrane_permittivity(ci, thickness).tolist()}


# ------------------------------------------------------------------------------------------- fit
#: The optimiser's tolerances, on dimensionless residuals and log variables (module docstring).
TOLERANCES = {"ftol": 1e-10, "xtol": 1e-10, "gtol": 1e-10}
#: A singular value of the column-equilibrated whitened Jacobian below RANK_RTOL × the largest
#: counts as zero (JᵀJ's condition number above 1e12: the parameters are not identifiable).
RANK_RTOL = 1e-6
#: The fit stops where the Gauss–Newton step left is below this many standard errors of every
#: parameter (module docstring).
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


@dataclasses.dataclass(frozen=True)
class FitResult:
    """A finished fit: `data`, every reported number (SI, JSON-ready; the JSON of
    ``rbc-ngs fit --json``), as an experiment's :class:`~rbc_ngs.registry.Reported` result."""

    data: dict

    def to_dict(self) -> dict:
        """Every reported number of the fit (module docstring of :mod:`rbc_ngs.inverse`)."""
        return self.data


class Whitened:
    """The residuals r = L⁻¹ (d(ϑ) − d_measured) of the observations' covariance C = L Lᵀ
    (:meth:`Measurement.covariance`), so that χ² = rᵀr = (d − d_m)ᵀ C⁻¹ (d − d_m) counts the
    reference row's shared error once; dimensionless (in σ, or in the data scale S)."""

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


def _quantile(dof: int | None) -> float:
    from scipy import stats

    return float(stats.norm.ppf(0.975) if dof is None else stats.t.ppf(0.975, dof))


def fit(forward, measurement: Measurement, parameters: list[Parameter], *, profile: bool = True,
        max_nfev: int = 40) -> FitResult:
    """Generalised least squares of `forward` (``predict(ϑ)``, ``jacobian(ϑ)`` at the last
    prediction's point, ``jacobian_method``: how it is computed, reported, and one that starts
    with "finite differences" adds the step test, ``solves``) against `measurement` for
    `parameters`: the optimiser
    (:func:`_optimise`), the linearised statistics (:func:`_statistics`), the report
    (:func:`_report`) and, for one parameter, the misfit profile."""
    from .config import plain

    t0 = time.perf_counter()
    check_observations(measurement.observations.size, len(parameters))
    whitened = Whitened(measurement)
    sigma_given = measurement.sigma is not None
    step_test = forward.jacobian_method.startswith("finite differences")
    sol, pred, bounds = _optimise(forward, whitened, parameters, max_nfev, step_test,
                                  sigma_given)
    r = whitened.residuals(pred)
    stats = _statistics(parameters, sol.x, r, sol.jac, sigma_given)
    result = _report(forward, measurement, parameters, sol, stats, pred, r)
    if profile and len(parameters) == 1 and stats["se_fitted"] is not None:
        grid = sol.x[0] + np.linspace(-3.0, 3.0, PROFILE_POINTS) * stats["se_fitted"][0]
        grid = np.clip(grid, *(b[0] for b in bounds))
        chi2 = [float(np.sum(whitened.residuals(forward.predict(np.array([g]))) ** 2))
                for g in grid]
        result["misfit_profile"] = {"parameter": parameters[0].name,
                                    "values": [parameters[0].from_fitted(g) for g in grid],
                                    "chi2": chi2}
    result["forward_solves"] = forward.solves
    result["forward_runs_from_cache"] = getattr(forward, "cached", 0)
    result["wall_time_s"] = time.perf_counter() - t0
    return FitResult(plain(result))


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


def _statistics(parameters, x, r, Jw, sigma_given: bool) -> dict:
    """Gauss–Newton uncertainty at the optimum `x` (module docstring) from the SVD of the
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


def _report(forward, measurement: Measurement, parameters, sol, stats: dict, pred, r) -> dict:
    """The result dictionary of a fit (module docstring), without the misfit profile."""
    from .mechanics.constitutive import small_strain_moduli

    est, corr = stats["estimates"], stats["correlation"]
    membrane, electrical = apply_parameters(parameters, list(est.values()), forward.membrane,
                                            forward.electrical)
    moduli = small_strain_moduli(membrane)
    given = measurement.sigma is not None
    result = {
        "experiment": measurement.experiment,
        "parameters": [dataclasses.asdict(p) for p in parameters],
        "estimates": est, "standard_errors": stats["standard_errors"],
        "confidence_intervals_95": stats["intervals"],
        "correlation": None if corr is None else
        {p.name: {q.name: float(corr[i, j]) for j, q in enumerate(parameters)}
         for i, p in enumerate(parameters)},
        "correlation_variables": ["log " + p.name if p.log else p.name for p in parameters],
        "at_bound": {p.name: "lower" if a < 0 else "upper"
                     for p, a in zip(parameters, sol.active_mask) if a != 0},
        "rank": stats["rank"], "rank_deficient": stats["rank"] < len(parameters),
        "condition_number": stats["condition_number"], "null_space": stats["null_space"],
        "small_strain_moduli": {key: moduli[key] for key in ("shear_modulus", "area_modulus",
                                                            "young_modulus", "poisson_ratio")},
        "membrane": dataclasses.asdict(membrane),
        "residual_norm": float(np.linalg.norm(r)), "chi2": stats["chi2"],
        "degrees_of_freedom": stats["dof"], "reduced_chi2": stats["reduced_chi2"],
        "p_value": stats["p_value"],
        "sigma_from": "data" if given else "residual variance",
        "residual_scale_m": None if given else measurement.scale,
        "sigma_estimate_m": None if given else measurement.scale * stats["sigma_scale"],
        "converged": converged(sol), "convergence": _convergence(sol, stats, parameters),
        "jacobian": forward.jacobian_method,
        "data": {"load": measurement.load, "timed": measurement.timed,
                 "reference": measurement.reference,
                 "reference_sigma": measurement.reference_sigma,
                 "observations": measurement.observations,
                 "sigma": np.concatenate([measurement.sigma[n] for n in measurement.diameters])
                 if given else None, "names": list(measurement.diameters)},
        "prediction": pred, "residuals": r,
    }
    if measurement.experiment == "electrodeform":
        result["electrical"] = dataclasses.asdict(electrical)
        result["membrane_permittivity"] = _permittivity_report(stats)
    return result


# ------------------------------------------------------------------------------ electrodeform
class ElectrodeformForward:
    """Diameters of the electro-deformation experiment at the measured voltages (one coupled run
    per measured frequency, to that frequency's largest voltage, whose schedule stops at every
    measured voltage: ``stops``, :func:`rbc_ngs.config.run`), their Jacobian by forward
    differences of step `step` in the fitted variables (only at the optimiser's accepted points),
    the runs mapped on a dask.distributed `client` when given (as the study engine's tasks,
    :func:`rbc_ngs.study.run_point`). The fixed-point `tolerance` defaults to 1e-6 so that the
    differences are not swamped by the iteration error. `cache`: a folder where each finished run
    is kept (``<identity>.json``, :meth:`_key`) and found again, so that a fit stopped by an
    interrupt or a crash and run again with the same cache replays the runs it had done (the
    optimiser is deterministic) instead of repeating them; runs of another package version are
    not used. `progress`: a line on stderr per finished run."""

    jacobian_method = "finite differences (forward, n_params runs per frequency, accepted points)"

    def __init__(self, measurement: Measurement, parameters, membrane, electrical, base: dict,
                 client=None, step=1e-3, cache=None, progress: bool = False):
        self.measurement = measurement
        self.parameters = parameters
        self.membrane, self.electrical = membrane, electrical
        self.base = dict(base)
        self.base.setdefault("tolerance", 1e-6)
        self.base.setdefault("max_iterations", 40)
        self.frequencies = (np.unique(measurement.frequency) if measurement.frequency is not None
                            else np.array([self.electrical.frequency]))
        self.rows = [np.ones(measurement.load.size, bool) if measurement.frequency is None
                     else measurement.frequency == f for f in self.frequencies]
        self.client = client
        self.step = float(step)
        self.cache = None if cache is None else Path(cache)
        self.progress = progress
        self.solves = self.cached = 0   # runs made, runs found in the cache
        self._last = None   # (fitted, prediction)

    def _config(self, fitted, frequency) -> dict:
        values = [p.from_fitted(v) for p, v in zip(self.parameters, fitted)]
        membrane, electrical = apply_parameters(self.parameters, values, self.membrane,
                                                self.electrical)
        electrical = dataclasses.replace(electrical, frequency=float(frequency))
        return dict(self.base, membrane=dataclasses.asdict(membrane),
                    electrical=dataclasses.asdict(electrical))

    def runs(self, fitted) -> list[tuple[dict, np.ndarray]]:
        """(configuration, stops) of the coupled run of each measured frequency at `fitted`: to
        that frequency's largest measured voltage, stopping at each measured one."""
        return [(dict(self._config(fitted, f), voltage_max=float(self._stops(k).max())),
                 self._stops(k)) for k, f in enumerate(self.frequencies)]

    def _stops(self, k: int) -> np.ndarray:
        """The measured voltages at the `k`-th frequency."""
        return self.measurement.load[self.rows[k]]

    def _predict(self, results) -> np.ndarray:
        """The diameters of the converged steps at the measured voltages (minus the reference)."""
        m = self.measurement
        out = {n: np.empty(m.load.size) for n in m.diameters}
        for k, result in enumerate(results):
            voltages = np.array([s["voltage_V"] for s in result["steps"]])
            at = [np.flatnonzero(np.isclose(voltages, v, rtol=1e-12, atol=0.0)) for v in
                  self._stops(k)]
            if any(len(i) == 0 for i in at):
                raise RuntimeError(f"electrodeform forward run at {self.frequencies[k]:g} Hz has "
                                   "no step at a measured voltage")
            for n in m.diameters:
                ref = result["reference_diameters_m"][DIAMETERS.index(n)] if m.reference else 0.0
                out[n][self.rows[k]] = [result["steps"][i[-1]][f"{n}_m"] - ref for i in at]
        return np.concatenate([out[n] for n in m.diameters])

    def _evaluate(self, points) -> list[np.ndarray]:
        """The predicted observations at each of the fitted points `points` (one coupled run per
        point and frequency: from the cache, else run)."""
        configs, stops = zip(*(run for p in points for run in self.runs(p)))
        keys = [self._key(c, v) for c, v in zip(configs, stops)]
        results = [self._cached(k) for k in keys]
        todo = [i for i, r in enumerate(results) if r is None]
        self.cached += len(results) - len(todo)
        for done, (i, result) in enumerate(self._run_each(todo, configs, stops), start=1):
            results[i] = {"reference_diameters_m": result["reference_diameters_m"],
                          "steps": result["steps"]}
            self.solves += 1
            if self.cache is not None:
                from .io import write_json

                write_json(self.cache / f"{keys[i]}.json", {
                    "version": __version__, "config": configs[i], "stops": stops[i],
                    "result": results[i]})
            if self.progress:
                frequency = self.frequencies[i % len(self.frequencies)]
                print(f"fit: forward run {done}/{len(todo)} of this evaluation done ({frequency:.4g}"
                      f" Hz; {self.solves} run, {self.cached} from the cache in all)",
                      file=sys.stderr, flush=True)
        nf = len(self.frequencies)
        return [self._predict(results[i * nf:(i + 1) * nf]) for i in range(len(points))]

    def _run_each(self, todo, configs, stops):
        """(index, result) of the coupled runs `todo` (indices into `configs`, `stops`) as they
        finish: mapped on the client when given (the study engine's tasks), else one by one."""
        from . import config

        if self.client is None:
            for i in todo:
                yield i, config.run("electrodeform", configs[i], stops=stops[i])
            return
        from distributed import as_completed

        from .study import run_point

        futures = {self.client.submit(run_point, "electrodeform", configs[i], stops[i],
                                      pure=False): i for i in todo}
        for future in as_completed(futures):
            record = future.result()
            if record["status"] != "ok":
                raise RuntimeError(f"electrodeform forward run failed: {record['error']}")
            yield futures[future], record["result"]

    @staticmethod
    def _key(config: dict, stops) -> str:
        """A run's identity: that of its settings (:func:`rbc_ngs.study.point_hash`) and stops."""
        from .config import identity
        from .study import point_hash

        return identity(point_hash("electrodeform", config), [float(v) for v in stops])

    def _cached(self, key: str) -> dict | None:
        """The cached result of the run `key`, or None (no cache, not there, unreadable or of
        another package version)."""
        if self.cache is None:
            return None
        try:
            record = json.loads((self.cache / f"{key}.json").read_text())
        except (OSError, json.JSONDecodeError):
            return None
        return record["result"] if record.get("version") == __version__ else None

    def predict(self, fitted) -> np.ndarray:
        """The predicted observations at the fitted variables `fitted`."""
        fitted = np.array(fitted, dtype=float)
        self._last = (fitted, self._evaluate([fitted])[0])
        return self._last[1]

    def jacobian(self, fitted) -> np.ndarray:
        """Forward differences (n_obs, n_par) from the prediction at `fitted` (that of the last
        :meth:`predict`, else a new one): n_par more coupled runs per frequency."""
        fitted = np.array(fitted, dtype=float)
        if self._last is None or not np.array_equal(self._last[0], fitted):
            self.predict(fitted)
        steps = self.step * np.eye(fitted.size)
        preds = self._evaluate([fitted + h for h in steps])
        return (np.array(preds).T - self._last[1][:, None]) / self.step


# ------------------------------------------------------------------------------------ CLI, output
def run_fit(experiment: str, data, parameters, *, bounds: dict | None = None,
            config: dict | None = None, client=None, profile: bool = True, cache=None,
            progress: bool = False) -> FitResult:
    """Fit `parameters` (names) of `experiment` to the CSV `data`. `config`: the experiment's
    configuration (:mod:`rbc_ngs.config`; ``force_max`` defaults to the largest measured force);
    `client`, `cache`, `progress`: the electrodeform forward runs' dask.distributed client, cache
    folder and progress lines (:class:`ElectrodeformForward`). n ≤ k is refused before any
    forward run."""
    from . import config as configuration

    measurement = read_data(data, experiment)
    base = configuration.normalise(dict(config or {}), experiment)
    if experiment == "tweezers" and not measurement.timed:
        base.setdefault("force_max", float(measurement.load.max()))
    settings = configuration.make_settings(experiment, base)
    check_time_series(measurement, settings, parameters)
    electrical = getattr(settings, "electrical", None) or ElectricalParameters()
    pars = make_parameters(experiment, parameters, settings.membrane, electrical, bounds)
    check_observations(measurement.observations.size, len(pars))
    if measurement.timed:
        forward = RecoveryForward(measurement, pars, settings)
    elif experiment == "tweezers":
        forward = TweezersForward(measurement, pars, settings)
    else:
        forward = ElectrodeformForward(measurement, pars, settings.membrane, electrical, base,
                                       client, cache=cache, progress=progress)
    result = fit(forward, measurement, pars, profile=profile)
    return FitResult(result.data | {"inputs": configuration.plain({
        "data": str(data), "parameters": list(parameters), "bounds": bounds or {},
        "config": base})})


def check_time_series(measurement: Measurement, settings, names) -> None:
    """ValueError (one line) unless data and loading agree: a viscosity (:data:`VISCOSITIES`)
    only from a time series, started from a value > 0 (it is fitted in log); a time series only
    with a time-dependent ``[loading]`` whose duration covers the measured times."""
    loading = getattr(settings, "loading", None)
    if not measurement.timed:
        for name in VISCOSITIES:
            if name in names:
                raise ValueError(f"parameters: {name} acts only in time and static data carry "
                                 f"none: fit it to a recovery curve (a {TIME_COLUMN} column, "
                                 "with a time-dependent loading, e.g. --set loading.kind=step)")
        return
    if loading is None or not loading.time_dependent:
        raise ValueError(f"data: a {TIME_COLUMN} column needs a time-dependent loading (e.g. "
                         "--set loading.kind=step loading.hold_s=… loading.release_s=…); the "
                         "loading is static")
    if measurement.load.max() > loading.duration * (1 + 1e-12):
        raise ValueError(f"data: {TIME_COLUMN} up to {measurement.load.max():g} s, after the "
                         f"loading's end at {loading.duration:g} s")
    for name in VISCOSITIES:
        if name in names and not getattr(settings.membrane, name) > 0:
            raise ValueError(f"parameters: {name} is fitted in log from its start: give one > 0 "
                             f"(e.g. --set membrane.{name}=5e-7)")


def _parse_bounds(items) -> dict:
    out = {}
    for item in items or []:
        try:
            name, rng = item.split("=", 1)
            lo, hi = (float(v) for v in rng.split(":"))
        except ValueError:
            raise ValueError(f"bounds: {item!r} must read NAME=LO:HI (SI numbers)") from None
        out[name.strip()] = (lo, hi)
    return out


def add_arguments(parser) -> None:
    parser.add_argument("experiment", choices=EXPERIMENTS, help="the experiment that made the data")
    parser.add_argument("--data", required=True, metavar="FILE.csv", help="measured diameters")
    parser.add_argument("--parameters", required=True, nargs="+", metavar="NAME",
                        help="parameters to fit (MembraneParameters fields, shear_modulus; "
                             "electrodeform also ElectricalParameters fields)")
    parser.add_argument("--bounds", nargs="+", metavar="NAME=LO:HI",
                        help="bounds of fitted parameters, SI")
    parser.add_argument("--resolution", help="mesh resolution of the experiment")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="electrodeform: run the forward runs on N local worker processes "
                             "(default 1: in this process)")
    parser.add_argument("--cache", metavar="DIR",
                        help="electrodeform: keep every forward run in DIR and reuse the ones "
                             "there (a stopped fit run again with the same DIR resumes)")


def run(args) -> dict:
    """``rbc-ngs fit``: `args` as parsed by the CLI (--config and --set give the experiment's
    configuration, flags not given are absent); the result's :meth:`FitResult.to_dict`."""
    from . import config as configuration

    flags = {"resolution": args.resolution} if getattr(args, "resolution", None) else {}
    config = configuration.layered(args.experiment, file=getattr(args, "config", None),
                                   flags=flags, sets=getattr(args, "set", None) or ())
    workers, cache = getattr(args, "workers", None), getattr(args, "cache", None)
    if args.experiment != "electrodeform" and (workers is not None or cache is not None):
        raise ValueError("--workers and --cache are options of electrodeform fits")
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be ≥ 1, not {workers}")
    options = dict(bounds=_parse_bounds(getattr(args, "bounds", None)), config=config,
                   cache=cache, progress=True)
    with contextlib.ExitStack() as stack:
        if workers is not None and workers > 1:
            from distributed import Client

            from .study import local_cluster

            options["client"] = stack.enter_context(Client(stack.enter_context(
                local_cluster(workers, 1))))
        result = run_fit(args.experiment, args.data, args.parameters, **options).to_dict()
    if getattr(args, "out", None):
        write_outputs(result, args.out)
    return result


def write_outputs(result: dict, out) -> None:
    """``fit.png`` (data with error bars against the fit, residuals, misfit profile) and
    ``fit.csv`` (load or time, observation, prediction, σ of the row, residual per fitted number and
    the whitened residual whose squares sum to χ²)."""
    from .io import write_csv
    from .plot import plot_fit

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    d = result["data"]
    n = len(d["load"])
    observed, predicted = np.asarray(d["observations"]), np.asarray(result["prediction"])
    write_csv(out / "fit.csv", {
        "diameter": np.repeat(np.arange(len(d["names"])), n),
        TIME_COLUMN if d["timed"] else "load": np.tile(d["load"], len(d["names"])),
        "observed_m": observed, "predicted_m": predicted,
        "sigma_m": d["sigma"] if d["sigma"] is not None else np.full(len(observed), np.nan),
        "residual_m": predicted - observed, "whitened_residual": result["residuals"]})
    plot_fit(result, out / "fit.png")


def _flags(result: dict) -> list[str]:
    """The summary's warnings: parameters at a bound, a rank-deficient JᵀJ, no convergence."""
    lines = [f"  WARNING: {name} is at its {side} bound (the linearised interval assumes an "
             "interior optimum)" for name, side in result["at_bound"].items()]
    if result["rank_deficient"]:
        lines.append(f"  WARNING: JᵀJ is rank-deficient (rank {result['rank']} of "
                     f"{len(result['estimates'])}, condition {result['condition_number']}): the "
                     "parameters are not identifiable from these data; no standard errors; "
                     f"null-space direction(s) in the fitted variables: {result['null_space']}")
    if not result["converged"]:
        lines.append("  WARNING: not converged")
    return lines


def summary(result: dict) -> str:
    c = result["convergence"]
    fit_quality = (f"χ² {result['chi2']:.4g} for {result['degrees_of_freedom']} dof, reduced "
                   f"{result['reduced_chi2']:.3g}, p = {result['p_value']:.3g} (σ from the data)"
                   if result["p_value"] is not None else
                   f"σ from the residual variance: {result['sigma_estimate_m']:.3g} m "
                   f"({result['degrees_of_freedom']} dof; residuals in the data scale "
                   f"S = {result['residual_scale_m']:.3g} m)")
    step = c["gauss_newton_step_in_se"]
    lines = [f"fit ({result['experiment']}): {result['forward_solves']} forward solves, "
             f"Jacobian by {result['jacobian']}, {result['wall_time_s']:.1f} s; {fit_quality}",
             f"  stopped by {c['criterion']} ({c['nfev']} evaluations, {c['njev']} Jacobians, "
             f"optimality {c['optimality']:.2e}"
             + ("" if step is None else f", Gauss–Newton step left {step:.1e} se") + ")",
             "  parameter                 estimate    std. error   95 % interval"]
    for name, value in result["estimates"].items():
        se, ci = result["standard_errors"][name], result["confidence_intervals_95"][name]
        lines.append(f"  {name:24s} {value:11.4e} " + ("        n/a   n/a" if se is None else
                     f"{se:11.3e}   [{ci[0]:.4e}, {ci[1]:.4e}]"))
    m = result["small_strain_moduli"]
    lines.append(f"  small-strain moduli: µ0 {m['shear_modulus'] * 1e6:.3f} µN/m, K "
                 f"{m['area_modulus'] * 1e6:.2f} µN/m, E {m['young_modulus'] * 1e6:.2f} µN/m, "
                 f"ν {m['poisson_ratio']:.4f}")
    eps = result.get("membrane_permittivity")
    if eps:
        lines.append(f"  membrane relative permittivity ε_mem = C d/ε₀ (d = "
                     f"{eps['thickness_m'] * 1e9:g} nm): {eps['value']:.4g}" +
                     ("" if eps["standard_error"] is None else
                      f" ± {eps['standard_error']:.2g}, 95 % [{eps['confidence_interval_95'][0]:.4g}, "
                      f"{eps['confidence_interval_95'][1]:.4g}]"))
    names = list(result["estimates"])
    if len(names) > 1 and result["correlation"] is not None:
        lines.append("  correlation: " + ", ".join(
            f"{a}/{b} {result['correlation'][a][b]:+.3f}" for i, a in enumerate(names)
            for b in names[i + 1:]))
    return "\n".join(lines + _flags(result))
