"""Results on disk in open formats: JSON, CSV, NPZ, VTK (pyvista), and the checks of output paths.

Solvers never import this module; experiments and the CLI do. The figures are in
:mod:`rbc_ngs.plot` (re-exported here under their earlier names).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

# re-exported: the figures' earlier home
from .plot import (plot_diameters_in_time, plot_fig7_diameters, plot_fig10, plot_fit,  # noqa: F401
                   plot_study, study_figures)

# VTK point/cell array names, the same in every command's output (complex arrays get _re / _im)
DISPLACEMENT = "displacement_m"
TRACTION = "traction_N_per_m2"                     # Maxwell traction f_Γ, eq. (36)
TRACTION_ANALYTIC = "traction_analytic_N_per_m2"   # Appendix B, eqs. (A.28)–(A.29)
TRANSMEMBRANE_POTENTIAL = "transmembrane_potential_V"  # [Ψ]
NODAL_LOAD = "nodal_load_N"                      # consistent nodal loads ∫ f_Γ λ_i dA, eq. (42)
ELECTRIC_FIELD_CELL = "E_cell_V_per_m"
ELECTRIC_FIELD_MEDIUM = "E_medium_V_per_m"
PRINCIPAL_STRETCHES = "principal_stretches"
TENSION = "tension_N_per_m"


def write_json(path, data) -> None:
    """Write `data` (dicts, lists, numpy arrays and scalars) as indented JSON, atomically, in the
    canonical plain form (:func:`rbc_ngs.config.plain`)."""
    from .config import plain

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        tmp.write_text(json.dumps(plain(data), indent=2) + "\n")
        tmp.replace(path)
    except BaseException:  # also an interrupt: no stray .tmp beside the (unchanged) file
        tmp.unlink(missing_ok=True)
        raise


def write_npz(path, **arrays) -> None:
    """Write `arrays` as an uncompressed ``.npz``, atomically (as :func:`write_json`: a temporary
    ``NAME.tmp.npz`` beside it, removed on any failure or interrupt)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    try:
        np.savez(tmp, **arrays)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def peak_rss_bytes() -> int:
    """The process's peak resident memory so far (bytes; Linux reports kB, macOS bytes)."""
    import resource
    import sys

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else 1024 * peak)


def _exists(path: Path, name: str) -> bool:
    try:
        return path.exists()
    except OSError as exc:  # e.g. a folder on the way that may not be searched
        raise ValueError(f"{name}: cannot access {path}: {exc.strerror or exc}") from None


def _writable(folder: Path, path: Path, name: str) -> None:
    if not os.access(folder, os.W_OK | os.X_OK):  # also false on a read-only file system
        raise ValueError(f"{name}: cannot write to {path}: the folder {folder} is read-only or "
                         "not permitted")


def check_output_folder(path, name: str) -> Path:
    """`path` as a folder outputs can be written to, checked before any computation: an existing
    writable folder, or a new one whose nearest existing parent is a writable folder (nothing is
    created). ValueError naming `name` (the option) otherwise."""
    path = Path(path)
    if _exists(path, name) and not path.is_dir():
        raise ValueError(f"{name}: {path} is a file, not a folder")
    existing = path
    while not _exists(existing, name):
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{name}: {path} is under {existing}, which is a file, not a folder")
    _writable(existing, path, name)
    return path


def replace_earlier_outputs(out: Path, pattern, overwrite: bool, *, first: str = "",
                            resume_hint: bool = False) -> None:
    """Before a run writes to the folder `out`: the files in it whose names match `pattern` (the
    outputs of an earlier run) are removed if `overwrite`, and refused (ValueError listing a few,
    `first` named first) otherwise — so that no stale file of another run stays beside the new
    ones. `resume_hint`: the refusal also offers ``--resume``."""
    earlier = sorted(p for p in out.iterdir() if pattern.match(p.name) and p.is_file()) \
        if out.is_dir() else []
    if earlier and not overwrite:
        names = sorted((p.name for p in earlier), key=lambda name: name != first)
        listed = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
        raise ValueError(f"--out: {out} holds the outputs of an earlier run ({listed}): "
                         + ("continue it with --resume, " if resume_hint else "")
                         + "replace it with --overwrite, or choose another --out")
    for path in earlier:
        path.unlink()


