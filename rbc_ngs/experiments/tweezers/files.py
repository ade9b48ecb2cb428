"""The files of a tweezers run in its folder (``--out DIR``): the outputs (:func:`write_outputs`)
and, for a time-dependent run, the checkpoint that ``--resume`` continues from.

A time-dependent run (``loading.kind`` not static) with `out` keeps, besides the outputs of
:func:`write_outputs`:

- ``tweezers_state_NNN.npz``: every accepted state of the time path, written as it is accepted
  (:mod:`~rbc_ngs.experiments.time_files`);
- ``tweezers_state.json``: the inputs the run must match to be resumed (the validated settings,
  the stops and the fixed grid: :func:`checkpoint_inputs`), written before the first step, and
  the solver statistics of the run so far, added when it ends, fails or is interrupted.

``--resume`` reads the states (:func:`read_checkpoint`) and
:func:`~rbc_ngs.mechanics.dynamics.integrate` continues with them (``resume=``): the step
lengths, the BDF2 history and the error scale come from the stored states, so the path is that of
the uninterrupted run. A run killed without an interrupt keeps its states but not its statistics
(``resumed.statistics_kept`` is then false and the counts cover only the new part).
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
from ..time_files import StateFiles
from .mills import load_mills2004
from .settings import Result

CHECKPOINT = "tweezers_state.json"
STATES = StateFiles("tweezers_state")
#: The checkpoint's file names (a regular expression; `overwrite` removes them with the outputs).
FILES = r"tweezers_state\.json(\.tmp)?|" + STATES.pattern
#: Every file a run writes to its folder (`overwrite` removes these and nothing else).
OUTPUT_FILES = re.compile(r"(tweezers_\d{3,}\.vtp|tweezers\.pvd|tweezers_diameters\.(csv|png)|"
                          + FILES + r")\Z")


def write_outputs(result: Result, out) -> None:
    """VTK series of the deformed membrane (+ .pvd: its steps are the bead forces, or the times
    of a time-dependent run), CSV of the diameters table, PNG of Fig. 7 (or of the diameters
    against time). The tensions are the elastic ones (eq. 32)."""
    from ...io import (DISPLACEMENT, PRINCIPAL_STRETCHES, TENSION, write_csv, write_pvd,
                       write_surface_vtk)
    from ...mechanics.network import cell_data
    from ...plot import plot_diameters_in_time, plot_fig7_diameters

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    X, tri, model = result.surface.vertices, result.surface.triangles, result.model
    timed = isinstance(result.path, TimePath)
    entries = []
    for k, state in enumerate(result.path.steps):
        name = f"tweezers_{k:03d}.vtp"
        write_surface_vtk(out / name, X + state.u, tri, point_data={DISPLACEMENT: state.u},
                          cell_data={PRINCIPAL_STRETCHES: model.element_principal_stretches(state.u),
                                     TENSION: model.element_tension(state.u),
                                     **cell_data(model.params, model.contour_lengths)})
        entries.append((state.time if timed else
                        state.load_factor * result.data["inputs"]["force_max_N"], name))
    write_pvd(out / "tweezers.pvd", entries)
    rows = result.data["steps"]
    write_csv(out / "tweezers_diameters.csv", {k: [r[k] for r in rows] for k in rows[0]})
    if timed:
        plot_diameters_in_time(result.data, out / "tweezers_diameters.png")
    else:
        plot_fig7_diameters(result.data, load_mills2004(), out / "tweezers_diameters.png")


def checkpoint_inputs(settings, stops, grid) -> dict:
    """What a resumed run must share with the run it continues: every setting (the options'
    unit-suffixed keys and the sections' fields as dotted keys, ``loading.hold_s``; plain JSON)
    and the stops and grid (s) of the time path."""
    from ...config import resume_inputs

    return resume_inputs(settings) | {name: None if t is None else [float(v) for v in np.atleast_1d(t)]
                   for name, t in (("stops_s", stops), ("grid_s", grid))}


class Checkpoint:
    """The checkpoint of one time-dependent run in `out`: its `inputs`, the path it continues
    (`earlier`, None for a new run: then the inputs are written at once) and how many states are
    on disk."""

    def __init__(self, out: Path, inputs: dict, earlier: tuple[TimePath, bool] | None = None):
        self.out, self.inputs = out, inputs
        self.earlier, self.statistics_kept = earlier if earlier is not None else (None, False)
        self.written = 0 if self.earlier is None else len(self.earlier.steps)
        if self.earlier is None:
            out.mkdir(parents=True, exist_ok=True)
            write_inputs(out, inputs)

    def state(self, state: TimeState) -> None:
        """Write the next accepted state."""
        STATES.write(self.out, self.written, state)
        self.written += 1

    def complete(self, path: TimePath) -> None:
        """At the end, a failure or an interrupt: the states not yet on disk and the statistics."""
        for k in range(self.written, len(path.steps)):
            STATES.write(self.out, k, path.steps[k])
        self.written = len(path.steps)
        write_inputs(self.out, self.inputs, path.statistics)

    def resumed(self) -> dict | None:
        """What the run continued (None for a new run): its states, its last time and whether its
        solver statistics were kept (not after a kill)."""
        if self.earlier is None:
            return None
        return {"states": len(self.earlier.steps), "time_s": self.earlier.steps[-1].time,
                "statistics_kept": self.statistics_kept}


def prepare(out: Path | None, settings, inputs: dict, outputs, resume: bool,
            overwrite: bool) -> Checkpoint | None:
    """Check the run's folder before any computation. A new run refuses a folder holding the
    outputs of an earlier one (the names `outputs` match) unless `overwrite` (they are removed);
    `resume` needs a time-dependent loading and the folder's checkpoint of the same `inputs`.
    Returns the run's Checkpoint (None for a static run or without `out`)."""
    from ...io import check_output_folder, check_run_folder_flags, replace_earlier_outputs

    check_run_folder_flags(out, resume, overwrite)
    if out is None:
        return None
    check_output_folder(out, "--out")
    timed = settings.loading.time_dependent
    if resume:
        if not timed:
            raise ValueError("--resume: only a time-dependent run (loading.kind not static) "
                             "keeps a checkpoint to continue from")
        if not (out / CHECKPOINT).is_file():
            raise ValueError(f"--resume: {out} holds no checkpoint ({CHECKPOINT}): there is no "
                             "run to continue (start one without --resume)")
        return Checkpoint(out, inputs, read_checkpoint(out, inputs))
    replace_earlier_outputs(out, outputs, overwrite, first=CHECKPOINT, resume_hint=timed)
    return Checkpoint(out, inputs) if timed else None


def write_inputs(out: Path, inputs: dict, statistics: SolverStatistics | None = None) -> None:
    """``tweezers_state.json``: the inputs and (at the end of a run) its solver statistics."""
    from ...io import write_json

    write_json(out / CHECKPOINT, {"inputs": inputs, "statistics": None if statistics is None
                                  else dataclasses.asdict(statistics)})


def read_checkpoint(out: Path, inputs: dict) -> tuple[TimePath, bool]:
    """(the accepted states of the checkpoint in `out` with its statistics, whether the statistics
    were kept), checked: ValueError
    naming the file and what to do if it cannot be read, was written with other inputs, or its
    states are not numbered 0, 1, … in increasing time."""
    path = out / CHECKPOINT
    need = checkpoint_check(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        need(False, f"not readable JSON: {exc}")
    need(isinstance(data, dict) and "inputs" in data, "no inputs")
    check_resume_inputs(path, inputs, data["inputs"])
    states = STATES.read(out, need)
    statistics = data.get("statistics")
    return (TimePath(states, SolverStatistics(**statistics) if statistics else SolverStatistics()),
            bool(statistics))
