"""Discretisation error of a number computed on a sequence of meshes: observed order, Richardson
extrapolation and an error estimate.

A number f computed with mesh size h behaves, in the asymptotic range, as f(h) = f* + C h^p. From
three levels h₁ > h₂ > h₃ the observed order p solves

    (f₁ − f₂)/(f₂ − f₃) = (h₁^p − h₂^p)/(h₂^p − h₃^p)                        (any ratios h₁/h₂, h₂/h₃)

(:func:`observed_order`; for equal ratios r it is ln((f₁ − f₂)/(f₂ − f₃))/ln r). The Richardson
extrapolation from the two finest levels, r = h₂/h₃,

    f* ≈ f₃ + (f₃ − f₂)/(r^p − 1),

and the error estimate of f₃ is Roache's grid convergence index (Roache, *Verification and
Validation in Computational Science and Engineering*, 1998; ASME V&V 20):

    E = F_s ‖f₃ − f₂‖/(r^p − 1),     F_s = 1.25 with p observed on three levels, 3 with p assumed,

a band around f₃ meant to contain f* (:func:`estimate`). Two levels and an assumed order are
what ``rbc-ngs electrodeform --error-estimate`` has (the run and one coarser run). Differences
that change sign between the levels (oscillatory convergence), or that do not shrink as any
order in :data:`ORDER_RANGE` asks, have no observed order: then :func:`observed_order` returns
None and :func:`estimate` the largest change between the levels times F_s, without
extrapolation. A mesh sequence is described by a representative size per level
(the membrane's maximum element size ``membrane_h``, which sets the triangles' size).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

#: Roache's safety factors: the order observed on three levels, or assumed on two.
SAFETY_OBSERVED, SAFETY_ASSUMED = 1.25, 3.0
#: The range searched for an observed order.
ORDER_RANGE = (0.05, 20.0)


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The error estimate of the finest level's `value`: the extrapolated value (None without an
    order), the error band ±`error`, the order used (None: no order observed), whether it was observed,
    and the levels' sizes and values."""

    value: float
    extrapolated: float | None
    error: float
    order: float | None
    observed: bool
    sizes: tuple[float, ...]
    values: tuple[float, ...]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _checked(sizes: Sequence[float], values: Sequence[float], least: int):
    h, f = [float(v) for v in sizes], [float(v) for v in values]
    if len(h) != len(f) or len(h) < least:
        raise ValueError(f"convergence: at least {least} levels of (size, value), "
                         f"got {len(h)} sizes and {len(f)} values")
    if any(not math.isfinite(v) for v in h + f) or any(v <= 0 for v in h):
        raise ValueError("convergence: sizes must be positive and values finite")
    if any(a <= b for a, b in zip(h, h[1:])):
        raise ValueError(f"convergence: sizes must decrease from level to level, got {h}")
    return h, f


def observed_order(sizes: Sequence[float], values: Sequence[float]) -> float | None:
    """The order p of f(h) = f* + C h^p through the last three levels (module docstring); None
    when their two changes differ in sign or vanish (no monotone convergence) or when no p in
    :data:`ORDER_RANGE` fits."""
    (h1, h2, h3), (f1, f2, f3) = (v[-3:] for v in _checked(sizes, values, 3))
    d12, d23 = f1 - f2, f2 - f3
    if d12 == 0.0 or d23 == 0.0 or (d12 > 0) != (d23 > 0):
        return None
    ratio = d12 / d23

    def mismatch(p):  # in logs: the two sides span orders of magnitude over ORDER_RANGE
        return math.log((h1**p - h2**p) / (h2**p - h3**p)) - math.log(ratio)

    lo, hi = ORDER_RANGE
    if mismatch(lo) * mismatch(hi) > 0:
        return None
    from scipy.optimize import brentq

    return float(brentq(mismatch, lo, hi, xtol=1e-12))


def estimate(sizes: Sequence[float], values: Sequence[float],
             order: float | None = None, max_order: float | None = None) -> Estimate:
    """The error estimate of the finest level (module docstring): with three or more levels and
    no `order`, the order observed on the last three, limited to `max_order` (the method's formal
    order: an observed order above it comes from changes that happen to shrink fast, and would
    make the band too narrow — the practice of ASME V&V 20); with two levels (or an `order`
    given), that order, assumed."""
    h, f = _checked(sizes, values, 2)
    if order is None and len(h) < 3:
        raise ValueError("convergence: two levels need an assumed order")
    observed = order is None
    p = observed_order(h, f) if observed else float(order)
    if p is not None and max_order is not None:
        p = min(p, float(max_order))
    if p is not None and p <= 0:
        raise ValueError(f"convergence: the order must be positive, got {p}")
    if p is None:  # no order: the largest change between the levels used, no extrapolation
        change = max(abs(f[-3] - f[-2]), abs(f[-2] - f[-1]))
        return Estimate(f[-1], None, SAFETY_OBSERVED * change, None, True, tuple(h), tuple(f))
    denominator = (h[-2] / h[-1]) ** p - 1.0
    correction = (f[-1] - f[-2]) / denominator
    safety = SAFETY_OBSERVED if observed else SAFETY_ASSUMED
    return Estimate(f[-1], f[-1] + correction, safety * abs(correction), p, observed, tuple(h),
                    tuple(f))
