"""Which experiments exist, what they report, and the unit and label of every configuration key.

The command line, studies, figures and the documentation read this module (fits read the
experiments whose data they parse, :data:`rbc_ngs.inverse.data.LOAD_COLUMN`): adding an experiment or
an output is one entry here.

- :data:`EXPERIMENTS`: name → :class:`Experiment` (the module that provides ``Settings``,
  ``simulate`` and ``Result``, the command's help, its outputs, the load-step key of a result
  whose outputs are per step).
- every configuration key with a unit — an experiment's option, a field of a section — declares
  its unit and label where it is defined, on its dataclass field (:func:`rbc_ngs.units.option`);
  :func:`quantity` reads them (and :data:`STEP_QUANTITIES`, the load-step keys).

An output name carries its unit and, for a component, its axis (DESIGN.md): ``half_force_x_N`` is
the signed x component (the field axis; negative = compressive) in every experiment,
``half_force_vector_N`` the vector (dimension ``component``), ``axial_m`` a number. :func:`outputs` reads
an experiment's outputs from its JSON result (:meth:`Result.to_dict`), which is what a study
records.

This module imports no solver; :meth:`Experiment.module` imports the experiment.
"""
from __future__ import annotations

import dataclasses
import importlib

from .geometry import CellShape
from .loading import Loading
from .params import ElectricalParameters, MembraneParameters
from .units import Quantity, field_quantity

COMPONENTS = ("x", "y", "z")
#: The configuration sections and their classes (their fields are the section keys).
SECTIONS = {"electrical": ElectricalParameters, "membrane": MembraneParameters, "cell": CellShape,
            "loading": Loading}


def check_sections(settings) -> None:
    """ValueError unless every field of `settings` named after a section (``membrane``, ``cell``,
    ...) holds an instance of that section's class: one rule for every experiment's Settings."""
    for f in dataclasses.fields(settings):
        cls = SECTIONS.get(f.name)
        value = getattr(settings, f.name)
        if cls is not None and not isinstance(value, cls):
            raise ValueError(f"{f.name} must be {_article(cls.__name__)}{cls.__name__}, "
                             f"got {value!r}")


def _article(name: str) -> str:
    return "" if name.endswith("Parameters") else "an " if name[0] in "AEIOU" else "a "


@dataclasses.dataclass(frozen=True)
class Output(Quantity):
    """A reported number of an experiment: its name, unit, label and whether it is a vector
    (dimension ``component``)."""

    name: str = ""
    vector: bool = False


@dataclasses.dataclass(frozen=True)
class Experiment:
    """An experiment: its module (``Settings``, ``simulate``, ``Result``, ``add_arguments``,
    ``summary``), its command's help, its outputs (the first ones are a study's default) and,
    for an experiment reported per load step, the step key of ``Result.to_dict()["steps"]``."""

    name: str
    module_name: str
    help: str
    outputs: tuple[Output, ...]
    defaults: tuple[str, ...]
    step: str | None = None

    def module(self):
        """The experiment's module (imports its solvers)."""
        return importlib.import_module(self.module_name)

    def step_key(self, result: dict) -> str | None:
        """The step dimension of `result`: ``time_s`` for a time-dependent run (its steps carry
        their times), else the experiment's load-step key."""
        steps = result.get("steps") or [{}]
        return "time_s" if "time_s" in steps[0] else self.step

    def output(self, name: str) -> Output:
        """The output `name` (ValueError naming the accepted ones)."""
        for output in self.outputs:
            if output.name == name:
                return output
        raise ValueError(f"{self.name} has no output {name!r}; its outputs: "
                         f"{', '.join(o.name for o in self.outputs)}")


class Reported:
    """The protocol of an experiment's ``Result`` (a dataclass whose first field is ``data``, the
    JSON-ready dict of every reported number): :meth:`to_dict` and :meth:`outputs`. Each Result
    names its experiment in ``EXPERIMENT``."""

    EXPERIMENT = ""

    def to_dict(self) -> dict:
        """Every reported number (SI, JSON-ready): the JSON of ``rbc-ngs <experiment> --json``."""
        return self.data

    def outputs(self) -> dict:
        """The registered outputs (:func:`outputs`): numbers, vectors, or lists over the load
        steps of an experiment with a step key."""
        return outputs(self.EXPERIMENT, self.data)


def _out(name, unit, label, vector=False) -> Output:
    return Output(unit=unit, label=label, name=name, vector=vector)


_DIAMETERS = (_out("axial_m", "m", "axial diameter"),
              _out("transverse_m", "m", "transverse diameter"),
              _out("polar_m", "m", "polar diameter"))

