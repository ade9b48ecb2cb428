"""The simplified EDS analysis, now :mod:`rbc_ngs.inverse.forwards.simplified_eds` (a forward of
the inverse package); this module keeps its earlier import path."""
from __future__ import annotations

from .inverse.forwards.simplified_eds import (COMPLIANCE, NAMES, SingleShellForward,
                                               diameter_changes, fit_spectrum, stretching_force)

__all__ = ["COMPLIANCE", "NAMES", "SingleShellForward", "diameter_changes", "fit_spectrum",
           "stretching_force"]
