"""Moved: the Newton–Krylov solve of the coupled residual lives in :mod:`rbc_ngs.coupling.newton`.

This earlier path is that module itself (the same object in ``sys.modules``), so that its names
import from here as before and setting one here (``rbc_ngs.coupled.FD_STEP = …``) sets the one
the solve reads.
"""
import sys

from .coupling import newton

sys.modules[__name__] = newton
