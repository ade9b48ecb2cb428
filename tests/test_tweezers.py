"""Optical-tweezers experiment (paper §5.2): rigid beads, symmetric supports, Mills (2004) comparison."""
import json

import numpy as np
import pytest

from rbc_ngs import config
from rbc_ngs.cli import main
from rbc_ngs.experiments import tweezers
from rbc_ngs.io import DISPLACEMENT, PRINCIPAL_STRETCHES, TENSION
from rbc_ngs.mechanics import ShellModel
from rbc_ngs.geometry import RBC_RADIUS, MembraneSurface, biconcave_profile, cell_surface

from conftest import interrupt_after


def symmetric_cell(n_meridian=12, n_azimuth=32):
    """Biconcave surface (eq. 58) meshed on a grid of the meridian angle t (r = R sin t) and the
    azimuth φ, each quad split into four triangles about its centre, fans at the poles: the mesh is
    mirror symmetric about x = 0, y = 0 and z = 0 (n_meridian even, n_azimuth divisible by 4)."""
    R = RBC_RADIUS

    def point(t, phi):
        r = R * np.sin(t)
        return [r * np.cos(phi), r * np.sin(phi), np.sign(np.cos(t)) * biconcave_profile(r)]

    t = np.pi * np.arange(1, n_meridian) / n_meridian
    phi = 2 * np.pi * np.arange(n_azimuth) / n_azimuth
    ring = [[point(a, b) for b in phi] for a in t]
    centre = [[point(a + np.pi / (2 * n_meridian), b + np.pi / n_azimuth) for b in phi] for a in t[:-1]]
    v = np.array([point(0.0, 0.0), point(np.pi, 0.0)] + sum(ring, []) + sum(centre, []))
    node = lambda i, j: 2 + i * n_azimuth + j % n_azimuth
    mid = lambda i, j: 2 + len(t) * n_azimuth + i * n_azimuth + j
    tris = [(0, node(0, j), node(0, j + 1)) for j in range(n_azimuth)]
    tris += [(1, node(len(t) - 1, j + 1), node(len(t) - 1, j)) for j in range(n_azimuth)]
    for i in range(len(t) - 1):
        for j in range(n_azimuth):
            a, b, c, d = node(i, j), node(i, j + 1), node(i + 1, j + 1), node(i + 1, j)
            m = mid(i, j)
            tris += [(a, m, b), (b, m, c), (c, m, d), (d, m, a)]
    tris = np.array(tris)
    a, b, c = (v[tris[:, k]] for k in range(3))
    if np.einsum("ij,ij->", a, np.cross(b, c)) < 0:
        tris = tris[:, ::-1]
    return MembraneSurface(vertices=v, triangles=tris, vertex_numbers=np.arange(len(v)))


@pytest.fixture(scope="module")
def coarse():
    """Default model (mirrored one-eighth mesh, symmetric displacements) at coarse resolution, two
    load steps to 40 pN (the soft, strongly nonlinear start of Fig. 7)."""
    return tweezers.simulate(tweezers.Settings(force_max=40e-12, steps=2, resolution="coarse"))


@pytest.fixture(scope="module")
def supported():
    """No symmetry imposed, four pole supports, on a mirror-symmetric mesh (1,344 triangles, 5
    nodes per contact area), one load step to 20 pN."""
    return tweezers.simulate(tweezers.Settings(force_max=20e-12, steps=1, symmetry="none"),
                             surface=symmetric_cell())


def mirror_permutation(vertices, axis):
    """Index of the mirror image (about the plane x_axis = 0) of every vertex."""
    flip = np.ones(3)
    flip[axis] = -1
    key = {tuple(np.round(p / 1e-15).astype(np.int64)): i for i, p in enumerate(vertices)}
    return np.array([key[tuple(np.round(p * flip / 1e-15).astype(np.int64))] for p in vertices]), flip


