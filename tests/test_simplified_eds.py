"""The membrane permittivity of a fitted capacitance and the simplified EDS analysis
(rbc_ngs.simplified_eds) against closed forms."""
import math

import numpy as np
import pytest

from rbc_ngs import inverse, simplified_eds
from rbc_ngs.params import VACUUM_PERMITTIVITY, ElectricalParameters

GAP = 20e-6


def test_membrane_permittivity_is_c_d_over_eps0():
    # 1 µF/cm² over 4.5 nm: 0.01 × 4.5e-9 / 8.8541878128e-12
    assert inverse.membrane_permittivity(1e-2) == pytest.approx(5.0823408, rel=1e-6)
    assert inverse.membrane_permittivity(1e-2, 9e-9) == pytest.approx(2 * 5.0823408, rel=1e-6)
    assert inverse.MEMBRANE_THICKNESS == 4.5e-9
    with pytest.raises(ValueError, match="thickness"):
        inverse.membrane_permittivity(1e-2, 0.0)


def test_permittivity_report_maps_the_interval_and_the_standard_error():
    stats = {"estimates": {"membrane_capacitance": 9e-3, "shear_modulus": 2e-6},
             "standard_errors": {"membrane_capacitance": 4e-4, "shear_modulus": 1e-7},
             "intervals": {"membrane_capacitance": [8.2e-3, 9.9e-3], "shear_modulus": [1, 3]}}
    report = inverse._permittivity_report(stats)
    factor = 4.5e-9 / VACUUM_PERMITTIVITY
    assert report["value"] == pytest.approx(9e-3 * factor, rel=1e-12)
    assert report["standard_error"] == pytest.approx(4e-4 * factor, rel=1e-12)
    assert report["confidence_interval_95"] == pytest.approx([8.2e-3 * factor, 9.9e-3 * factor],
                                                             rel=1e-12)
    stats["estimates"].pop("membrane_capacitance")
    assert inverse._permittivity_report(stats) is None


def test_insulating_sphere_limit_of_the_simplified_model():
    """Far below the membrane's dispersion (ωCR ≪ σ_medium) the shell insulates: no field inside,
    outside the tangential field (3/2) E sin θ of an insulating sphere, so the time-averaged
    traction is −(ε₂/4)(9/4)E² sin²θ n and its x-resultant over the half sphere
    F = −9π ε₂ E² R²/32 (E the amplitude); the linear-elastic cell changes the diameters by
    ±F/(π µ)."""
    radius, field, mu = 4e-6, 34e3, 2.5e-6
    electrical = ElectricalParameters()
    closed = -9 * math.pi * electrical.permittivity_medium * field ** 2 * radius ** 2 / 32
    force = simplified_eds.stretching_force(100.0, field, electrical, [radius] * 3)
    assert force == pytest.approx(closed, rel=2e-3)
    change = simplified_eds.diameter_changes([100.0], [field * GAP], mu, electrical, GAP,
                                             [radius] * 3)
    assert change["axial"][0] == pytest.approx(force / (math.pi * mu), rel=1e-12)
    assert change["transverse"][0] == pytest.approx(-force / (math.pi * mu), rel=1e-12)


def test_simplified_fit_recovers_its_own_spectrum(tmp_path):
    """Noise-free diameters of the comparison model at a known (C, µ, σ_cell), with error columns:
    the fit through rbc_ngs.inverse.fit returns them, χ² ≈ 0 and ε_mem = C d/ε₀."""
    truth = {"membrane_capacitance": 8.5e-3, "shear_modulus": 2.6e-6, "sigma_cell": 0.7}
    electrical = ElectricalParameters(sigma_cell=truth["sigma_cell"],
                                      membrane_capacitance=truth["membrane_capacitance"])
    f = np.geomspace(1e5, 1.5e7, 9)
    change = simplified_eds.diameter_changes(f, np.full(f.size, 0.68), truth["shear_modulus"],
                                             electrical, GAP)
    rows = ["frequency_Hz,voltage_V,axial_um,axial_err_um,transverse_um,transverse_err_um",
            "1e5,0,7.8,0.05,7.8,0.05"]
    rows += [f"{fk:.17g},0.68,{7.8 + a * 1e6:.17g},0.05,{7.8 + t * 1e6:.17g},0.05"
             for fk, a, t in zip(f, change["axial"], change["transverse"])]
    (tmp_path / "s.csv").write_text("\n".join(rows) + "\n")
    for diameters in (("axial",), ("axial", "transverse")):
        result = simplified_eds.fit_spectrum(tmp_path / "s.csv", GAP, diameters=diameters)
        assert result["diameters"] == list(diameters)
        assert result["degrees_of_freedom"] == f.size * len(diameters) - 3
        for name, value in truth.items():
            assert result["estimates"][name] == pytest.approx(value, rel=1e-6), name
        # central differences are an inexact Jacobian: the step test may stop the fit within
        # 1e-3 standard errors of the exact optimum (χ² 0), where χ² is ≲ 1e-6
        assert result["chi2"] < 1e-6 and result["converged"]
    eps = truth["membrane_capacitance"] * 4.5e-9 / VACUUM_PERMITTIVITY
    assert result["membrane_permittivity"]["value"] == pytest.approx(eps, rel=1e-6)
    assert f"ε_mem = C d/ε₀ (d = 4.5 nm): {eps:.4g}" in inverse.summary(result)
