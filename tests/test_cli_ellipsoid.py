"""`rbc-ngs ellipsoid`: outputs of a coarse run and the one-line error contract (exit status 2)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from rbc_ngs.cli import main


def test_coarse_run_writes_json_csv_and_vtk(tmp_path, capsys):
    out, report, csv = tmp_path / "out", tmp_path / "result.json", tmp_path / "traction.csv"
    loads_csv = tmp_path / "loads.csv"
    status = main(["ellipsoid", "--resolution", "coarse", "--json", str(report),
                   "--export-traction", str(csv), "--export-loads", str(loads_csv),
                   "--out", str(out)])
    assert status == 0
    assert "half-cell force" in capsys.readouterr().out
    result = json.loads(report.read_text())
    for key in ("inputs", "ndof", "iterations", "wall_times_s", "error_potential_l2",
                "error_traction_l2", "half_force_vector_N", "analytic_half_force_vector_N"):
        assert key in result
    assert set(result["wall_times_s"]) == {"mesh", "assemble", "solve", "post"}
    # this package's Appendix B value (the paper's §5.1 COMSOL number is 231 pN)
    assert result["analytic_half_force_x_N"] == pytest.approx(230e-12, abs=1e-12)
    # coarse = p 2 with the paper's face conditions: force error 7.2e-4 (docs/validation/results/ellipsoid.md)
    assert result["half_force_x_N"] == pytest.approx(result["analytic_half_force_x_N"], rel=1e-3)
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert csv.read_text().splitlines()[0] == "x,y,z,fx,fy,fz"
    assert table.shape[1] == 6 and len(table) > 100
    # one row per membrane vertex: all on the ellipsoid x²/a² + y²/b² + z²/c² = 1
    axes = np.array(result["inputs"]["semi_axes_m"])
    assert np.allclose(((table[:, :3] / axes) ** 2).sum(axis=1), 1.0, atol=1e-9)
    assert (out / "ellipsoid_membrane.vtp").is_file()
    # the inputs are echoed with unit suffixes, the electrical section in SI (ideal electrodes)
    assert result["inputs"]["field_V_per_m"] == 1.25e5 and result["inputs"]["frequency_Hz"] == 5e5
    assert result["electrical"]["frequency"] == 5e5 and result["electrical"]["sigma_cell"] == 0.5
    assert result["electrical"]["electrode_capacitance"] == "inf"
    assert result["mesh"]["order"] == 2
    import pyvista as pv

    from rbc_ngs.io import TRACTION, TRANSMEMBRANE_POTENTIAL

    arrays = set(pv.read(out / "ellipsoid_membrane.vtp").point_data)
    assert {TRACTION, TRANSMEMBRANE_POTENTIAL + "_re", TRANSMEMBRANE_POTENTIAL + "_im"} <= arrays
    # consistent nodal loads of the octant's elements at the octant's vertices: four times their
    # x sum is the half-cell force (the same integral, Σ λ_i = 1), y and z are the octant's own
    loads = np.loadtxt(loads_csv, delimiter=",", skiprows=1)
    assert loads_csv.read_text().splitlines()[0] == "x,y,z,fx,fy,fz"
    assert np.array_equal(loads[:, :3], table[:, :3])
    assert 4.0 * loads[:, 3].sum() == pytest.approx(result["half_force_x_N"], rel=1e-9)


@pytest.mark.parametrize("flags, field", [
    (["--semi-axes", "7e-6", "0", "1e-6"], "semi_axes"),
    (["--frequency", "0"], "frequency"),
    (["--order", "0"], "order"),
])
def test_bad_input_is_one_line_on_stderr(flags, field, capsys):
    assert main(["ellipsoid", *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0]


def test_exit_status_of_the_console_command():
    proc = subprocess.run([sys.executable, "-m", "rbc_ngs.cli", "ellipsoid", "--field", "nan"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "field" in proc.stderr


def test_mesher_failure_is_one_line_with_the_shape_and_sizes(monkeypatch, capsys):
    """A netgen failure (forced with netgen's axis-aligned Ellipsoid, whose one-eighth model of
    semi-axes (3, 2, 1) µm does not mesh) → `rbc-ngs: failed: ...`, exit 1, no traceback."""
    from rbc_ngs import geometry
    from test_geometry import aligned_ellipsoid

    monkeypatch.setattr(geometry.domains, "ellipsoid_solid", aligned_ellipsoid)  # read there
    assert main(["ellipsoid", "--semi-axes", "3e-6", "2e-6", "1e-6"]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("rbc-ngs: failed: netgen could not mesh the one-eighth domain of the "
                          "ellipsoid of semi-axes 3e-06, 2e-06, 1e-06 m")
    assert "membrane_h=5e-07 m" in err and "Traceback" not in err


def test_zero_field_is_a_trivial_run_without_nan(tmp_path, capsys):
    """E∞ = 0: zero potential and traction; the relative errors are undefined (null), not NaN."""
    out = tmp_path / "zero.json"
    assert main(["ellipsoid", "--field", "0", "--json", str(out)]) == 0
    result = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert result["half_force_vector_N"] == [0.0, 0.0, 0.0] and result["analytic_half_force_x_N"] == 0.0
    assert result["error_traction_l2"] is None and result["half_force_relative_error"] is None
    assert "nan" not in capsys.readouterr().out.lower()


def test_moved_and_remeshed_meshes_are_as_accurate_as_a_direct_mesh(tmp_path, capsys):
    """Issue 7, point 2: the paper's ellipsoid meshed with semi-axes 15 % / 10 % / 11 % off and
    moved onto it by the coupling's mesh motion (and remeshed): traction error ≤ 2 × that of
    the directly meshed target at the same (coarse) resolution."""
    results = {}
    for name, flags in (("direct", []),
                        ("moved", ["--moved-from", "6.0e-6", "2.55e-6", "1.35e-6"]),
                        ("remeshed", ["--moved-from", "6.0e-6", "2.55e-6", "1.35e-6", "--remesh"])):
        report = tmp_path / f"{name}.json"
        assert main(["ellipsoid", "--resolution", "coarse", "--json", str(report), *flags]) == 0
        results[name] = json.loads(report.read_text())
    assert "mesh moved from" in capsys.readouterr().out
    direct = results["direct"]["error_traction_l2"]
    for name in ("moved", "remeshed"):
        r = results[name]
        assert r["inputs"]["moved_from_m"] == [6.0e-6, 2.55e-6, 1.35e-6]
        assert r["inputs"]["remesh"] == (name == "remeshed")
        assert r["error_traction_l2"] <= 2.0 * direct
        assert abs(r["half_force_relative_error"]) < 5e-3
    assert main(["ellipsoid", "--remesh"]) == 2  # a remesh needs a moved mesh
    assert "moved_from" in capsys.readouterr().err


@pytest.mark.parametrize("target, meshed", [
    ((4.0e-6, 3.5e-6, 2.5e-6), (4.6e-6, 3.2e-6, 2.2e-6)),   # meshed for a sharper ellipsoid
    ((5.5e-6, 2.2e-6, 1.3e-6), (4.8e-6, 2.5e-6, 1.5e-6)),   # meshed for a blunter one
])
def test_moved_meshes_are_within_1_5_times_the_direct_error_on_a_held_out_shape(target, meshed):
    """Issue 17, point 2: ellipsoids not used to develop the projection of the moved membrane
    nor the sizing of a mesh for its target (docs/validation/results/ellipsoid.md), meshed with other
    semi-axes and moved onto the target (and remeshed), coarse: traction error within 1.5 × that
    of the directly meshed target."""
    from rbc_ngs.experiments.ellipsoid import Settings, simulate

    base = dict(semi_axes=target, field=1e5, frequency=2e6, bc="exact")
    direct = simulate(Settings(**base)).to_dict()["error_traction_l2"]
    for remesh in (False, True):
        r = simulate(Settings(**base, moved_from=meshed, remesh=remesh)).to_dict()
        assert r["error_traction_l2"] <= 1.5 * direct, remesh


def test_curvature_ratio_is_that_of_the_ellipsoids_sharpest_points():
    from rbc_ngs.experiments.ellipsoid import Settings, curvature_ratio

    # κ_max = a/c²: 6/1.5² against 5.4/1.7², whatever the order of the semi-axes
    assert curvature_ratio((6.0, 2.5, 1.5), (1.7, 5.4, 2.8)) == pytest.approx(
        (6.0 / 1.5**2) / (5.4 / 1.7**2), rel=1e-14)
    assert curvature_ratio((1.0, 1.0, 1.0), (2.0, 2.0, 2.0)) == pytest.approx(2.0)  # spheres: 1/r
    target, blunter, sharper = (6e-6, 2.5e-6, 1.5e-6), (5.4e-6, 2.8e-6, 1.7e-6), (7e-6, 2e-6, 1e-6)
    preset = Settings(semi_axes=target).mesh["curvature_safety"]
    sized = Settings(semi_axes=target, moved_from=blunter).mesh["curvature_safety"]
    assert sized == pytest.approx(preset * curvature_ratio(target, blunter))
    assert Settings(semi_axes=target, moved_from=blunter,
                    size_for_target=False).mesh["curvature_safety"] == preset
    assert Settings(semi_axes=target, moved_from=sharper).mesh["curvature_safety"] == preset
