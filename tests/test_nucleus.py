"""A nucleated cell in the electric problem: the second imperfect interface (the nuclear envelope)
in the compound space, its tractions and half forces against the analytic double-shell sphere
(rbc_ngs.electric.shells), the single-shell limit on the same mesh, and the input contract."""
import dataclasses
import math

import numpy as np
import pytest

from rbc_ngs import ElectricalParameters
from rbc_ngs.cli import main
from rbc_ngs.geometry import CellShape

R, RN = 5e-6, 3.5e-6
FIELD = 1.25e5


@pytest.fixture(scope="module")
def domain():
    from rbc_ngs.geometry import ellipsoid_domain

    # a box of 20 × the radius: its walls change the forces by ~(1/10)³, within the tolerances
    return ellipsoid_domain((R,) * 3, nucleus_semi_axes=(RN,) * 3, symmetric=True, order=2,
                            membrane_h=1.5e-6, curvaturesafety=2.0, box_factor=20.0)


def _solve(domain, params):
    from rbc_ngs.electric import MembraneFields, half_cell_force, solve_potential

    h = domain.half_lengths[0]
    solution = solve_potential(domain, params, {"electrode_1": FIELD * h,
                                                "electrode_2": -FIELD * h})
    forces = [half_cell_force(MembraneFields(solution, interface=name).traction(), domain, 6,
                              name)[0] for name in (("membrane", "envelope")
                                                   if domain.has_nucleus else ("membrane",))]
    return solution, forces


@pytest.mark.parametrize("frequency", [1e5, 4e7])
def test_double_shell_sphere_against_the_analytic_solution(domain, frequency):
    """Coarse mesh (p = 2): both half forces within 1 % of the analytic double-shell sphere."""
    from rbc_ngs.electric.shells import ConfocalShells

    params = ElectricalParameters(electrode_capacitance=math.inf, frequency=frequency)
    exact = ConfocalShells.from_params((R,) * 3, FIELD, params, (RN,) * 3)
    _, (membrane, envelope) = _solve(domain, params)
    assert membrane == pytest.approx(exact.half_force(0)[0], rel=1e-2)
    assert envelope == pytest.approx(exact.half_force(1)[0], rel=1e-2)


def test_transparent_nucleus_is_the_single_shell_cell_on_the_same_mesh(domain):
    """Nucleoplasm = cytoplasm, envelope 1e9 S/m²: the membrane half force of the mesh with the
    nucleus renamed cytoplasm (same elements, no envelope term) within 0.1 %."""
    from ngsolve import Mesh

    from rbc_ngs.geometry import ElectricDomain

    params = ElectricalParameters(electrode_capacitance=math.inf, frequency=1e6,
                                  sigma_nucleus=0.5, eps_nucleus=60.0, envelope_conductance=1e9)
    _, (membrane, envelope) = _solve(domain, params)
    ngmesh = domain.mesh.ngmesh.Copy()
    ngmesh.SetMaterial(1 + list(domain.mesh.GetMaterials()).index("nucleus"), "cell")
    mesh = Mesh(ngmesh)
    mesh.Curve(domain.order)
    single = dataclasses.replace(domain, mesh=mesh, nucleus_positive_faces=None)
    assert isinstance(single, ElectricDomain) and not single.has_nucleus
    _, (reference,) = _solve(single, params)
    assert membrane == pytest.approx(reference, rel=1e-3)
    assert abs(envelope) < 1e-3 * abs(reference)