def test_eighth_mesh_is_closed_mirror_symmetric_and_the_energy_mirror_invariant():
    """The mirrored mesh has every mirror image of every vertex, and the discrete energy of a
    displacement equals that of its mirror image, so a symmetric equilibrium of the reduced problem
    is an equilibrium of the full cell (symmetric criticality)."""
    surface = tweezers.eighth_cell_surface(tweezers.RESOLUTIONS["coarse"])
    model = ShellModel(surface.vertices, surface.triangles)
    assert model.euler_characteristic == 2
    u = 0.05e-6 * np.random.default_rng(0).standard_normal(surface.vertices.shape)
    for axis in range(3):
        perm, flip = mirror_permutation(surface.vertices, axis)
        mirrored = (u * flip)[perm]
        assert model.energy(mirrored)["total"] == pytest.approx(model.energy(u)["total"], rel=1e-12)


@pytest.mark.parametrize("case", ["coarse", "supported"])
def test_rigid_beads_share_one_axial_displacement(case, request):
    solution = request.getfixturevalue(case)
    X = solution.surface.vertices
    for sign in (1, -1):
        nodes = tweezers.contact_nodes(X, [sign * RBC_RADIUS, 0, 0], 1.1e-6)
        ux = solution.path.steps[-1].u[nodes, 0]
        np.testing.assert_array_equal(ux, ux[0])
        assert sign * ux[0] > 0  # pulled outwards


@pytest.mark.parametrize("case", ["coarse", "supported"])
def test_constraint_reactions_vanish(case, request):
    """Minimal supports under self-equilibrated loads, or symmetry constraints of a mirror-invariant
    energy, carry no reaction: what is left is Newton's out-of-balance (residual_tol 1e-8 of the
    load) times O(1) lever ratios."""
    assert request.getfixturevalue(case).to_dict()["max_reaction_relative"] <= 1e-6


@pytest.mark.parametrize("case", ["coarse", "supported"])
def test_response_is_symmetric(case, request):
    """Mesh, loads and constraints are mirror symmetric about x = 0, y = 0 and z = 0, so the
    deformed cell is symmetric to the solver's tolerance (residual 1e-8 of the load): the beads move
    apart by equal amounts and the cell stays centred. With the pole supports this is a result;
    with the symmetric displacements it checks their construction, node by node. (The structured
    mesh's elements have lattice axes g1 that are not mirror images of each other, so its energy is
    mirror invariant only up to the lattice's third-order anisotropy, ~1e-5: no node-wise check.)"""
    solution = request.getfixturevalue(case)
    X = solution.surface.vertices
    u = solution.path.steps[-1].u
    right, left = (u[tweezers.contact_nodes(X, [s * RBC_RADIUS, 0, 0], 1.1e-6)[0], 0] for s in (1, -1))
    assert abs(right + left) <= 1e-6 * (right - left)
    x = X + u
    for k in range(3):
        assert abs(x[:, k].max() + x[:, k].min()) <= 1e-6 * (x[:, k].max() - x[:, k].min())
        if case == "coarse":
            perm, flip = mirror_permutation(X, k)
            np.testing.assert_allclose((u * flip)[perm], u, rtol=0, atol=1e-9 * np.abs(u).max())


def test_load_path_stops_at_the_measured_forces():
    factors = tweezers.load_factors(4, 40e-12)
    np.testing.assert_allclose(factors, [0, 0.25, 15.99 / 40, 19.34 / 40, 0.5, 0.75, 30.75 / 40,
                                         38.37 / 40, 1.0])


def test_diameters_monotone_in_force(coarse):
    steps = coarse.to_dict()["steps"]
    assert [s["force_N"] for s in steps] == pytest.approx([0.0, 20e-12, 40e-12])
    assert coarse.to_dict()["inputs"]["symmetry"] == "eighth"
    axial = np.array([s["axial_m"] for s in steps])
    transverse = np.array([s["transverse_m"] for s in steps])
    assert np.all(np.diff(axial) > 0) and np.all(np.diff(transverse) < 0)
    assert all(s["newton_iterations"] > 0 and s["substeps"] >= 1 for s in steps[1:])


