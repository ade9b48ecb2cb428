"""The electro-deformation experiment (§5.3) on a tiny chamber mesh: convergence, repeatability,
zero voltage, resume, bad inputs."""
import json

import numpy as np
import pytest

from rbc_ngs import cli, coupling
from rbc_ngs.experiments import electrodeform
from rbc_ngs.experiments.electrodeform import Settings, simulate


def run(settings, **kwargs) -> dict:
    return simulate(settings, **kwargs).to_dict()

# 1.5 µm membrane triangles, p = 1, coarse far field: ≈ 2,500 electric dofs, a minute per run
TINY = dict(voltage_max=1.0, steps=2, membrane_h=1.5e-6, far_h=8e-6, order=1)
NUMBERS = ("voltage_V", "half_force_N", "axial_m", "transverse_m", "polar_m",
           "fixed_point_iterations", "newton_iterations", "electric_ndof", "area_change",
           "volume_change")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    return run(Settings(**TINY), out=out), out


def all_finite(value) -> bool:
    """No NaN or infinity in a result (nested dicts, lists, arrays, numbers)."""
    if isinstance(value, dict):
        return all(all_finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(all_finite(v) for v in value)
    if isinstance(value, (float, np.floating, np.ndarray)):
        return bool(np.all(np.isfinite(value)))
    return True


def _table(steps):
    return np.array([[s[k] for k in NUMBERS] for s in steps], dtype=float)


def _same(a, b):
    """Equal up to round-off: NGSolve's parallel (TaskManager) sums are not bitwise reproducible
    (observed differences ~1e-16 relative, amplified to ~1e-14 by Newton's stopping test); 1e-9
    leaves the fixed point's δ = 1e-3 untouched. Area and volume changes are differences A/A0 − 1
    of numbers near 1, so their round-off is absolute: 1e-12."""
    changes = [NUMBERS.index("area_change"), NUMBERS.index("volume_change")]
    rest = [i for i in range(len(NUMBERS)) if i not in changes]
    return a.shape == b.shape and np.allclose(a[:, rest], b[:, rest], rtol=1e-9, atol=0) \
        and np.allclose(a[:, changes], b[:, changes], rtol=0, atol=1e-12)


def test_tiny_case_converges(tiny):
    result, out = tiny
    steps = result["steps"]
    assert [s["voltage_V"] for s in steps] == [0.25, 1.0] and all(s["scheduled"] for s in steps)
    for s in steps:  # the paper's criterion, δ = 1e-3, met within the iteration bound
        assert s["relative_changes"][-1] < 1e-3
        assert s["fixed_point_iterations"] <= Settings().max_iterations
    # the field stretches the cell along its axis and narrows it across (Fig. 10)
    assert steps[1]["axial_m"] > steps[0]["axial_m"] > 7.7e-6
    assert steps[1]["transverse_m"] < steps[0]["transverse_m"]
    assert steps[1]["half_force_N"] > steps[0]["half_force_N"] > 0
    # area penalty and volume penalty of Table 3 (paper: area ≤ 1 %, volume ≤ 0.5 % at 2.5 V)
    assert abs(result["area_change"]) < 1e-2 and abs(result["volume_change"]) < 5e-3
    written = json.loads((out / "state.json").read_text())
    assert len(written["steps"]) == 2
    # the load applied to the half (sum of its faces' nodal loads ∫ f λ_i dA) is the reported
    # resultant to round-off; both integrate the traction of the same solve at the same points
    for s in steps:
        assert s["applied_half_force_N"] == pytest.approx(s["half_force_vector_N"][0], rel=1e-9)
    # the checkpoint's inputs (compared on --resume) include the sections, as dotted keys
    assert written["inputs"]["voltage_max_V"] == 1.0 and written["inputs"]["membrane_h_m"] == 1.5e-6
    assert written["inputs"]["electrical.electrode_capacitance"] == 144e-3
    assert written["inputs"]["membrane.persistence_length"] == 18.7e-9
    assert written["inputs"]["cell.shape"] == "biconcave"
    # the result echoes the inputs with unit suffixes and the sections in SI
    assert result["inputs"]["gap_m"] == 20e-6 and result["inputs"]["frequency_Hz"] == 5e5
    assert result["electrical"]["sigma_medium"] == 0.05 and result["cell"]["radius"] == 3.91e-6
    assert result["membrane"]["temperature"] == 296.0
    import pyvista as pv

    from rbc_ngs.io import DISPLACEMENT, NODAL_LOAD, TRACTION, TRANSMEMBRANE_POTENTIAL

    vtp = pv.read(out / "membrane_001.vtp")
    arrays = set(vtp.point_data)
    assert {DISPLACEMENT, TRACTION, TRANSMEMBRANE_POTENTIAL + "_re", NODAL_LOAD} <= arrays
    # the nodal loads the shell was given at the last step (the checkpoint's), in N
    assert np.array_equal(vtp.point_data[NODAL_LOAD], written["state"]["load_N"])
    for name in ("electrodeform.csv", "electrodeform.pvd", "fig10.png", "membrane_000.vtp",
                 "membrane_001.vtp"):
        assert (out / name).stat().st_size > 0


def test_tiny_case_is_repeatable(tiny):
    again = run(Settings(**TINY))
    assert _same(_table(again["steps"]), _table(tiny[0]["steps"]))


def test_zero_voltage_leaves_the_cell_unchanged():
    result = run(Settings(**dict(TINY, voltage_max=0.0, steps=1)))
    (step,) = result["steps"]
    assert step["half_force_N"] == 0.0 and step["newton_iterations"] == 0
    assert step["area_change"] == 0.0 and step["volume_change"] == 0.0
    assert step["fixed_point_iterations"] == 1 and step["relative_changes"] == [0.0]
    assert all_finite(result)  # no NaN or infinity anywhere


def test_small_voltages_converge_and_deform_as_the_square_of_the_voltage():
    """Loads ∝ Ψ²: at 1 mV and 10 mV (loads 1e-15 N and below, under the rounding of the internal
    force for the relative tolerance alone) the area change scales by 100; at 1 µV the load is
    under the solver's absolute floor (a strain of 1e-12) and the cell stays as it is."""
    results = {v: run(Settings(**dict(TINY, voltage_max=v, steps=1))) for v in (1e-6, 1e-3, 1e-2)}
    assert all(all_finite(result) for result in results.values())
    area = {v: r["steps"][0]["area_change"] for v, r in results.items()}
    assert area[1e-3] > 0 and area[1e-2] / area[1e-3] == pytest.approx(100, rel=1e-2)
    assert abs(area[1e-6]) <= 1e-12


def test_resume_reproduces_the_uninterrupted_run(tiny, tmp_path, monkeypatch):
    original = electrodeform._checkpoint

    def crash_after_first(*args):
        original(*args)
        raise KeyboardInterrupt  # the run dies right after writing its first step

    monkeypatch.setattr(electrodeform, "_checkpoint", crash_after_first)
    with pytest.raises(KeyboardInterrupt):
        run(Settings(**TINY), out=tmp_path)
    monkeypatch.setattr(electrodeform, "_checkpoint", original)
    assert len(json.loads((tmp_path / "state.json").read_text())["steps"]) == 1
    resumed = run(Settings(**TINY), out=tmp_path, resume=True)
    assert _same(_table(resumed["steps"]), _table(tiny[0]["steps"]))
    with pytest.raises(ValueError, match="voltage_max"):
        run(Settings(**dict(TINY, voltage_max=2.0)), out=tmp_path, resume=True)


def test_remeshing_keeps_the_membrane_and_resumes(tiny, tmp_path, monkeypatch):
    # remesh after every converged step (threshold 1: the quality of a moved mesh is < 1).
    # On the netgen chamber mesh: netgen's volume mesh of a mirror-symmetric surface is decided
    # by round-off ties, so a crashed run's remesh and the uninterrupted one's differ (the steps
    # then agree to the discretisation, 5e-5 relative, not to round-off)
    monkeypatch.setattr(electrodeform, "REMESH_QUALITY", 1.0)
    netgen = dict(TINY, chamber_mesh="netgen")
    uninterrupted = run(Settings(**netgen))
    assert uninterrupted["counts"]["remeshes"] == 2
    # the same mechanics on another electric mesh: same physics up to the electric discretisation
    for a, b in zip(uninterrupted["steps"], tiny[0]["steps"]):
        assert a["axial_m"] == pytest.approx(b["axial_m"], rel=1e-2)
    original = electrodeform._checkpoint

    def crash_after_first(*args):
        original(*args)
        raise KeyboardInterrupt

    monkeypatch.setattr(electrodeform, "_checkpoint", crash_after_first)
    with pytest.raises(KeyboardInterrupt):
        run(Settings(**netgen), out=tmp_path)
    monkeypatch.setattr(electrodeform, "_checkpoint", original)
    assert (tmp_path / "electric_mesh_000.vol").exists()
    resumed = run(Settings(**netgen), out=tmp_path, resume=True)
    assert _same(_table(resumed["steps"]), _table(uninterrupted["steps"]))


def test_degraded_mesh_inside_a_step_is_remeshed_not_split():
    # a mesh motion that fails inside a step (here: any motion, threshold ~1) must lead to a
    # remesh at the converged state and the step solved on the new mesh, not to a split step
    problem = electrodeform.ElectroDeformation(Settings(**TINY))
    zero = np.zeros_like(problem.surface.vertices)
    first = problem.step(electrodeform.State(0.0, zero, zero), 0.5)
    assert problem.counts["remeshes"] == 0
    problem.motion.min_quality = 1.0 - 1e-13
    second = problem.step(first, 1.0)
    assert second.voltage == 1.0 and problem.counts["remeshes"] == 1
    assert second.record["relative_changes"][-1] < 1e-3
    # a fresh mesh (quality 1 at its base) is not remeshed again: the step fails (and
    # continuation splits it)
    problem.remesh(second.u)
    problem.motion.min_quality = 1.0 - 1e-13
    with pytest.raises(coupling.MeshQualityError):
        problem.step(second, 1.2)
    assert problem.counts["remeshes"] == 2


def _mirror_partners(points, signs):
    key = {tuple(k): i for i, k in enumerate(np.round(points / 1e-15).astype(np.int64))}
    return np.array([key[tuple(k)] for k in np.round(points * signs / 1e-15).astype(np.int64)])


def test_mirrored_chamber_gives_a_mirror_symmetric_cell(tiny):
    # the default chamber mesh is mirror-symmetric: so is the deformation, to solver tolerance
    result, _ = tiny
    assert result["mesh"]["chamber"] == "mirrored"
    problem = electrodeform.ElectroDeformation(Settings(**TINY))
    state = problem.step(electrodeform.State(0.0, *(np.zeros_like(problem.surface.vertices),) * 2),
                         1.0)
    x, u = problem.surface.vertices, state.u
    for signs in (np.array([-1, 1, 1]), np.array([1, -1, 1]), np.array([1, 1, -1])):
        partner = _mirror_partners(x, signs)
        assert np.abs(u[partner] - u * signs).max() < 1e-9 * np.abs(u).max()
    low, high = state.record["polar_extent_m"]
    assert abs(low + high) < 1e-9 * high


@pytest.mark.parametrize("changes, field", [
    (dict(voltage_max=-1.0), "voltage_max"),
    (dict(steps=0), "steps"),
    (dict(gap=5e-6), "gap"),
    (dict(acceleration="magic"), "acceleration"),
    (dict(resolution="ultra"), "resolution"),
    (dict(rotation=((1, 0, 0), (0, 1, 0), (0, 0, -1))), "rotation"),  # a reflection
    (dict(electrostatic_tension="yes"), "electrostatic_tension"),
])
def test_bad_inputs_name_the_field(changes, field):
    with pytest.raises(ValueError, match=field):
        Settings(**changes)


@pytest.mark.slow
@pytest.mark.xfail(raises=coupling.FixedPointError, strict=True,
                   reason="with the tension of eq. (5) the fixed point diverges (relative changes "
                          "grow ×2–3 per iteration, measured 2e-3 → 0.44 in 10 iterations at 1 V "
                          "on this mesh): a negative isotropic tension that the bending stiffness "
                          "of the mesh-scale modes cannot resist; a load stiffness (45) or the "
                          "paper's area conservation would be needed")
def test_electrostatic_tension_grows_the_area(tiny):
    """⟨t_Γ⟩ = −¼ C |[Ψ]|² < 0 (eq. (5)) pushes the membrane towards larger area: at the same
    voltage the cell's area grows more than under the Maxwell tractions alone, while the loads it
    adds are self-equilibrated (the cell stays centred; the half-cell force is the Maxwell one).
    The expected behaviour, which the coupled iteration does not reach today (xfail)."""
    result = run(Settings(**dict(TINY, electrostatic_tension=True)))
    plain, tense = tiny[0]["steps"][-1], result["steps"][-1]
    assert tense["area_change"] > plain["area_change"] > 0
    assert tense["applied_half_force_N"] == pytest.approx(tense["half_force_vector_N"][0],
                                                          rel=1e-9)
    assert result["inputs"]["electrostatic_tension"] is True


def test_cli_bad_input_is_one_line_and_exit_2(capsys, tmp_path):
    config = tmp_path / "bad.toml"
    config.write_text('acceleration = "magic"\n')  # a config bypasses argparse's choices
    assert cli.main(["electrodeform", "--config", str(config)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "acceleration" in err
    assert cli.main(["electrodeform", "--voltage-max", "-2"]) == 2
    assert "voltage_max" in capsys.readouterr().err


@pytest.mark.slow
def test_paper_resolution_matches_section_5_3():
    """Acceptance (issue 4): at 2.5 V and `paper` resolution, half-cell force 252 pN ± 5 % and
    diameters 14.1 / 4.64 / 2.44 µm ± 5 % (§5.3), all 8 scheduled steps converged (simulate
    raises otherwise), area change ≤ 1 % and volume change ≤ 0.5 %."""
    r = run(Settings(resolution="paper", acceleration="aitken"))
    last = r["steps"][-1]
    assert last["voltage_V"] == 2.5 and sum(s["scheduled"] for s in r["steps"]) == 8
    assert last["half_force_N"] == pytest.approx(252e-12, rel=0.05)
    for key, paper in zip(("axial_m", "transverse_m", "polar_m"), (14.1e-6, 4.64e-6, 2.44e-6)):
        assert last[key] == pytest.approx(paper, rel=0.05)
    assert abs(r["area_change"]) <= 0.01 and abs(r["volume_change"]) <= 0.005
