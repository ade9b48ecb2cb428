"""Checkpoints and output files of the electro-deformation run (``--out DIR``).

The checkpoint of a static run is ``state.json``, written after every converged step: the
inputs, the step table, the displacement, load and predictor history of the last step, the mesh
motion's base and the remeshed electric mesh (``electric_mesh_NNN.vol``, saved when it was
made). A time-dependent run (:mod:`~rbc_ngs.experiments.electrodeform.in_time`) writes with every
accepted time state:

- ``electrodeform_state_NNN.npz``: the state of the time path
  (:mod:`~rbc_ngs.experiments.time_files`), one small file per state;
- ``electrodeform_electric_NNN.npz``: the displacement and load of its electric state and the
  mesh motion's base (the file of the state before is removed once the JSON names the new one, so
  that one such file stays);
- ``electrodeform_state.json``, last: the inputs, the step records, the state's potential, the
  names of its electric file and of the remeshed electric mesh, the wall times and counts. It is
  the commit of the state: a state file beyond its records (a kill between the writes) is not
  read, and is overwritten by the resumed run.

So the cost of a time checkpoint is one state's arrays and the JSON of the records.
``--resume`` continues from either checkpoint: :func:`read_checkpoint` or
:func:`read_time_checkpoint` (checked before any computation), then :func:`restore`. Also here:
the VTK series ``membrane_NNN.vtp`` / ``electrodeform.pvd``, ``electrodeform.csv`` and
``fig10.png``, and the folder checks of a new, resumed or overwritten run. The run loop is
:func:`rbc_ngs.experiments.electrodeform.simulation.simulate`.
"""
from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np

from ...io import check_resume_inputs, checkpoint_check
from ...mechanics.dynamics import TimePath, TimeState
from ...mechanics.newton import SolverStatistics
from ...coupling.problem import ElectroDeformation, State
from ..time_files import StateFiles
from .settings import Result


CHECKPOINT = "state.json"
TIME_CHECKPOINT = "electrodeform_state.json"  # of a time-dependent run
TIME_STATES = StateFiles("electrodeform_state")
ELECTRIC = "electrodeform_electric_{:03d}.npz"
ELECTRIC_FILES = r"electrodeform_electric_\d{3,}\.npz"
#: Options that change how, not what, is computed: a resumed run may change them (e.g. more
#: splits to get through the step at which it failed).
SOLVER_CONTROLS = ("acceleration", "coupling", "max_iterations", "max_splits", "locate_critical")
#: Every file a run writes to its folder (`overwrite` removes these and nothing else).
OUTPUT_FILES = re.compile(r"(state\.json(\.tmp)?|electrodeform\.(csv|pvd)|fig10\.png"
                          r"|path_state\.json(\.tmp)?|critical_mode\.vtu"
                          r"|membrane_\d{3,}\.vtp|electric_mesh_\d{3,}\.vol"
                          r"|electrodeform_state\.json(\.tmp)?|" + TIME_STATES.pattern
                          + "|" + ELECTRIC_FILES + r"(\.tmp\.npz)?)\Z")
#: The columns of ``electrodeform.csv``: the numbers of a step record.
CSV_COLUMNS = ("voltage_V", "half_force_x_N", "half_force_norm_N", "applied_half_force_x_N",
               "axial_m", "transverse_m", "polar_m", "fixed_point_iterations", "newton_iterations", "electric_ndof",
               "area_change", "volume_change")
#: Those of a time-dependent run (:mod:`~rbc_ngs.experiments.electrodeform.in_time`).
TIME_COLUMNS = ("time_s", *CSV_COLUMNS, "dissipated_J", "rejected_steps")
STEP_KEYS = ("scheduled", "vtk")  # of a step record besides its numbers, read back
STATE_KEYS = ("voltage_V", "u_m", "load_N", "history", "mesh_motion", "remeshed")
TIME_STATE_KEYS = ("voltage_V", "electric", "remeshed")  # of a time checkpoint's state


@dataclasses.dataclass
class Checkpoint:
    """A checkpoint read back for a resume: its `file`, its JSON `data`, the last converged
    electric `state`, the mesh motion's base `motion` (:meth:`rbc_ngs.coupling.MeshMotion.state`)
    and, of a time-dependent run, the accepted states of its time `path`."""

    file: Path
    data: dict
    state: State
    motion: dict
    path: TimePath | None = None


