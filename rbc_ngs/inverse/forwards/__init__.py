"""The forward models of a fit, each an implementation of the
:class:`~rbc_ngs.inverse.forward.Forward` protocol, each driving its experiment through
``simulate(settings, stops=…)``: the static tweezers load path
(:mod:`~rbc_ngs.inverse.forwards.tweezers`, sensitivities), the tweezers recovery curve
(:mod:`~rbc_ngs.inverse.forwards.recovery`) and the coupled electro-deformation
(:mod:`~rbc_ngs.inverse.forwards.electrodeform`), both by forward differences, the
coupled electro-deformation by warm starts and sensitivities
(:mod:`~rbc_ngs.inverse.forwards.coupled_sensitivities`), and the
simplified EDS analysis (:mod:`~rbc_ngs.inverse.forwards.simplified_eds`, central differences
of a closed form)."""
from __future__ import annotations

from .coupled_sensitivities import CoupledSensitivityForward, FrequencyModel
from .electrodeform import ElectrodeformForward, simulate_record
from .recovery import GRID_POINTS, RecoveryForward
from .simplified_eds import SingleShellForward
from .tweezers import TweezersForward, diameter_derivatives, equilibrium_sensitivities

__all__ = ["GRID_POINTS", "CoupledSensitivityForward", "ElectrodeformForward", "FrequencyModel",
           "RecoveryForward", "SingleShellForward", "TweezersForward", "diameter_derivatives",
           "equilibrium_sensitivities", "simulate_record"]
