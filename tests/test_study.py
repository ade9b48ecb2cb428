"""Parameter studies (rbc_ngs.study): grid expansion and hashing, the engine on a stand-in runner
(point records, resume, failures, Dataset/CSV/figures), mesh reuse (an undeformed mesh each time),
the ellipsoid spectrum against Appendix B, and the CLI on an external LocalCluster."""
import csv
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import rbc_ngs
from rbc_ngs import cli, geometry, study, timelimit
from rbc_ngs import config as configuration
from rbc_ngs.electric.analytic import CoatedEllipsoid
from rbc_ngs.experiments.ellipsoid import PAPER_FIELD, PAPER_SEMI_AXES
from rbc_ngs.params import ElectricalParameters


# ---------------------------------------------------------------------------------------------
# the study: grid, points, hash
# ---------------------------------------------------------------------------------------------

def test_nested_and_quoted_grid_keys_mean_the_same():
    nested = study.load({"experiment": "ellipsoid", "grid": {
        "frequency": [1e5, 1e6], "electrical": {"sigma_medium": [0.01, 0.05, 0.1]}}})
    quoted = study.load({"experiment": "ellipsoid", "grid": {
        "frequency": [1e5, 1e6], "electrical.sigma_medium": [0.01, 0.05, 0.1]}})
    assert nested == quoted
    points = study.expand(nested)
    assert len(points) == 6
    assert points[1]["coords"] == {"frequency": 1e5, "electrical.sigma_medium": 0.05}
    assert points[1]["config"] == {"frequency": 1e5, "electrical": {"sigma_medium": 0.05}}
    assert points[4]["index"] == (1, 1)
    assert len({p["hash"] for p in points}) == 6


def test_point_hash_is_the_settings_not_their_spelling():
    """Nested or dotted keys, an int or a float for a real, an alias or its section key, a
    default given or omitted: one point (the hash of the validated Settings)."""
    h = study.point_hash("ellipsoid", {"electrical": {"sigma_medium": 0.05}, "order": 2})
    assert h == study.point_hash("ellipsoid", {"order": 2, "electrical.sigma_medium": 0.05})
    assert h == study.point_hash("ellipsoid", {"order": 2, "electrical.sigma_medium": 0.05,
                                               "field": PAPER_FIELD, "resolution": "coarse"})
    f = study.point_hash("electrodeform", {"frequency": 4e5, "voltage_max": 1})
    assert f == study.point_hash("electrodeform", {"electrical.frequency": 400000,
                                                   "voltage_max": 1.0})
    assert study.point_hash("ellipsoid", {"order": 2.0}) != study.point_hash("ellipsoid",
                                                                            {"order": 2})
    assert h != study.point_hash("ellipsoid", {"electrical": {"sigma_medium": 0.1}, "order": 2})
    assert h != study.point_hash("electrodeform", {"electrical": {"sigma_medium": 0.05},
                                                   "order": 2})


def test_explicit_points_cross_the_grid():
    s = study.load({"experiment": "ellipsoid", "base": {"resolution": "coarse"},
                    "grid": {"frequency": [1e5, 1e6]},
                    "points": [{"field": 1e5}, {"field": 2e5}, {"field": 3e5}]})
    points = study.expand(s)
    assert len(points) == 6
    assert points[5]["index"] == (1, 2)
    assert points[5]["config"] == {"resolution": "coarse", "frequency": 1e6, "field": 3e5}


@pytest.mark.parametrize("bad, word", [
    ({"experiment": "nothing"}, "experiment"),
    ({"experiment": "ellipsoid", "grids": {}}, "grids"),
    ({"experiment": "ellipsoid", "grid": {"frequency": 1e5}}, "grid.frequency"),
    ({"experiment": "ellipsoid", "grid": {"frequency": []}}, "grid.frequency"),
    ({"experiment": "ellipsoid", "grid": {"frequency": [1e5, 1e5]}}, "repeats"),
    ({"experiment": "ellipsoid", "grid": {"field": [1e5]}, "points": [{"field": 2e5}]}, "field"),
    ({"experiment": "ellipsoid", "outputs": "half_force_vector_N"}, "outputs"),
])
def test_bad_studies_name_the_key(bad, word):
    with pytest.raises(ValueError, match=word):
        study.load(bad)


