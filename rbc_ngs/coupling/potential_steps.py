"""The potential steps of a run (paper §4.3, §5.3): the schedule, the prediction of a step's first
geometry from the converged ones, and the continuation that splits a step that fails.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .staggered import FixedPointError


def voltage_schedule(voltage_max: float, steps: int) -> np.ndarray:
    """Applied potentials of the steps, quadratic spacing Ψ_k = Ψ_max (k/N)², k = 1..N (§5.3)."""
    if not (isinstance(steps, (int, np.integer)) and steps > 0):
        raise ValueError(f"steps must be an integer > 0, got {steps!r}")
    if not (math.isfinite(voltage_max) and voltage_max >= 0.0):
        raise ValueError(f"voltage_max must be finite and ≥ 0 V, got {voltage_max!r}")
    k = np.arange(1, steps + 1)
    return voltage_max * (k / steps) ** 2


def extrapolate(voltage: float, states) -> np.ndarray:
    """Predicted displacement at potential `voltage` from converged states ``[(Ψ_i, u_i)]``: the
    polynomial through them in the load parameter λ = Ψ² (Lagrange form; the Maxwell tractions (10)
    scale with Ψ²), of degree len(states) − 1. A repeated λ counts once (its last state). The
    fixed point of a new step starts there, so that it iterates only on the prediction's error."""
    by_load = {float(v) ** 2: np.asarray(u, dtype=float) for v, u in states}
    loads, target = list(by_load), float(voltage) ** 2
    prediction = np.zeros_like(next(iter(by_load.values())))
    for i, (load, u) in enumerate(by_load.items()):
        weight = math.prod((target - other) / (load - other)
                           for j, other in enumerate(loads) if j != i)
        prediction += weight * u
    return prediction


def split_voltage(previous: float, target: float) -> float:
    """Potential halving the load increment of a step (the load scales with Ψ², eq. 10)."""
    return math.sqrt(0.5 * (previous ** 2 + target ** 2))


def continuation(step: Callable, state, voltages, *, max_splits: int = 4,
                 on_step: Callable | None = None, failures=(FixedPointError,)):
    """Advance `state` through the potentials `voltages`, splitting steps that fail (§4.3).

    ``step(state, voltage) -> state`` solves one potential step from the converged `state`
    (``state.voltage`` is its potential) or raises one of `failures`; a failed step is split at
    :func:`split_voltage` and the halves are attempted in turn, at most `max_splits` times per
    scheduled potential.
    ``on_step(state, scheduled)`` is called after every converged step (`scheduled`: the step is one
    of `voltages`, not an intermediate one). Returns the final state; a step that still fails after
    `max_splits` splits re-raises its error (the last converged state has been passed to `on_step`).
    """
    for target in voltages:
        pending = [float(target)]
        depth = 0
        while pending:
            voltage = pending[-1]
            try:
                state = step(state, voltage)
            except failures:
                if depth >= max_splits:
                    raise
                depth += 1
                pending.append(split_voltage(state.voltage, voltage))
                continue
            pending.pop()
            if on_step is not None:
                on_step(state, not pending)
    return state
