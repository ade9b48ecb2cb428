"""Inverse analysis (rbc_ngs.inverse): parameter derivatives, sensitivities through the load path
against finite differences of the forward model, data files, synthetic recovery, CLI."""
import dataclasses
import json
import math

import numpy as np
import pytest

from rbc_ngs import inverse
from rbc_ngs.config import make_settings
from rbc_ngs.cli import main
from rbc_ngs.experiments import tweezers
from rbc_ngs.geometry import diameters
from rbc_ngs.mechanics.constitutive import in_plane_energy, small_strain_moduli
from rbc_ngs.mechanics.model import ShellModel, material_vector
from rbc_ngs.params import ElectricalParameters, MembraneParameters

# a small load path on a coarse mesh (696 triangles): three stops, 15-45 pN
OPTIONS = dict(force_max=45e-12, steps=3, maxh=0.6e-6, contact_diameter=1.6e-6)
FORCES = np.array([15e-12, 30e-12, 45e-12])
SIGMA = 0.05e-9  # noise σ of the synthetic diameters (m); the two-parameter estimates' se ≈ 0.1 %


def synthetic_data(path, truth: MembraneParameters, noise=0.0, seed=0, transverse=True,
                   errors=True):
    """Diameters of the forward model at `truth`, with Gaussian noise of `noise` σ (m), as a CSV
    (with error columns σ = SIGMA if `errors`; 12 decimals in µm: exact to 1e-18 m)."""
    s = tweezers.simulate(tweezers.Settings(**OPTIONS, membrane=truth), stops=FORCES)
    rng = np.random.default_rng(seed)
    cols = ["axial", "transverse"] if transverse else ["axial"]
    head = [f"{c}_um,{c}_err_um" if errors else f"{c}_um" for c in cols]
    lines = ["# synthetic", "force_pN," + ",".join(head)]
    for k, step in enumerate(s.to_dict()["steps"]):
        values = [step[f"{c}_m"] + (noise * rng.standard_normal() if k else 0.0) for c in cols]
        lines.append(f"{step['force_N'] * 1e12:.9g}," + ",".join(
            f"{v * 1e6:.12f}" + (f",{SIGMA * 1e6:g}" if errors else "") for v in values))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_force_derivative_matches_rebuilt_model():
    """d q_int/dp at fixed u along dz/dp equals the central difference of the force of models
    rebuilt with p ± h, for every parameter that changes the force."""
    surface = tweezers.eighth_cell_surface(0.8e-6)
    P = MembraneParameters(spontaneous_curvature=-1e5)
    model = ShellModel(surface.vertices, surface.triangles, P)
    u = 0.02e-6 * np.random.default_rng(0).standard_normal(surface.vertices.shape)
    for name in ("contour_length", "rest_length", "persistence_length", "exponent_q", "temperature",
                 "bending_modulus", "area_penalty", "volume_penalty", "spontaneous_curvature"):
        p = getattr(P, name)
        h = 1e-4 * abs(p)
        varied = [dataclasses.replace(P, **{name: p + s * h}) for s in (1, -1)]
        dz = (material_vector(varied[0]) - material_vector(varied[1])) / (2 * h)
        derivative = model.internal_force_derivative(u, dz)
        f = [ShellModel(surface.vertices, surface.triangles, v).internal_force(u) for v in varied]
        fd = (f[0] - f[1]) / (2 * h)
        assert np.abs(derivative - fd).max() <= 1e-6 * np.abs(fd).max(), name


def test_shear_modulus_scales_the_spectrin_energy():
    """shear_modulus sets µ0 exactly through p, and scales the network (WLC + hydrostatic) energy
    at every strain by the same factor, leaving the area penalty alone."""
    P = MembraneParameters()
    pars = inverse.make_parameters("tweezers", ["shear_modulus"], P, ElectricalParameters())
    mu0 = small_strain_moduli(P)["shear_modulus"]
    assert pars[0].start == pytest.approx(mu0, rel=1e-14) and pars[0].log
    Q, _ = inverse.apply_parameters(pars, [0.6 * mu0], P, ElectricalParameters())
    assert small_strain_moduli(Q)["shear_modulus"] == pytest.approx(0.6 * mu0, rel=1e-12)
    E = np.array([[0.3, 0.05], [0.05, -0.2]])
    alpha = math.sqrt(np.linalg.det(np.eye(2) + 2 * E))

    def network(params):
        return in_plane_energy(E, params) - 0.5 * params.area_penalty * (alpha - 1) ** 2

    assert network(Q) == pytest.approx(0.6 * network(P), rel=1e-12)


def test_sensitivities_match_finite_differences():
    """d(diameters)/dϑ by sensitivities through the converged equilibria equals central finite
    differences of the whole forward model (log parameters, step 1e-3) to 1e-4."""
    data = inverse.Measurement("tweezers", FORCES, None, {"axial": np.zeros(3),
                               "transverse": np.zeros(3)}, None, {"axial": 0.0, "transverse": 0.0})
    P, E = MembraneParameters(), ElectricalParameters()
    pars = inverse.make_parameters("tweezers", ["shear_modulus", "contour_length"], P, E)
    forward = inverse.TweezersForward(data, pars, tweezers.Settings(**OPTIONS))
    x = np.array([p.to_fitted(p.start) for p in pars])
    J = forward.jacobian(x)  # no prediction at x yet: it runs the load path once
    assert forward.solves == 1
    for j in range(len(pars)):
        step = 1e-3 * np.eye(len(pars))[j]
        fd = (forward.predict(x + step) - forward.predict(x - step)) / 2e-3
        assert np.abs(J[:, j] - fd).max() <= 1e-4 * np.abs(fd).max(), pars[j].name
    assert forward.solves == 1 + 2 * len(pars)


