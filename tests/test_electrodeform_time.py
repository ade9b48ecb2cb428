"""Time-dependent electro-deformation (issue 20): the amplitude of the envelope, the refusal of an
elastic membrane, the per-cycle summary, and on the tiny chamber mesh: η → 0 reproduces the
static equilibrium at the same Ψ, a creep at constant Ψ reaches it at long times, an ASK cycle
recovers, the dissipation is never negative, the outputs carry the times; a run checkpoints
every accepted state and resumes from it."""
import csv
import dataclasses
import json
import math
import re
import shutil

import numpy as np
import pytest

from rbc_ngs import cli, config
from rbc_ngs.experiments import electrodeform
from rbc_ngs.experiments import electrodeform_files as files
from rbc_ngs.experiments import electrodeform_time as timed
from rbc_ngs.experiments.electrodeform import Settings, simulate
from rbc_ngs.io import checkpoint_check
from rbc_ngs.loading import Loading
from rbc_ngs.mechanics.constitutive import small_strain_moduli
from rbc_ngs.params import MembraneParameters

from conftest import interrupt_after

# the tiny mesh of test_electrodeform: 1.5 µm membrane triangles, p = 1, coarse far field
TINY = dict(voltage_max=1.0, steps=2, membrane_h=1.5e-6, far_h=8e-6, order=1)
MU = small_strain_moduli(MembraneParameters())["shear_modulus"]
DIAMETERS = ("axial_m", "transverse_m", "polar_m")


def viscous(relaxation_time: float) -> MembraneParameters:
    return MembraneParameters(shear_viscosity=relaxation_time * MU)


def _as_json(obj):
    """`obj` as a checkpoint holds it (JSON)."""
    return json.loads(json.dumps(config.plain(obj)))


def test_the_amplitude_is_the_square_root_of_the_load_fraction():
    loading = Loading(kind="ask", period_s=2.0, duty=0.5, cycles=2, low=0.25)
    assert timed.amplitude(loading, 2.0, 0.0) == 0.0
    assert timed.amplitude(loading, 2.0, 0.5) == pytest.approx(2.0)
    assert timed.amplitude(loading, 2.0, 1.5) == pytest.approx(1.0)  # Ψ² ∝ load: √0.25
    sine = Loading(kind="sine", period_s=2.0, cycles=1)
    assert timed.amplitude(sine, 2.0, 0.5) == pytest.approx(2.0 * math.sqrt(0.5))


def test_a_time_dependent_loading_needs_viscosity(capsys):
    with pytest.raises(ValueError, match="shear_viscosity"):
        Settings(**TINY, loading=Loading(kind="ask"))
    code = cli.main(["electrodeform", "--set", "loading.kind=ask"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "shear_viscosity" in err


def test_cycles_take_the_peak_and_the_trough_after_it():
    loading = Loading(kind="ask", period_s=2.0, duty=0.5, cycles=2)
    t = np.arange(9) * 0.5  # creep for 1 s, recovery for 1 s, twice
    axial = np.array([1.0, 1.4, 1.6, 1.2, 1.05, 1.45, 1.62, 1.21, 1.06])
    steps = [{"time_s": s, "axial_m": a, "transverse_m": 2.0 - a, "polar_m": 0.5}
             for s, a in zip(t, axial)]
    rows = timed.cycles(steps, loading)
    assert [r["peak_time_s"] for r in rows] == [1.0, 3.0]
    assert [r["trough_time_s"] for r in rows] == [2.0, 4.0]
    assert rows[0]["peak_axial_change_m"] is None
    assert rows[1]["peak_axial_change_m"] == pytest.approx(0.02)
    assert rows[1]["trough_axial_change_m"] == pytest.approx(0.01)
    assert timed.cycles(steps, Loading(kind="step")) == []


@pytest.fixture(scope="module")
def static():
    """The static equilibrium at 1 V, its fixed point converged far below δ = 1e-3 (the time
    path's late steps, whose shapes barely change, converge to the coupled equilibrium itself)."""
    return simulate(Settings(**dict(TINY, tolerance=1e-6))).to_dict()


def _close(state, reference, tol):
    return max(abs(state[k] - reference[k]) for k in DIAMETERS) < tol


@pytest.mark.slow
def test_a_vanishing_viscosity_reproduces_the_static_equilibrium(static):
    # t_c = 1e-4 s against a hold of 1 s: η → 0 at the times of the load
    result = simulate(Settings(**TINY, membrane=viscous(1e-4), loading=Loading(
        kind="step", hold_s=1.0, release_s=0.0, time_tolerance=1e-2))).to_dict()
    end = result["steps"][-1]
    assert end["time_s"] == 1.0 and end["voltage_V"] == 1.0
    assert _close(end, static["steps"][-1], 5e-9)
    assert all(s["dissipated_J"] >= 0.0 for s in result["steps"])


@pytest.fixture(scope="module")
def ask(tmp_path_factory):
    """One ASK cycle, each phase 12 t_c long (t_c = 0.05 s): (result, out, settings)."""
    out = tmp_path_factory.mktemp("ask")
    settings = Settings(**TINY, membrane=viscous(0.05), loading=Loading(
        kind="ask", period_s=1.2, duty=0.5, cycles=1, time_tolerance=1e-2))
    return simulate(settings, out=out).to_dict(), out, settings


@pytest.mark.slow
def test_creep_reaches_the_static_equilibrium_and_recovers(ask, static):
    result, _, _ = ask
    steps = result["steps"]
    on = [s for s in steps if s["time_s"] <= 0.6]
    assert on[-1]["time_s"] == 0.6 and on[-1]["voltage_V"] == 1.0
    # exp(−12) of the creep is left: 6e-6 of the deformation (1.2 µm), below the coupling's δ
    assert _close(on[-1], static["steps"][-1], 5e-9)
    reference = dict(zip(DIAMETERS, result["reference_diameters_m"]))
    assert _close(steps[-1], reference, 5e-9) and steps[-1]["voltage_V"] == 0.0
    cycle = result["cycles"][0]
    assert cycle["peak_time_s"] == pytest.approx(0.6, abs=0.05)
    assert cycle["trough_time_s"] == pytest.approx(1.2)


@pytest.mark.slow
def test_every_step_dissipates_and_the_outputs_carry_the_times(ask):
    result, out, settings = ask
    steps = result["steps"]
    assert steps[0]["time_s"] == 0.0 and all(s["dissipated_J"] >= 0.0 for s in steps)
    assert result["min_step_dissipated_J"] >= 0.0 and result["dissipated_J"] > 0.0
    times = [s["time_s"] for s in steps]
    assert np.all(np.diff(times) > 0) and 0.6 in times  # the jump is landed on
    assert all(s["fixed_point_iterations"] == 0 for s in steps if s["voltage_V"] == 0.0)
    with open(out / "electrodeform.csv") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["time_s"]) for r in rows] == pytest.approx(times)
    pvd = (out / "electrodeform.pvd").read_text()
    assert [float(t) for t in re.findall(r'timestep="([^"]+)"', pvd)] == pytest.approx(times)
    # every accepted state is checkpointed; resuming the finished run computes nothing
    assert len(list(out.glob("electrodeform_state_*.npz"))) == len(steps)
    assert not (out / "state.json").exists()
    again = simulate(settings, out=out, resume=True).to_dict()
    assert again["steps"] == _as_json(steps) and again["counts"] == result["counts"]
    assert again["resumed"]["converged_steps"] == len(steps)