#: The registered experiments: name → :class:`Experiment`.
EXPERIMENTS = {e.name: e for e in (
    Experiment(
        "ellipsoid", "rbc_ngs.experiments.ellipsoid",
        "coated ellipsoid in a uniform field (paper §5.1)",
        (_out("half_force_x_N", "N", "half-cell force, x"),
         _out("analytic_half_force_x_N", "N", "half-cell force, x, Appendix B"),
         _out("half_force_vector_N", "N", "half-cell force", vector=True),
         _out("analytic_half_force_vector_N", "N", "half-cell force, Appendix B", vector=True),
         _out("half_force_relative_error", "1", "relative error of the half-cell force"),
         _out("error_traction_l2", "1", "relative L2 error of the traction"),
         _out("error_traction_l2_direct_En", "1", "relative L2 error of the traction, E_n = −∇Ψ·n"),
         _out("error_jump_l2", "1", "relative L2 error of the potential jump"),
         _out("nucleus_half_force_x_N", "N", "half-envelope force, x"),
         _out("analytic_nucleus_half_force_x_N", "N", "half-envelope force, x, analytic"),
         _out("nucleus_half_force_vector_N", "N", "half-envelope force", vector=True),
         _out("analytic_nucleus_half_force_vector_N", "N", "half-envelope force, analytic",
              vector=True),
         _out("nucleus_half_force_relative_error", "1",
              "relative error of the half-envelope force"),
         _out("nucleus_error_traction_l2", "1", "relative L2 error of the envelope traction"),
         _out("nucleus_error_jump_l2", "1", "relative L2 error of the envelope potential jump"),
         _out("cm_factor_re", "1", "Re K (Clausius–Mossotti, from the dipole moment)"),
         _out("cm_factor_im", "1", "Im K (Clausius–Mossotti, from the dipole moment)"),
         _out("analytic_cm_factor_re", "1", "Re K, analytic"),
         _out("analytic_cm_factor_im", "1", "Im K, analytic")),
        ("half_force_x_N", "analytic_half_force_x_N", "error_traction_l2")),
    Experiment(
        "tweezers", "rbc_ngs.experiments.tweezers",
        "optical-tweezers stretching of a RBC (paper §5.2)",
        _DIAMETERS + (_out("area_change", "1", "area change"),
                      _out("volume_change", "1", "volume change")),
        ("axial_m", "transverse_m", "polar_m"), step="force_N"),
    Experiment(
        "electrodeform", "rbc_ngs.experiments.electrodeform",
        "electro-deformation of a RBC between two electrodes (paper §5.3)",
        (_out("half_force_x_N", "N", "half-cell force, x"),
         _out("half_force_norm_N", "N", "half-cell force, norm"),
         _out("applied_half_force_x_N", "N", "applied half-cell load, x"),
         _out("half_force_vector_N", "N", "half-cell force", vector=True),
         _out("nucleus_half_force_x_N", "N", "half-envelope force, x")) + _DIAMETERS
        + (_out("axial_stretch", "1", "axial stretch"),
           _out("deformation_index", "1", "deformation index"),
           _out("area_change", "1", "area change"),
           _out("volume_change", "1", "volume change"),
           _out("coupled_stability", "1", "coupled tangent's smallest eigenvalue (real part)")),
        ("half_force_x_N", "applied_half_force_x_N", "axial_m", "transverse_m", "polar_m",
         "axial_stretch", "deformation_index")),
)}

#: Unit and label of the load-step keys of the experiments' results.
STEP_QUANTITIES = {"force_N": Quantity("N", "force on each bead"), "time_s": Quantity("s", "time")}


def experiment(name: str) -> Experiment:
    """The registered experiment `name` (ValueError naming the accepted ones)."""
    if name not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {', '.join(EXPERIMENTS)}, got {name!r}")
    return EXPERIMENTS[name]


def quantity(key: str, settings=None) -> Quantity:
    """Unit and label of a configuration key — an option of the ``Settings`` class `settings` or
    a section key ``section.field``, as its field declares it (:func:`rbc_ngs.units.option`) —,
    of a load-step key or of an output name of any experiment; a key without one is
    dimensionless and labelled by its name."""
    section, _, name = key.rpartition(".")
    declared = (field_quantity(SECTIONS[section], name) if section in SECTIONS else
                field_quantity(settings, name) if settings is not None and not section else None)
    if declared is not None:
        return declared
    if name in STEP_QUANTITIES:
        return STEP_QUANTITIES[name]
    for e in EXPERIMENTS.values():
        for output in e.outputs:
            if output.name == name:
                return Quantity(output.unit, output.label)
    return Quantity("1", name)


def outputs(name: str, result: dict, names=None) -> dict:
    """The outputs `names` (default: every registered one) of experiment `name` read from its
    JSON result: a top-level entry, else the last step's entry, else a derived quantity of the
    last step (:func:`_step_value`); for a result with a step dimension
    (:meth:`Experiment.step_key`: the load steps of tweezers, the times of a time-dependent run),
    the list over its ``steps``. Names the result does not hold are left out."""
    e = experiment(name)
    steps = result.get("steps") or []
    per_step = e.step_key(result) is not None
    values = {}
    for output in e.outputs if names is None else [e.output(n) for n in names]:
        key = output.name
        if per_step:
            series = [_step_value(key, step, result) for step in steps]
            if series and series[0] is not None:
                values[key] = series
        elif key in result:
            values[key] = result[key]
        elif (value := _step_value(key, steps[-1] if steps else {}, result)) is not None:
            values[key] = value
    return values


def _step_value(key: str, step: dict, result: dict):
    """Output `key` of one step: its entry, or the derived ``axial_stretch`` (axial diameter /
    the reference's) or ``deformation_index`` ((axial − transverse)/(axial + transverse)); None
    when the step has neither."""
    if key in step:
        return step[key]
    if key == "axial_stretch" and "axial_m" in step and "reference_diameters_m" in result:
        return step["axial_m"] / result["reference_diameters_m"][0]
    if key == "deformation_index" and "axial_m" in step and "transverse_m" in step:
        return (step["axial_m"] - step["transverse_m"]) / (step["axial_m"] + step["transverse_m"])
    return None