def test_result_reports_inputs_counts_and_times(coarse):
    r = coarse.to_dict()
    assert r["inputs"]["force_max_N"] == 40e-12 and r["inputs"]["steps"] == 2
    assert r["elements"] == len(coarse.surface.triangles) and r["ndof"] == 3 * r["vertices"]
    assert r["newton_iterations"] == sum(s["newton_iterations"] for s in r["steps"])
    assert r["solver"]["linear_solves"] == r["newton_iterations"]  # one solve per iteration
    assert r["wall_times_s"]["solve"] > 0
    json.dumps(tweezers.summary(r))


def test_newton_counts_include_rejected_substeps(monkeypatch):
    """With at most 6 iterations per sub-step some sub-steps fail and are halved; the reported
    counts still add up to every Newton correction computed (one linear solve each)."""
    from rbc_ngs.mechanics.newton import NewtonOptions

    monkeypatch.setattr(tweezers.simulation, "NewtonOptions",
                        lambda **options: NewtonOptions(max_iterations=6, **options))
    r = tweezers.simulate(tweezers.Settings(force_max=20e-12, steps=1, resolution="coarse")).to_dict()
    assert r["solver"]["rejected_substeps"] > 0
    assert r["newton_iterations"] == sum(s["newton_iterations"] for s in r["steps"]) \
        == r["solver"]["linear_solves"]


@pytest.mark.parametrize("force", [1e-16, 1e-14])
def test_small_forces_converge_to_the_linear_response(force):
    """Bead forces of 1e-16 N and 1e-14 N (the internal force is rounded at ~1e-22 N, the
    relative tolerance asks for 1e-24 N): the state is the linearised response K⁻¹q at u = 0 up
    to the geometric nonlinearity, which is O(F) (measured 3e-5 at 1e-16 N, 3e-3 at 1e-14 N)."""
    solution = tweezers.simulate(tweezers.Settings(force_max=force, steps=1, resolution="coarse"))
    state = solution.path.steps[-1]
    X = solution.surface.vertices
    beads = tuple(tweezers.contact_nodes(X, [s * RBC_RADIUS, 0.0, 0.0], 1.1e-6) for s in (1, -1))
    constraints, _ = tweezers.symmetric_constraints(X, beads)
    tangent = solution.model.tangent(np.zeros_like(X))
    linear = tangent.solver(transform=constraints.T)(state.external_force.ravel()).reshape(-1, 3)
    assert state.newton_iterations > 0
    np.testing.assert_allclose(state.u, linear, rtol=0, atol=0.05 * force / 1e-14
                               * np.abs(linear).max())


def test_outputs(coarse, tmp_path):
    tweezers.write_outputs(coarse, tmp_path)
    n = len(coarse.path.steps)
    assert sorted(p.name for p in tmp_path.glob("*.vtp")) == [f"tweezers_{k:03d}.vtp" for k in range(n)]
    assert (tmp_path / "tweezers.pvd").read_text().count("<DataSet") == n
    table = np.loadtxt(tmp_path / "tweezers_diameters.csv", delimiter=",", skiprows=1)
    assert table.shape[0] == len(coarse.to_dict()["steps"]) == 3
    assert (tmp_path / "tweezers_diameters.png").stat().st_size > 0
    import pyvista as pv

    mesh = pv.read(tmp_path / f"tweezers_{n - 1:03d}.vtp")
    assert {DISPLACEMENT} <= set(mesh.point_data)
    assert {PRINCIPAL_STRETCHES, TENSION} <= set(mesh.cell_data)


