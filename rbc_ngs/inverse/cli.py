"""``rbc-ngs fit``: the command's options (:func:`add_arguments`), one cell's fit from them
(:func:`run_from_arguments`; the command's entry, which hands a sample of cells to
:mod:`rbc_ngs.inverse.sample`, is :func:`rbc_ngs.inverse.sample.run_from_arguments`) and its
Python twin :func:`run_fit`, which reads the data, makes the experiment's settings (the model
cell's size: :func:`size_cell`), checks data and parameters against each other before any
forward run, picks the forward model and fits."""
from __future__ import annotations

import contextlib

from .. import config as configuration
from ..canonical import plain
from ..params import ElectricalParameters
from .data import EXPERIMENTS, TIME_COLUMN, Measurement, read_data
from .forwards.coupled_sensitivities import CoupledSensitivityForward
from .forwards.electrodeform import ElectrodeformForward
from .forwards.recovery import RecoveryForward
from .forwards.tweezers import TweezersForward
from .optimiser import check_observations, fit
from .parameters import VISCOSITIES, make_parameters
from .report import FitResult, write_outputs

#: The models a sample of cells is fitted with (``--model``; :mod:`rbc_ngs.inverse.sample`).
MODELS = ("full", "simplified")


#: How an electrodeform fit evaluates its model and Jacobian (``--method``): ``differences``, a
#: coupled run from 0 V per frequency and forward differences of n_params more
#: (:class:`~rbc_ngs.inverse.forwards.electrodeform.ElectrodeformForward`, the default, cached),
#: or ``sensitivities``, warm starts and the implicit function theorem
#: (:class:`~rbc_ngs.inverse.forwards.coupled_sensitivities.CoupledSensitivityForward`).
METHODS = ("differences", "sensitivities")

#: Where an electrodeform fit's model cell gets its size (``--cell-size``): ``config``, the
#: configuration's (default: Table 2's R = 3.91 µm), or ``measured``, the zero-field diameters'
#: (:func:`size_cell`).
CELL_SIZES = ("config", "measured")


def size_cell(measurement: Measurement, base: dict, cell_size: str) -> str:
    """Give the model cell of the configuration `base` (normalised; changed in place) its
    size by the rule `cell_size` (:data:`CELL_SIZES`) and say where it came from: ``measured``
    sets ``cell.radius`` to the measured cell's
    :attr:`~rbc_ngs.inverse.data.Measurement.zero_field_radius` (the biconcave profile, eq. 58,
    scales with R: its thickness follows; the data hold no polar diameter), unless the
    configuration gives the size (``--set cell.radius=…`` overrides the rule)."""
    if cell_size not in CELL_SIZES:
        raise ValueError(f"--cell-size must be one of {', '.join(CELL_SIZES)}, got {cell_size!r}")
    cell = base.get("cell", {})
    if "radius" in cell or "semi_axes" in cell:
        return "configuration"
    if cell_size == "config":
        return "default"
    if measurement.zero_field_radius is None:
        raise ValueError("data: --cell-size measured takes the cell's size from its zero-field "
                         "diameters, and the data have no row at voltage_V = 0")
    if cell.get("shape", "biconcave") == "ellipsoid":
        raise ValueError("--cell-size measured sets cell.radius, which shape 'ellipsoid' has "
                         "not: give cell.semi_axes")
    base.setdefault("cell", {})["radius"] = measurement.zero_field_radius
    return "measured: half the mean zero-field diameter"


