"""The time-dependent electro-deformation now lives in
:mod:`rbc_ngs.experiments.electrodeform.in_time`; this module keeps the earlier import path.

A patch of a name here does not reach the run: patch it in
:mod:`rbc_ngs.experiments.electrodeform.in_time`.
"""
from .electrodeform.in_time import (COUPLING_SHARE, DIAMETER_KEYS, FAILURES, CoupledTimeStep,
                                    amplitude, check_stops, cycles, evolve, predict,
                                    summary_lines, time_numbers, time_options)

__all__ = [
    "COUPLING_SHARE", "DIAMETER_KEYS", "FAILURES", "CoupledTimeStep", "amplitude", "check_stops",
    "cycles", "evolve", "predict", "summary_lines", "time_numbers", "time_options",
]