def write_checkpoint(out: Path, inputs: dict, steps: list, state: State, problem: ElectroDeformation,
                wall_times: dict) -> dict:
    """Write ``state.json`` (and the electric mesh, if it was remeshed) for a resume; the wall
    times and counts are those of the whole run so far. Returns what was written."""
    from ...io import write_json

    data = {"inputs": inputs, "steps": list(steps),
            "state": {"voltage_V": state.voltage, "u_m": state.u, "load_N": state.load,
                      "history": state.history, "mesh_motion": problem.motion.state(),
                      "remeshed": _saved_mesh(out, problem, len(steps) - 1)},
            "wall_times_s": wall_times, "counts": dict(problem.counts)}
    write_json(out / CHECKPOINT, data)
    return data


def write_time_checkpoint(out: Path, inputs: dict, steps: list, accepted: TimeState,
                          state: State, problem: ElectroDeformation, wall_times: dict) -> dict:
    """Write the checkpoint of the accepted time state `accepted` (the last of `steps`), its
    electric `state` (module docstring), the JSON last; the wall times and counts are those of
    the whole run so far. Returns the JSON's data."""
    from ...io import write_json, write_npz

    index = len(steps) - 1
    TIME_STATES.write(out, index, accepted)
    electric = ELECTRIC.format(index)
    write_npz(out / electric, u_m=state.u, load_N=state.load, **problem.motion.state())
    data = {"inputs": inputs, "steps": list(steps),
            "state": {"voltage_V": state.voltage, "electric": electric,
                      "remeshed": _saved_mesh(out, problem, index)},
            "wall_times_s": wall_times, "counts": dict(problem.counts)}
    write_json(out / TIME_CHECKPOINT, data)
    if index > 0:  # the JSON names the new file now
        (out / ELECTRIC.format(index - 1)).unlink(missing_ok=True)
    return data


def _saved_mesh(out: Path, problem: ElectroDeformation, index: int) -> dict | None:
    """``problem.remeshed``, its electric mesh saved as ``electric_mesh_NNN.vol`` (`index`) if it
    was remeshed since the last checkpoint."""
    remeshed = problem.remeshed
    if remeshed is not None and remeshed["file"] is None:
        remeshed["file"] = f"electric_mesh_{index:03d}.vol"
        problem.domain.mesh.ngmesh.Save(str(out / remeshed["file"]))
    return remeshed


def prepare_folder(out: Path | None, inputs: dict, resume: bool, overwrite: bool,
                   timed: bool = False) -> Checkpoint | None:
    """Check the run's folder before any computation. A new run refuses a folder holding the
    outputs of an earlier one unless `overwrite` (they are removed, and only they); `resume`
    needs the folder's checkpoint (of a time-dependent run if `timed`): returns it, read by
    :func:`read_checkpoint` or :func:`read_time_checkpoint` (None without `resume`)."""
    from ...io import check_output_folder, check_run_folder_flags, replace_earlier_outputs

    name = TIME_CHECKPOINT if timed else CHECKPOINT
    check_run_folder_flags(out, resume, overwrite, holding=name)
    if out is None:
        return None
    check_output_folder(out, "--out")
    if resume:
        if not out.is_dir():
            raise ValueError(f"--resume: {out} does not exist: there is no run to continue (start "
                             "one without --resume)")
        if not (out / name).is_file():
            raise ValueError(f"--resume: {out} holds no checkpoint ({name}): there is no run "
                             "to continue (start one without --resume)")
        return (read_time_checkpoint if timed else read_checkpoint)(out, inputs)
    replace_earlier_outputs(out, OUTPUT_FILES, overwrite, first=name, resume_hint=True)
    return None


def _finite(obj) -> bool:
    """No NaN or infinity in the nested lists/dicts `obj` (as JSON holds them: also the strings
    ``"nan"``, ``"inf"``, ``"-inf"`` that :func:`rbc_ngs.io.write_json` writes for them)."""
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    if isinstance(obj, float):
        return np.isfinite(obj)
    return not (isinstance(obj, str) and obj.lower() in ("nan", "inf", "-inf", "infinity"))


def _read_json(path: Path, need) -> dict:
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise ValueError(f"--resume: cannot read {path}: {exc.strerror or exc}") from None
    except ValueError as exc:  # not UTF-8, not JSON (e.g. truncated)
        need(False, f"not valid JSON, perhaps truncated: {exc}")
    need(isinstance(data, dict), "not a JSON object of inputs, steps and state")
    missing = [k for k in ("inputs", "steps", "state", "wall_times_s", "counts") if k not in data]
    need(not missing, f"no {', '.join(missing)}")
    return data


