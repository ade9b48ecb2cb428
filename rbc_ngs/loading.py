"""Time-dependent loadings (the ``[loading]`` section): the envelope a(t) of an experiment's load.

An experiment's load is ``a(t)`` times its maximum (tweezers: the bead force ``force_max``). The
kinds:

- ``static``: no time (the load path of the static experiments, today's runs);
- ``step``: creep and recovery: a = 1 for 0 < t <= hold_s, then a = low until hold_s + release_s;
- ``ask``: amplitude-shift keying, a square wave of `cycles` periods `period_s`: a = 1 for the
  first `duty` of each period, a = low for the rest;
- ``sine``: amplitude-modulated, a = low + (1 - low) (1 - cos(2 pi t / period_s))/2 for `cycles`
  periods.

The start (t = 0) is the unloaded state, a(0) = 0. The envelope is continuous between its
breakpoints (:meth:`Loading.breakpoints`: the start, every jump, the end) and left-continuous at
them: its value at a breakpoint is that of the phase that ends there. The time integration
(:mod:`rbc_ngs.mechanics.dynamics`, `scheme`, `time_tolerance`, `error_measure`: the local error
on the displacements or on the viscous strains) lands on every breakpoint.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import checks
from .units import option

KINDS = ("static", "step", "ask", "sine")
SCHEMES = ("bdf2", "euler")
#: What the time integration's local error is measured on (rbc_ngs.mechanics.dynamics).
MEASURES = ("displacement", "strain")


@dataclasses.dataclass(frozen=True)
class Loading:
    """The loading's kind and times (s), validated on construction (module docstring)."""

    kind: str = "static"
    hold_s: float = option(1.0, "s", "hold time")
    release_s: float = option(1.0, "s", "release time")
    period_s: float = option(4.0, "s", "period")
    duty: float = option(0.5, "1", "duty cycle")
    cycles: int = 3
    low: float = option(0.0, "1", "off-phase load fraction")
    time_tolerance: float = option(1e-3, "1", "time tolerance")
    scheme: str = "bdf2"
    error_measure: str = "displacement"

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        checks.choice("kind", self.kind, KINDS)
        put("hold_s", checks.real("hold_s", self.hold_s, 0.0, low_open=True))
        put("release_s", checks.real("release_s", self.release_s, 0.0))
        put("period_s", checks.real("period_s", self.period_s, 0.0, low_open=True))
        put("duty", checks.real("duty", self.duty, 0.0, 1.0, low_open=True, high_open=True))
        put("cycles", checks.integer("cycles", self.cycles, 1))
        put("low", checks.real("low", self.low, 0.0, 1.0, high_open=True))
        put("time_tolerance", checks.real("time_tolerance", self.time_tolerance, 0.0, 1.0,
                                          low_open=True, high_open=True))
        checks.choice("scheme", self.scheme, SCHEMES)
        checks.choice("error_measure", self.error_measure, MEASURES)

    @property
    def time_dependent(self) -> bool:
        return self.kind != "static"

    @property
    def duration(self) -> float:
        """The end time (s)."""
        if self.kind == "step":
            return self.hold_s + self.release_s
        return self.cycles * self.period_s

    def breakpoints(self) -> np.ndarray:
        """The start, the jumps of the envelope and the end (s), increasing."""
        if self.kind == "step":
            return np.unique([0.0, self.hold_s, self.duration])
        if self.kind == "ask":
            starts = self.period_s * np.arange(self.cycles)
            return np.sort(np.concatenate([starts, starts + self.duty * self.period_s,
                                           [self.duration]]))
        return np.array([0.0, self.duration])

    def envelope(self, t: float) -> float:
        """a(t) (module docstring; left-continuous at the breakpoints, 0 at the start)."""
        if not self.time_dependent:
            raise ValueError("a static loading has no envelope in time")
        if t <= 0.0:
            return 0.0
        if self.kind == "step":
            return 1.0 if t <= self.hold_s else self.low
        if self.kind == "sine":
            return self.low + (1.0 - self.low) * 0.5 * (1.0 - math.cos(2 * math.pi * t / self.period_s))
        marks = self.breakpoints()
        phase = int(np.searchsorted(marks, t)) - 1  # t in (marks[phase], marks[phase + 1]]
        return 1.0 if phase % 2 == 0 else self.low

    def grid(self, points: int, first: float = 1e-3) -> np.ndarray:
        """A fixed time grid (s) for runs whose result must be a smooth function of their
        parameters (a fit's forward model): the breakpoints and, in each phase [a, b], `points`
        times a + (b − a) g_k with g_k geometric from `first` to 1 (short steps after each jump,
        where the response is fastest)."""
        marks = self.breakpoints()
        offsets = np.geomspace(first, 1.0, int(points))
        return np.unique(np.concatenate([marks] + [a + (b - a) * offsets
                                                   for a, b in zip(marks[:-1], marks[1:])]))

    def first_step(self, relaxation_time: float) -> float:
        """The first time step after each breakpoint (s): `time_tolerance` of the shortest phase
        or of the membrane's relaxation time eta_s/mu0 (if positive), whichever is shorter."""
        shortest = float(np.diff(self.breakpoints()).min())
        if relaxation_time > 0.0:
            shortest = min(shortest, relaxation_time)
        return self.time_tolerance * shortest
