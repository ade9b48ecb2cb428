"""The `rbc-ngs` command line: config files, flags and --set merged in order and checked like the
Settings, exit statuses, help texts."""
import dataclasses
import os
from pathlib import Path
import tempfile

import pytest

from rbc_ngs import __version__
from rbc_ngs.cli import main
from rbc_ngs.experiments import electrodeform, ellipsoid, tweezers

MODULES = {"ellipsoid": ellipsoid, "tweezers": tweezers, "electrodeform": electrodeform}


class _Done:
    def to_dict(self):
        return {}


@pytest.fixture
def seen(monkeypatch):
    """(settings, run options) of each call of an experiment's `simulate` (replaced: no solve)."""
    calls = []
    for module in MODULES.values():
        monkeypatch.setattr(module, "simulate",
                            lambda settings, **options: calls.append((settings, options)) or _Done())
        monkeypatch.setattr(module, "summary", lambda result: "summary")
    return calls


def _config(tmp_path, text, name="config.toml"):
    path = tmp_path / name
    path.write_text(text + "\n")
    return str(path)


@pytest.mark.parametrize("command, line, accepted", [
    ("ellipsoid", 'resolution = "bogus"', "resolution must be one of coarse, fine, medium"),
    ("ellipsoid", 'bc = 3', "bc must be one of faces, exact"),
    ("ellipsoid", 'field = "strong"', "field must be a number"),            # a string
    ("ellipsoid", 'field = true', "field must be a number"),                # a bool
    ("ellipsoid", 'order = 2.5', "order must be an integer in [1, 8]"),
    ("ellipsoid", 'semi_axes = [7e-6, 2e-6]', "semi_axes must be a list of 3 numbers"),
    ("ellipsoid", 'semi_axes = [[7e-6, 2e-6, 1e-6]]', "semi_axes must be a list of 3 numbers"),
    ("ellipsoid", 'symmetric = "no"', "symmetric must be true or false"),
    ("electrodeform", 'rotation = [[1.0, 0.0], [0.0, 1.0]]', "rotation must be a proper 3×3"),
    ("electrodeform", 'rotation = [1, 0, 0, 0, 1, 0, 0, 0, 1]', "rotation must be a proper 3×3"),
    ("electrodeform", 'steps = "eight"', "steps must be an integer"),
    ("electrodeform", '[electrical]\nsigma_medium = -1', "electrical.sigma_medium must be a number"),
    ("tweezers", '[membrane]\npersistence_length = "long"', "membrane.persistence_length must"),
    ("tweezers", '[cell]\nshape = "cube"', "cell.shape must be one of biconcave, ellipsoid, sphere"),
    ("tweezers", 'progress = 1', "progress must be true or false"),
])
def test_bad_config_value_is_one_line_and_exit_2(command, line, accepted, tmp_path, capsys, seen):
    assert main([command, "--config", _config(tmp_path, line)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and accepted in err[0], err
    assert not seen


def test_config_values_are_converted_like_flags(tmp_path, seen):
    config = _config(tmp_path, 'semi_axes = [7e-6, 2e-6, 1e-6]\norder = 3\nfield = 100000\n'
                               'symmetric = false\nresolution = "medium"')
    assert main(["ellipsoid", "--config", config, "--order", "4"]) == 0
    settings, _ = seen[-1]
    assert settings.semi_axes == (7e-6, 2e-6, 1e-6) and settings.resolution == "medium"
    assert settings.order == 4  # the command line wins
    assert isinstance(settings.field, float) and settings.field == 1e5
    assert settings.symmetric is False
    rotation = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    assert main(["electrodeform", "--config", _config(tmp_path, f"rotation = {rotation}")]) == 0
    assert seen[-1][0].rotation == tuple(map(tuple, rotation))
    assert main(["electrodeform", "--rotation", *map(str, sum(rotation, []))]) == 0
    assert seen[-1][0].rotation == tuple(map(tuple, rotation))


def test_precedence_defaults_config_flags_set(tmp_path, seen):
    """defaults < config file < command-line flags < --set (the last --set of a key wins)."""
    config = _config(tmp_path, 'steps = 3\nvoltage_max = 1.0\ntolerance = 1e-4\n'
                               '[membrane]\npersistence_length = 20e-9\n'
                               '[electrical]\nsigma_medium = 0.1')
    argv = ["electrodeform", "--config", config, "--steps", "5", "--voltage-max", "2.0",
            "--set", "voltage_max=1.5", "--set", "membrane.persistence_length=21e-9",
            "--set", "membrane.persistence_length=22e-9"]
    assert main(argv) == 0
    s, _ = seen[-1]
    assert s.max_splits == electrodeform.Settings().max_splits   # default
    assert s.tolerance == 1e-4 and s.electrical.sigma_medium == 0.1  # config file
    assert s.steps == 5                                           # flag over config
    assert s.voltage_max == 1.5                                   # --set over flag
    assert s.membrane.persistence_length == 22e-9                 # last --set
    assert s.membrane.temperature == 296.0                        # untouched section field


def test_set_round_trips_every_kind_of_value(seen):
    argv = ["tweezers", "--set", "steps=3", "--set", "resolution=coarse",
            "--set", 'symmetry="none"', "--set", "membrane.spontaneous_curvature=reference",
            "--set", "cell.shape=ellipsoid", "--set", "cell.semi_axes=[4e-6, 3e-6, 2e-6]",
            "--set", "membrane.temperature=310"]
    assert main(argv) == 0
    s, _ = seen[-1]
    assert (s.steps, s.resolution, s.symmetry) == (3, "coarse", "none")
    assert s.membrane.spontaneous_curvature == "reference" and s.membrane.temperature == 310.0
    assert s.cell.shape == "ellipsoid" and s.cell.semi_axes == (4e-6, 3e-6, 2e-6)


@pytest.mark.parametrize("text", ["steps", "=3", "a.b.c=1", "steps=", "voltage_max=(1)"])
def test_malformed_set_is_one_line_exit_2(text, capsys, seen):
    assert main(["electrodeform", "--set", text]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--set" in err[0] and not seen


@pytest.mark.parametrize("command", ["ellipsoid", "electrodeform"])
def test_frequency_alias(command, tmp_path, capsys, seen):
    assert main([command, "--frequency", "1e6"]) == 0
    assert seen[-1][0].electrical.frequency == 1e6 == seen[-1][0].frequency
    # one source giving both spellings differently is a contradiction
    config = _config(tmp_path, 'frequency = 1e6\n[electrical]\nfrequency = 2e6')
    assert main([command, "--config", config]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "frequency" in err[0] and "electrical.frequency" in err[0]
    # a later source overrides either spelling
    assert main([command, "--frequency", "1e6", "--set", "electrical.frequency=3e6"]) == 0
    assert seen[-1][0].electrical.frequency == 3e6


@pytest.mark.parametrize("command, options", [
    ("ellipsoid", ["symmetric", "membrane_h"]),
    ("electrodeform", ["voltage_max", "max_splits"]),
    ("tweezers", ["force_max", "symmetry"]),
])
def test_unknown_config_key_lists_the_accepted_keys(command, options, tmp_path, capsys, seen):
    assert main([command, "--config", _config(tmp_path, "no_such_key = 1")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key no_such_key" in err[0]
    accepted = err[0].split("accepted: ")[1].split("; ")[0]
    assert all(o in accepted.split(", ") for o in options)
    assert main([command, "--set", "membrane.no_such=1"]) == 2
    err = capsys.readouterr().err
    assert "membrane.no_such" in err or "[membrane] is not used" in err


@pytest.mark.parametrize("command", list(MODULES))
def test_progress_switch_has_one_name(command, tmp_path, seen):
    """`progress = false` in a config file and `--no-progress` / `--quiet` on the command line;
    on by default on the command line."""
    assert main([command]) == 0 and seen[-1][1]["progress"] is True
    assert main([command, "--config", _config(tmp_path, "progress = false")]) == 0
    assert seen[-1][1]["progress"] is False
    for flag in ("--no-progress", "--quiet"):
        assert main([command, flag]) == 0 and seen[-1][1]["progress"] is False


def test_paths_in_a_config_file_are_relative_to_it(tmp_path, seen):
    folder = tmp_path / "study"
    folder.mkdir()
    config = _config(folder, 'export_traction = "traction.csv"\nout = "results"', "run.toml")
    assert main(["ellipsoid", "--config", config]) == 0
    settings, options = seen[-1]
    assert settings.export_traction == str(folder / "traction.csv")
    assert options["out"] == str(folder / "results")
    assert main(["ellipsoid", "--config", config, "--export-traction", "here.csv"]) == 0
    assert seen[-1][0].export_traction == "here.csv"  # a flag is relative to the working folder


def test_unreadable_config_names_the_file(tmp_path, capsys, seen):
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes('# température\nsteps = 3\n'.encode("latin-1"))
    broken = _config(tmp_path, "steps = = 3", "broken.toml")
    for path, what in ((str(latin1), "not UTF-8"), (broken, "not valid TOML"),
                       (str(tmp_path / "missing.toml"), "cannot read")):
        assert main(["tweezers", "--config", path]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and path in err[0] and what in err[0]
    assert not seen


def test_version_and_bare_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out.strip() == f"rbc-ngs {__version__}"
    assert main([]) == 2
    err = capsys.readouterr().err
    assert all(name in err for name in MODULES)


@pytest.mark.parametrize("command, shown", [
    ("ellipsoid", ["(default: coarse)", "(default: auto)", "(default: faces)"]),
    ("tweezers", ["(default: 16)", "(default: medium)", "(default: eighth)"]),
    ("electrodeform", ["(default: 8)", "(default: coarse)", "(default: none)"]),
])
def test_help_shows_the_defaults(command, shown, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # undo argparse's line wrapping
    assert all(s in text for s in shown)
    assert "(default: None)" not in text and "(default: False)" not in text
    assert "SUPPRESS" not in text


def test_ellipsoid_has_full_but_no_symmetric_flag(capsys, seen):
    with pytest.raises(SystemExit) as exit_:  # argparse's own errors exit directly
        main(["ellipsoid", "--symmetric"])
    assert exit_.value.code == 2
    assert "unrecognized arguments: --symmetric" in capsys.readouterr().err
    assert main(["ellipsoid"]) == 0 and seen[-1][0].symmetric is True
    assert main(["ellipsoid", "--full"]) == 0 and seen[-1][0].symmetric is False


def test_flags_reach_the_settings_unchanged(seen):
    """Every flag's destination is a Settings field or a run option: nothing is dropped."""
    assert main(["tweezers", "--force-max", "1e-10", "--maxh", "4e-7", "--symmetry", "none"]) == 0
    s, _ = seen[-1]
    assert dataclasses.replace(tweezers.Settings(), force_max=1e-10, maxh=4e-7,
                               symmetry="none") == s


def _failures():
    from rbc_ngs.coupling import FixedPointError, MeshQualityError
    from rbc_ngs.electric import LinearSolverError
    from rbc_ngs.mechanics.newton import ConvergenceError

    return [
        ("tweezers", ConvergenceError("load step 0.5 -> 1 failed", path=None, load_factor=1.0)),
        ("electrodeform", FixedPointError("fixed point not converged in 10 iterations")),
        ("electrodeform", MeshQualityError("mesh motion: element quality 0.01 below 0.05")),
        ("ellipsoid", LinearSolverError("CG did not reach tol=1e-08 in 2000 iterations")),
    ]


@pytest.mark.parametrize("command, error", _failures(),
                         ids=lambda x: x if isinstance(x, str) else type(x).__name__)
def test_solver_failure_is_one_line_and_exit_1(command, error, tmp_path, monkeypatch, capsys):
    def simulate(settings, **options):
        raise error

    monkeypatch.setattr(MODULES[command], "simulate", simulate)
    report = tmp_path / "result.json"
    assert main([command, "--json", str(report)]) == 1
    out, err = capsys.readouterr()
    assert err.splitlines() == [f"rbc-ngs: failed: {error}"] and out == ""
    assert not report.exists()


def test_a_json_that_cannot_be_written_is_one_line_and_exit_1(tmp_path, monkeypatch, capsys):
    """A --json file that cannot be written after the run (a full disk here) is one line, exit 1;
    the summary was printed and the run's other outputs are kept."""
    from rbc_ngs import io

    class Done:
        def to_dict(self):
            return {"answer": 42}

    def simulate(settings, **options):
        (Path(options["out"]) / "kept.csv").write_text("1\n")
        return Done()

    def full_disk(path, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ellipsoid, "simulate", simulate)
    monkeypatch.setattr(ellipsoid, "summary", lambda result: "summary")
    monkeypatch.setattr(io, "write_json", full_disk)
    out = tmp_path / "out"
    out.mkdir()
    assert main(["ellipsoid", "--out", str(out), "--json", str(tmp_path / "r.json")]) == 1
    printed, err = capsys.readouterr()
    assert printed == "summary\n" and err.splitlines() == [
        f"rbc-ngs: failed: cannot write --json {tmp_path / 'r.json'}: No space left on device "
        "(the run's other outputs are kept)"]
    assert (out / "kept.csv").exists()


def test_ngsolve_exception_is_one_line_and_exit_1(tmp_path, monkeypatch, capsys):
    # netgen's NgException is not a RuntimeError; its message has several lines
    from netgen.meshing import NgException

    def simulate(settings, **options):
        raise NgException("Local Heap overflow\n\tName: CF evaluate\n\tSize: 1000")

    monkeypatch.setattr(ellipsoid, "simulate", simulate)
    report = tmp_path / "result.json"
    assert main(["ellipsoid", "--json", str(report)]) == 1
    out, err = capsys.readouterr()
    assert err.splitlines() == ["rbc-ngs: failed: NgException: Local Heap overflow Name: CF "
                                "evaluate Size: 1000"] and out == ""
    assert not report.exists()


def test_other_runtime_errors_are_not_hidden(monkeypatch):
    def simulate(settings, **options):
        raise RuntimeError("a bug")

    monkeypatch.setattr(ellipsoid, "simulate", simulate)
    with pytest.raises(RuntimeError, match="a bug"):
        main(["ellipsoid"])


def _output_cases(tmp_path):
    """(flags, the path the one-line error must name) of output paths that cannot be written;
    each is refused whoever runs the test, also root."""
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    (tmp_path / "a_folder").mkdir()
    return [
        (["--out", str(a_file)], str(a_file)),                                     # a file
        (["--out", str(a_file / "results")], str(a_file)),                         # under a file
        (["--json", str(tmp_path / "a_folder")], str(tmp_path / "a_folder")),      # a folder
        (["--json", str(tmp_path / "missing" / "r.json")], str(tmp_path / "missing")),
        (["--json", str(a_file / "r.json")], str(a_file)),                         # under a file
    ]


@pytest.mark.parametrize("command", list(MODULES))
def test_output_paths_are_checked_before_any_computation(command, tmp_path, capsys, seen):
    for flags, named in _output_cases(tmp_path):
        before = sorted(tmp_path.rglob("*"))
        assert main([command, *flags]) == 2, flags
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and named in err[0] and flags[0] in err[0], (flags, err)
        assert not seen                                       # nothing was computed
        assert sorted(tmp_path.rglob("*")) == before          # nothing created, no stray .tmp
    # the --json file may be in the --out folder the run creates (`make demo`)
    out = tmp_path / "new" / "results"
    assert main([command, "--out", str(out), "--json", str(out / "r.json")]) == 0 and seen


def _permissions_bind() -> bool:
    """Whether a folder's permissions stop this process (they do not stop root, which has the
    capability to override them)."""
    with tempfile.TemporaryDirectory() as folder:
        os.chmod(folder, 0o500)
        try:
            return not os.access(folder, os.W_OK)
        finally:
            os.chmod(folder, 0o700)


@pytest.mark.skipif(not _permissions_bind(), reason="running as root (with the capability to "
                    "override permissions): read-only folders are writable to it; the root-proof "
                    "cases (a file, under a file, a missing folder) are "
                    "test_output_paths_are_checked_before_any_computation")
@pytest.mark.parametrize("command", list(MODULES))
def test_read_only_and_forbidden_folders_are_refused(command, tmp_path, capsys, seen):
    read_only, forbidden = tmp_path / "read_only", tmp_path / "forbidden"
    read_only.mkdir()
    forbidden.mkdir()
    read_only.chmod(0o500)
    forbidden.chmod(0o000)
    try:
        for flags in (["--out", str(read_only)], ["--out", str(read_only / "new")],
                      ["--json", str(read_only / "r.json")], ["--out", str(forbidden / "new")],
                      ["--json", str(forbidden / "r.json")]):
            assert main([command, *flags]) == 2, flags
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and flags[0] in err[0], err
    finally:
        read_only.chmod(0o700)
        forbidden.chmod(0o700)
    assert not seen


def test_interrupt_is_one_line_and_exit_130(monkeypatch, capsys):
    """The run's note (how far it got, what to do) or just "interrupted"; no traceback."""
    def interrupted(note):
        def simulate(settings, **options):
            exc = KeyboardInterrupt()
            if note:
                exc.add_note(note)
            raise exc
        return simulate

    monkeypatch.setattr(electrodeform, "simulate",
                        interrupted("interrupted after step 1 of 2; continue with --resume"))
    monkeypatch.setattr(tweezers, "simulate", interrupted(None))
    assert main(["electrodeform"]) == 130
    out, err = capsys.readouterr()
    assert err.splitlines() == ["rbc-ngs: interrupted after step 1 of 2; continue with --resume"]
    assert main(["tweezers"]) == 130
    assert capsys.readouterr().err.splitlines() == ["rbc-ngs: interrupted"]


def test_export_traction_is_checked_before_the_computation(tmp_path, capsys, monkeypatch):
    import rbc_ngs.geometry

    monkeypatch.setattr(rbc_ngs.geometry, "ellipsoid_domain",
                        lambda *args, **kwargs: pytest.fail("the computation started"))
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    for path in (a_file / "traction.csv", tmp_path / "missing" / "traction.csv", tmp_path):
        assert main(["ellipsoid", "--export-traction", str(path)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "export_traction" in err[0], err


def test_study_output_folder_is_checked_before_any_computation(tmp_path, capsys, monkeypatch):
    import rbc_ngs.study.cli

    # the study command's own reference to run (a patch of rbc_ngs.study.run would not reach it)
    monkeypatch.setattr(rbc_ngs.study.cli, "run", lambda *args, **kwargs: pytest.fail("started"))
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    for out in (a_file, a_file / "results"):
        assert main(["study", str(tmp_path / "study.toml"), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--out" in err[0] and str(a_file) in err[0], err


def test_fit_output_paths_are_checked_before_any_computation(tmp_path, capsys, monkeypatch):
    import rbc_ngs.inverse

    # the name the command calls (rbc_ngs.cli calls run_from_arguments)
    monkeypatch.setattr(rbc_ngs.inverse, "run_from_arguments", lambda args: pytest.fail("started"))
    for flags, named in _output_cases(tmp_path):
        argv = ["fit", "tweezers", "--data", str(tmp_path / "d.csv"), "--parameters", "mu0"]
        assert main([*argv, *flags]) == 2, flags
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and named in err[0] and flags[0] in err[0], (flags, err)


@pytest.mark.parametrize("rows, parameters, named", [
    ("0,7.8\n20,9.0\n", ["shear_modulus"], "1 observation(s) for 1 parameter(s)"),
    ("0,7.8\n20,9.0\n40,9.9\n", ["persistence_length", "contour_length"],
     "2 observation(s) for 2 parameter(s)")])
def test_fit_with_no_more_observations_than_parameters_is_one_line_exit_2(
        rows, parameters, named, tmp_path, capsys, monkeypatch):
    import rbc_ngs.inverse

    monkeypatch.setattr(rbc_ngs.inverse.TweezersForward, "__init__",
                        lambda *args, **kwargs: pytest.fail("started"))
    data = tmp_path / "d.csv"
    data.write_text("force_pN,axial_um\n" + rows)
    assert main(["fit", "tweezers", "--data", str(data), "--parameters", *parameters]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0], err