def _check_tables(data: dict, need, columns=CSV_COLUMNS, state_keys=STATE_KEYS) -> None:
    """The inputs, the step records (their numbers `columns`), the state's keys (`state_keys`),
    the wall times and counts."""
    steps, s = data["steps"], data["state"]
    need(isinstance(data["inputs"], dict) and isinstance(s, dict), "inputs and state must be "
         "JSON objects")
    need(isinstance(steps, list) and steps and all(isinstance(r, dict) for r in steps),
         "steps must be a list of the converged steps")
    for k, record in enumerate(steps):
        missing = [key for key in (*columns, *STEP_KEYS) if key not in record]
        need(not missing, f"step {k} has no {', '.join(missing)}")
        need(all(isinstance(record[c], (int, float)) and not isinstance(record[c], bool)
                 and np.isfinite(record[c]) for c in columns),
             f"step {k}: its numbers must be finite numbers")
    missing = [key for key in state_keys if key not in s]
    need(not missing, f"no {', '.join('state.' + key for key in missing)}")
    need(_finite(s), "the state holds NaN or infinite numbers")
    need(all(isinstance(v, (int, float)) and not isinstance(v, bool)
             for v in (*data["wall_times_s"].values(), *data["counts"].values()))
         if isinstance(data["wall_times_s"], dict) and isinstance(data["counts"], dict) else False,
         "wall_times_s and counts must map names to numbers")


def _state(s: dict, need) -> State:
    """The converged State of a checkpoint's ``state``."""
    try:
        u, load = np.array(s["u_m"], dtype=float), np.array(s["load_N"], dtype=float)
        history = tuple((float(v), np.array(w, dtype=float)) for v, w in s["history"])
        voltage = float(s["voltage_V"])
    except (TypeError, ValueError, KeyError):
        need(False, "state.u_m, load_N and history must hold arrays of numbers")
    need(u.ndim == 2 and u.shape[1] == 3 and load.shape == u.shape
         and all(w.shape == u.shape for _, w in history),
         "state.u_m, load_N and history must be (vertices, 3) arrays")
    return State(voltage, u, load, history=history)


def read_checkpoint(out: Path, inputs: dict) -> Checkpoint:
    """The checkpoint ``out/state.json`` of a static run, checked before any computation:
    ValueError naming the file and what to do if it cannot be read, is not JSON (e.g. truncated),
    lacks a key, holds a non-number or a NaN, was written with other inputs
    (:data:`SOLVER_CONTROLS` may differ), or names a remeshed electric mesh that is missing."""
    path = out / CHECKPOINT
    need = checkpoint_check(path)
    data = _read_json(path, need)
    _check_tables(data, need)
    state = _state(data["state"], need)
    need(state.voltage == data["steps"][-1]["voltage_V"],
         "state.voltage_V is not the last step's potential")
    check_resume_inputs(path, inputs, data["inputs"], SOLVER_CONTROLS)
    _check_remeshed(out, path, data["state"]["remeshed"], state.u.shape, need)
    return Checkpoint(path, data, state, data["state"]["mesh_motion"])


def read_time_checkpoint(out: Path, inputs: dict) -> Checkpoint:
    """The checkpoint of a time-dependent run in `out` (module docstring), checked before any
    computation as :func:`read_checkpoint`, and: its states ``electrodeform_state_NNN.npz``
    numbered 0, 1, … in increasing time, one per step record at the record's time, and its
    electric file readable and of the membrane's shape. The accepted states are the
    Checkpoint's `path` (no solver statistics: the coupled steps keep none)."""
    path = out / TIME_CHECKPOINT
    need = checkpoint_check(path)
    data = _read_json(path, need)
    _check_tables(data, need, TIME_COLUMNS, TIME_STATE_KEYS)
    check_resume_inputs(path, inputs, data["inputs"], SOLVER_CONTROLS)
    steps = data["steps"]
    states = TIME_STATES.read(out, need, count=len(steps))
    need([s.time for s in states] == [r["time_s"] for r in steps],
         "its states are not at the times of its steps")
    state, motion = _electric_state(out, data["state"], need)
    need(state.voltage == steps[-1]["voltage_V"] and state.u.shape == states[-1].u.shape,
         "state.voltage_V and the electric file are not those of the last step")
    _check_remeshed(out, path, data["state"]["remeshed"], state.u.shape, need)
    return Checkpoint(path, data, state, motion, TimePath(states, SolverStatistics()))


def _electric_state(out: Path, s: dict, need) -> tuple[State, dict]:
    """(the electric State, the mesh motion's base) of a time checkpoint's ``state``, its arrays
    read from the electric file it names."""
    name = s["electric"]
    need(isinstance(name, str) and re.fullmatch(ELECTRIC_FILES, name),
         "state.electric must name its electrodeform_electric_NNN.npz")
    try:
        voltage = float(s["voltage_V"])
        with np.load(out / name) as f:
            u, load, deformation, displacement = (np.array(f[k], dtype=float) for k in (
                "u_m", "load_N", "deformation", "displacement"))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        need(False, f"{name} cannot be read: {exc}")
    need(u.ndim == 2 and u.shape[1] == 3 and load.shape == u.shape == displacement.shape
         and all(np.all(np.isfinite(a)) for a in (u, load, deformation, displacement)),
         f"{name}: its arrays are not finite (vertices, 3) arrays")
    return State(voltage, u, load), {"deformation": deformation, "displacement": displacement}