# ---------------------------------------------------------------------------------------------
# the engine, on a stand-in runner (in-process workers: the runner needs no pickling by value)
# ---------------------------------------------------------------------------------------------

def dipole_runner(experiment, config):
    """A stand-in experiment: a 'force' f = (log10 frequency − 6) · σ, a scalar f², bad input
    rejected as a real experiment does."""
    frequency = config["frequency"]
    if frequency <= 0:
        raise ValueError(f"frequency must lie in (0, inf], got {frequency!r}")
    sigma = config.get("electrical", {}).get("sigma_medium", 0.05)
    force = (math.log10(frequency) - 6.0) * sigma
    return {"half_force_vector_N": np.array([force, 0.0, 0.0]),
            "analytic_half_force_vector_N": [force, 0.0, 0.0], "error_traction_l2": force**2}


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as c:
        yield c


SPECTRUM = {"experiment": "ellipsoid", "base": {"resolution": "coarse"},
            "outputs": ["half_force_vector_N", "analytic_half_force_vector_N", "error_traction_l2"],
            "grid": {"frequency": [1e4, 1e5, -1.0, 1e7],
                     "electrical": {"sigma_medium": [0.01, 0.1]}}}


def test_records_dataset_csv_and_figures(client, tmp_path):
    ds = study.run(SPECTRUM, client, out=tmp_path, runner=dipole_runner)
    assert ds.attrs["failed"] == 2 and ds.attrs["skipped"] == 0
    assert ds["frequency"].attrs["units"] == "Hz"
    assert ds["electrical.sigma_medium"].attrs["units"] == "S/m"
    assert ds["half_force_vector_N"].dims == ("frequency", "electrical.sigma_medium", "component")
    assert ds["half_force_vector_N"].attrs["units"] == "N"
    f = ds["half_force_vector_N"].sel(component="x")
    assert float(f.sel(frequency=1e7, **{"electrical.sigma_medium": 0.1})) == pytest.approx(0.1)
    assert float(f.sel(frequency=1e4, **{"electrical.sigma_medium": 0.01})) == pytest.approx(-0.02)
    bad = ds.sel(frequency=-1.0)
    assert list(bad["status"].values) == ["failed", "failed"]
    assert all("frequency must lie in (0, inf], got -1.0" in e for e in bad["error"].values)
    assert np.all(np.isnan(bad["half_force_vector_N"].values))
    assert (ds["status"] == "ok").sum() == 6

    records = sorted((tmp_path / "points").glob("*.json"))
    assert len(records) == 8
    record = json.loads(records[0].read_text())
    assert set(record) >= {"experiment", "config", "coords", "status", "error", "seconds", "result"}

    stored = xr.open_dataset(tmp_path / "study.nc", engine="h5netcdf")
    assert stored["half_force_vector_N"].attrs["units"] == "N"
    np.testing.assert_array_equal(stored["half_force_vector_N"].values, ds["half_force_vector_N"].values)
    with open(tmp_path / "study.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8
    assert list(rows[0])[:5] == ["frequency", "electrical.sigma_medium", "half_force_vector_N_x",
                                 "half_force_vector_N_y", "half_force_vector_N_z"]
    assert list(rows[0])[-3:] == ["status", "error", "seconds"]
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 2 and "frequency must lie" in failed[0]["error"]
    figures = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    # y and z components are zero: one figure per output (x components) over the 2-D grid
    assert figures == [f"{n}__vs__frequency__electrical.sigma_medium.png" for n in
                       ("analytic_half_force_vector_N_x", "error_traction_l2", "half_force_vector_N_x")]


def test_resume_skips_finished_points_and_returns_the_same(client, tmp_path):
    first = study.run(SPECTRUM, client, out=tmp_path, runner=dipole_runner)
    records = {p: p.stat().st_mtime_ns for p in (tmp_path / "points").glob("*.json")}
    damaged = next(p for p in sorted(records)  # an unreadable record is run again
                   if json.loads(p.read_text())["status"] == "ok")
    damaged.write_text("{")
    second = study.run(SPECTRUM, client, out=tmp_path, runner=dipole_runner)
    assert second.attrs["skipped"] == 5  # 6 ok minus the damaged; the 2 failed run again
    xr.testing.assert_identical(first.drop_attrs().drop_vars("seconds"),
                                second.drop_attrs().drop_vars("seconds"))
    rewritten = {p for p, t in records.items() if p.stat().st_mtime_ns != t}
    assert damaged in rewritten and len(rewritten) == 3
    # the resumed points keep their recorded seconds (a re-run point may, on a coarse clock,
    # repeat its time, so only the kept ones are compared)
    for kept in set(records) - rewritten:
        at = json.loads(kept.read_text())["coords"]
        assert float(second["seconds"].sel(at)) == float(first["seconds"].sel(at))
    assert not list((tmp_path / "points").glob("*.tmp"))  # no leftovers of atomic writes


def test_changed_base_is_a_new_point(client, tmp_path):
    study.run(SPECTRUM, client, out=tmp_path, runner=dipole_runner)
    changed = dict(SPECTRUM, base={"resolution": "medium"})
    assert study.run(changed, client, out=tmp_path, runner=dipole_runner).attrs["skipped"] == 0


def stretch_runner(experiment, config):
    """A stand-in tweezers or electrodeform result: diameters growing with the load or voltage."""
    scale = config["membrane"]["persistence_length"] / 20e-9
    loads = (0.0, 1e-11, 2e-11) if experiment == "tweezers" else (1.0, 2.0)
    steps = [{"force_N" if experiment == "tweezers" else "voltage_V": x,
              "axial_m": 8e-6 * (1 + scale * x / loads[-1]), "transverse_m": 7e-6,
              "polar_m": 2e-6, "half_force_x_N": 1e-10 * x} for x in loads]
    return {"steps": steps, "reference_diameters_m": [8e-6, 7e-6, 2e-6]}


def test_tweezers_outputs_have_the_force_as_a_dimension(client, tmp_path):
    s = {"experiment": "tweezers", "grid": {"membrane": {"persistence_length": [10e-9, 20e-9]}}}
    ds = study.run(s, client, out=tmp_path, runner=stretch_runner)
    assert ds["axial_m"].dims == ("membrane.persistence_length", "force_N")
    np.testing.assert_allclose(ds["force_N"].values, [0.0, 1e-11, 2e-11])
    np.testing.assert_allclose(ds["axial_m"].sel(force_N=2e-11).values, [12e-6, 16e-6])
    with open(tmp_path / "study.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and list(rows[0])[:2] == ["membrane.persistence_length", "force_N"]
    assert sorted(p.name for p in (tmp_path / "figures").glob("*.png")) == [
        f"{n}__vs__membrane.persistence_length.png" for n in ("axial_m", "polar_m",
                                                              "transverse_m")]


def test_electrodeform_outputs_are_the_last_step_and_derived(client):
    s = {"experiment": "electrodeform", "grid": {"membrane.persistence_length": [20e-9]}}
    ds = study.run(s, client, runner=stretch_runner).isel({"membrane.persistence_length": 0})
    assert float(ds["axial_m"]) == pytest.approx(16e-6)
    assert float(ds["half_force_x_N"]) == pytest.approx(2e-10)
    assert float(ds["axial_stretch"]) == pytest.approx(2.0)
    assert float(ds["deformation_index"]) == pytest.approx((16 - 7) / (16 + 7))
    assert ds.attrs["absent_outputs"] == "applied_half_force_x_N"  # not in this result


# ---------------------------------------------------------------------------------------------
# mesh reuse
# ---------------------------------------------------------------------------------------------

@pytest.fixture
def reuse():
    geometry.reuse_meshes(4)
    yield
    geometry.reuse_meshes(0)


def _cell_volume(mesh):
    from ngsolve import Integrate

    return Integrate(1.0, mesh, definedon=mesh.Materials("cell"))


def test_reuse_returns_the_same_mesh_for_the_same_arguments_only(reuse):
    small = dict(box_factor=8.0, order=1, membrane_h=1e-6)
    a = geometry.ellipsoid_domain((2e-6, 1.5e-6, 1e-6), **small)
    b = geometry.ellipsoid_domain(np.array([2e-6, 1.5e-6, 1e-6]), **small)
    c = geometry.ellipsoid_domain((2e-6, 1.5e-6, 1.1e-6), **small)
    assert a.mesh is b.mesh and c.mesh is not a.mesh
    geometry.reuse_meshes(0)
    assert geometry.ellipsoid_domain((2e-6, 1.5e-6, 1e-6), **small).mesh is not a.mesh


def test_a_reused_chamber_mesh_starts_undeformed(reuse):
    from rbc_ngs.coupling import MeshMotion

    tiny = dict(order=1, membrane_h=1.5e-6, far_h=8e-6, split_axis=0)
    domain = geometry.chamber_domain(**tiny)
    surface = geometry.membrane_surface(domain.mesh)
    volume = _cell_volume(domain.mesh)
    # the electro-deformation moves the membrane (and the electric mesh with it)
    stretch = surface.vertices * np.array([0.1, -0.05, -0.05])
    MeshMotion(domain.mesh, surface.vertex_numbers).apply(stretch)
    assert abs(_cell_volume(domain.mesh) / volume - 1.0) > 1e-3  # the cell volume changed
    again = geometry.chamber_domain(**tiny)
    assert again.mesh is domain.mesh
    assert _cell_volume(again.mesh) == pytest.approx(volume, rel=1e-12)
    np.testing.assert_array_equal(geometry.membrane_surface(again.mesh).vertices,
                                  surface.vertices)


# ---------------------------------------------------------------------------------------------
# the real experiment
# ---------------------------------------------------------------------------------------------

def test_ellipsoid_spectrum_agrees_with_appendix_b(tmp_path):
    """Half force at `medium` against Appendix B, away from the crossover (where the force
    vanishes and a relative error says nothing): below it (negative force) and above."""
    frequencies = [3e4, 2e6, 3e7]
    spectrum = {"experiment": "ellipsoid", "base": {"resolution": "medium"},
                "outputs": ["half_force_x_N", "half_force_vector_N"],
                "grid": {"frequency": frequencies}}
    ds = study.run(spectrum, out=tmp_path, workers=2)
    assert list(ds["status"].values) == ["ok"] * 3
    numerical = ds["half_force_x_N"].values  # signed: negative = compressive
    np.testing.assert_array_equal(numerical, ds["half_force_vector_N"].sel(component="x").values)
    for f, value in zip(frequencies, numerical):
        params = ElectricalParameters(frequency=f, electrode_capacitance=math.inf)
        exact = CoatedEllipsoid(PAPER_SEMI_AXES, PAPER_FIELD, params).half_force()[0]
        assert value == pytest.approx(exact, rel=5e-3)
    assert numerical[0] < 0 < numerical[1]  # the crossover lies between


def test_cli_on_an_external_cluster_reports_the_bad_point(tmp_path, capsys):
    from distributed import LocalCluster

    path = tmp_path / "tiny.toml"
    path.write_text('experiment = "ellipsoid"\noutputs = ["half_force_vector_N"]\n'
                    '[base]\nresolution = "coarse"\nbox_factor = 20.0\n'
                    '[grid]\nfrequency = [1e6, -1.0]\n')
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        status = cli.main(["study", str(path), "--scheduler", cluster.scheduler_address,
                           "--out", str(tmp_path / "out"), "--no-progress"])
        assert cluster.scheduler.workers  # the cluster was left running
    assert status == 1
    text = capsys.readouterr().out
    assert "1 ok, 1 failed" in text and "electrical.frequency must be" in text and "got -1.0" in text
    ds = xr.open_dataset(tmp_path / "out" / "study.nc", engine="h5netcdf")
    assert list(ds["status"].values) == ["ok", "failed"]
    assert float(ds["half_force_vector_N"].sel(frequency=1e6, component="x")) > 0


def test_cli_bad_study_is_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('experiment = "ellipse"\n')
    assert cli.main(["study", str(path), "--out", str(tmp_path)]) == 2
    assert "experiment must be one of" in capsys.readouterr().err


def test_an_unknown_key_is_a_bad_study_not_failed_points():
    with pytest.raises(ValueError, match="electrical.sigma_medum"):
        study.load({"experiment": "ellipsoid", "grid": {"electrical.sigma_medum": [0.1]}})


def test_threads_per_worker_runs_one_point_at_a_time_with_the_same_numbers(tmp_path):
    """Two coarse electrodeform points on one worker with T = 2 threads each (they used to run
    concurrently in one process and share its mesh cache: "cannot evaluate ProxyFunction without
    userdata") give the numbers of T = 1; the fixed point is converged to 1e-6 so that a
    different summation order can only change them by its iteration error."""
    spectrum = {"experiment": "electrodeform",
                "base": {"resolution": "coarse", "voltage_max": 1.2, "steps": 2,
                         "tolerance": 1e-6, "max_iterations": 30},
                "grid": {"frequency": [4e5, 3e6]}}
    runs = {t: study.run(spectrum, out=tmp_path / f"t{t}", workers=1, threads_per_worker=t)
            for t in (2, 1)}
    for t, ds in runs.items():
        assert list(ds["status"].values) == ["ok", "ok"], list(ds["error"].values)
    for name in ("half_force_x_N", "axial_m", "transverse_m", "polar_m"):
        np.testing.assert_allclose(runs[2][name].values, runs[1][name].values, rtol=1e-5)


def test_spellings_of_one_point_resume_and_conflicts_are_refused(client, tmp_path):
    """`frequency` and `electrical.frequency` are one point: a re-run spelled the other way
    resumes every point; a key in [base] and [grid], or two equal points, are refused."""
    first = dict(SPECTRUM, grid={"frequency": [1e5, 1e6]})
    study.run(first, client, out=tmp_path, runner=dipole_runner)
    other = dict(SPECTRUM, grid={"electrical.frequency": [1e5, 1e6]})
    again = study.run(other, client, out=tmp_path, runner=dipole_runner)
    assert again.attrs["skipped"] == 2 and len(list((tmp_path / "points").glob("*.json"))) == 2
    with pytest.raises(ValueError, match=r"set both in \[base\] and \[grid\]"):
        study.load(dict(first, base={"electrical.frequency": 1e5}))
    with pytest.raises(ValueError, match="same settings"):
        study.expand(study.load({"experiment": "ellipsoid", "points": [{"field": 1e5},
                                                                       {"field": 100000}]}))


def test_tweezers_points_with_different_load_steps_keep_one_status_each(client, tmp_path):
    """Points whose load paths differ (another number of steps) share the union of the loads;
    each keeps one status, the loads a point did not reach are NaN, and study.csv has one row per
    point and load."""
    s = {"experiment": "tweezers", "base": {"membrane.persistence_length": 20e-9},
         "grid": {"steps": [1, 2, 3]}}
    ds = study.run(s, client, out=tmp_path, runner=uneven_runner)
    assert ds["status"].dims == ("steps",) and ds.attrs["failed"] == 1
    np.testing.assert_allclose(ds["force_N"].values, [0.0, 1e-11, 2e-11])
    assert np.isnan(float(ds["axial_m"].sel(steps=1, force_N=1e-11)))
    assert float(ds["axial_m"].sel(steps=2, force_N=1e-11)) == pytest.approx(12e-6)
    with open(tmp_path / "study.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 9 and list(rows[0])[:2] == ["steps", "force_N"]


def uneven_runner(experiment, config):
    """A stand-in tweezers result whose load path has config["steps"] steps to 2e-11 N (the
    point with 3 steps fails)."""
    if config["steps"] == 3:
        raise ValueError("steps: a failing point")
    loads = np.linspace(0.0, 2e-11, config["steps"] + 1)
    return {"steps": [{"force_N": x, "axial_m": 8e-6 * (1 + x / 2e-11), "transverse_m": 7e-6,
                       "polar_m": 2e-6} for x in loads]}


def test_time_dependent_tweezers_points_have_time_as_their_step_dimension(client, tmp_path):
    """Points of a time-dependent loading over the viscosity: time (s) is the step dimension of
    study.nc (with its unit) and a column of study.csv."""
    s = {"experiment": "tweezers", "base": {"loading.kind": "step"},
         "grid": {"membrane.shear_viscosity": [0.5e-6, 1e-6]}}
    ds = study.run(s, client, out=tmp_path, runner=creep_runner)
    assert ds["axial_m"].dims == ("membrane.shear_viscosity", "time_s")
    assert ds["time_s"].attrs["units"] == "s"
    times = ds["time_s"].values
    late = ds["axial_m"].sel(time_s=times[times < 0.25].max())
    assert float(late[0]) > float(late[1])  # the stiffer dashpot creeps less
    with open(tmp_path / "study.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * len(times) and "time_s" in rows[0]


def creep_runner(experiment, config, stops):
    """A stand-in time-dependent tweezers result: creep 1 - exp(-t eta0/eta) at the output times."""
    rate = 0.5e-6 / configuration.nest(config)["membrane"]["shear_viscosity"] / 0.08
    return {"steps": [{"time_s": t, "force_N": 1e-10, "axial_m": 8e-6 * (2 - np.exp(-t * rate)),
                       "transverse_m": 7e-6, "polar_m": 2e-6} for t in stops]}


def ask_runner(experiment, config, stops):
    """A stand-in ASK electro-deformation: states at the `stops` (the study's output times) and at
    adaptive times between them that depend on the point (as a real run's do)."""
    settings = configuration.make_settings(experiment, config)
    period = settings.loading.period_s
    times = np.union1d(stops, np.linspace(0.0, settings.loading.duration, 7 + int(4 * period)))
    on = np.array([settings.loading.envelope(t) for t in times])
    return {"reference_diameters_m": [7.82e-6, 7.82e-6, 2.5e-6],
            "steps": [{"time_s": t, "voltage_V": 2.5 * np.sqrt(a), "half_force_x_N": 2.5e-10 * a,
                       "axial_m": 7.82e-6 * (1 + 0.7 * a), "transverse_m": 7.82e-6 * (1 - 0.4 * a),
                       "polar_m": 2.5e-6} for t, a in zip(times, on)]}


def test_time_dependent_electrodeform_points_report_at_the_loadings_output_times(client, tmp_path):
    """An ASK study over the period: each point's run stops at its loading's fixed output grid
    (TIME_POINTS per phase), and study.nc keeps the states there — the adaptive steps between
    them, different for every point, are left out — with time as the step dimension."""
    s = {"experiment": "electrodeform",
         "base": {"loading.kind": "ask", "loading.cycles": 1, "loading.duty": 0.5,
                  "membrane.shear_viscosity": 1e-6},
         "grid": {"loading.period_s": [1.0, 2.0]},
         "outputs": ["half_force_x_N", "axial_m", "deformation_index"]}
    ds = study.run(s, client, out=tmp_path, runner=ask_runner)
    assert ds["axial_m"].dims == ("loading.period_s", "time_s")
    for period in (1.0, 2.0):
        point = ds.sel({"loading.period_s": period}).dropna("time_s", subset=["axial_m"])
        grid = configuration.make_settings("electrodeform", {
            **s["base"], "loading.period_s": period}).loading.grid(study.TIME_POINTS)
        np.testing.assert_allclose(point["time_s"], grid, rtol=1e-12)
        assert point["deformation_index"].max() > 0.3 and point["deformation_index"].min() == 0.0


@pytest.mark.parametrize("earlier", ["no identity", "another identity"])
def test_records_written_under_earlier_names_resume(client, tmp_path, earlier):
    """A record named by the old hash of its configuration (no `identity`), or by an earlier form
    of the identity (the hash of every setting: a setting added later changed it), is found,
    renamed to the point's identity and resumed."""
    spec = dict(SPECTRUM, grid={"frequency": [1e5, 1e6]})
    first = study.run(spec, client, out=tmp_path, runner=dipole_runner)
    for path in (tmp_path / "points").glob("*.json"):  # as an earlier version wrote them
        record = json.loads(path.read_text())
        if earlier == "no identity":
            del record["identity"]
        else:
            record["identity"] = "0123456789abcdef"
        path.unlink()
        (tmp_path / "points" / f"old{path.stem[:8]}.json").write_text(json.dumps(record))
    again = study.run(spec, client, out=tmp_path, runner=dipole_runner)
    assert again.attrs["skipped"] == 2
    np.testing.assert_array_equal(first["half_force_vector_N"].values,
                                  again["half_force_vector_N"].values)
    assert not list((tmp_path / "points").glob("old*.json"))


def test_a_record_without_a_wanted_output_is_run_again(client, tmp_path):
    """A record of an earlier version that lacks an output (a renamed one: `half_force_N` became
    `half_force_vector_N`) is not resumed with that output missing: its point runs again."""
    spec = dict(SPECTRUM, grid={"frequency": [1e5, 1e6]})
    first = study.run(spec, client, out=tmp_path, runner=dipole_runner)
    old = sorted((tmp_path / "points").glob("*.json"))[0]
    record = json.loads(old.read_text())
    record["result"]["half_force_N"] = record["result"].pop("half_force_vector_N")
    old.write_text(json.dumps(record))
    again = study.run(spec, client, out=tmp_path, runner=dipole_runner)
    assert again.attrs["skipped"] == 1
    xr.testing.assert_identical(first.drop_attrs().drop_vars("seconds"),
                                again.drop_attrs().drop_vars("seconds"))


def test_cli_outputs_that_cannot_be_written_are_one_line_and_exit_1(tmp_path, monkeypatch,
                                                                    capsys):
    """A full disk while study.nc is written: one line, exit 1, the point records kept."""
    def full_disk(dataset, out):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(study.runner, "write_outputs", full_disk)  # where run() looks them up
    monkeypatch.setattr(study.runner, "run_config", dipole_runner)
    path = tmp_path / "s.toml"
    path.write_text('experiment = "ellipsoid"\n[grid]\nfrequency = [1e6]\n')
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        status = cli.main(["study", str(path), "--scheduler", cluster.scheduler_address,
                           "--out", str(tmp_path / "out"), "--no-progress"])
    assert status == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0] and "resume" in err[0]
    assert len(list((tmp_path / "out" / "points").glob("*.json"))) == 1


def looping_runner(experiment, config):
    """A stand-in point that runs until its time limit stops it (rbc_ngs.timelimit)."""
    while True:
        timelimit.check("in the stand-in's loop")
        time.sleep(1e-3)


def test_points_past_the_timeout_fail_and_the_study_goes_on(client, tmp_path):
    s = {"experiment": "ellipsoid", "grid": {"frequency": [1e5, 1e6, 1e7]}}
    ds = study.run(s, client, out=tmp_path, runner=looping_runner, timeout=0.05)
    assert list(ds["status"].values) == ["failed"] * 3 and ds.attrs["failed"] == 3
    assert all(e == "TimeLimitExceeded: the time limit of 0.05 s was reached (in the "
               "stand-in's loop)" for e in ds["error"].values)
    again = study.run(s, client, out=tmp_path, runner=dipole_runner)  # resumed: run again
    assert again.attrs["skipped"] == 0 and list(again["status"].values) == ["ok"] * 3


def test_a_resume_that_runs_nothing_rewrites_nothing(client, tmp_path):
    spec = dict(SPECTRUM, grid={"frequency": [1e5, 1e6, 1e7]})
    first = study.run(spec, client, out=tmp_path, runner=dipole_runner)
    assert first.attrs["outputs_unchanged"] == 0
    written = sorted(p for p in tmp_path.rglob("*") if p.is_file() and p.parent.name != "points")
    assert len(written) == 5  # study.nc, study.csv, three figures
    stamps = {p: p.stat().st_mtime_ns for p in written}
    again = study.run(spec, client, out=tmp_path, runner=dipole_runner)
    assert again.attrs["skipped"] == 3 and again.attrs["outputs_unchanged"] == 1
    assert {p: p.stat().st_mtime_ns for p in written} == stamps
    assert "(unchanged)" in study.summary(again, tmp_path)
    written[-1].unlink()  # a missing figure: everything is written again
    third = study.run(spec, client, out=tmp_path, runner=dipole_runner)
    assert third.attrs["outputs_unchanged"] == 0 and written[-1].exists()


@pytest.mark.parametrize("name", sorted(p.stem for p in (
    Path(rbc_ngs.__file__).parent / "data" / "studies").glob("*.toml")))
def test_every_shipped_study_loads_and_its_points_validate(name):
    spec = study.load(study.shipped(name))
    for point in study.expand(spec):
        configuration.make_settings(spec["experiment"], point["config"])


@pytest.mark.parametrize("set_up", [False, True])
def test_a_set_up_worker_prints_no_ngsolve_timer_noise(set_up):
    """More finite-element spaces than ngcore has profiling timers: a plain process prints the
    library's overflow line on stderr, a worker set up by set_up_worker nothing."""
    import subprocess
    import sys

    code = ("import ngsolve\nfrom netgen.occ import unit_square\n"
            "from rbc_ngs.study.points import NGSOLVE_TIMERS, set_up_worker\n"
            + ("set_up_worker(1)\n" if set_up else "")
            + "mesh = ngsolve.Mesh(unit_square.GenerateMesh(maxh=0.5))\n"
            "for _ in range(NGSOLVE_TIMERS // 2):\n    ngsolve.H1(mesh, order=1)\nprint('done')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=Path(rbc_ngs.__file__).parent.parent)
    assert done.returncode == 0 and done.stdout.strip() == "done", done.stderr
    assert ("no more timer available" in done.stderr) != set_up, done.stderr