# a short creep and recovery on TINY (t_c = 0.05 s, 20 ms each): 14 states, 8 of them loaded
CREEP = Settings(**TINY, membrane=viscous(0.05), loading=Loading(
    kind="step", hold_s=0.02, release_s=0.02, time_tolerance=0.1))


@pytest.fixture(scope="module")
def creep(tmp_path_factory):
    """The uninterrupted CREEP run with `out`: (result, out)."""
    out = tmp_path_factory.mktemp("creep")
    return simulate(CREEP, out=out).to_dict(), out


def test_a_time_run_checkpoints_every_accepted_state(creep, tmp_path, monkeypatch):
    """One state file per accepted state at the records' times, one electric file (the last
    state's), the JSON of the records; other inputs and a static run's resume are refused, a new
    run is offered --resume and --overwrite removes the checkpoint, all before any computation."""
    result, out = creep
    steps = result["steps"]
    assert len(list(out.glob("electrodeform_state_*.npz"))) == len(steps) == 14
    assert [p.name for p in out.glob("electrodeform_electric_*.npz")] == [
        "electrodeform_electric_013.npz"]
    checkpoint = files.read_time_checkpoint(out, files.checkpoint_inputs(CREEP, times=[]))
    assert [s.time for s in checkpoint.path.steps] == [s["time_s"] for s in steps]
    assert checkpoint.data["steps"] == _as_json(steps) and checkpoint.state.voltage == 0.0
    with pytest.raises(ValueError, match=r"other inputs \(voltage_max_V\)"):
        simulate(dataclasses.replace(CREEP, voltage_max=1.5), out=out, resume=True)
    with pytest.raises(ValueError, match=r"other inputs \(stops_s\)"):
        simulate(CREEP, out=out, resume=True, stops=[0.01])
    with pytest.raises(ValueError, match=r"holds no checkpoint \(state\.json\)"):
        simulate(Settings(**TINY), out=out, resume=True)
    with pytest.raises(ValueError, match="continue it with --resume"):
        simulate(CREEP, out=out)

    class Started(Exception):
        pass

    def start(settings):
        raise Started

    monkeypatch.setattr(electrodeform.simulation, "ElectroDeformation", start)  # the run builds it
    copy = shutil.copytree(out, tmp_path / "run")
    (copy / "notes.txt").write_text("not an output")
    with pytest.raises(Started):
        simulate(CREEP, out=copy, overwrite=True)
    assert [p.name for p in copy.iterdir()] == ["notes.txt"]


