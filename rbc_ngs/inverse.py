"""Membrane and electric parameters from measured deformation, with uncertainty: ``rbc-ngs fit``.

Weighted nonlinear least squares (``scipy.optimize.least_squares``, trust-region reflective with
bounds) of the diameters predicted by an experiment against measured ones::

    min_θ  ½ Σ_i r_i²,   r_i = (d_i(θ) − d_i^measured) / σ_i

over the fitted parameters θ (positive ones in log space). A data row at zero load is the reference:
it is not fitted (the model's reference cell does not depend on the parameters) and both the model
and the data enter as changes from their reference, d_i = D_i − D_ref, which removes the offset
between the model's and the measured cell size (for Mills (2004) 7.82 vs 7.74 µm).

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
consistent tangent of the electric load, so forward differences, 1 + n_params forward runs, run in
parallel with ``client.map`` when a dask.distributed client is given.

Uncertainty (linearised, Gauss–Newton). With J the Jacobian of r in the fitted (log) variables
ϑ, Cov(ϑ) = s² (JᵀJ)⁻¹, s² = 1 when the data carry σ and s² = ‖r‖²/(n − k) (σ = 1 m) when they
do not. Standard errors of θ by the delta method (θ·se(log θ) for log parameters); 95 % intervals
ϑ̂ ± z se(ϑ) mapped back (asymmetric for log parameters), z the normal quantile (Student's t with
n − k degrees of freedom when s² is estimated); correlations of ϑ. One-parameter fits also get the
profile of the misfit Σ r² over ϑ̂ ± 3 se.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from .geometry import diameters
from .params import ElectricalParameters, MembraneParameters

#: The load column of the data of each experiment a fit reads, and its scale to SI.
LOAD_COLUMN = {"tweezers": ("force_pN", 1e-12), "electrodeform": ("voltage_V", 1.0)}
EXPERIMENTS = tuple(LOAD_COLUMN)  # the registered experiments a fit can read data of
DIAMETERS = ("axial", "transverse")
PROFILE_POINTS = 9
_NOT_IDENTIFIABLE = {"gaussian_modulus": "it adds the constant 2π χ k_g to the energy of a closed "
                                         "membrane (Gauss–Bonnet) and no force"}


# ------------------------------------------------------------------------------------------ data
@dataclasses.dataclass(frozen=True)
class Measurement:
    """Measured diameters (m) at loads (N or V), SI; `sigma` None where the file gives no errors.

    `reference`: the diameters at zero load (None if the file has no such row); the other rows are
    the fitted ones.
    """

    experiment: str
    load: np.ndarray
    frequency: np.ndarray | None
    diameters: dict          # name -> (rows,) m, for the names of DIAMETERS present
    sigma: dict | None       # name -> (rows,) m, or None
    reference: dict | None   # name -> m

    @property
    def observations(self) -> np.ndarray:
        """The fitted numbers: each diameter (minus its reference) at every row, diameter-major."""
        return np.concatenate([self.diameters[n] - (self.reference[n] if self.reference else 0.0)
                               for n in self.diameters])

    @property
    def weights(self) -> np.ndarray:
        """1/σ of the observations (ones when the data carry no errors)."""
        if self.sigma is None:
            return np.ones(sum(len(d) for d in self.diameters.values()))
        return 1.0 / np.concatenate([self.sigma[n] for n in self.diameters])


def read_data(path, experiment: str) -> Measurement:
    """Read a CSV of measured diameters (module docstring of :mod:`rbc_ngs.inverse`; `#` lines are
    comments). Tweezers: ``force_pN``; electrodeform: ``voltage_V`` (and optional ``frequency_Hz``);
    both ``axial_um`` (required), ``transverse_um`` (optional) and per diameter either
    ``NAME_err_um`` (one standard deviation) or ``NAME_lo_um``/``NAME_hi_um`` (σ = half the bar).
    """
    if experiment not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {', '.join(EXPERIMENTS)}, got {experiment!r}")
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
    col = dict(zip(header, values.T))
    load_name, load_scale = LOAD_COLUMN[experiment]
    for required in (load_name, "axial_um"):
        if required not in col:
            raise ValueError(f"data: {path} has no column {required!r} (columns: {', '.join(header)})")
    load = col[load_name] * load_scale
    frequency = col["frequency_Hz"] if experiment == "electrodeform" and "frequency_Hz" in col else None
    points = load[:, None] if frequency is None else np.column_stack([frequency, load])
    if np.any(load < 0) or np.unique(points, axis=0).shape[0] != load.size:
        raise ValueError(f"data: {load_name} must be distinct values ≥ 0"
                         + ("" if frequency is None else " at each frequency_Hz"))
    names = [n for n in DIAMETERS if f"{n}_um" in col]
    diam, sigma = {}, {}
    for n in names:
        diam[n] = col[f"{n}_um"] * 1e-6
        if f"{n}_err_um" in col:
            sigma[n] = col[f"{n}_err_um"] * 1e-6
        elif f"{n}_lo_um" in col and f"{n}_hi_um" in col:
            sigma[n] = 0.5 * (col[f"{n}_hi_um"] - col[f"{n}_lo_um"]) * 1e-6
    if sigma and len(sigma) != len(names):
        raise ValueError(f"data: give errors for all of {', '.join(names)} or for none")
    if sigma and not all(np.all(s > 0) for s in sigma.values()):
        raise ValueError("data: every error (σ, or hi − lo) must be > 0")
    zero = load == 0.0
    reference = {n: float(diam[n][zero][0]) for n in names} if zero.any() else None
    keep = ~zero
    if not keep.any():
        raise ValueError(f"data: {path} has no row with a {load_name} > 0")
    return Measurement(experiment, load[keep], None if frequency is None else frequency[keep],
                       {n: d[keep] for n, d in diam.items()},
                       {n: s[keep] for n, s in sigma.items()} if sigma else None, reference)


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
    """Diameters at the measured forces as a function of the fitted variables, and their Jacobian
    by sensitivities. `settings`: the experiment's :class:`~rbc_ngs.experiments.tweezers.Settings`
    (its membrane is the start); the membrane mesh is built once."""

    jacobian = "sensitivities (implicit function theorem at each measured force)"

    def __init__(self, measurement: Measurement, parameters, settings):
        from .experiments import tweezers
        from .geometry import cell_surface

        if settings.force_max < measurement.load.max() * (1 - 1e-12):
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
        self.solves = 0

    def __call__(self, fitted, jacobian=True):
        """(predicted observations, their Jacobian d/dϑ (n_obs, n_par) or None)."""
        values = [p.from_fitted(v) for p, v in zip(self.parameters, fitted)]
        membrane, _ = apply_parameters(self.parameters, values, self.membrane, self.electrical)
        solution = self.tw.simulate(dataclasses.replace(self.settings, membrane=membrane),
                                    surface=self.surface, stops=self.measurement.load)
        self.solves += 1
        X = self.surface.vertices
        force = np.array([s.load_factor for s in solution.path.steps]) * self.settings.force_max
        index = [int(np.argmin(np.abs(force - f))) for f in self.measurement.load]
        axes = {"axial": (1.0, 0.0, 0.0), "transverse": (0.0, 1.0, 0.0)}
        names = list(self.measurement.diameters)
        E = np.array([axes[n] for n in names])
        which = [DIAMETERS.index(n) for n in names]

        def measured_diameters(x):  # the stretch axis x, the symmetry axis z (Fig. 5)
            return np.asarray(diameters(x, (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)))[which]

        pred = np.array([measured_diameters(X + solution.path.steps[k].u) for k in index])
        if self.measurement.reference:
            pred = pred - measured_diameters(X)
        J = None
        if jacobian:
            dz = _material_directions(self.parameters, fitted, self.membrane, self.electrical)
            J = np.empty((len(index), len(names), len(self.parameters)))
            for row, k in enumerate(index):
                u = solution.path.steps[k].u
                du = equilibrium_sensitivities(solution.model, solution.constraints, u, dz)
                J[row] = diameter_derivatives(X + u, du, E).T
            J = J.transpose(1, 0, 2).reshape(-1, len(self.parameters))
        return pred.T.ravel(), J


# ------------------------------------------------------------------------------------------- fit
def _quantile(dof: int | None) -> float:
    from scipy import stats

    return float(stats.norm.ppf(0.975) if dof is None else stats.t.ppf(0.975, dof))


def fit(forward, measurement: Measurement, parameters: list[Parameter], *, profile: bool = True,
        max_nfev: int = 40) -> dict:
    """Weighted least squares of `forward` (callable ϑ, jacobian -> (prediction, J)) against
    `measurement` for `parameters`; returns the result dictionary of :mod:`rbc_ngs.inverse`:
    the optimiser (:func:`_optimise`), the linearised statistics (:func:`_statistics`) and the
    report (:func:`_report`)."""
    t0 = time.perf_counter()
    obs, w = measurement.observations, measurement.weights
    cache = {}

    def evaluate(x, jac):
        key = tuple(np.asarray(x, dtype=float))
        if key not in cache or (jac and cache[key][1] is None):
            cache.clear()
            cache[key] = forward(np.asarray(x, dtype=float), jac)
        return cache[key]

    sol, bounds = _optimise(evaluate, parameters, obs, w, max_nfev)
    pred, J = evaluate(sol.x, True)
    r = (pred - obs) * w
    stats = _statistics(parameters, sol.x, r, J * w[:, None], measurement.sigma is not None)
    result = _report(forward, measurement, parameters, sol, stats, pred, r)
    if profile and len(parameters) == 1:
        grid = sol.x[0] + np.linspace(-3.0, 3.0, PROFILE_POINTS) * stats["se_fitted"][0]
        grid = np.clip(grid, *(b[0] for b in bounds))
        chi2 = [float(np.sum(((forward(np.array([g]), False)[0] - obs) * w) ** 2)) for g in grid]
        result["misfit_profile"] = {"parameter": parameters[0].name,
                                    "values": [parameters[0].from_fitted(g) for g in grid],
                                    "chi2": chi2}
    result["forward_solves"] = forward.solves
    result["wall_time_s"] = time.perf_counter() - t0
    return result


def _optimise(evaluate, parameters, obs, w, max_nfev):
    """``scipy.optimize.least_squares`` (trust-region reflective, bounds) of the weighted
    residuals in the fitted variables; returns (its solution, (lower, upper) bounds)."""
    from scipy.optimize import least_squares

    x0 = np.array([p.to_fitted(p.start) for p in parameters])
    lb = np.array([p.to_fitted(p.lower) if p.log else p.lower for p in parameters])
    ub = np.array([p.to_fitted(p.upper) if p.log else p.upper for p in parameters])
    sol = least_squares(lambda x: (evaluate(x, True)[0] - obs) * w,
                        x0, jac=lambda x: evaluate(x, True)[1] * w[:, None], bounds=(lb, ub),
                        method="trf", ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=max_nfev)
    return sol, (lb, ub)


def _statistics(parameters, x, r, Jw, sigma_given: bool) -> dict:
    """Gauss–Newton uncertainty at the optimum `x` (module docstring): covariance, standard errors
    in the fitted and the physical variables, 95 % intervals, correlations."""
    dof = r.size - len(parameters)
    s2 = 1.0 if sigma_given else float(r @ r) / max(dof, 1)
    cov = s2 * np.linalg.pinv(Jw.T @ Jw)
    se_fitted = np.sqrt(np.diag(cov))
    z = _quantile(None if sigma_given else max(dof, 1))
    est = {p.name: p.from_fitted(v) for p, v in zip(parameters, x)}
    return {"dof": dof, "se_fitted": se_fitted, "estimates": est,
            "standard_errors": {p.name: (est[p.name] * s if p.log else s)
                                for p, s in zip(parameters, se_fitted)},
            "intervals": {p.name: sorted([p.from_fitted(v - z * s), p.from_fitted(v + z * s)])
                          for p, v, s in zip(parameters, x, se_fitted)},
            "correlation": cov / np.outer(se_fitted, se_fitted)}


def _report(forward, measurement: Measurement, parameters, sol, stats: dict, pred, r) -> dict:
    """The result dictionary of a fit (module docstring), without the misfit profile."""
    from .mechanics.constitutive import small_strain_moduli

    est, corr, w = stats["estimates"], stats["correlation"], measurement.weights
    membrane, electrical = apply_parameters(parameters, list(est.values()), forward.membrane,
                                            forward.electrical)
    moduli = small_strain_moduli(membrane)
    result = {
        "experiment": measurement.experiment,
        "parameters": [dataclasses.asdict(p) for p in parameters],
        "estimates": est, "standard_errors": stats["standard_errors"],
        "confidence_intervals_95": stats["intervals"],
        "correlation": {p.name: {q.name: float(corr[i, j]) for j, q in enumerate(parameters)}
                        for i, p in enumerate(parameters)},
        "correlation_variables": ["log " + p.name if p.log else p.name for p in parameters],
        "small_strain_moduli": {key: moduli[key] for key in ("shear_modulus", "area_modulus",
                                                            "young_modulus", "poisson_ratio")},
        "membrane": dataclasses.asdict(membrane),
        "residual_norm": float(np.linalg.norm(r)),
        "chi2": float(r @ r), "degrees_of_freedom": stats["dof"],
        "sigma_from": "data" if measurement.sigma is not None else "residual variance",
        "converged": bool(sol.status > 0), "message": sol.message,
        "iterations": int(sol.nfev), "optimality": float(sol.optimality),
        "jacobian": forward.jacobian,
        "data": {"load": measurement.load, "reference": measurement.reference,
                 "observations": measurement.observations,
                 "sigma": 1.0 / w if measurement.sigma is not None else None,
                 "names": list(measurement.diameters)},
        "prediction": pred, "residuals": r,
    }
    if measurement.experiment == "electrodeform":
        result["electrical"] = dataclasses.asdict(electrical)
    return result


# ------------------------------------------------------------------------------ electrodeform
class ElectrodeformForward:
    """Diameters of the electro-deformation experiment at the measured voltages (one coupled run
    per measured frequency, to that frequency's largest voltage, whose schedule stops at every
    measured voltage: ``stops``, :func:`rbc_ngs.config.run`), their Jacobian by forward
    differences of step `step` in the fitted variables, the 1 + n_params runs mapped on a
    dask.distributed `client` when given (as the study engine's tasks,
    :func:`rbc_ngs.study.run_point`). The fixed-point `tolerance` defaults to 1e-6 so that the
    differences are not swamped by the iteration error."""

    jacobian = "finite differences (forward, 1 + n_params coupled runs per evaluation)"

    def __init__(self, measurement: Measurement, parameters, membrane, electrical, base: dict,
                 client=None, step=1e-3):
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
        self.solves = 0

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

    def __call__(self, fitted, jacobian=True):
        from . import config

        points = [np.asarray(fitted, dtype=float)]
        if jacobian:
            points += [points[0] + self.step * np.eye(len(points[0]))[j]
                       for j in range(len(points[0]))]
        configs, stops = zip(*(run for p in points for run in self.runs(p)))
        if self.client is not None:  # the study engine's task: one thread per worker
            from .study import run_point

            records = self.client.gather(self.client.map(
                run_point, ["electrodeform"] * len(configs), configs, stops, pure=False))
            failed = [r["error"] for r in records if r["status"] != "ok"]
            if failed:
                raise RuntimeError(f"electrodeform forward run failed: {failed[0]}")
            results = [r["result"] for r in records]
        else:
            results = [config.run("electrodeform", c, stops=v) for c, v in zip(configs, stops)]
        self.solves += len(configs)
        nf = len(self.frequencies)
        preds = [self._predict(results[i * nf:(i + 1) * nf]) for i in range(len(points))]
        J = (np.array(preds[1:]).T - preds[0][:, None]) / self.step if jacobian else None
        return preds[0], J


# ------------------------------------------------------------------------------------ CLI, output
def run_fit(experiment: str, data, parameters, *, bounds: dict | None = None,
            config: dict | None = None, client=None, profile: bool = True) -> dict:
    """Fit `parameters` (names) of `experiment` to the CSV `data`. `config`: the experiment's
    configuration (:mod:`rbc_ngs.config`; ``force_max`` defaults to the largest measured force);
    `client`: a dask.distributed client for the finite-difference runs of electrodeform. Returns
    the result dict (module docstring)."""
    from . import config as configuration

    measurement = read_data(data, experiment)
    base = configuration.normalise(dict(config or {}), experiment)
    if experiment == "tweezers":
        base.setdefault("force_max", float(measurement.load.max()))
    settings = configuration.make_settings(experiment, base)
    electrical = getattr(settings, "electrical", None) or ElectricalParameters()
    pars = make_parameters(experiment, parameters, settings.membrane, electrical, bounds)
    if experiment == "tweezers":
        forward = TweezersForward(measurement, pars, settings)
    else:
        forward = ElectrodeformForward(measurement, pars, settings.membrane, electrical, base, client)
    result = fit(forward, measurement, pars, profile=profile)
    result["inputs"] = {"data": str(data), "parameters": list(parameters), "bounds": bounds or {},
                        "config": base}
    return result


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


def run(args) -> dict:
    """``rbc-ngs fit``: `args` as parsed by the CLI (--config and --set give the experiment's
    configuration, flags not given are absent)."""
    from . import config as configuration

    flags = {"resolution": args.resolution} if getattr(args, "resolution", None) else {}
    config = configuration.layered(args.experiment, file=getattr(args, "config", None),
                                   flags=flags, sets=getattr(args, "set", None) or ())
    result = run_fit(args.experiment, args.data, args.parameters,
                     bounds=_parse_bounds(getattr(args, "bounds", None)), config=config)
    if getattr(args, "out", None):
        write_outputs(result, args.out)
    return result


def write_outputs(result: dict, out) -> None:
    """``fit.png`` (data with error bars against the fit, residuals, misfit profile) and
    ``fit.csv`` (load, observation, prediction, σ, residual per fitted number)."""
    from .io import plot_fit, write_csv

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    d = result["data"]
    n = len(d["load"])
    write_csv(out / "fit.csv", {
        "diameter": np.repeat(np.arange(len(d["names"])), n), "load": np.tile(d["load"], len(d["names"])),
        "observed_m": d["observations"], "predicted_m": result["prediction"],
        "sigma_m": d["sigma"] if d["sigma"] is not None else np.full(len(d["observations"]), np.nan),
        "weighted_residual": result["residuals"]})
    plot_fit(result, out / "fit.png")


def summary(result: dict) -> str:
    lines = [f"fit ({result['experiment']}): {result['forward_solves']} forward solves, "
             f"{result['iterations']} least-squares evaluations, Jacobian by {result['jacobian']}, "
             f"{result['wall_time_s']:.1f} s; |r| = {result['residual_norm']:.4g} "
             f"(χ² {result['chi2']:.4g}, {result['degrees_of_freedom']} dof, σ from "
             f"{result['sigma_from']})",
             "  parameter                 estimate    std. error   95 % interval"]
    for name, value in result["estimates"].items():
        lo, hi = result["confidence_intervals_95"][name]
        lines.append(f"  {name:24s} {value:11.4e} {result['standard_errors'][name]:11.3e}   "
                     f"[{lo:.4e}, {hi:.4e}]")
    m = result["small_strain_moduli"]
    lines.append(f"  small-strain moduli: µ0 {m['shear_modulus'] * 1e6:.3f} µN/m, K "
                 f"{m['area_modulus'] * 1e6:.2f} µN/m, E {m['young_modulus'] * 1e6:.2f} µN/m, "
                 f"ν {m['poisson_ratio']:.4f}")
    names = list(result["estimates"])
    if len(names) > 1:
        lines.append("  correlation: " + ", ".join(
            f"{a}/{b} {result['correlation'][a][b]:+.3f}" for i, a in enumerate(names)
            for b in names[i + 1:]))
    return "\n".join(lines)