def test_mills_data_and_comparison():
    data = tweezers.load_mills2004()
    assert data["force_N"].size == 13 and data["force_N"][-1] == pytest.approx(192.69e-12)
    assert np.all(data["axial_lo_m"] < data["axial_m"]) and np.all(data["axial_m"] < data["axial_hi_m"])
    # a simulated curve through the measured means deviates by 0 and lies inside every bar
    steps = [{"force_N": f, "axial_m": a, "transverse_m": t}
             for f, a, t in zip(data["force_N"], data["axial_m"], data["transverse_m"])]
    m = tweezers.compare_with_mills(steps)
    assert m["axial_rms_deviation_m"] == pytest.approx(0, abs=1e-15) and m["all_inside_error_bars"]
    # a curve 1 µm above the means everywhere: RMS 1 µm
    shifted = [dict(s, axial_m=s["axial_m"] + 1e-6) for s in steps]
    assert tweezers.compare_with_mills(shifted)["axial_rms_deviation_m"] == pytest.approx(1e-6)


@pytest.mark.parametrize("kwargs, field", [({"force_max": -1e-12}, "force_max"),
                                           ({"force_max": float("nan")}, "force_max"),
                                           ({"steps": 0}, "steps"),
                                           ({"contact_diameter": 2 * RBC_RADIUS}, "contact_diameter"),
                                           ({"contact_diameter": 0.0}, "contact_diameter"),
                                           ({"resolution": "huge"}, "resolution"),
                                           ({"maxh": -1.0}, "maxh"),
                                           ({"symmetry": "half"}, "symmetry")])
def test_bad_input(kwargs, field):
    with pytest.raises(ValueError, match=field):
        tweezers.Settings(**kwargs)


def test_contact_area_without_nodes_is_rejected():
    X = cell_surface(maxh=tweezers.RESOLUTIONS["coarse"]).vertices
    with pytest.raises(ValueError, match="contact_diameter"):
        tweezers.contact_nodes(X, [RBC_RADIUS, 0, 0], 1e-9)


@pytest.mark.parametrize("argv, field", [(["--force-max=-1e-12"], "force_max"),
                                         (["--steps", "0"], "steps"),
                                         (["--contact-diameter", "8e-6"], "contact_diameter")])