def run_fit(experiment: str, data, parameters, *, bounds: dict | None = None,
            config: dict | None = None, client=None, profile: bool = True, cache=None,
            progress: bool = False, cell_size: str = "config",
            method: str = "differences") -> FitResult:
    """Fit `parameters` (names) of `experiment` to the CSV `data`. `config`: the experiment's
    configuration (:mod:`rbc_ngs.config`; ``force_max`` defaults to the largest measured force);
    `client`, `cache`, `progress`: the electrodeform forward runs' dask.distributed client, cache
    folder and progress lines
    (:class:`~rbc_ngs.inverse.forwards.electrodeform.ElectrodeformForward`); `cell_size`: where
    an electrodeform model cell's size comes from (:func:`size_cell`; the result's
    ``cell_size``); `method`: how its model and Jacobian are evaluated (:data:`METHODS`; with
    ``sensitivities`` the result's ``forward_counts``). n ≤ k is refused before any forward run."""
    if method not in METHODS:
        raise ValueError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "sensitivities" and (experiment != "electrodeform" or cache is not None):
        raise ValueError("--method sensitivities: an electrodeform fit's, without --cache (its "
                         "warm-started runs depend on the states they start from)")
    measurement = read_data(data, experiment)
    base = configuration.normalise(dict(config or {}), experiment)
    if experiment == "tweezers" and not measurement.timed:
        base.setdefault("force_max", float(measurement.load.max()))
    size = size_cell(measurement, base, cell_size) if experiment == "electrodeform" else None
    settings = configuration.make_settings(experiment, base)
    check_time_series(measurement, settings, parameters)
    electrical = getattr(settings, "electrical", None) or ElectricalParameters()
    pars = make_parameters(experiment, parameters, settings.membrane, electrical, bounds)
    check_observations(measurement.observations.size, len(pars))
    if measurement.timed:
        forward = RecoveryForward(measurement, pars, settings)
    elif experiment == "tweezers":
        forward = TweezersForward(measurement, pars, settings)
    elif method == "sensitivities":
        forward = CoupledSensitivityForward(measurement, pars, settings.membrane, electrical,
                                            base, client, progress=progress)
    else:
        forward = ElectrodeformForward(measurement, pars, settings.membrane, electrical, base,
                                       client, cache=cache, progress=progress)
    result = fit(forward, measurement, pars, profile=profile)
    extra = {} if size is None else {"cell_size": size_record(settings.cell, size)}
    if method == "sensitivities":
        extra["forward_counts"] = forward.counts()
    return FitResult(result.data | extra | {"inputs": plain({
        "data": str(data), "parameters": list(parameters), "bounds": bounds or {},
        "config": base})})


def size_record(cell, source: str) -> dict:
    """The model cell's size as a fit reports it."""
    return {"radius_m": cell.radius, "half_extents_m": [float(v) for v in cell.half_extents],
            "source": source}


def check_time_series(measurement: Measurement, settings, names) -> None:
    """ValueError (one line) unless data and loading agree: a viscosity
    (:data:`~rbc_ngs.inverse.parameters.VISCOSITIES`) only from a time series, started from a
    value > 0 (it is fitted in log); a time series only with a time-dependent ``[loading]``
    whose duration covers the measured times."""
    loading = getattr(settings, "loading", None)
    if not measurement.timed:
        for name in VISCOSITIES:
            if name in names:
                raise ValueError(f"parameters: {name} acts only in time and static data carry "
                                 f"none: fit it to a recovery curve (a {TIME_COLUMN} column, "
                                 "with a time-dependent loading, e.g. --set loading.kind=step)")
        return
    if loading is None or not loading.time_dependent:
        raise ValueError(f"data: a {TIME_COLUMN} column needs a time-dependent loading (e.g. "
                         "--set loading.kind=step loading.hold_s=… loading.release_s=…); the "
                         "loading is static")
    if measurement.load.max() > loading.duration * (1 + 1e-12):
        raise ValueError(f"data: {TIME_COLUMN} up to {measurement.load.max():g} s, after the "
                         f"loading's end at {loading.duration:g} s")
    for name in VISCOSITIES:
        if name in names and not getattr(settings.membrane, name) > 0:
            raise ValueError(f"parameters: {name} is fitted in log from its start: give one > 0 "
                             f"(e.g. --set membrane.{name}=5e-7)")


def parse_bounds(items) -> dict:
    """``--bounds NAME=LO:HI …`` as name → (lo, hi) (SI)."""
    out = {}
    for item in items or []:
        try:
            name, rng = item.split("=", 1)
            lo, hi = (float(v) for v in rng.split(":"))
        except ValueError:
            raise ValueError(f"bounds: {item!r} must read NAME=LO:HI (SI numbers)") from None
        out[name.strip()] = (lo, hi)
    return out