def test_read_data_mills_and_errors(tmp_path):
    from importlib import resources

    mills = inverse.read_data(resources.files("rbc_ngs").joinpath("data",
                              "mills2004_optical_tweezers.csv"), "tweezers")
    assert mills.load.size == 12 and mills.load.min() == pytest.approx(15.99e-12)
    assert mills.reference == pytest.approx({"axial": 7.738e-6, "transverse": 7.740e-6})
    assert mills.sigma["axial"][0] == pytest.approx(0.5 * (9.995 - 8.344) * 1e-6)
    assert mills.observations[0] == pytest.approx((9.155 - 7.738) * 1e-6)
    assert mills.reference_rows == 1
    assert mills.reference_sigma["axial"] == pytest.approx(0.5 * (8.492 - 7.160) * 1e-6)
    f = tmp_path / "a.csv"
    f.write_text("# no transverse, no errors\nvoltage_V,axial_um\n0.5,8.0\n1.0,9.0\n")
    d = inverse.read_data(f, "electrodeform")
    assert list(d.diameters) == ["axial"] and d.sigma is None and d.reference is None
    # no errors, no reference: independent observations in the data scale S = rms(8, 9 µm)
    assert d.scale == pytest.approx(np.sqrt((8.0 ** 2 + 9.0 ** 2) / 2) * 1e-6, rel=1e-14)
    assert d.covariance() == pytest.approx(d.scale ** 2 * np.eye(2), rel=1e-14, abs=0.0)
    with pytest.raises(ValueError, match="force_pN"):
        inverse.read_data(f, "tweezers")
    # a spectrum: the same voltages at two frequencies, one reference row
    f.write_text("voltage_V,frequency_Hz,axial_um\n0,5e5,7.8\n1,5e5,9.0\n1,2e6,9.5\n")
    d = inverse.read_data(f, "electrodeform")
    assert list(d.load) == [1.0, 1.0] and list(d.frequency) == [5e5, 2e6]
    f.write_text("voltage_V,frequency_Hz,axial_um\n1,5e5,9.0\n1,5e5,9.5\n")
    with pytest.raises(ValueError, match="distinct values ≥ 0 at each frequency_Hz"):
        inverse.read_data(f, "electrodeform")
    f.write_text("force_pN,axial_um,axial_err_um\n10,8.0,0\n")
    with pytest.raises(ValueError, match="error"):
        inverse.read_data(f, "tweezers")
    with pytest.raises(ValueError, match="gaussian_modulus"):
        inverse.make_parameters("tweezers", ["gaussian_modulus"], MembraneParameters(),
                                ElectricalParameters())
    with pytest.raises(ValueError, match="membrane_capacitance"):
        inverse.make_parameters("tweezers", ["membrane_capacitance"], MembraneParameters(),
                                ElectricalParameters())


def test_recovers_one_parameter(tmp_path):
    """µ0 = 0.7 × Table 3, noisy axial and transverse diameters: recovered from the default start
    within 0.5 %, inside the 95 % interval; the moduli are those of the estimate."""
    P = MembraneParameters()
    mu0 = small_strain_moduli(P)["shear_modulus"]
    pars = inverse.make_parameters("tweezers", ["shear_modulus"], P, ElectricalParameters())
    truth, _ = inverse.apply_parameters(pars, [0.7 * mu0], P, ElectricalParameters())
    data = synthetic_data(tmp_path / "d.csv", truth, noise=SIGMA, seed=2)
    r = inverse.run_fit("tweezers", data, ["shear_modulus"], config=dict(OPTIONS),
                        profile=False).to_dict()
    assert r["converged"]
    assert r["estimates"]["shear_modulus"] == pytest.approx(0.7 * mu0, rel=5e-3)
    lo, hi = r["confidence_intervals_95"]["shear_modulus"]
    assert lo <= 0.7 * mu0 <= hi
    assert r["small_strain_moduli"]["shear_modulus"] == pytest.approx(r["estimates"]["shear_modulus"])


@pytest.mark.parametrize("truth", [
    {"shear_modulus": 0.7},
    pytest.param({"persistence_length": 1.25, "contour_length": 0.9}, marks=pytest.mark.slow)],
    ids=["shear_modulus", "persistence_and_contour_length"])
def test_noise_free_data_without_errors_give_the_truth(tmp_path, truth):
    """Exact data of the model, no error columns (residuals in the data scale): the fit from the
    defaults recovers the truth (factors of the defaults) to 1e-4 and stops by a convergence test
    (ftol, xtol or gtol), not by its budget."""
    P, E = MembraneParameters(), ElectricalParameters()
    pars = inverse.make_parameters("tweezers", list(truth), P, E)
    values = [p.start * truth[p.name] for p in pars]
    membrane, _ = inverse.apply_parameters(pars, values, P, E)
    data = synthetic_data(tmp_path / "d.csv", membrane, errors=False)
    r = inverse.run_fit("tweezers", data, list(truth), config=dict(OPTIONS),
                        profile=False).to_dict()
    assert r["converged"] and r["convergence"]["status"] != 0, r["convergence"]
    assert r["sigma_from"] == "residual variance"
    for p, value in zip(pars, values):
        assert abs(r["estimates"][p.name] / value - 1) <= 1e-4, (p.name, r["convergence"])