def test_cli_bad_input_exits_2(argv, field, capsys):
    assert main(["tweezers", "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert field in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_medium_matches_mills2004():
    """Acceptance (issue 3): at medium resolution every axial and transverse diameter lies within
    the Mills (2004) error bars, the axial RMS deviation is ≤ 0.5 µm, and at 200 pN the area changes
    by ≤ 1 % and the volume by ≤ 0.5 %."""
    r = tweezers.simulate(tweezers.Settings(resolution="medium")).to_dict()
    m = r["mills2004"]
    assert m["force_N"].size == 13
    assert m["axial_inside_error_bar"].all() and m["transverse_inside_error_bar"].all()
    assert m["axial_rms_deviation_m"] <= 0.5e-6
    assert abs(r["area_change"]) <= 0.01 and abs(r["volume_change"]) <= 0.005
    assert r["max_reaction_relative"] <= 1e-6


def test_residual_tol_reaches_newton_and_is_checked(monkeypatch):
    """The option is Newton's relative residual tolerance of every load step, echoed in the
    inputs; a tolerance outside (0, 1) names the option."""
    from rbc_ngs.mechanics.newton import NewtonOptions

    used = []
    monkeypatch.setattr(tweezers.simulation, "NewtonOptions",
                        lambda **options: used.append(options) or NewtonOptions(**options))
    r = tweezers.simulate(tweezers.Settings(force_max=20e-12, steps=1, resolution="coarse",
                                            residual_tol=1e-10)).to_dict()
    assert used == [{"residual_tol": 1e-10}] and r["inputs"]["residual_tol"] == 1e-10
    with pytest.raises(ValueError, match="residual_tol"):
        tweezers.Settings(residual_tol=0.0)


def test_out_with_earlier_outputs_is_refused_unless_overwrite(tmp_path, capsys):
    """A folder holding an earlier run's files is refused (exit 2, before any computation);
    --overwrite removes them, so that no stale tweezers_NNN.vtp of a longer run stays."""
    from rbc_ngs import cli

    stale = tmp_path / "tweezers_007.vtp"
    stale.write_text("an earlier, longer run")
    (tmp_path / "notes.txt").write_text("not an output")
    flags = ["tweezers", "--resolution", "coarse", "--steps", "1", "--force-max", "2e-11",
             "--out", str(tmp_path), "--no-progress"]
    assert cli.main(flags) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tweezers_007.vtp" in err and "--overwrite" in err
    assert cli.main(flags + ["--overwrite"]) == 0
    assert not stale.exists() and (tmp_path / "notes.txt").exists()
    names = sorted(p.name for p in tmp_path.glob("tweezers_*.vtp"))  # this run's states only
    assert len(names) >= 2 and names == [f"tweezers_{k:03d}.vtp" for k in range(len(names))]
    assert all(name in (tmp_path / "tweezers.pvd").read_text() for name in names)


def test_interrupt_writes_the_converged_steps(tmp_path):
    """An interrupt during the third load step: the two converged states are written to --out
    and the note says how far the run got (the CLI prints it and exits with status 130)."""
    interrupt = interrupt_after(3)  # the start and two load steps have converged

    with pytest.raises(KeyboardInterrupt) as info:
        tweezers.simulate(tweezers.Settings(force_max=40e-12, steps=4, resolution="coarse"),
                          stops=[], out=tmp_path, on_step=interrupt)
    assert info.value.__notes__[-1] == (f"interrupted after F = 2e-11 N of 4e-11 N; the converged "
                                        f"steps are in {tmp_path}")
    assert len(list(tmp_path.glob("tweezers_*.vtp"))) == 3
    table = np.loadtxt(tmp_path / "tweezers_diameters.csv", delimiter=",", skiprows=1, ndmin=2)
    assert table.shape[0] == 3 and table[-1, 0] == pytest.approx(2e-11)


CREEP = {"resolution": "coarse", "force_max": 20e-12, "membrane.shear_viscosity": 0.5e-6,
         "loading.kind": "step", "loading.hold_s": 0.04, "loading.release_s": 0.04,
         "loading.time_tolerance": 1e-2}


@pytest.fixture(scope="module")
def creep(tmp_path_factory):
    """A coarse cell held at 20 pN for half of t_c = 0.08 s, then released (loose tolerance)."""
    out = tmp_path_factory.mktemp("creep")
    return tweezers.simulate(config.make_settings("tweezers", CREEP), out=out), out


def test_time_dependent_run_reports_a_time_series(creep):
    solution, out = creep
    data = solution.to_dict()
    steps = data["steps"]
    t = np.array([s["time_s"] for s in steps])
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.08) and np.all(np.diff(t) > 0)
    assert 0.04 in t                                  # the release is landed on
    force = np.array([s["force_N"] for s in steps])
    assert np.all(force[(t > 0) & (t <= 0.04)] == 20e-12) and np.all(force[t > 0.04] == 0.0)
    axial = np.array([s["axial_m"] for s in steps])
    hold, after = axial[(t > 0) & (t <= 0.04)], axial[t > 0.04]
    assert np.all(np.diff(hold) > 0) and np.all(np.diff(after) < 0)  # creep, then recovery
    assert all(s["dissipated_J"] >= 0.0 for s in steps)
    assert data["relaxation_time_s"] == pytest.approx(0.5e-6 / 6.254e-6, rel=1e-3)
    table = np.genfromtxt(out / "tweezers_diameters.csv", delimiter=",", names=True)
    assert table["time_s"] == pytest.approx(t, rel=1e-10, abs=0)  # written with 11 digits
    pvd = (out / "tweezers.pvd").read_text()
    assert pvd.count("<DataSet") == len(t) and 'timestep="0.04"' in pvd
    assert (out / "tweezers_diameters.png").stat().st_size > 0
    assert "time steps" in tweezers.summary(data)


def test_states_at_the_stops_of_a_time_dependent_run():
    """Times given as stops are landed on, and states_at finds them (the fit's hook)."""
    settings = config.make_settings("tweezers", {**CREEP, "loading.hold_s": 0.01,
                                                 "loading.release_s": 0.0})
    solution = tweezers.simulate(settings, stops=[0.0025, 0.005])
    states = solution.states_at([0.0025, 0.005])
    assert [s.time for s in states] == [0.0025, 0.005]
    with pytest.raises(ValueError, match="stops"):
        solution.states_at([0.003])


def test_without_viscosity_a_held_force_is_the_static_equilibrium():
    """eta_s = 0: the state held at F_max is the static load path's end (Newton's tolerance
    1e-8 of the load: diameters within 1e-7 relative)."""
    timed = config.run("tweezers", {**CREEP, "membrane.shear_viscosity": 0.0,
                                     "loading.release_s": 0.0})
    static = config.run("tweezers", {"resolution": "coarse", "force_max": 20e-12, "steps": 2})
    for key in ("axial_m", "transverse_m", "polar_m"):
        assert timed["steps"][-1][key] == pytest.approx(static["steps"][-1][key], rel=1e-7)


def test_viscosity_does_not_enter_a_static_run():
    """The same load path (iterations) and states: two runs of one static problem differ only
    by the threaded solves' round-off (tools/outputs_unchanged.py)."""
    base = {"resolution": "coarse", "force_max": 20e-12, "steps": 1}
    elastic = config.run("tweezers", base)
    viscous = config.run("tweezers", {**base, "membrane.shear_viscosity": 0.5e-6})
    for a, b in zip(viscous["steps"], elastic["steps"]):
        assert a["newton_iterations"] == b["newton_iterations"]
        for key in ("axial_m", "transverse_m", "polar_m"):
            assert a[key] == pytest.approx(b[key], rel=1e-12)


# a cheap time-dependent run: 744 triangles, held 10 ms at 20 pN, released 5 ms (loose tolerance)
TIMED = {"maxh": 0.8e-6, "contact_diameter": 2e-6, "force_max": 20e-12,
         "membrane.shear_viscosity": 0.5e-6, "loading.kind": "step", "loading.hold_s": 0.01,
         "loading.release_s": 0.005, "loading.time_tolerance": 0.05}


def test_a_resumed_time_run_takes_the_uninterrupted_path(tmp_path):
    """Interrupted after five accepted steps, the run keeps its states (the interrupt's note
    offers --resume); resumed, it takes the uninterrupted run's path, state for state, and says
    from where it continued. The same path to the solver's reproducibility, not bit for bit: two
    runs of the same inputs are not bitwise equal (NGSolve's parallel sums; observed under
    OpenBLAS's Prescott, Nehalem and Zen kernels: a step's time 7 ulp apart, displacements
    1.7e-12 of their maximum apart), Newton's stopping test amplifies that, and the adaptive step
    lengths carry it on; 1e-9 (as in test_electrodeform) is far below the time tolerance."""
    settings = config.make_settings("tweezers", TIMED)
    whole = tweezers.simulate(settings)
    interrupt = interrupt_after(6)  # the start and five steps

    with pytest.raises(KeyboardInterrupt) as info:
        tweezers.simulate(settings, out=tmp_path, on_step=interrupt)
    assert info.value.__notes__[-1].endswith("; continue with --resume")
    assert len(list(tmp_path.glob("tweezers_state_*.npz"))) == 6
    resumed = tweezers.simulate(settings, out=tmp_path, resume=True)
    assert len(resumed.path.steps) == len(whole.path.steps) > 8
    for a, b in zip(resumed.path.steps, whole.path.steps):
        assert a.time == pytest.approx(b.time, rel=1e-9)
        assert a.load_factor == pytest.approx(b.load_factor, rel=1e-9)
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9 * np.abs(b.u).max())
    data = resumed.to_dict()
    assert data["resumed"] == {"states": 6, "time_s": resumed.path.steps[5].time,
                               "statistics_kept": True}
    assert resumed.path.steps[5].time == pytest.approx(whole.path.steps[5].time, rel=1e-9)
    assert [r["time_s"] for r in data["steps"]] == pytest.approx(
        [r["time_s"] for r in whole.to_dict()["steps"]], rel=1e-9)
    assert len(list(tmp_path.glob("tweezers_state_*.npz"))) == len(whole.path.steps)
    with pytest.raises(ValueError, match="other inputs .*force_max"):
        tweezers.simulate(config.make_settings("tweezers", {**TIMED, "force_max": 25e-12}),
                          out=tmp_path, resume=True)