def add_arguments(parser) -> None:
    parser.add_argument("experiment", choices=EXPERIMENTS, help="the experiment that made the data")
    parser.add_argument("--data", required=True, metavar="FILE.csv", help="measured diameters")
    parser.add_argument("--parameters", required=True, nargs="+", metavar="NAME",
                        help="parameters to fit (MembraneParameters fields, shear_modulus; "
                             "electrodeform also ElectricalParameters fields)")
    parser.add_argument("--bounds", nargs="+", metavar="NAME=LO:HI",
                        help="bounds of fitted parameters, SI")
    parser.add_argument("--resolution", help="mesh resolution of the experiment")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="electrodeform: run the forward runs on N local worker processes "
                             "(default 1: in this process); a sample of cells: fit N cells at "
                             "a time, each cell's runs serial on its worker (default 1)")
    parser.add_argument("--cache", metavar="DIR",
                        help="electrodeform: keep every forward run in DIR and reuse the ones "
                             "there (a stopped fit run again with the same DIR resumes)")
    parser.add_argument("--method", choices=METHODS,
                        help="electrodeform: a coupled run from 0 V per frequency and forward "
                             "differences (differences, the default; cached) or warm starts "
                             "and the implicit function theorem (sensitivities; not "
                             "cached)")
    parser.add_argument("--cell-size", choices=CELL_SIZES,
                        help="electrodeform: the model cell's size from the configuration "
                             "(config; default for one cell) or from the cell's zero-field "
                             "diameters (measured; default for a sample); --set cell.radius=… "
                             "overrides both")
    parser.add_argument("--model", choices=MODELS,
                        help="a sample of cells (a 'cell' column): fit the full model, with the "
                             "simplified analysis side by side in OUT/simplified (full, the "
                             "default), or the simplified analysis alone")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="a sample of cells: run the cells' fits on this running Dask "
                             "scheduler (its workers import rbc_ngs and see --out)")


def fit_config(args) -> tuple:
    """(configuration, ``--workers``) of the parsed `args` of ``rbc-ngs fit`` (--config and --set
    give the experiment's configuration, flags not given are absent), the options checked
    against the experiment (ValueError, one line)."""
    flags = {"resolution": args.resolution} if getattr(args, "resolution", None) else {}
    config = configuration.layered(args.experiment, file=getattr(args, "config", None),
                                   flags=flags, sets=getattr(args, "set", None) or ())
    workers, cache = getattr(args, "workers", None), getattr(args, "cache", None)
    if args.experiment != "electrodeform" and (
            workers is not None or cache is not None or
            getattr(args, "cell_size", None) is not None or getattr(args, "method", None)):
        raise ValueError("--workers, --cache, --method and --cell-size are options of "
                         "electrodeform fits")
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be ≥ 1, not {workers}")
    return config, workers


def run_from_arguments(args) -> dict:
    """``rbc-ngs fit`` of one cell: the fit of the arguments `args` as parsed by the CLI
    (:func:`fit_config`), its output files written to ``--out`` when given; the result's
    :meth:`~rbc_ngs.inverse.report.FitResult.to_dict`. (The command itself calls
    :func:`rbc_ngs.inverse.sample.run_from_arguments`, which hands a single cell's data here.)"""
    config, workers = fit_config(args)
    cache = getattr(args, "cache", None)
    for option in ("model", "scheduler"):
        if getattr(args, option, None) is not None:
            raise ValueError(f"--{option} is an option of a sample of cells (data with a "
                             "'cell' column)")
    options = dict(bounds=parse_bounds(getattr(args, "bounds", None)), config=config,
                   cache=cache, progress=True, cell_size=getattr(args, "cell_size", None) or
                   "config", method=getattr(args, "method", None) or "differences")
    with contextlib.ExitStack() as stack:
        if workers is not None and workers > 1:
            from distributed import Client

            from ..study import local_cluster

            options["client"] = stack.enter_context(Client(stack.enter_context(
                local_cluster(workers, 1))))
        result = run_fit(args.experiment, args.data, args.parameters, **options).to_dict()
    if getattr(args, "out", None):
        write_outputs(result, args.out)
    return result

