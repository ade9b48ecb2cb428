"""The accepted states of a time path on disk: one ``PREFIX_NNN.npz`` per
:class:`~rbc_ngs.mechanics.dynamics.TimeState`, the checkpoints of the time-dependent runs
(:mod:`~rbc_ngs.experiments.tweezers.files`: ``tweezers_state_NNN.npz``,
:mod:`~rbc_ngs.experiments.electrodeform.files`: ``electrodeform_state_NNN.npz``).

A file holds the state's time, envelope, displacements, dissipated energy, Newton iterations,
rejected attempts, error ratio (NaN for None) and the step length proposed after it, float64, so
that a resumed run continues from the same numbers; one small file per state, written atomically
as the state is accepted, so that the cost of a checkpoint does not grow with the run.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..mechanics.dynamics import TimeState

_SCALARS = ("time", "load_factor", "dissipated", "newton_iterations", "rejected", "next_step")


class StateFiles:
    """The state files ``PREFIX_NNN.npz`` of one checkpoint kind (`prefix`, e.g.
    ``"tweezers_state"``)."""

    def __init__(self, prefix: str):
        self.prefix = prefix
        self._numbered = re.compile(re.escape(prefix) + r"_(\d{3,})\.npz\Z")
        #: The files' names (a regular expression; also a write's temporary file), for `overwrite`.
        self.pattern = re.escape(prefix) + r"_\d{3,}\.npz(\.tmp\.npz)?"

    def name(self, index: int) -> str:
        return f"{self.prefix}_{index:03d}.npz"

    def write(self, out: Path, index: int, state: TimeState) -> None:
        """The `index`-th accepted state (written atomically)."""
        from ..io import write_npz

        write_npz(out / self.name(index), u=state.u,
                  error=np.nan if state.error is None else state.error,
                  **{name: getattr(state, name) for name in _SCALARS})

    def read(self, out: Path, need, count: int | None = None) -> list[TimeState]:
        """The states in `out`, checked by ``need(ok, why)`` (:func:`rbc_ngs.io.checkpoint_check`):
        numbered 0, 1, … without a gap (`count` given: the first `count` of them, later ones
        being those of a write the checkpoint does not yet record), readable, finite
        displacements, increasing times."""
        numbers = sorted(int(m.group(1)) for p in out.iterdir()
                         if (m := self._numbered.match(p.name)))
        wanted = len(numbers) if count is None else count
        need(wanted > 0 and numbers[:wanted] == list(range(wanted)),
             f"its states {self.prefix}_NNN.npz are missing or not numbered 0, 1, …")
        states = [self._state(out / self.name(k), need) for k in range(wanted)]
        need(all(a.time < b.time for a, b in zip(states, states[1:])), "its times do not increase")
        return states

    @staticmethod
    def _state(path: Path, need) -> TimeState:
        try:
            with np.load(path) as f:
                u, error = np.array(f["u"], dtype=float), float(f["error"])
                values = {name: f[name].item() for name in _SCALARS}
        except (OSError, ValueError, KeyError) as exc:
            need(False, f"{path.name} cannot be read: {exc}")
        need(u.ndim == 2 and u.shape[1] == 3 and np.all(np.isfinite(u)),
             f"{path.name}: the displacements are not a finite (vertices, 3) array")
        return TimeState(u=u, error=None if np.isnan(error) else error, **values)
