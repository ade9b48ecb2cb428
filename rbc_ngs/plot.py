"""Figures (matplotlib): the paper's Fig. 7 and Fig. 10, diameters in time, a fit, a sample of
cells' fits, a study and a cell's dielectric spectrum.

Matplotlib is imported here only, and a figure is rendered by the Agg canvas, with no pyplot and
no display, so that the caller's backend (e.g. a notebook's inline one) is left alone.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _finished(fig, path):
    """`fig` laid out, and saved to `path` (150 dpi) unless it is None."""
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=150)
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
    return _finished(fig, path)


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
    return _finished(fig, path)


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
    return _finished(fig, path)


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
    return _finished(fig, path)


def plot_cm_spectrum(spectra: dict, path=None, title: str | None = None):
    """The dielectric spectrum of cells: Re K (dielectrophoresis, left) and Im K
    (electrorotation, right) of the Clausius–Mossotti factor against frequency (log axis), one
    colour per cell. `spectra` maps a cell's label to ``{"frequency_Hz": f, "cm_factor": K}``
    (arrays; K complex: a line) with optional ``"meshed": (f, K)`` (points, e.g. from the dipole
    moment of meshed cells, :func:`rbc_ngs.electric.dipole.cm_factor`) and ``"crossovers_Hz"``
    (marked on Re K = 0). Saved to `path` if given. Returns the matplotlib figure."""
    fig = _figure((9, 3.6))
    left, right = fig.subplots(1, 2)
    for k, (label, spectrum) in enumerate(spectra.items()):
        color = f"C{k}"
        f, K = np.asarray(spectrum["frequency_Hz"]), np.asarray(spectrum["cm_factor"])
        left.semilogx(f, K.real, color=color, label=label)
        right.semilogx(f, K.imag, color=color, label=label)
        if "meshed" in spectrum:
            fm, Km = (np.asarray(v) for v in spectrum["meshed"])
            left.plot(fm, Km.real, "o", mfc="none", color=color, label=f"{label}, meshed")
            right.plot(fm, Km.imag, "o", mfc="none", color=color)
        for fc in spectrum.get("crossovers_Hz", ()):
            left.plot(fc, 0.0, "s", color=color, ms=4)
    left.set_ylabel("Re K (dielectrophoresis)")
    right.set_ylabel("Im K (electrorotation)")
    for ax in (left, right):
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xlabel("frequency (Hz)")
        ax.grid(alpha=0.3)
    left.legend(fontsize=8)
    if title is not None:
        fig.suptitle(title, fontsize=10)
    return _finished(fig, path)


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


def _sample_parameters(rows: list) -> list:
    """The fitted parameters of a sample's cells.csv `rows`: the columns with a standard-error
    column beside them."""
    return [name for name in rows[0] if f"{name}_se" in rows[0]]


def plot_sample_estimates(rows: list, population: dict, path=None):
    """A sample of cells (:mod:`rbc_ngs.inverse.sample`): each cell's estimate with its 95 %
    interval, one panel per fitted parameter (SI), against the population's mean (line) and its
    95 % interval (band). Saved to `path` if given. Returns the matplotlib figure."""
    names = _sample_parameters(rows)
    fig = _figure((4 * len(names), 3.5))
    axes = np.atleast_1d(fig.subplots(1, len(names)))
    ok = [r for r in rows if r["status"] == "ok" and r[names[0]] is not None]
    for ax, name in zip(axes, names):
        value = np.array([r[name] for r in ok], dtype=float)
        lo = np.array([r[f"{name}_ci95_lo"] for r in ok], dtype=float)
        hi = np.array([r[f"{name}_ci95_hi"] for r in ok], dtype=float)
        where = np.arange(len(ok))
        ax.errorbar(where, value, yerr=[value - lo, hi - value], fmt="o", capsize=3)
        if "mean" in population:
            ax.axhline(population["mean"][name], color="k", lw=0.8, label="population mean")
            ax.axhspan(*population["mean_ci95"][name], color="k", alpha=0.1, label="its 95 %")
            ax.legend(fontsize=8)
        ax.set_xticks(where, [r["cell"] for r in ok], rotation=90, fontsize=6)
        ax.set_ylabel(f"{name} (SI)")
        ax.grid(alpha=0.3)
    return _finished(fig, path)


def plot_sample_population(rows: list, population: dict, path=None):
    """A sample's per-cell estimates as a histogram per fitted parameter (SI) with the fitted
    population's density (normal in the fitted variables: log-normal for a log parameter).
    Saved to `path` if given. Returns the matplotlib figure."""
    names = _sample_parameters(rows)
    fig = _figure((4 * len(names), 3.5))
    axes = np.atleast_1d(fig.subplots(1, len(names)))
    for ax, name in zip(axes, names):
        value = np.array([r[name] for r in rows if r["status"] == "ok" and r[name] is not None],
                         dtype=float)
        ax.hist(value, bins=max(5, int(np.sqrt(value.size))), density=True, alpha=0.5,
                label="cells' estimates")
        if "log_mean" in population:
            m, s = population["log_mean"][name], population["log_sd"][name]
            log = f"log {name}" in population["fitted_variables"]
            grid = np.linspace(value.min(), value.max(), 200) if value.size else np.array([])
            z = (np.log(grid) if log else grid) - m
            density = np.exp(-0.5 * (z / s) ** 2) / (s * np.sqrt(2 * np.pi))
            ax.plot(grid, density / grid if log else density, "k-", label="population")
        ax.set_xlabel(f"{name} (SI)")
        ax.set_ylabel("density")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    return _finished(fig, path)