def test_resume_refusals(tmp_path, capsys):
    """--resume: one line, exit 2, before any computation: a static run, no --out, no checkpoint,
    with --overwrite; a new run in the folder of a time-dependent one is offered --resume."""
    flags = ["tweezers", "--maxh", "8e-7", "--contact-diameter", "2e-6", "--no-progress"]
    timed = flags + [f"--set={k}={v}" for k, v in TIMED.items() if k.startswith(("loading", "mem"))]
    cases = {("--resume", "--out", str(tmp_path)): "only a time-dependent run",
             tuple(timed[6:]) + ("--resume",): "--resume needs --out",
             tuple(timed[6:]) + ("--resume", "--out", str(tmp_path)): "holds no checkpoint",
             tuple(timed[6:]) + ("--resume", "--overwrite", "--out", str(tmp_path)): "exclude"}
    for extra, message in cases.items():
        assert main(flags + list(extra)) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, (extra, err)
    (tmp_path / "tweezers_state.json").write_text("{}")
    assert main(timed + ["--out", str(tmp_path)]) == 2
    assert "continue it with --resume" in capsys.readouterr().err


def test_checkpoint_states_round_trip(tmp_path):
    """The checkpoint's states read back bit for bit (an error ratio None included), with the
    statistics written at the end; a gap in their numbering and other inputs are refused."""
    from rbc_ngs.experiments import tweezers_files as files
    from rbc_ngs.mechanics.dynamics import TimePath, TimeState
    from rbc_ngs.mechanics.newton import SolverStatistics

    settings = config.make_settings("tweezers", TIMED)
    inputs = files.checkpoint_inputs(settings, None, None)
    rng = np.random.default_rng(0)
    states = [TimeState(0.1 * k, 1.0, rng.standard_normal((5, 3)), 1e-20 * k, k, k % 2,
                        None if k < 2 else 0.5 / (k + 1), 0.01 * k) for k in range(4)]
    checkpoint = files.Checkpoint(tmp_path, inputs)
    for state in states[:3]:
        checkpoint.state(state)
    checkpoint.complete(TimePath(states, SolverStatistics(assemblies=7)))
    path, kept = files.read_checkpoint(tmp_path, inputs)
    assert kept and path.statistics.assemblies == 7 and len(path.steps) == 4
    for a, b in zip(path.steps, states):
        assert a.time == b.time and a.error == b.error and a.next_step == b.next_step
        assert np.array_equal(a.u, b.u) and a.rejected == b.rejected
    with pytest.raises(ValueError, match=r"other inputs \(force_max_N\)"):
        files.read_checkpoint(tmp_path, {**inputs, "force_max_N": 1e-11})
    (tmp_path / "tweezers_state_002.npz").unlink()
    with pytest.raises(ValueError, match="not numbered"):
        files.read_checkpoint(tmp_path, inputs)