def check_run_folder_flags(out, resume: bool, overwrite: bool, holding: str = "") -> None:
    """ValueError for `--resume` with `--overwrite`, or either without `--out` (`holding`: what
    the folder of a resumed run must hold, named in the message)."""
    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other: continue the run in "
                         "--out, or replace it")
    if out is None and (resume or overwrite):
        raise ValueError(f"{'--resume' if resume else '--overwrite'} needs --out (the folder of "
                         f"the run{f' holding {holding}' if resume and holding else ''})")


def checkpoint_check(path: Path):
    """The check of a checkpoint's content (``need(ok, why)``): a failed one is a ValueError
    naming the file, what is wrong with it and what to do (the electrodeform and the
    time-dependent tweezers checkpoints)."""
    def need(ok, why):
        if not ok:
            raise ValueError(f"--resume: {path} is not a usable checkpoint ({why}); start the run "
                             "again with --overwrite, or use another --out")
    return need


def check_resume_inputs(path: Path, inputs: dict, written: dict, may_change=()) -> None:
    """ValueError if the checkpoint `path` was `written` with other inputs than `inputs` (plain
    JSON, as a checkpoint holds them), but for the keys `may_change`."""
    changed = sorted(k for k in inputs.keys() | written.keys()
                     if written.get(k) != inputs.get(k) and k not in may_change)
    if changed:
        raise ValueError(f"--resume: {path} was written with other inputs ({', '.join(changed)}); "
                         "use the same options or another --out")


def check_output_file(path, name: str) -> Path:
    """`path` as a file that can be written, checked before any computation: not a folder, in an
    existing writable folder, not a read-only file. ValueError naming `name` otherwise."""
    path = Path(path)
    folder = path.parent
    if _exists(path, name) and path.is_dir():
        raise ValueError(f"{name}: {path} is a folder; give a file name")
    if not _exists(folder, name):
        raise ValueError(f"{name}: the folder of {path} does not exist: create {folder} first")
    if not folder.is_dir():
        raise ValueError(f"{name}: {path} is under {folder}, which is a file, not a folder")
    _writable(folder, path, name)
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"{name}: cannot write to {path}: the file is read-only")
    return path


def write_csv(path, columns: dict[str, np.ndarray]) -> None:
    """Write equally long 1-D arrays as CSV columns with a header row."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.10e")


def surface_polydata(vertices: np.ndarray, triangles: np.ndarray, point_data: dict | None = None,
                     cell_data: dict | None = None):
    """A pyvista PolyData of a triangulated surface with named point/cell arrays.

    Complex arrays are stored as their real and imaginary parts (`name_re`, `name_im`).
    """
    import pyvista as pv

    faces = np.hstack([np.full((len(triangles), 1), 3), np.asarray(triangles)]).astype(np.int64)
    mesh = pv.PolyData(np.asarray(vertices, dtype=float), faces.ravel())
    for target, arrays in ((mesh.point_data, point_data), (mesh.cell_data, cell_data)):
        for name, values in (arrays or {}).items():
            values = np.asarray(values)
            if np.iscomplexobj(values):
                target[f"{name}_re"] = values.real
                target[f"{name}_im"] = values.imag
            else:
                target[name] = values
    return mesh


def write_surface_vtk(path, vertices, triangles, point_data=None, cell_data=None) -> None:
    """Write a triangulated surface with data as a VTK PolyData file (.vtp)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    surface_polydata(vertices, triangles, point_data, cell_data).save(str(path))


def write_pvd(path, entries: list[tuple[float, str]]) -> None:
    """Write a ParaView collection (.pvd) listing (time, relative file name) pairs — a VTK series."""
    path = Path(path)
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1">', "  <Collection>"]
    lines += [f'    <DataSet timestep="{t:.10g}" file="{name}"/>' for t, name in entries]
    lines += ["  </Collection>", "</VTKFile>", ""]
    path.write_text("\n".join(lines))

