"""The electro-deformation experiment (§5.3) on a tiny chamber mesh: convergence, repeatability,
zero voltage, resume, bad inputs."""
import json
import re

import numpy as np
import pytest

from rbc_ngs import cli, coupling
from rbc_ngs.coupling import mesh as coupling_mesh
from rbc_ngs.experiments import electrodeform, electrodeform_files, electrodeform_step
from rbc_ngs.experiments.electrodeform import Settings, simulate


def run(settings, **kwargs) -> dict:
    return simulate(settings, **kwargs).to_dict()

# 1.5 µm membrane triangles, p = 1, coarse far field: ≈ 2,500 electric dofs, a minute per run
TINY = dict(voltage_max=1.0, steps=2, membrane_h=1.5e-6, far_h=8e-6, order=1)
NUMBERS = ("voltage_V", "half_force_x_N", "axial_m", "transverse_m", "polar_m",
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
    assert steps[1]["half_force_x_N"] > steps[0]["half_force_x_N"] > 0
    # area penalty and volume penalty of Table 3 (paper: area ≤ 1 %, volume ≤ 0.5 % at 2.5 V)
    assert abs(result["area_change"]) < 1e-2 and abs(result["volume_change"]) < 5e-3
    written = json.loads((out / "state.json").read_text())
    assert len(written["steps"]) == 2
    # the load applied to the half (sum of its faces' nodal loads ∫ f λ_i dA) is the reported
    # resultant to round-off; both integrate the traction of the same solve at the same points
    for s in steps:
        assert s["applied_half_force_x_N"] == pytest.approx(s["half_force_vector_N"][0], rel=1e-9)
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
    assert step["half_force_x_N"] == 0.0 and step["newton_iterations"] == 0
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
    original = electrodeform.files.write_checkpoint

    def crash_after_first(*args):
        original(*args)
        raise KeyboardInterrupt  # the run dies right after writing its first step

    monkeypatch.setattr(electrodeform.files, "write_checkpoint", crash_after_first)
    with pytest.raises(KeyboardInterrupt):
        run(Settings(**TINY), out=tmp_path)
    monkeypatch.setattr(electrodeform.files, "write_checkpoint", original)
    assert len(json.loads((tmp_path / "state.json").read_text())["steps"]) == 1
    resumed = run(Settings(**TINY), out=tmp_path, resume=True)
    assert _same(_table(resumed["steps"]), _table(tiny[0]["steps"]))
    with pytest.raises(ValueError, match="voltage_max"):
        run(Settings(**dict(TINY, voltage_max=2.0)), out=tmp_path, resume=True)


def test_remeshing_keeps_the_membrane_and_resumes(tiny, tmp_path, monkeypatch):
    # remesh before every step after the first (threshold 1: the quality of a moved mesh is < 1;
    # the last step's mesh is not remeshed: no step follows). On the netgen chamber mesh:
    # netgen's volume mesh of a mirror-symmetric surface is decided by round-off ties, so a
    # crashed run's remesh and the uninterrupted one's differ (the steps then agree to the
    # discretisation, 5e-5 relative, not to round-off)
    monkeypatch.setattr(coupling_mesh, "REMESH_QUALITY", 1.0)
    netgen = dict(TINY, chamber_mesh="netgen", steps=3)
    uninterrupted = run(Settings(**netgen))
    assert uninterrupted["counts"]["remeshes"] == 2
    # the same mechanics on another electric mesh: same physics up to the electric discretisation
    assert uninterrupted["steps"][-1]["axial_m"] == pytest.approx(tiny[0]["steps"][-1]["axial_m"],
                                                                  rel=1e-2)
    original = electrodeform.files.write_checkpoint
    checkpoints = []

    def crash_after_second(*args):
        checkpoints.append(original(*args))
        if len(checkpoints) == 2:  # the second step started on a remeshed mesh
            raise KeyboardInterrupt
        return checkpoints[-1]

    monkeypatch.setattr(electrodeform.files, "write_checkpoint", crash_after_second)
    with pytest.raises(KeyboardInterrupt):
        run(Settings(**netgen), out=tmp_path)
    monkeypatch.setattr(electrodeform.files, "write_checkpoint", original)
    assert (tmp_path / "electric_mesh_001.vol").exists()
    resumed = run(Settings(**netgen), out=tmp_path, resume=True)
    assert _same(_table(resumed["steps"]), _table(uninterrupted["steps"]))


def test_degraded_mesh_inside_a_step_is_remeshed_not_split():
    # a mesh motion that fails inside a step (here: any motion, threshold ~1) must lead to a
    # remesh at the converged state and the step solved on the new mesh, not to a split step
    problem = electrodeform_step.ElectroDeformation(Settings(**TINY))
    zero = np.zeros_like(problem.surface.vertices)
    first = problem.step(electrodeform_step.State(0.0, zero, zero), 0.5)
    assert problem.counts["remeshes"] == 0
    problem._prepare_mesh(first.u)  # as the next step starts: the motion's base is first.u
    problem.motion.min_quality = 1.0 - 1e-13
    second = problem.step(first, 1.0)
    assert second.voltage == 1.0 and problem.counts["remeshes"] == 1
    assert second.record["relative_changes"][-1] < 1e-3
    # a fresh mesh (quality 1 at its base) is not remeshed again: the step fails (and
    # continuation splits it)
    problem.motion.min_quality = 0.1
    problem.motion.apply(second.u)
    problem.remesh(second.u)
    problem.motion.min_quality = 1.0 - 1e-13
    with pytest.raises(coupling.MeshQualityError):
        problem.step(second, 1.2)
    assert problem.counts["remeshes"] == 2


def test_a_failed_remesh_after_a_converged_step_keeps_the_step(monkeypatch):
    # remesh before every step after the first (threshold 1), but no valid new mesh can be made:
    # the converged step stands and the moved mesh goes on (rebased), as the next step shows
    def no_mesh(*args, **kwargs):
        raise coupling.MeshQualityError("remeshing made an inverted curved element")

    monkeypatch.setattr(coupling_mesh, "REMESH_QUALITY", 1.0)
    monkeypatch.setattr(coupling_mesh, "remesh", no_mesh)
    problem = electrodeform_step.ElectroDeformation(Settings(**TINY))
    zero = np.zeros_like(problem.surface.vertices)
    first = problem.step(electrodeform_step.State(0.0, zero, zero), 0.5)
    second = problem.step(first, 1.0)
    assert problem.counts["remeshes"] == 0
    assert np.array_equal(problem.motion.state()["displacement"], first.u)  # rebased there
    assert second.voltage == 1.0 and second.record["relative_changes"][-1] < 1e-3


def _mirror_partners(points, signs):
    key = {tuple(k): i for i, k in enumerate(np.round(points / 1e-15).astype(np.int64))}
    return np.array([key[tuple(k)] for k in np.round(points * signs / 1e-15).astype(np.int64)])


def test_mirrored_chamber_gives_a_mirror_symmetric_cell(tiny):
    # the default chamber mesh is mirror-symmetric: so is the deformation, to solver tolerance
    result, _ = tiny
    assert result["mesh"]["chamber"] == "mirrored"
    problem = electrodeform_step.ElectroDeformation(Settings(**TINY))
    state = problem.step(electrodeform_step.State(0.0, *(np.zeros_like(problem.surface.vertices),) * 2),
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
def test_electrostatic_tension_grows_the_area_and_the_fixed_point_converges(tiny):
    """⟨t_Γ⟩ = −¼ C |[Ψ]|² < 0 (eq. (5)) pushes the membrane towards larger area: at the same
    voltage the cell's area grows more than under the Maxwell tractions alone (measured 3.6e-2
    against 1.8e-3 at 1 V), while the loads it adds are self-equilibrated (the half-cell force is
    the Maxwell one: the applied load is the reported one). With the tension's stiffness in the
    Newton solve the fixed point converges to a fixed point: the end point at δ = 1e-3 lies
    within δ of the one at δ = 1e-6 (a contraction: its last change is below δ, the error of the
    accepted state below the next change)."""
    tense = run(Settings(**dict(TINY, electrostatic_tension=True)))
    tight = run(Settings(**dict(TINY, electrostatic_tension=True, tolerance=1e-6)))
    plain, last, exact = tiny[0]["steps"][-1], tense["steps"][-1], tight["steps"][-1]
    assert last["area_change"] > 10 * plain["area_change"] > 0
    assert last["applied_half_force_x_N"] == pytest.approx(last["half_force_vector_N"][0],
                                                         rel=1e-9)
    for key in ("axial_m", "transverse_m", "polar_m", "half_force_x_N"):
        assert last[key] == pytest.approx(exact[key], rel=1e-3)
    # a relative change δ of the coordinates changes the area by at most ~2δ
    assert last["area_change"] == pytest.approx(exact["area_change"], abs=2e-3)
    assert exact["relative_changes"][-1] < 1e-6
    assert tense["inputs"]["electrostatic_tension"] is True


def test_cli_bad_input_is_one_line_and_exit_2(capsys, tmp_path):
    config = tmp_path / "bad.toml"
    config.write_text('acceleration = "magic"\n')  # a config bypasses argparse's choices
    assert cli.main(["electrodeform", "--config", str(config)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "acceleration" in err
    assert cli.main(["electrodeform", "--voltage-max", "-2"]) == 2
    assert "voltage_max" in capsys.readouterr().err


def test_error_estimate_compares_the_run_with_one_at_twice_the_membrane_mesh_size(tiny, capsys):
    """--error-estimate: the coarser run has fewer membrane triangles, each end-point number's
    estimate is Roache's two-level one with the assumed order (rbc_ngs.convergence), the summary
    prints value ± estimate. Refused in one line: a coarser run that is not coarser (the tiny
    case's 1.5 µm is already the curvature's size), a time-dependent run (before any work)."""
    with pytest.raises(ValueError, match="no fewer membrane triangles"):
        electrodeform.estimate_error(Settings(**TINY), tiny[0])
    settings = Settings(**dict(TINY, membrane_h=0.5e-6, voltage_max=0.5, steps=1))
    result = run(settings, error_estimate=True)
    estimates = result["error_estimate"]
    assert estimates["coarser_membrane_h_m"] == pytest.approx(1e-6)
    for key in electrodeform.ESTIMATED:
        e = estimates[key]
        assert e["value"] == result["steps"][-1][key] and e["sizes"][0] > e["sizes"][1]
        r, p = e["sizes"][0] / e["sizes"][1], electrodeform.ORDERS[key]
        assert e["order"] == p and not e["observed"]
        assert e["error"] == pytest.approx(3 * abs(e["values"][1] - e["values"][0]) / (r**p - 1))
    assert "discretisation error estimate" in electrodeform._error_line(estimates)
    assert cli.main(["electrodeform", "--error-estimate", "--set", "loading.kind=step",
                     "--set", "membrane.shear_viscosity=1e-6"]) == 2
    assert "--error-estimate" in capsys.readouterr().err


@pytest.mark.slow
def test_paper_resolution_matches_section_5_3():
    """Acceptance (issue 4): at 2.5 V and `paper` resolution, half-cell force 252 pN ± 5 % and
    diameters 14.1 / 4.64 / 2.44 µm ± 5 % (§5.3), all 8 scheduled steps converged (simulate
    raises otherwise), area change ≤ 1 % and volume change ≤ 0.5 %."""
    r = run(Settings(resolution="paper", acceleration="aitken"))
    last = r["steps"][-1]
    assert last["voltage_V"] == 2.5 and sum(s["scheduled"] for s in r["steps"]) == 8
    assert last["half_force_x_N"] == pytest.approx(252e-12, rel=0.05)
    for key, paper in zip(("axial_m", "transverse_m", "polar_m"), (14.1e-6, 4.64e-6, 2.44e-6)):
        assert last[key] == pytest.approx(paper, rel=0.05)
    assert abs(r["area_change"]) <= 0.01 and abs(r["volume_change"]) <= 0.005


# ---------------------------------------------------------------------------------------------
# nothing lost, nothing silent (issue 8): folders, checkpoints, failures, interrupts
# ---------------------------------------------------------------------------------------------

def _flags(out, *more):
    """The command line of TINY with its outputs in `out`."""
    return ["electrodeform", "--voltage-max", "1.0", "--steps", "2", "--membrane-h", "1.5e-6",
            "--far-h", "8e-6", "--order", "1", "--quiet", "--out", str(out), *more]


class _Started(Exception):
    """Raised where a run would start computing (the coupled problem is built)."""


@pytest.fixture
def no_computation(monkeypatch):
    def start(settings):
        raise _Started

    monkeypatch.setattr(electrodeform.simulation, "ElectroDeformation", start)  # the run builds it


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_a_folder_with_outputs_is_refused_unless_resume_or_overwrite(tmp_path, capsys,
                                                                     no_computation):
    ours = ["state.json", "state.json.tmp", "membrane_000.vtp", "membrane_012.vtp",
            "electric_mesh_001.vol", "electrodeform.csv", "electrodeform.pvd", "fig10.png"]
    theirs = ["notes.txt", "membrane_final.vtp", "result.json", "fig10.pdf"]
    for name in ours + theirs:
        (tmp_path / name).write_text("earlier\n")
    assert cli.main(_flags(tmp_path)) == 2
    line = _one_line(capsys)
    assert str(tmp_path) in line and "state.json" in line
    assert "--resume" in line and "--overwrite" in line
    with pytest.raises(ValueError, match="earlier run"):  # the library refuses it too
        simulate(Settings(**TINY), out=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(ours + theirs)  # untouched
    assert cli.main(_flags(tmp_path, "--resume", "--overwrite")) == 2
    assert "exclude each other" in _one_line(capsys)
    # --overwrite removes this program's outputs, only them, before it starts computing
    with pytest.raises(_Started):
        cli.main(_flags(tmp_path, "--overwrite"))
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(theirs)
    with pytest.raises(_Started):  # a folder holding none of them needs no flag
        cli.main(_flags(tmp_path))


def test_resume_needs_a_checkpoint(tmp_path, capsys, no_computation):
    missing, empty = tmp_path / "missing", tmp_path / "empty"
    empty.mkdir()
    for folder, what in ((missing, "does not exist"), (empty, "holds no checkpoint")):
        assert cli.main(_flags(folder, "--resume")) == 2
        line = _one_line(capsys)
        assert str(folder) in line and what in line and "without --resume" in line
    assert not missing.exists()
    assert cli.main(["electrodeform", "--resume"]) == 2
    assert "--resume needs --out" in _one_line(capsys)


def _corrupt(kind, data: dict, text: str):
    """The text of a state.json corrupted by `kind` (from a good one, `data` parsed)."""
    state = data["state"]
    if kind == "truncated":
        return text[: len(text) // 2]
    if kind == "empty list":
        return "[]"
    if kind == "missing key":
        del state["load_N"]
    if kind == "NaN displacement":
        state["u_m"][3][1] = "nan"  # how write_json writes a NaN
    if kind == "NaN literal":
        return text.replace(str(state["u_m"][3][1]), "NaN", 1)
    if kind == "missing mesh":  # a remeshed checkpoint whose .vol is gone
        state["remeshed"] = {"displacement": state["u_m"], "file": "electric_mesh_000.vol"}
    if kind == "no steps":
        data["steps"] = []
    return json.dumps(data)


@pytest.mark.parametrize("kind, named", [
    ("truncated", "state.json"), ("empty list", "state.json"), ("missing key", "load_N"),
    ("NaN displacement", "NaN"), ("NaN literal", "NaN"), ("no steps", "steps"),
    ("missing mesh", "electric_mesh_000.vol"),
])
def test_corrupt_checkpoint_is_one_line_exit_2(kind, named, tiny, tmp_path, capsys,
                                               no_computation):
    text = (tiny[1] / "state.json").read_text()
    (tmp_path / "state.json").write_text(_corrupt(kind, json.loads(text), text))
    assert cli.main(_flags(tmp_path, "--resume")) == 2
    line = _one_line(capsys)
    assert named in line and "--overwrite" in line, line
    assert str(tmp_path / ("electric_mesh_000.vol" if kind == "missing mesh" else "state.json")) \
        in line


def test_failed_run_keeps_its_steps_and_resumes_with_other_solver_controls(tiny, tmp_path,
                                                                           capsys):
    """The second step of TINY takes more fixed-point iterations than the first: with one fewer
    than it needs, no split and the fixed point alone (auto would switch to Newton), it fails;
    the converged first step's outputs are written and the
    run is rescued by --resume with more iterations (a solver control, which may change),
    reproducing the uninterrupted run, its wall times and counts covering both parts."""
    first, second = (s["fixed_point_iterations"] for s in tiny[0]["steps"])
    assert first < second  # the test's premise
    allowed = second - 1
    assert cli.main(_flags(tmp_path, "--max-iterations", str(allowed), "--max-splits", "0",
                           "--coupling", "fixed-point")) == 1
    line = _one_line(capsys)
    assert line.startswith("rbc-ngs: failed: no equilibrium at Ψ = 1 V (step 2 of 2")
    assert "(to Ψ = 0.25 V)" in line and str(tmp_path) in line and "--resume" in line
    assert ".path" not in line and f"fixed point not converged in {allowed} iterations" in line
    table = np.loadtxt(tmp_path / "electrodeform.csv", delimiter=",", skiprows=1, ndmin=2)
    assert table.shape == (1, len(electrodeform_files.CSV_COLUMNS)) and table[0, 0] == 0.25
    assert 'file="membrane_000.vtp"' in (tmp_path / "electrodeform.pvd").read_text()
    assert (tmp_path / "fig10.png").stat().st_size > 0
    failed = json.loads((tmp_path / "state.json").read_text())
    # the work on the failed step is counted: one electric solve per fixed-point iteration
    assert failed["counts"]["electric_solves"] == first + allowed

    report = tmp_path / "result.json"
    assert cli.main(_flags(tmp_path, "--resume", "--json", str(report))) == 0
    assert "resumed after 1 converged steps" in capsys.readouterr().out
    resumed = json.loads(report.read_text())
    assert _same(_table(resumed["steps"]), _table(tiny[0]["steps"]))
    assert resumed["inputs"]["max_iterations"] == Settings().max_iterations
    earlier = resumed["resumed"]
    assert earlier["converged_steps"] == 1 and earlier["voltage_V"] == 0.25
    assert earlier["counts"] == failed["counts"] and earlier["wall_times_s"] == failed["wall_times_s"]
    for key in ("electric_solves", "mechanical_solves", "mesh_updates"):  # one per iteration
        assert resumed["counts"][key] == tiny[0]["counts"][key] + allowed
    times, before = resumed["wall_times_s"], earlier["wall_times_s"]
    assert times.keys() == before.keys() and all(times[k] >= before[k] for k in times)
    assert times["mesh"] >= 2 * min(before["mesh"], times["mesh"] - before["mesh"])  # two meshings
    assert resumed["coupling_overhead"] == pytest.approx(
        (times["motion"] + times["transfer"]) / times["total"])
    assert tiny[0]["resumed"] is None


def test_sigint_is_one_line_exit_130_and_keeps_the_converged_steps(tmp_path):
    """A real SIGINT to `rbc-ngs electrodeform` once its first step is checkpointed (12 steps; the
    step it stops after is read from the message)."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    # a suite started in the background of a shell inherits SIGINT ignored, and Python then
    # installs no KeyboardInterrupt handler: the child gets the default disposition, as in a terminal
    run = subprocess.Popen([sys.executable, "-m", "rbc_ngs.cli", *_flags(tmp_path, "--steps", "12")],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 900
        while not (tmp_path / "state.json").exists() and run.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        assert run.poll() is None, run.communicate()
        run.send_signal(signal.SIGINT)
        out, err = run.communicate(timeout=300)
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 130, err
    [line] = err.splitlines()
    told = re.fullmatch(r"rbc-ngs: interrupted after step (\d+) of 12 \(Ψ = (\S+) V\); "
                        r"continue with --resume", line)
    assert told, line
    done = int(told[1])
    assert 1 <= done < 12
    assert len(json.loads((tmp_path / "state.json").read_text())["steps"]) == done
    table = np.loadtxt(tmp_path / "electrodeform.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(table) == done and f"{table[-1, 0]:.4g}" == told[2]  # as printed
    assert (tmp_path / "fig10.png").exists() and not list(tmp_path.glob("*.tmp"))


def test_newton_failure_is_told_in_the_terms_of_the_options():
    """The message of a step whose Newton solve failed: the potential, the step, the splits,
    Newton's reason; not the load factors of the inner load path nor its `.path`."""
    from types import SimpleNamespace

    from rbc_ngs import coupling
    from rbc_ngs.mechanics.newton import ConvergenceError

    path = SimpleNamespace(steps=[SimpleNamespace(load_factor=0.0), SimpleNamespace(load_factor=0.58)])
    try:
        try:
            raise ArithmeticError("no convergence in 25 iterations (residual 2.4e-23)")
        except ArithmeticError:
            raise ConvergenceError("load step 0 -> 1 failed at load factor 0.6 after 8 sub-step "
                                   "halvings; the last converged state is in .path", path,
                                   0.6) from None
    except ConvergenceError as exc:
        failure = exc
    schedule = coupling.voltage_schedule(2.5, 8)
    steps = [{"scheduled": True, "voltage_V": v} for v in schedule[:4]]
    error = electrodeform._failed(failure, Settings(), {"start": 0.625, "voltage": 0.8},
                                  schedule, steps, None)
    assert isinstance(error, ConvergenceError) and error.path is path
    message = str(error)
    assert message.startswith("no equilibrium at Ψ = 0.8 V (step 5 of 8, a split of the step "
                              "from 0.625 V to 0.9766 V, after 4 splits): no mechanical "
                              "equilibrium: Newton's method got through 58% of")
    assert "(no convergence in 25 iterations (residual 2.4e-23))" in message
    assert message.endswith("4 converged steps (to Ψ = 0.625 V) not saved (no --out)")
    assert ".path" not in message and "load factor" not in message


def test_stops_on_step_and_outputs_of_the_entry_style():
    """`stops` adds potentials to the schedule (a fit's measured ones), `on_step` sees a copy of
    every converged step's record, and `Result.outputs()` are the registered outputs of the last
    step."""
    seen = []
    result = simulate(Settings(**TINY), stops=[0.5], on_step=seen.append)
    steps = result.to_dict()["steps"]
    assert [s["voltage_V"] for s in steps] == [0.25, 0.5, 1.0] == [s["voltage_V"] for s in seen]
    seen[-1]["axial_m"] = -1.0  # the run's own records are not the callback's
    assert steps[-1]["axial_m"] > 0
    outputs = result.outputs()
    assert outputs["axial_m"] == steps[-1]["axial_m"]
    assert outputs["axial_stretch"] == steps[-1]["axial_m"] / \
        result.to_dict()["reference_diameters_m"][0]
    with pytest.raises(ValueError, match="stops"):
        simulate(Settings(**TINY), stops=[2.0])


@pytest.mark.slow  # 28 s (a tiny run's mesh, one step and the end state's G)
def test_a_path_following_that_reaches_voltage_max_is_the_runs_result(tmp_path, monkeypatch):
    """When the steps fail and the path-following reaches Ψ_max, its end state is the run's
    result (critical.end_state: the map G evaluated once more there), the record saying that
    the continuation reached it; a resume of that folder has no step left. Stand-ins: the
    second step fails, and the path is one state at Ψ_max."""
    from types import SimpleNamespace

    from rbc_ngs.coupling.arclength import Path, PathState
    from rbc_ngs.experiments.electrodeform import critical, simulation

    solve = simulation._Run.step

    def step(run, current, voltage):
        if voltage > 0.25:
            raise coupling.FixedPointError("stand-in: no fixed point")
        return solve(run, current, voltage)

    def analyse(problem, state, voltage_max, out):
        system = SimpleNamespace(seed=state, size=problem.cell_size, lam_ref=voltage_max ** 2)
        u = state.u.ravel() / system.size
        path = Path([PathState(u, 1.0, np.zeros(u.size + 1), 0.1)], [])
        return "stand-in finding", {"kind": None}, critical.end_state(problem, system, path)

    monkeypatch.setattr(simulation._Run, "step", step)
    monkeypatch.setattr(critical, "analyse", analyse)
    settings = Settings(**dict(TINY, coupling="newton", max_splits=0))
    result = run(settings, out=tmp_path)
    first, last = result["steps"]
    assert first["coupling_used"] == "newton" and last["coupling_used"] == "continuation"
    assert last["voltage_V"] == 1.0 and last["half_force_x_N"] > 5 * first["half_force_x_N"] > 0
    assert result["path_following"] == "stand-in finding"
    assert result["critical_point"] == {"kind": None}
    assert (tmp_path / "electrodeform.csv").read_text().count("\n") == 3  # header, two steps
    monkeypatch.setattr(simulation._Run, "step", lambda *a: pytest.fail("a step was solved"))
    resumed = run(settings, out=tmp_path, resume=True)
    assert np.array_equal(_table(resumed["steps"]), _table(result["steps"]))


def test_a_run_stopped_by_its_time_limit_says_that_no_critical_point_was_looked_for():
    """A time limit (a study's --timeout) stops a run inside a step: not a failed step (no
    split, no path-following), and its message says so, where it stopped and what was kept."""
    from rbc_ngs import timelimit

    with timelimit.limit(0.0), pytest.raises(timelimit.TimeLimitExceeded) as info:
        simulate(Settings(**TINY))
    message = str(info.value)
    assert message.startswith("the time limit of 0 s was reached (")
    assert "in the step to Ψ = 0.25 V; no critical point was looked for" in message
    assert message.endswith("stopped before the first step converged")
    assert info.value.solution is None
