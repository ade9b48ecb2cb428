"""The sensitivities of the coupled equilibrium and the fit forward built on them
(rbc_ngs.coupling.sensitivity, rbc_ngs.inverse.forwards.coupled_sensitivities)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rbc_ngs.coupling.sensitivity import recycled_solves


def test_recycled_solves_solve_every_right_hand_side_and_reuse_the_space():
    """A x = b for three right-hand sides of a nonsymmetric matrix near the identity (like
    I − K⁻¹L): each solution to the tolerance; a right-hand side in the span of the earlier
    ones' Krylov spaces costs no new application."""
    rng = np.random.default_rng(4)
    n = 60
    A = np.eye(n) + 0.3 * rng.standard_normal((n, n)) / np.sqrt(n)
    applications = []

    def apply(v):
        applications.append(1)
        return A @ v

    b = [rng.standard_normal(n) for _ in range(2)]
    x, residuals = recycled_solves(apply, b, rtol=1e-10, max_iterations=n)
    for xi, bi, r in zip(x, b, residuals):
        assert np.linalg.norm(A @ xi - bi) <= 1e-10 * np.linalg.norm(bi)
        assert r <= 1e-10
    alone = len(applications)
    combined = 0.7 * b[0] - 1.3 * b[1]
    x = recycled_solves(apply, b + [combined], rtol=1e-10, max_iterations=n)[0]
    # the same two solves again; the combination of their right-hand sides lies in the space
    # they built (to their residuals): at most one new application
    assert len(applications) - alone <= alone + 1
    assert np.linalg.norm(A @ x[2] - combined) <= 1e-9 * np.linalg.norm(combined)


@pytest.fixture(scope="module")
def frequency_model():
    """The kept coupled problem of one measured frequency (coarse, 1 MHz, 0.68 V in one
    step), observed at the default parameters, and the fitted variables (log µ0, log σ_cell)."""
    from rbc_ngs import config, inverse
    from rbc_ngs.inverse.forwards.coupled_sensitivities import FrequencyModel

    base = config.normalise({"resolution": "coarse", "coupling": "newton", "steps": 1,
                             "tolerance": 1e-6, "max_iterations": 40}, "electrodeform")
    settings = config.make_settings("electrodeform", base)
    settings = dataclasses.replace(settings, frequency=None, voltage_max=0.68,
                                   electrical=dataclasses.replace(settings.electrical,
                                                                  frequency=1e6))
    pars = inverse.make_parameters("electrodeform", ["shear_modulus", "sigma_cell"],
                                   settings.membrane, settings.electrical)
    model = FrequencyModel(settings, [0.68])
    theta = np.array([p.to_fitted(p.start) for p in pars])

    def observe(fitted):
        values = [p.from_fitted(v) for p, v in zip(pars, fitted)]
        membrane, electrical = inverse.apply_parameters(pars, values, settings.membrane,
                                                        settings.electrical)
        step = model.observe(fitted, membrane, electrical)["steps"][0]
        return np.array([step["axial_m"], step["transverse_m"]])

    return model, pars, theta, observe, settings


@pytest.mark.slow
def test_sensitivities_match_central_differences_of_the_coupled_equilibrium(frequency_model):
    """d(axial, transverse)/dϑ by the implicit function theorem on the coupled residual against
    central differences of warm-started coupled solves (each converged to δ = 1e-6, step 5e-2
    in the log parameter: truncation ~4e-4): within 1 %; the warm solve back at ϑ0 returns the
    ramp's diameters to the coupling tolerance."""
    from rbc_ngs.inverse.forwards.coupled_sensitivities import directions

    model, pars, theta, observe, settings = frequency_model
    d0 = observe(theta)
    along = directions(pars, theta, settings.membrane, settings.electrical)
    assert along[0].electrical is None and along[1].material is None
    J = model.sensitivities(theta, along)[0]   # (2 diameters, 2 parameters)
    h = 5e-2
    central = np.column_stack([(observe(theta + h * e) - observe(theta - h * e)) / (2 * h)
                               for e in np.eye(theta.size)])
    assert np.all(np.abs(J - central) <= 1e-2 * np.abs(central))
    assert np.all(np.abs(central) > 1e-9)   # both parameters move both diameters
    assert observe(theta) == pytest.approx(d0, rel=0, abs=1e-11)
    counts = model.report()
    assert counts["ramps"] == 1 and counts["warm_solves"] == 5 and counts["warm_failures"] == 0


def test_the_sensitivity_method_is_an_electrodeform_option_without_a_cache(tmp_path, capsys):
    from rbc_ngs.cli import main

    data = tmp_path / "d.csv"
    data.write_text("frequency_Hz,voltage_V,axial_um,transverse_um\n1e6,0,7.8,7.8\n"
                    "1e6,0.68,8.6,7.4\n2e6,0.68,8.7,7.3\n")
    assert main(["fit", "tweezers", "--data", str(data), "--parameters", "shear_modulus",
                 "--method", "sensitivities"]) == 2
    assert "electrodeform" in capsys.readouterr().err
    assert main(["fit", "electrodeform", "--data", str(data), "--parameters", "shear_modulus",
                 "--method", "sensitivities", "--cache", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "--cache" in err and len(err.strip().splitlines()) == 1
