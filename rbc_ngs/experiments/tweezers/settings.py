"""The inputs of the tweezers experiment (:class:`Settings`, the mesh resolutions, the symmetry
models) and what a run returns (:class:`Result`)."""
from __future__ import annotations

import dataclasses

import numpy as np

from ... import checks, registry
from ...geometry import CellShape, MembraneSurface
from ...loading import Loading
from ...mechanics.dynamics import TimePath
from ...mechanics.model import ShellModel
from ...mechanics.newton import LinearConstraints, LoadPath
from ...params import MembraneParameters
from ...units import option

# membrane mesh size per resolution; full-cell triangles coarse/medium/fine: 1,440 / 4,040 / 13,080
# (mirrored eighth: 180 / 505 / 1,635 per eighth, the paper had 524) or 1,468 / 4,140 / 13,174 (netgen)
RESOLUTIONS = {"coarse": 0.45e-6, "medium": 0.27e-6, "fine": 0.15e-6}
SYMMETRIES = ("eighth", "none")


@dataclasses.dataclass(frozen=True)
class Settings:
    """Inputs of the experiment (SI), validated on construction. `maxh` None: from `resolution`."""

    force_max: float = option(200e-12, "N", "F_max")  # on each bead
    steps: int = 16                   # uniform load steps
    contact_diameter: float = option(1.1e-6, "m", "contact diameter")
    resolution: str = "medium"
    maxh: float | None = option(None, "m", "membrane mesh size")
    symmetry: str = "eighth"
    residual_tol: float = 1e-8        # Newton's relative residual tolerance (NewtonOptions)
    membrane: MembraneParameters = MembraneParameters()
    cell: CellShape = CellShape()
    loading: Loading = Loading()

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        registry.check_sections(self)
        self.cell.check_no_nucleus("tweezers")
        diameter = self.cell.diameter
        put("force_max", checks.real("force_max", self.force_max, 0.0, low_open=True))
        put("steps", checks.integer("steps", self.steps, 1))
        put("contact_diameter", checks.real("contact_diameter", self.contact_diameter, 0.0,
                                            diameter, low_open=True, high_open=True))
        checks.choice("resolution", self.resolution, tuple(RESOLUTIONS))
        if self.maxh is not None:
            put("maxh", checks.real("maxh", self.maxh, 0.0, diameter, low_open=True,
                                    high_open=True))
        checks.choice("symmetry", self.symmetry, SYMMETRIES)
        if self.membrane.network == "random" and self.symmetry != "none":
            raise ValueError("membrane.network = 'random' has no mirror symmetry: it needs "
                             f"symmetry = 'none' (--symmetry none), got {self.symmetry!r}")
        put("residual_tol", checks.real("residual_tol", self.residual_tol, 0.0, 1.0,
                                        low_open=True, high_open=True))


@dataclasses.dataclass
class Result(registry.Reported):
    """A finished (or, attached to a ConvergenceError, partial) run: `data` (every reported
    number, :meth:`to_dict`), the mesh, the model, the load path and the constraints u = T ũ
    (rigid beads, symmetry) under which it was solved."""

    EXPERIMENT = "tweezers"
    data: dict
    surface: MembraneSurface
    model: ShellModel
    path: LoadPath | TimePath
    constraints: LinearConstraints

    def states_at(self, stops) -> list:
        """The states of the path at the `stops` given to
        :func:`~rbc_ngs.experiments.tweezers.simulate` (each landed on exactly): bead forces (N)
        of a static run, times (s) of a time-dependent one (a fit's measured loads or times).
        ValueError for a stop the path did not reach."""
        timed = isinstance(self.path, TimePath)
        scale = 1.0 if timed else self.data["inputs"]["force_max_N"]
        at = np.array([s.time if timed else s.load_factor for s in self.path.steps]) * scale
        found = [int(np.argmin(np.abs(at - stop))) for stop in np.atleast_1d(stops)]
        if any(abs(at[k] - stop) > 1e-9 * max(abs(stop), 1e-300) for k, stop in
               zip(found, np.atleast_1d(stops))):
            raise ValueError("stops: the path has no state at some of them")
        return [self.path.steps[k] for k in found]