def _check_remeshed(out: Path, path: Path, remeshed, shape: tuple, need) -> None:
    """The checkpoint's ``state.remeshed`` (None: not remeshed) names its mesh file, which
    exists, and its displacement, of the membrane's `shape`."""
    if remeshed is None:
        return
    try:
        named = isinstance(remeshed["file"], str) and np.shape(
            np.array(remeshed["displacement"], dtype=float)) == shape
    except (TypeError, ValueError, KeyError):
        named = False
    need(named, "state.remeshed must name its mesh file and displacement")
    if not (out / remeshed["file"]).is_file():
        raise ValueError(f"--resume: {out / remeshed['file']} is missing (the remeshed electric "
                         f"mesh that {path} continues on): restore it, or start the run again "
                         "with --overwrite")


def restore(out: Path, checkpoint: Checkpoint, problem: ElectroDeformation) -> None:
    """Put `problem` back on the electric mesh and mesh-motion base of the `checkpoint`."""
    path, state = checkpoint.file, checkpoint.state
    if state.u.shape != problem.surface.vertices.shape:
        raise ValueError(f"--resume: {path} does not match this mesh ({len(state.u)} membrane "
                         f"vertices, the mesh has {len(problem.surface.vertices)}); start the run "
                         "again with --overwrite, or use another --out")
    remeshed = checkpoint.data["state"]["remeshed"]
    try:
        if remeshed is not None:
            problem.load_mesh(out / remeshed["file"],
                              np.array(remeshed["displacement"], dtype=float))
        problem.motion.restore(checkpoint.motion)
    except Exception as exc:  # any failure here means the files do not fit: one line, no trace
        raise ValueError(f"--resume: the checkpoint {path} cannot be restored on this mesh "
                         f"({type(exc).__name__}: {' '.join(str(exc).split())}); start the run "
                         "again with --overwrite, or use another --out") from None


def write_vtk(out: Path, problem: ElectroDeformation, state: State, index: int) -> str:
    from ...io import (DISPLACEMENT, NODAL_LOAD, TRACTION, TRANSMEMBRANE_POTENTIAL,
                      write_surface_vtk)
    from ...mechanics.network import cell_data

    name = f"membrane_{index:03d}.vtp"
    traction, jump = problem.vertex_fields()
    write_surface_vtk(out / name, problem.surface.vertices + state.u, problem.surface.triangles,
                      point_data={DISPLACEMENT: state.u, TRACTION: traction,
                                  TRANSMEMBRANE_POTENTIAL: jump, NODAL_LOAD: state.load},
                      cell_data=cell_data(problem.model.params, problem.model.contour_lengths))
    return name


def checkpoint_inputs(settings, voltages=None, *, times=None) -> dict:
    """The inputs a checkpoint must match to be resumed (except :data:`SOLVER_CONTROLS`): the
    options (unit-suffixed keys), the sections' fields as dotted keys (``electrical.sigma_cell``)
    and, for a schedule with stops, its potentials `voltages` (``stops_V``); of a time-dependent
    run the times it lands on, `times` (``stops_s``)."""
    from ...config import resume_inputs

    flat = resume_inputs(settings)
    if voltages is not None:
        flat["stops_V"] = [float(v) for v in voltages]
    if times is not None:
        flat["stops_s"] = [float(t) for t in times]
    return flat


def write_outputs(result: Result, out: Path) -> None:
    """The step table (CSV), Fig. 10 (PNG) and the VTK series (.pvd, its steps the potentials) of
    the converged steps of `result`; of a time-dependent run: the table with ``time_s``
    (TIME_COLUMNS), the diameters and Ψ against time (``fig10.png``) and the .pvd at the real
    times."""
    from ...io import write_csv, write_pvd
    from ...plot import plot_diameters_in_time, plot_fig10

    steps = result.data["steps"]
    key, columns = ("time_s", TIME_COLUMNS) if "time_s" in steps[0] else ("voltage_V", CSV_COLUMNS)
    if "nucleus_half_force_x_N" in steps[0]:  # a nucleated cell
        columns = (*columns, "nucleus_half_force_x_N")
    write_csv(out / "electrodeform.csv", {c: [s[c] for s in steps] for c in columns})
    if key == "time_s":
        plot_diameters_in_time(result.data, out / "fig10.png", load="voltage_V")
    else:
        plot_fig10(result.data, out / "fig10.png")
    write_pvd(out / "electrodeform.pvd", [(s[key], s["vtk"]) for s in steps])