@pytest.mark.slow
def test_recovers_two_network_parameters(tmp_path):
    """Persistence and contour length 25 % and −10 % off the defaults, exact data with σ = 0.05 nm
    (the two are correlated −0.9994 below 45 pN: se ≈ 0.06 % and 0.02 %): recovered from the
    defaults within 0.5 % (in fact ~1e-9), and the 95 % intervals contain the truth. (With noise of
    that σ, seed 3, the persistence length came out 2.3 se high: a 95 % interval misses the truth
    once in twenty, so noisy data make no deterministic interval test.)"""
    P = MembraneParameters()
    truth = {"persistence_length": 1.25 * P.persistence_length, "contour_length": 0.9 * P.contour_length}
    data = synthetic_data(tmp_path / "d.csv", dataclasses.replace(P, **truth))
    result = inverse.run_fit("tweezers", data, list(truth), config=dict(OPTIONS),
                             profile=False).to_dict()
    assert result["converged"]
    for name, value in truth.items():
        assert result["estimates"][name] == pytest.approx(value, rel=5e-3)
        lo, hi = result["confidence_intervals_95"][name]
        assert lo <= value <= hi
    assert result["jacobian"].startswith("sensitivities")
    assert result["sigma_from"] == "data"


@pytest.mark.slow
def test_cli_fit_one_parameter(tmp_path):
    """`rbc-ngs fit tweezers` recovers µ0 from data of the model at 0.7 µ0 (axial diameter only,
    noisy), writes the JSON keys of the contract, the figure and a misfit profile with its
    minimum at the estimate."""
    P = MembraneParameters()
    mu0 = small_strain_moduli(P)["shear_modulus"]
    truth, _ = inverse.apply_parameters(
        inverse.make_parameters("tweezers", ["shear_modulus"], P, ElectricalParameters()),
        [0.7 * mu0], P, ElectricalParameters())
    data = synthetic_data(tmp_path / "d.csv", truth, noise=SIGMA, seed=1, transverse=False)
    config = tmp_path / "c.toml"
    config.write_text("\n".join(f"{k} = {v!r}" for k, v in OPTIONS.items()) + "\n")
    out = tmp_path / "out"
    assert main(["fit", "tweezers", "--data", str(data), "--parameters", "shear_modulus",
                 "--config", str(config), "--json", str(tmp_path / "r.json"), "--out", str(out)]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    for key in ("estimates", "standard_errors", "confidence_intervals_95", "correlation",
                "small_strain_moduli", "residual_norm", "forward_solves", "jacobian", "wall_time_s"):
        assert key in r
    assert r["estimates"]["shear_modulus"] == pytest.approx(0.7 * mu0, rel=5e-3)
    lo, hi = r["confidence_intervals_95"]["shear_modulus"]
    assert lo <= 0.7 * mu0 <= hi
    assert r["small_strain_moduli"]["shear_modulus"] == pytest.approx(r["estimates"]["shear_modulus"])
    chi2 = r["misfit_profile"]["chi2"]
    assert np.argmin(chi2) == len(chi2) // 2
    assert (out / "fit.png").stat().st_size > 0 and (out / "fit.csv").exists()


def test_cli_fit_bad_input(tmp_path, capsys):
    data = tmp_path / "d.csv"
    data.write_text("force_pN,axial_um\n0,7.8\n20,9.0\n")
    assert main(["fit", "tweezers", "--data", str(data), "--parameters", "nonsense"]) == 2
    assert "nonsense" in capsys.readouterr().err
    assert main(["fit", "tweezers", "--data", str(data), "--parameters", "shear_modulus",
                 "--bounds", "shear_modulus=1e-5:2e-5"]) == 2
    assert "bounds" in capsys.readouterr().err


def test_electrodeform_forward_runs_stop_at_the_measured_voltages():
    """The electrodeform forward runs are Settings carrying the fitted values, one per
    frequency up to its own largest measured voltage and stopping at each measured one; the
    prediction is the step table at the measured voltages (no interpolation)."""
    data = inverse.Measurement("electrodeform", np.array([1.0, 2.0, 1.5]),
                               np.array([1e5, 1e5, 1e6]), {"axial": np.zeros(3)}, None,
                               {"axial": 0.0})
    P, E = MembraneParameters(), ElectricalParameters()
    pars = inverse.make_parameters("electrodeform", ["membrane_capacitance", "shear_modulus"], P, E)
    forward = inverse.ElectrodeformForward(data, pars, P, E, {"resolution": "coarse"})
    assert list(forward.frequencies) == [1e5, 1e6]
    runs = forward.runs(np.log([2e-2, 3e-6]))
    assert [list(stops) for _, stops in runs] == [[1.0, 2.0], [1.5]]
    settings = [s for s, _ in runs]
    assert all(s.resolution == "coarse" and s.tolerance == 1e-6 and s.max_iterations == 40
               for s in settings)
    assert settings[1].electrical.membrane_capacitance == pytest.approx(2e-2)
    assert [s.electrical.frequency for s in settings] == [1e5, 1e6]
    assert [s.voltage_max for s in settings] == [2.0, 1.5]
    assert small_strain_moduli(settings[0].membrane)["shear_modulus"] == pytest.approx(3e-6)
    tables = [{"reference_diameters_m": [8e-6, 8e-6, 2e-6],
               "steps": [{"voltage_V": v, "axial_m": 8e-6 + 1e-7 * v**2} for v in stops]}
              for _, stops in runs]
    assert forward._predict(tables) == pytest.approx(1e-7 * np.array([1.0, 4.0, 2.25]))

# ------------------------------------------------------------------- the fit on closed-form maps
class ProductForward:
    """A forward map in closed form: observations exp(power Σ_j ϑ_j) f (for one log parameter
    θ^power f), its Jacobian analytic; it records the points of its calls."""

    jacobian_kind = inverse.ANALYTIC
    jacobian_method = "analytic (test)"

    def __init__(self, f, power=1.0):
        self.f, self.power = np.asarray(f, dtype=float), power
        self.membrane, self.electrical = MembraneParameters(), ElectricalParameters()
        self.solves, self.cached, self.calls = 0, 0, []

    def predict(self, x):
        self.solves += 1
        self.calls.append(("predict", np.array(x)))
        return np.exp(self.power * np.sum(x)) * self.f

    def jacobian(self, x):
        self.calls.append(("jacobian", np.array(x)))
        return np.outer(self.power * np.exp(self.power * np.sum(x)) * self.f, np.ones(len(x)))


class InexactJacobian(ProductForward):
    """ProductForward whose Jacobian is twice the true one, as a finite-difference Jacobian of a
    coupled run is off by its truncation and solver errors: the Gauss–Newton steps are half as
    long as they should be, and the iterates approach the optimum only linearly."""

    jacobian_kind = inverse.FORWARD_DIFFERENCES
    jacobian_method = "finite differences (test: twice the true Jacobian)"

    def jacobian(self, x):
        return 2.0 * super().jacobian(x)


def test_a_fit_with_an_inexact_jacobian_stops_by_the_step_test():
    """With error columns and an inexact Jacobian the relative tolerances (1e-10) would take
    many more iterations; the fit stops where the Gauss–Newton step left is below STEP_IN_SE
    standard errors, within a thousandth of a standard error of the exact optimum."""
    f = np.array([1.0, 2.5, 4.0, -0.4, -0.9, -1.5]) * 1e-6
    noise = 0.02e-6 * np.array([1.0, -0.5, 0.3, 0.8, -1.2, 0.4])
    sigma = {"axial": np.full(3, 0.05e-6), "transverse": np.full(3, 0.05e-6)}
    m = inverse.Measurement("tweezers", FORCES, None, {"axial": 0.7 * f[:3] + noise[:3],
                            "transverse": 0.7 * f[3:] + noise[3:]}, sigma,
                            {"axial": 0.0, "transverse": 0.0},
                            {"axial": 0.05e-6, "transverse": 0.05e-6}, 1)
    slow = inverse.fit(InexactJacobian(f), m, [shear(1.0, 0.1, 10.0)], profile=False).to_dict()
    exact = inverse.fit(ProductForward(f), m, [shear(1.0, 0.1, 10.0)], profile=False).to_dict()
    c = slow["convergence"]
    assert slow["converged"] and c["status"] == -2 and c["criterion"].startswith("step")
    assert c["criterion"] in inverse.summary(slow)
    se = exact["standard_errors"]["shear_modulus"]
    assert abs(slow["estimates"]["shear_modulus"] - exact["estimates"]["shear_modulus"]) < 1e-3 * se


def test_every_finite_difference_jacobian_adds_the_step_test():
    """The forward's declared jacobian_kind, not its description, decides the step test: forward
    and central differences (the recovery, electrodeform and simplified EDS forwards) get it,
    sensitivities and closed forms do not; a forward without a known kind is refused."""
    assert inverse.uses_step_test(InexactJacobian([1.0]))
    assert not inverse.uses_step_test(ProductForward([1.0]))
    assert isinstance(ProductForward([1.0]), inverse.Forward)
    kinds = {cls: cls.jacobian_kind for cls in (inverse.TweezersForward, inverse.RecoveryForward,
                                                inverse.ElectrodeformForward,
                                                inverse.SingleShellForward,
                                                inverse.CoupledSensitivityForward)}
    assert kinds == {inverse.TweezersForward: inverse.SENSITIVITIES,
                     inverse.RecoveryForward: inverse.FORWARD_DIFFERENCES,
                     inverse.ElectrodeformForward: inverse.FORWARD_DIFFERENCES,
                     inverse.SingleShellForward: inverse.CENTRAL_DIFFERENCES,
                     inverse.CoupledSensitivityForward: inverse.COUPLED_SENSITIVITIES}
    assert [inverse.uses_step_test(cls) for cls in kinds] == [False, True, True, True, True]
    with pytest.raises(TypeError, match="jacobian_kind"):
        inverse.uses_step_test(object())


def shear(start=6e-6, lower=6e-7, upper=6e-5):
    return inverse.Parameter("shear_modulus", "shear", start, True, lower, upper)


def write_rows(path, rows, errors):
    """A tweezers CSV of (force_pN, axial, transverse[, axial_err, transverse_err]) rows (µm)."""
    head = "force_pN,axial_um,transverse_um" + (",axial_err_um,transverse_err_um" if errors else "")
    path.write_text(head + "\n" + "\n".join(",".join(f"{v:.17g}" for v in r) for r in rows) + "\n")
    return path


@pytest.mark.parametrize("errors", [True, False])
def test_generalised_least_squares_of_a_linear_map(tmp_path, errors):
    """Observations θ f with the reference row's error in every observation: the fit in log θ
    gives the generalised least-squares estimate, standard error, χ², its p-value (σ from the
    data) or σ² = χ²/(n − k) and Student's t (without errors), with the covariance
    C_ij = σ_i² δ_ij + σ_ref² [same diameter] written out here element by element."""
    from scipy import stats

    f = np.array([0.5, 1.1, 1.9, 2.6, -0.3, -0.6, -0.8, -1.2])  # µm per unit θ/θ0
    sig = np.array([0.04, 0.05, 0.03, 0.06, 0.02, 0.03, 0.05, 0.04])
    ref, ref_sig = (7.8, 7.7), (0.07, 0.05)
    noise = np.array([0.031, -0.052, 0.018, 0.07, -0.011, 0.026, -0.04, 0.009])
    obs = 1.3 * f + noise                                         # truth θ = 1.3 (units of θ0)
    rows = [[0.0, *ref] + ([*ref_sig] if errors else [])]
    rows += [[10.0 * (i + 1), ref[0] + obs[i], ref[1] + obs[4 + i]]
             + ([sig[i], sig[4 + i]] if errors else []) for i in range(4)]
    m = inverse.read_data(write_rows(tmp_path / "d.csv", rows, errors), "tweezers")
    theta0 = 1e-6
    r = inverse.fit(ProductForward(f * 1e-6 / theta0), m, [shear(theta0, 1e-7, 1e-5)],
                    profile=False).to_dict()
    n = f.size
    s = sig if errors else np.ones(n)
    rs = np.array(ref_sig) if errors else np.ones(2)
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            C[i, j] = (s[i] ** 2 if i == j else 0.0) + (rs[i // 4] ** 2 if i // 4 == j // 4 else 0.0)
    Ci = np.linalg.inv(C)
    theta = (f @ Ci @ obs) / (f @ Ci @ f)
    chi2 = (obs - theta * f) @ Ci @ (obs - theta * f)
    s2 = 1.0 if errors else chi2 / (n - 1)
    se = np.sqrt(s2 / (f @ Ci @ f))
    q = stats.norm.ppf(0.975) if errors else stats.t.ppf(0.975, n - 1)
    assert r["converged"] and r["degrees_of_freedom"] == n - 1
    assert r["estimates"]["shear_modulus"] == pytest.approx(theta * theta0, rel=1e-9)
    assert r["standard_errors"]["shear_modulus"] == pytest.approx(se * theta0, rel=1e-7)
    lo, hi = r["confidence_intervals_95"]["shear_modulus"]
    assert [lo, hi] == pytest.approx(theta * theta0 * np.exp(np.array([-q, q]) * se / theta),
                                     rel=1e-7)
    if errors:
        assert r["chi2"] == pytest.approx(chi2, rel=1e-9)
        assert r["reduced_chi2"] == pytest.approx(chi2 / (n - 1), rel=1e-9)
        assert r["p_value"] == pytest.approx(stats.chi2.sf(chi2, n - 1), rel=1e-7)
        assert r["sigma_estimate_m"] is None
    else:
        assert r["p_value"] is None
        assert r["sigma_estimate_m"] == pytest.approx(np.sqrt(s2) * 1e-6, rel=1e-9)  # µm → m


def test_termination_is_scale_free():
    """Noise-free data without errors, as the same cell in metres and a thousand times smaller:
    the same evaluations, the same stopping criterion, the truth to 1e-10, and the reported
    criterion is one of the convergence tests (not the evaluation budget)."""
    f = np.array([1.0, 2.5, 4.0, -0.4, -0.9, -1.5]) * 1e-6
    out = []
    for unit in (1.0, 1e-3):
        m = inverse.Measurement("tweezers", FORCES, None, {"axial": 0.7 * f[:3] * unit,
                                "transverse": 0.7 * f[3:] * unit}, None,
                                {"axial": 0.0, "transverse": 0.0}, None, 1)
        out.append(inverse.fit(ProductForward(f * unit), m, [shear(1.0, 0.1, 10.0)],
                               profile=False).to_dict())
    a, b = out
    assert a["estimates"]["shear_modulus"] == pytest.approx(0.7, rel=1e-10)
    assert b["estimates"]["shear_modulus"] == pytest.approx(0.7, rel=1e-10)
    assert a["convergence"]["nfev"] == b["convergence"]["nfev"]
    assert a["convergence"]["criterion"] == b["convergence"]["criterion"]
    assert a["converged"] and a["convergence"]["status"] != 0
    assert a["convergence"]["criterion"] in inverse.summary(a)


def test_jacobian_only_at_accepted_points():
    """A strongly nonlinear map (θ³) from a start ten times below the truth: the optimiser rejects
    trial points, and the forward's Jacobian is evaluated once per accepted point (njev times),
    always at the point just predicted (no second forward run), never at a rejected one."""
    f = np.array([1.0, 2.0, 3.0, 4.0]) * 1e-6
    m = inverse.Measurement("tweezers", np.arange(1.0, 5.0), None, {"axial": 1000.0 * f}, None,
                            None)
    forward = ProductForward(f, power=3.0)
    r = inverse.fit(forward, m, [shear(1.0, 0.01, 100.0)], profile=False).to_dict()
    assert r["estimates"]["shear_modulus"] == pytest.approx(10.0, rel=1e-10)
    kinds = [k for k, _ in forward.calls]
    assert kinds.count("predict") == r["convergence"]["nfev"]
    assert kinds.count("jacobian") == r["convergence"]["njev"] < r["convergence"]["nfev"]
    for i, (kind, x) in enumerate(forward.calls):
        if kind == "jacobian":
            assert forward.calls[i - 1][0] == "predict" and np.array_equal(forward.calls[i - 1][1], x)


def test_bound_and_rank_deficiency_are_flagged():
    """An optimum beyond the upper bound is reported at that bound; two parameters that enter
    only through their product make JᵀJ singular: no standard errors, the null space (ϑ1 − ϑ2)
    and both in the printed summary."""
    f = np.array([1.0, 2.0, 3.0, 4.0]) * 1e-6
    m = inverse.Measurement("tweezers", np.arange(1.0, 5.0), None, {"axial": 3.0 * f}, None, None)
    r = inverse.fit(ProductForward(f), m, [shear(1.0, 0.5, 2.0)], profile=False).to_dict()
    assert r["at_bound"] == {"shear_modulus": "upper"}
    assert r["estimates"]["shear_modulus"] == pytest.approx(2.0, rel=1e-9)
    assert "shear_modulus is at its upper bound" in inverse.summary(r)
    P = MembraneParameters()
    pars = [inverse.Parameter(name, "membrane", getattr(P, name), True,
                              0.5 * getattr(P, name), 2.0 * getattr(P, name))
            for name in ("persistence_length", "bending_modulus")]
    r = inverse.fit(ProductForward(f / (P.persistence_length * P.bending_modulus)), m, pars,
                    profile=False).to_dict()
    assert r["rank_deficient"] and r["rank"] == 1
    assert r["standard_errors"] == {"persistence_length": None, "bending_modulus": None}
    assert np.abs(np.array(r["null_space"][0])) == pytest.approx([2 ** -0.5] * 2, rel=1e-6)
    assert r["null_space"][0][0] * r["null_space"][0][1] < 0
    assert "rank-deficient" in inverse.summary(r)
    # the product is still fitted: 3 × the start
    product = r["estimates"]["persistence_length"] * r["estimates"]["bending_modulus"]
    assert product == pytest.approx(3.0 * P.persistence_length * P.bending_modulus, rel=1e-8)


def test_as_many_parameters_as_observations_is_refused():
    m = inverse.Measurement("tweezers", FORCES[:1], None, {"axial": np.array([1e-6])}, None, None)
    with pytest.raises(ValueError, match="1 observation"):
        inverse.fit(ProductForward([1e-6]), m, [shear()])


def test_fit_electrodeform_with_set_frequency_and_a_frequency_column(tmp_path, monkeypatch):
    """`rbc-ngs fit electrodeform --set frequency=…` on data with a `frequency_Hz` column runs: each
    forward run's Settings are at its data frequency, and the fit recovers C from a closed-form
    stand-in of the coupled run (electrodeform.simulate replaced)."""
    from rbc_ngs.experiments import electrodeform

    seen = []

    def run(s, *, stops=None, **kwargs):  # diameters ∝ C Ψ² (1 + f/MHz), the real settings
        assert isinstance(s, electrodeform.Settings) and s.frequency == s.electrical.frequency
        seen.append(s.electrical.frequency)
        c = s.electrical.membrane_capacitance / 0.01 * (1 + s.electrical.frequency / 1e6)
        return electrodeform.Result({"reference_diameters_m": [8e-6, 8e-6, 2.5e-6], "steps": [
            {"voltage_V": v, "axial_m": 8e-6 + 1e-7 * c * v ** 2,
             "transverse_m": 8e-6 - 5e-8 * c * v ** 2} for v in stops]}, None)

    rows = [(0.0, 5e5, 8.0, 8.0)] + [(v, f, 8.0 + 0.1 * 1.2 * (1 + f / 1e6) * v ** 2,
                                      8.0 - 0.05 * 1.2 * (1 + f / 1e6) * v ** 2)
                                     for f in (5e5, 2e6) for v in (1.0, 2.0)]
    data = tmp_path / "spectrum.csv"
    data.write_text("voltage_V,frequency_Hz,axial_um,transverse_um\n"
                    + "\n".join(",".join(f"{x:.15g}" for x in r) for r in rows) + "\n")
    monkeypatch.setattr(electrodeform, "simulate", run)
    out = tmp_path / "r.json"
    assert main(["fit", "electrodeform", "--data", str(data), "--parameters",
                 "membrane_capacitance", "--set", "frequency=1e6", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert set(seen) == {5e5, 2e6}
    assert r["estimates"]["membrane_capacitance"] == pytest.approx(0.012, rel=1e-6)
    assert r["converged"]


def test_viscosity_fit_refusals(tmp_path, capsys):
    """One line, exit 2, before any forward run: shear_viscosity from static data; a time_s
    column with the (default) static loading; a viscosity started at 0; times after the
    loading's end; force_pN and time_s together."""
    static = tmp_path / "static.csv"
    static.write_text("force_pN,axial_um\n0,7.8\n20,9.0\n40,9.9\n")
    recovery = tmp_path / "recovery.csv"
    recovery.write_text("time_s,axial_um\n0,7.8\n1,9.0\n1.2,8.4\n1.5,8.0\n")
    both = tmp_path / "both.csv"
    both.write_text("time_s,force_pN,axial_um\n0,0,7.8\n1,20,9.0\n")
    step = ["--set", "loading.kind=step", "--set", "loading.hold_s=1", "--set",
            "loading.release_s=1"]
    cases = [(static, ["--set", "membrane.shear_viscosity=1e-6"], "acts only in time"),
             (recovery, ["--set", "membrane.shear_viscosity=1e-6"], "needs a time-dependent loading"),
             (recovery, step, "give one > 0"),
             (recovery, step[:4] + ["--set", "loading.release_s=0.2",
                                    "--set", "membrane.shear_viscosity=1e-6"], "after the loading's end"),
             (both, step, "not both")]
    for data, extra, message in cases:
        assert main(["fit", "tweezers", "--data", str(data), "--parameters", "shear_viscosity",
                     *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, (message, err)


def test_read_data_of_a_recovery_curve(tmp_path):
    """A time_s column: the rows' times, the rows at t = 0 the reference."""
    f = tmp_path / "r.csv"
    f.write_text("time_s,axial_um,axial_err_um\n0,7.8,0.05\n1,9.0,0.05\n1.5,8.2,0.05\n")
    d = inverse.read_data(f, "tweezers")
    assert d.timed and d.load.tolist() == [1.0, 1.5] and d.reference["axial"] == pytest.approx(7.8e-6)
    assert d.observations == pytest.approx([1.2e-6, 0.4e-6])


@pytest.mark.slow
def test_recovery_fit_recovers_the_viscosity(tmp_path, monkeypatch):
    """A noise-free synthetic recovery of the fit's own forward model (744 triangles, held
    20 ms at 20 pN, released 40 ms, a grid of 6 times per phase) gives η_s back to 1e-6 from a
    start a factor 2 off, with the Jacobian by finite differences."""
    from rbc_ngs.inverse.forwards import recovery

    monkeypatch.setattr(recovery, "GRID_POINTS", 6)
    setup = {"maxh": 0.8e-6, "contact_diameter": 2e-6, "force_max": 20e-12, "loading.kind": "step",
             "loading.hold_s": 0.02, "loading.release_s": 0.04}
    eta, times = 0.1e-6, np.array([0.0, 0.02, 0.025, 0.03, 0.04, 0.06])
    settings = make_settings("tweezers", {**setup, "membrane.shear_viscosity": eta})
    solution = tweezers.simulate(settings, stops=times, grid=settings.loading.grid(6))
    X = solution.surface.vertices
    rows = ["time_s,axial_um,transverse_um"] + [
        f"{float(t)!r}," + ",".join(f"{v * 1e6:.12f}" for v in diameters(X + s.u, (1, 0, 0), (0, 0, 1))[:2])
        for t, s in zip(times, solution.states_at(times))]
    data = tmp_path / "recovery.csv"
    data.write_text("\n".join(rows) + "\n")
    r = inverse.run_fit("tweezers", data, ["shear_viscosity"], profile=False,
                        config={**setup, "membrane.shear_viscosity": 2 * eta}).to_dict()
    assert r["converged"] and r["jacobian"].startswith("finite differences")
    assert r["estimates"]["shear_viscosity"] == pytest.approx(eta, rel=1e-6)


def test_recovery_fit_wiring_on_a_surrogate_run(tmp_path, monkeypatch):
    """The recovery fit's plumbing without the mechanics: tweezers.simulate replaced by a
    surrogate whose displacement recovers as exp(−(t − 1)/(η/µ)); RecoveryForward asks for the
    measured times and a fixed grid, subtracts the t = 0 reference, differentiates in log η, and
    the fit returns η to 1e-8 with the truth inside its interval."""
    import types

    from rbc_ngs.loading import Loading

    surface = tweezers.eighth_cell_surface(1.2e-6)
    calls = []

    def surrogate(settings, *, surface, stops, grid):
        calls.append((np.array(stops), np.array(grid)))
        eta = settings.membrane.shear_viscosity

        def u(t):
            return surface.vertices * 0.1 * (t > 0) * np.exp(-max(t - 1.0, 0.0) * 6e-6 / eta)

        return types.SimpleNamespace(states_at=lambda times: [types.SimpleNamespace(u=u(t))
                                                             for t in times])

    monkeypatch.setattr(tweezers, "simulate", surrogate)
    monkeypatch.setattr(tweezers, "eighth_cell_surface", lambda *a: surface)
    times = [0.0, 1.0, 1.05, 1.1, 1.2, 1.4]
    eta = 1.2e-6
    d = [np.ptp(surrogate(types.SimpleNamespace(membrane=MembraneParameters(
        shear_viscosity=eta)), surface=surface, stops=[t], grid=[]).states_at([t])[0].u
        + surface.vertices, axis=0)[0] for t in times]
    data = tmp_path / "recovery.csv"
    data.write_text("time_s,axial_um\n" + "".join(f"{t!r},{v * 1e6:.12f}\n"
                                                   for t, v in zip(times, d)))
    r = inverse.run_fit("tweezers", data, ["shear_viscosity"], profile=False, config={
        "maxh": 1.2e-6, "loading.kind": "step", "loading.hold_s": 1.0, "loading.release_s": 1.0,
        "membrane.shear_viscosity": 0.5e-6}).to_dict()
    assert r["estimates"]["shear_viscosity"] == pytest.approx(eta, rel=1e-8)
    stops, grid = calls[-1]
    assert stops.tolist() == times[1:]
    assert np.array_equal(grid, Loading(kind="step").grid(inverse.GRID_POINTS))
    assert r["data"]["timed"] and r["jacobian"].startswith("finite differences")


def test_electrodeform_forward_runs_are_kept_in_the_cache_and_reused(tmp_path, monkeypatch, capsys):
    """With a cache folder every finished forward run is stored and a second forward model (a fit
    run again) makes no run it finds there; a record of another package version is run again."""
    from rbc_ngs.experiments import electrodeform

    made = []

    def fake_run(settings, *, stops, **options):
        made.append(settings.electrical.frequency)
        c = settings.electrical.membrane_capacitance
        return electrodeform.Result({"reference_diameters_m": [8e-6, 8e-6, 2e-6], "steps": [
            {"voltage_V": v, "axial_m": 8e-6 + c * 1e-5 * v**2} for v in stops]}, None)

    monkeypatch.setattr(electrodeform, "simulate", fake_run)
    data = inverse.Measurement("electrodeform", np.array([1.0, 2.0, 1.5]),
                               np.array([1e5, 1e5, 1e6]), {"axial": np.zeros(3)}, None,
                               {"axial": 0.0})
    P, E = MembraneParameters(), ElectricalParameters()
    pars = inverse.make_parameters("electrodeform", ["membrane_capacitance"], P, E)

    def forward():
        return inverse.ElectrodeformForward(data, pars, P, E, {"resolution": "coarse"},
                                            cache=tmp_path / "cache", progress=True)

    x = np.log([2e-2])
    first = forward()
    prediction, jacobian = first.predict(x), first.jacobian(x)
    assert (first.solves, first.cached, len(made)) == (4, 0, 4)
    assert "fit: forward run 2/2 of this evaluation done" in capsys.readouterr().err
    assert len(list((tmp_path / "cache").glob("*.json"))) == 4
    again = forward()
    assert again.predict(x) == pytest.approx(prediction, rel=1e-15)
    assert again.jacobian(x) == pytest.approx(jacobian, rel=1e-12)
    assert (again.solves, again.cached, len(made)) == (0, 4, 4)
    from distributed import Client

    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=None) as client:  # the --workers path, in this process
        mapped = forward()
        mapped.client, mapped.cache = client, None
        assert mapped.predict(x) == pytest.approx(prediction, rel=1e-15)
        assert mapped.jacobian(x) == pytest.approx(jacobian, rel=1e-12)
    assert (mapped.solves, len(made)) == (4, 8)
    record = next((tmp_path / "cache").glob("*.json"))
    record.write_text(record.read_text().replace(f'"{inverse.__version__}"', '"0.0.0"'))
    third = forward()
    third.predict(x), third.jacobian(x)
    assert (third.solves, third.cached) == (1, 3)


def test_a_cache_of_the_earlier_record_format_is_read(tmp_path, monkeypatch):
    """A cache folder written before the forwards took Settings (files named by the study's
    point hash of a configuration, the configuration in the record) is read: a run is found
    under the identity of the settings its configuration makes, and not made again."""
    from rbc_ngs import config
    from rbc_ngs.experiments import electrodeform

    monkeypatch.setattr(electrodeform, "simulate", lambda *a, **k: pytest.fail("run"))
    data = inverse.Measurement("electrodeform", np.array([1.0, 2.0]), None,
                               {"axial": np.zeros(2)}, None, {"axial": 0.0})
    P, E = MembraneParameters(), ElectricalParameters()
    pars = inverse.make_parameters("electrodeform", ["membrane_capacitance"], P, E)
    forward = inverse.ElectrodeformForward(data, pars, P, E, {"resolution": "coarse"},
                                           cache=tmp_path)
    x = np.log([2e-2])
    (settings, stops), = forward.runs(x)
    earlier = {"resolution": "coarse", "tolerance": 1e-6, "max_iterations": 40,
               "membrane": dataclasses.asdict(settings.membrane),
               "electrical": dataclasses.asdict(settings.electrical), "voltage_max": 2.0}
    assert config.make_settings("electrodeform", earlier) == settings
    result = {"reference_diameters_m": [8e-6, 8e-6, 2e-6],
              "steps": [{"voltage_V": v, "axial_m": 8e-6 + 1e-7 * v} for v in (0.5, 1.0, 2.0)]}
    (tmp_path / "0123456789abcdef.json").write_text(json.dumps(
        {"version": inverse.__version__, "config": earlier, "stops": stops.tolist(),
         "result": result}))
    assert forward.predict(x) == pytest.approx([1e-7, 2e-7], rel=1e-12)
    assert (forward.solves, forward.cached) == (0, 1)


def test_workers_and_cache_are_electrodeform_options(tmp_path, capsys):
    from rbc_ngs.cli import main

    data = tmp_path / "d.csv"
    data.write_text("force_pN,axial_um\n0,7.8\n20,9.0\n40,10.0\n")
    for extra in (["--workers", "2"], ["--cache", str(tmp_path / "c")]):
        assert main(["fit", "tweezers", "--data", str(data), "--parameters", "shear_modulus",
                     *extra]) == 2
        assert "electrodeform" in capsys.readouterr().err
    assert main(["fit", "electrodeform", "--data", str(data), "--parameters",
                 "membrane_capacitance", "--workers", "0"]) == 2
    assert "--workers must be" in capsys.readouterr().err