def test_time_resume_refusals_are_one_line(tmp_path, capsys):
    """--resume of a time-dependent run: no checkpoint, or a truncated one, is one line, exit 2."""
    flags = ["electrodeform", "--membrane-h", "1.5e-6", "--far-h", "8e-6", "--order", "1",
             "--set", "membrane.shear_viscosity=1e-7", "--set", "loading.kind=step",
             "--no-progress", "--resume", "--out", str(tmp_path)]
    assert cli.main(flags) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds no checkpoint (electrodeform_state.json)" in err
    (tmp_path / "electrodeform_state.json").write_text('{"inputs": {')
    assert cli.main(flags) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a usable checkpoint" in err and "truncated" in err


def test_a_resumed_time_run_takes_the_uninterrupted_path(creep, tmp_path):
    """Interrupted after three steps (within the loaded phase, its BDF2 history and error control
    under way), the run keeps its checkpoint and its note offers --resume; resumed, it reaches
    the end with the uninterrupted run's states: as many, with the same fixed-point iterations and
    rejections, the states before the resume equal to the solver's reproducibility (1e-9, as in
    test_tweezers), the later times and diameters within the coupling tolerance.

    Why not 1e-9 throughout: the uninterrupted run warm starts the electric CG solve from the
    step before (and keeps its preconditioner, built on an earlier geometry) within a phase of
    constant Ψ, the resumed run starts it cold with a fresh one; both stop at the same residual
    tolerance (1e-8), so their electric solutions, and the coupled states solved from them,
    differ within the solvers' tolerances. The coupled solve of a step stops at the relative
    change tol_c = min(δ, COUPLING_SHARE · time_tolerance · s/‖X_ref‖) (s the largest nodal
    displacement): each state is within about tol_c ‖X_ref‖ = COUPLING_SHARE · time_tolerance · s
    of the step's coupled solution, so two runs' diameters (differences of two coordinates) may
    differ by 2 · COUPLING_SHARE · time_tolerance · s, the bound asserted. The times follow from
    the step lengths that the error ratios of those states set; the coupling tolerance gives
    them no sharper bound than its relative level, COUPLING_SHARE · time_tolerance, at which
    they are compared. Measured: the displacements after the resume 6e-7 of s apart, the times
    8e-7 relatively, the diameters 1e-6 of the deformation (3.7e-13 m). The bounds are far above
    that, so the number of states and the fixed-point iterations and rejections of every step
    are compared too (a resume given only the start and the last state, its BDF2 history lost,
    took 15 states instead of 14)."""
    whole, reference_out = creep
    interrupt = interrupt_after(4)  # the start and three steps

    with pytest.raises(KeyboardInterrupt) as info:
        simulate(CREEP, out=tmp_path, on_step=interrupt)
    assert info.value.__notes__[-1] == ("interrupted after t = 0.006 s of 0.04 s; continue with "
                                        "--resume")
    assert len(list(tmp_path.glob("electrodeform_state_*.npz"))) == 4
    result = simulate(CREEP, out=tmp_path, resume=True).to_dict()
    steps, reference = result["steps"], whole["steps"]
    assert result["resumed"]["converged_steps"] == 4 and result["resumed"]["time_s"] == 0.006
    assert len(steps) == len(reference) == 14
    for key in ("fixed_point_iterations", "rejected_steps"):
        assert [s[key] for s in steps] == [s[key] for s in reference]
    need = checkpoint_check(reference_out)
    scale = max(np.abs(s.u).max() for s in files.TIME_STATES.read(reference_out, need))
    share = timed.COUPLING_SHARE * CREEP.loading.time_tolerance
    for k, (a, b) in enumerate(zip(steps, reference)):
        before = k < 4  # read back from the checkpoint
        assert a["time_s"] == pytest.approx(b["time_s"], rel=1e-9 if before else share)
        for key in DIAMETERS:
            assert a[key] == pytest.approx(b[key], abs=(1e-9 if before else 2 * share) * scale)
    # the wall times and counts cover the whole run
    assert result["counts"]["electric_solves"] == whole["counts"]["electric_solves"]
    assert result["wall_times_s"]["total"] > result["resumed"]["wall_times_s"]["total"]


def test_a_resumed_coupled_step_takes_its_scale_from_the_stored_states():
    """The coupling tolerance's scale s after a resume: the largest nodal displacement of the
    stored states (not only the last one's), as the uninterrupted run has it."""
    from types import SimpleNamespace

    from rbc_ngs.experiments.electrodeform_step import State
    from rbc_ngs.mechanics.dynamics import TimePath, TimeState
    from rbc_ngs.mechanics.newton import SolverStatistics

    rng = np.random.default_rng(1)
    vertices = rng.standard_normal((6, 3))
    problem = SimpleNamespace(surface=SimpleNamespace(vertices=vertices), rebase_quality=None)
    step = timed.CoupledTimeStep(problem, CREEP)
    u = [np.zeros((6, 3)), np.full((6, 3), -3e-7), np.full((6, 3), 2e-7)]
    last = State(1.0, u[2], np.ones((6, 3)))
    step.resume(last, TimePath([TimeState(0.002 * k, 1.0, v) for k, v in enumerate(u)],
                               SolverStatistics()))
    assert step.scale == 3e-7 and step.state is last
