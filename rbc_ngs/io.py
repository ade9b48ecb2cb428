"""Results on disk in open formats: JSON, CSV, VTK (pyvista) and figures (matplotlib).

Solvers never import this module; experiments and the CLI do.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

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


def write_results_section(page, lines: list[str], head: list[str] = ()) -> None:
    """Replace the section of the Markdown `page` whose heading line is ``lines[0]`` (up to the
    next level-2 heading) by `lines`, or append it: a benchmark's part of a shared results page,
    the other sections (and the page's text before them) kept. `head`, the page's title and
    introduction, starts a page that does not exist yet."""
    page = Path(page)
    text = page.read_text().rstrip("\n").split("\n") if page.exists() else list(head)
    start = next((i for i, line in enumerate(text) if line.rstrip() == lines[0]), None)
    if start is None:
        text += ([""] if text else []) + list(lines)
    else:
        end = next((i for i in range(start + 1, len(text)) if text[i].startswith("## ")),
                   len(text))
        text[start:end] = list(lines) + [""]
    page.write_text("\n".join(text).rstrip("\n") + "\n")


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


# ---------------------------------------------------------------------------------------------
# figures (matplotlib, imported here only; rendered by the Agg canvas, no pyplot and no display,
# so the caller's backend, e.g. a notebook's inline one, is left alone)
# ---------------------------------------------------------------------------------------------

def _figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def plot_fig7_diameters(result: dict, measured: dict | None = None, path=None):
    """Fig. 7 of the paper: axial, transverse and polar diameters (µm) of the stretched cell versus
    the bead force F (pN), from the optical-tweezers `result` (its ``steps``).

    `measured`: the Mills et al. (2004) data with their error bars (SI arrays ``force_N``,
    ``axial_m``, ``axial_lo_m``, ``axial_hi_m`` and the same for ``transverse``, as returned by
    :func:`rbc_ngs.experiments.tweezers.load_mills2004`), or None. Saved to `path` if given.
    Returns the matplotlib figure.
    """
    steps = result["steps"]
    force = np.array([s["force_N"] for s in steps]) * 1e12
    fig = _figure((6, 4.5))
    ax = fig.subplots()
    for name, colour in (("axial", "C0"), ("transverse", "C1"), ("polar", "C2")):
        ax.plot(force, np.array([s[f"{name}_m"] for s in steps]) * 1e6, "-", color=colour,
                label=f"{name} (simulation)")
        if measured is not None and name != "polar":
            mean = measured[f"{name}_m"] * 1e6
            err = np.array([mean - measured[f"{name}_lo_m"] * 1e6,
                            measured[f"{name}_hi_m"] * 1e6 - mean])
            ax.errorbar(measured["force_N"] * 1e12, mean, yerr=err, fmt="o", color=colour,
                        capsize=3, label=f"{name} (Mills et al. 2004)")
    ax.set_xlabel("stretching force F (pN)")
    ax.set_ylabel("diameter (µm)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


#: The load of a time-dependent run's figure: step key -> (scale, axis label).
_LOADS_IN_TIME = {"force_N": (1e12, "force on each bead F (pN)"),
                  "voltage_V": (1.0, "voltage amplitude Ψ (V)")}


def plot_diameters_in_time(result: dict, path=None, load: str = "force_N"):
    """Axial, transverse and polar diameters (µm) and the load (right axis) against time (s)
    of a time-dependent run (its ``steps`` with ``time_s``; `load` the step key of the load:
    the tweezers' bead force ``force_N`` (pN), the electro-deformation's amplitude
    ``voltage_V``). Saved to `path` if given. Returns the matplotlib figure."""
    steps = result["steps"]
    t = np.array([s["time_s"] for s in steps])
    fig = _figure((6, 4.5))
    ax = fig.subplots()
    for name, colour in (("axial", "C0"), ("transverse", "C1"), ("polar", "C2")):
        ax.plot(t, np.array([s[f"{name}_m"] for s in steps]) * 1e6, ".-", color=colour,
                markersize=3, label=name)
    scale, label = _LOADS_IN_TIME[load]
    right = ax.twinx()
    right.plot(t, np.array([s[load] for s in steps]) * scale, "k:", label=load)
    right.set_ylabel(label)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("diameter (µm)")
    ax.legend(fontsize=8, loc="center right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def plot_fig10(result: dict, path=None):
    """Fig. 10 of the paper: axial, transverse and polar diameters (µm) and the half-cell resultant
    force (pN) versus the applied potential Ψ (V), from Ψ = 0 (the reference cell), for the
    electro-deformation `result` (its ``steps`` and ``reference_diameters_m``). Saved to `path`
    if given. Returns the matplotlib figure.
    """
    steps = result["steps"]
    v = [0.0] + [s["voltage_V"] for s in steps]
    fig = _figure((6, 4))
    left = fig.subplots()
    for k, (key, label) in enumerate((("axial_m", "axial"), ("transverse_m", "transverse"),
                                      ("polar_m", "polar"))):
        d = [result["reference_diameters_m"][k]] + [s[key] for s in steps]
        left.plot(v, np.array(d) * 1e6, "o-", label=f"{label} diameter")
    left.set_xlabel("applied potential Ψ (V)")
    left.set_ylabel("diameter (µm)")
    right = left.twinx()
    right.plot(v, [0.0] + [s["half_force_x_N"] * 1e12 for s in steps], "k--s",
               label="half-cell force")
    right.set_ylabel("half-cell resultant force (pN)")
    lines = left.get_legend_handles_labels()[0] + right.get_legend_handles_labels()[0]
    labels = left.get_legend_handles_labels()[1] + right.get_legend_handles_labels()[1]
    left.legend(lines, labels, loc="center left", fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


def plot_fit(result: dict, path=None):
    """A least-squares fit (:mod:`rbc_ngs.inverse` result): measured diameters (µm, or their changes
    from the reference row) with ±σ error bars against the fitted model versus the load (pN or V)
    or the time (s, a recovery curve); the residuals (fit − data, µm, with the rows' σ); and, for
    a one-parameter fit, the misfit χ² along the parameter.
    Saved to `path` if given. Returns the matplotlib figure."""
    d = result["data"]
    tweezers = result["experiment"] == "tweezers" and not d.get("timed")
    load = np.asarray(d["load"]) * (1e12 if tweezers else 1.0)
    n = len(load)
    profile = result.get("misfit_profile")
    fig = _figure((12 if profile else 8, 4))
    axes = fig.subplots(1, 3 if profile else 2)
    obs, pred = np.asarray(d["observations"]) * 1e6, np.asarray(result["prediction"]) * 1e6
    sigma = None if d["sigma"] is None else np.asarray(d["sigma"]) * 1e6
    for k, name in enumerate(d["names"]):
        rows = slice(k * n, (k + 1) * n)
        order = np.argsort(load)
        axes[0].errorbar(load, obs[rows], yerr=None if sigma is None else sigma[rows], fmt="o",
                         color=f"C{k}", capsize=3, label=f"{name} (data)")
        axes[0].plot(load[order], pred[rows][order], "-", color=f"C{k}", label=f"{name} (fit)")
        axes[1].errorbar(load, (pred - obs)[rows], yerr=None if sigma is None else sigma[rows],
                         fmt="o", color=f"C{k}", capsize=3, label=name)
    xlabel = ("time t (s)" if d.get("timed") else "force F (pN)" if tweezers
              else "potential Ψ (V)")
    axes[0].set_xlabel(xlabel)
    axes[0].set_ylabel("diameter change (µm)" if d["reference"] else "diameter (µm)")
    axes[0].legend(fontsize=8)
    axes[1].axhline(0.0, color="k", lw=0.8)
    axes[1].set_xlabel(xlabel)
    axes[1].set_ylabel("fit − data (µm)")
    axes[1].legend(fontsize=8)
    if profile:
        axes[2].plot(profile["values"], profile["chi2"], "o-")
        axes[2].axvline(result["estimates"][profile["parameter"]], color="k", lw=0.8)
        axes[2].set_xlabel(f"{profile['parameter']} (SI)")
        axes[2].set_ylabel("misfit χ² = Σ r²")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=150)
    return fig


DISPLAY_UNITS = {"N": ("pN", 1e12), "m": ("µm", 1e6)}  # SI unit → (unit shown, factor)


def _shown(variable) -> tuple[str, str, float]:
    """(label, unit shown, factor) of a study variable or coordinate, from its CF attributes."""
    unit = variable.attrs.get("units", "1")
    shown, factor = DISPLAY_UNITS.get(unit, (unit, 1.0))
    return variable.attrs.get("long_name", variable.name), shown, factor


def _axis_label(variable, component=None) -> str:
    label, unit, _ = _shown(variable)
    label = label if component is None else f"{label}, {component}"
    return label if unit == "1" else f"{label} ({unit})"


def study_figures(dataset) -> list[tuple]:
    """The figures :func:`plot_study` draws for a study's Dataset: (file name, output name,
    component or None, abscissa dimension, family dimensions), see there."""
    grid = list(dataset["status"].dims)
    if not 1 <= len(grid) <= 2 or "point" in grid:
        return []
    figures = []
    for name in [n for n in dataset.data_vars if n not in ("status", "error", "seconds")]:
        variable = dataset[name]
        extra = [d for d in variable.dims if d not in grid and d != "component"]
        dims = extra + grid if extra else grid  # a load-step output: the load is the abscissa
        size = np.nanmax(np.abs(variable.values), initial=0.0)
        components = [None] if "component" not in variable.dims else [
            c for c in variable["component"].values  # zero up to round-off: not drawn
            if np.nanmax(np.abs(variable.sel(component=c).values), initial=0.0) > 1e-9 * size]
        for component in components:
            stem = name if component is None else f"{name}_{component}"
            figures.append((f"{stem}__vs__{'__'.join(grid)}.png", name, component, dims[0],
                            dims[1:]))
    return figures


def plot_study(dataset, directory) -> list[str]:
    """Figures of a parameter study (:mod:`rbc_ngs.study`): every output against a 1-D grid, or
    against the first key of a 2-D grid with one line per value of the second (a line family);
    a vector output gets one figure per component that is not zero (to 1e-9 of the largest), a per-load-step
    output one line per grid value against the load. Logarithmic axes for positive coordinates
    spanning more than a decade. Written as ``NAME[_c]__vs__KEY[__KEY2].png`` into `directory`
    (the list: :func:`study_figures`); returns the paths. Studies with more than two grid keys or
    ``[[points]]`` get none.
    """
    directory = Path(directory)
    figures = study_figures(dataset)
    if figures:
        directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for file_name, name, component, x_dim, families in figures:
        variable = dataset[name]
        values = variable if component is None else variable.sel(component=component)
        fig = _figure((6, 4))
        ax = fig.subplots()
        x = dataset[x_dim].values * _shown(dataset[x_dim])[2]
        factor = _shown(variable)[2]
        family = values.stack(line=families) if families else values.expand_dims(line=[None])
        for label in family["line"].values:
            y = family.sel(line=label).transpose(x_dim).values * factor
            text = None if label is None else ", ".join(
                _legend_entry(dataset[d], v) for d, v in
                zip(families, label if isinstance(label, tuple) else (label,)))
            ax.plot(x, y, "o-", markersize=3, label=text)
        positive = np.issubdtype(x.dtype, np.number) and np.all(x > 0)
        if positive and x.max() / x.min() > 10:
            ax.set_xscale("log")
        ax.set_xlabel(_axis_label(dataset[x_dim]))
        ax.set_ylabel(_axis_label(variable, component))
        ax.grid(alpha=0.3)
        if families:
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = directory / file_name
        fig.savefig(path, dpi=120)
        paths.append(str(path))
    return paths


def _legend_entry(coordinate, value) -> str:
    """``σ_medium = 0.01 S/m``: a family's label, value and unit (shown units, e.g. µm)."""
    label, unit, factor = _shown(coordinate)
    if isinstance(value, (float, np.floating)):
        text = f"{value * factor:.3g}"
    else:
        text = str(value)
    return f"{label} = {text}" + ("" if unit == "1" else f" {unit}")