def test_ellipsoid_experiment_reports_both_interfaces(tmp_path, capsys):
    assert main(["ellipsoid", "--semi-axes", str(R), str(R), str(R), "--nucleus", "sphere",
                 "--nucleus-radius", str(RN), "--membrane-h", "1.5e-6", "--order", "2",
                 "--box-factor", "20", "--json", str(tmp_path / "r.json")]) == 0
    import json

    result = json.loads((tmp_path / "r.json").read_text())
    assert "nuclear envelope" in capsys.readouterr().out
    for key in ("half_force_x_N", "nucleus_half_force_x_N", "analytic_half_force_x_N",
                "analytic_nucleus_half_force_x_N", "error_traction_l2",
                "nucleus_error_traction_l2"):
        assert np.isfinite(result[key]), key
    assert result["half_force_relative_error"] == pytest.approx(0, abs=1e-2)
    assert result["nucleus_half_force_relative_error"] == pytest.approx(0, abs=2e-2)
    k = complex(result["cm_factor_re"], result["cm_factor_im"])       # from the dipole moment
    analytic = complex(result["analytic_cm_factor_re"], result["analytic_cm_factor_im"])
    assert abs(k - analytic) < 1e-2 * abs(analytic)


@pytest.mark.parametrize("kwargs, field", [
    (dict(nucleus="sphere", nucleus_radius=1e-6), "nucleus"),                 # biconcave cell
    (dict(shape="sphere", radius=R, nucleus="sphere", nucleus_radius=R - 0.1e-6),
     "nucleus_radius"),                                                        # gap too small
    (dict(shape="sphere", radius=R, nucleus_radius=RN), "nucleus_radius"),    # without nucleus
    (dict(shape="sphere", radius=R, nucleus="ellipsoid"), "nucleus_semi_axes"),
])
def test_bad_nucleus_of_the_cell_section(kwargs, field):
    with pytest.raises(ValueError, match=field):
        CellShape(**kwargs)


@pytest.mark.parametrize("flags, field", [
    (["--nucleus", "sphere", "--nucleus-radius", "7e-6"], "nucleus_radius"),   # does not fit
    (["--nucleus-radius", "1e-6"], "nucleus_radius"),                          # no nucleus
    (["--set", "electrical.sigma_nucleus=1.0"], "electrical.sigma_nucleus"),   # no nucleus
    (["--nucleus", "sphere", "--nucleus-radius", "1e-6", "--set",
      "electrical.envelope_conductance=0", "--set", "electrical.envelope_capacitance=0"],
     "envelope_conductance"),
])
def test_bad_nucleus_input_is_one_line_exit_2(flags, field, capsys):
    assert main(["ellipsoid", *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0]


def test_nucleus_in_a_biconcave_cell_is_refused_by_the_command_line(capsys):
    assert main(["electrodeform", "--set", "cell.nucleus=sphere",
                 "--set", "cell.nucleus_radius=1e-6"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nucleus" in err[0]


def test_the_shipped_spectrum_studies_sweep_the_two_cells_on_the_same_frequencies():
    from rbc_ngs import study

    rbc, nucleated = (study.load(study.shipped(name))
                      for name in ("spectrum_rbc", "spectrum_nucleated"))
    assert rbc["grid"]["frequency"] == nucleated["grid"]["frequency"]
    assert len(rbc["grid"]["frequency"]) == 17
    for spec in (rbc, nucleated):
        assert spec["experiment"] == "ellipsoid"
        assert {"cm_factor_re", "cm_factor_im", "analytic_cm_factor_re",
                "analytic_cm_factor_im"} <= set(spec["outputs"])
    assert "nucleus" not in rbc["base"]
    assert nucleated["base"]["nucleus"] == "sphere" and "nucleus_half_force_x_N" in \
        nucleated["outputs"]


def test_the_spectrum_figure_draws_both_parts_of_k():
    from rbc_ngs.plot import plot_cm_spectrum

    f = np.geomspace(1e4, 1e8, 5)
    k = -0.5 + 1.5 * f / (f + 1e6) + 0.2j * np.sin(np.log(f))
    fig = plot_cm_spectrum({"cell": {"frequency_Hz": f, "cm_factor": k,
                                     "meshed": (f[:2], k[:2]), "crossovers_Hz": [3e5]}})
    left, right = fig.axes
    assert np.allclose(left.lines[0].get_ydata(), k.real)
    assert np.allclose(right.lines[0].get_ydata(), k.imag)
    assert np.allclose(left.lines[1].get_ydata(), k[:2].real)
