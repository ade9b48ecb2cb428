"""The electro-deformation forward by sensitivities (``method = "sensitivities"``): warm starts
and the implicit function theorem instead of a coupled run from 0 V per frequency and parameter.

Each measured frequency's coupled problem is kept between the optimiser's evaluations
(:class:`FrequencyModel`; on a dask.distributed client an actor, placed on the workers in turn,
that keeps its mesh and states on its worker). The first evaluation is the voltage ramp of
:func:`rbc_ngs.experiments.electrodeform.simulate` (the same steps, so the same numbers); an
evaluation at new parameters ϑ starts each measured voltage's solve from the states where the
Jacobian was last computed (ϑ_a), predicted to first order, u(ϑ_a) + du/dϑ (ϑ − ϑ_a), on the mesh
that followed them: one coupled Newton correction instead of a ramp of potential steps. The
Jacobian is du/dϑ at the converged states (:func:`rbc_ngs.coupling.sensitivity.equilibrium_sensitivities`:
the coupled tangent K − L solved once per parameter in a shared Krylov space) mapped to the
diameters (:func:`~rbc_ngs.inverse.forwards.tweezers.diameter_derivatives`). A warm solve that
fails falls back to the ramp on a fresh mesh (counted).

A warm-started state depends on where it started to within the coupling tolerance, so these runs
are not kept in a run cache (`--cache` is refused with this method); the fit reports its counts:
ramps, warm solves, electric and shell solves and the wall time.
"""
from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np

from ..data import DIAMETERS
from ..forward import COUPLED_SENSITIVITIES
from ..parameters import apply_parameters
from .electrodeform import ElectrodeformForward
from .tweezers import diameter_derivatives, material_directions


def directions(parameters, fitted, membrane, electrical) -> list:
    """The :class:`~rbc_ngs.coupling.sensitivity.Direction` of each fitted variable ϑ_j at
    `fitted`: dz/dϑ_j of the shell's material vector
    (:func:`~rbc_ngs.inverse.forwards.tweezers.material_directions`) and the electrical
    parameters at ϑ + h e_j (h = :data:`~rbc_ngs.coupling.sensitivity.ELECTRIC_STEP`), each None
    where ϑ_j does not change them; `membrane`, `electrical`: the parameters the fitted values
    are substituted into (:func:`~rbc_ngs.inverse.parameters.apply_parameters`)."""
    from ...coupling.sensitivity import ELECTRIC_STEP, Direction

    fitted = np.asarray(fitted, dtype=float)
    dz = material_directions(parameters, fitted, membrane, electrical)

    def electrical_at(x):
        values = [p.from_fitted(v) for p, v in zip(parameters, x)]
        return apply_parameters(parameters, values, membrane, electrical)[1]

    here, out = electrical_at(fitted), []
    for j, unit in enumerate(np.eye(fitted.size)):
        shifted = electrical_at(fitted + ELECTRIC_STEP * unit)
        out.append(Direction(dz[j] if np.any(dz[j]) else None,
                             None if shifted == here else shifted))
    return out


class FrequencyModel:
    """The coupled problem of one measured frequency between a fit's evaluations: the run
    settings `settings` (:class:`rbc_ngs.experiments.electrodeform.Settings`) stopping at the
    measured voltages `stops`; its states at the stops and those where the sensitivities were
    last computed (the anchor, with the fitted variables there and du/dϑ). `threads`: NGSolve's
    threads for the process (an actor's worker; None: leave them)."""

    def __init__(self, settings, stops, threads: int | None = None):
        if threads is not None:   # an actor on a worker: its share of the cores (as a study's
            from ...study.points import set_up_worker   # point; more threads wait for each other)

            set_up_worker(threads)
        self.settings, self.stops = settings, np.sort(np.asarray(stops, dtype=float))
        self.problem, self.states, self.anchor = None, None, None
        self.counts = {"ramps": 0, "warm_solves": 0, "warm_failures": 0,
                       "largest_krylov_residual": 0.0}
        self.failures = []   # why each failed warm solve failed (its error, one line)
        self.solver_counts = {"electric_solves": 0, "mechanical_solves": 0,
                              "load_derivatives": 0}

    def observe(self, fitted, membrane, electrical) -> dict:
        """The run's record at the fitted variables `fitted` with the parameters `membrane`,
        `electrical` (:func:`~rbc_ngs.inverse.forwards.electrodeform.simulate_record`'s form:
        reference diameters and the steps at the stops), warm-started from the anchor if there
        is one (module docstring)."""
        from ...coupling import FixedPointError, MeshQualityError
        from ...mechanics.newton import ConvergenceError

        settings = dataclasses.replace(self.settings, membrane=membrane, electrical=electrical)
        if self.anchor is None:
            self._ramp(settings)
        else:
            try:
                self._warm(settings, np.asarray(fitted, dtype=float))
            except (FixedPointError, MeshQualityError, ConvergenceError) as exc:
                self.counts["warm_failures"] += 1
                self.failures.append(" ".join(str(exc).split())[:300])
                self._ramp(settings)
        return {"reference_diameters_m": self._reference(),
                "steps": [dict(state.record, voltage_V=state.voltage) for state in self.states]}

    def _ramp(self, settings) -> None:
        """The run of :func:`rbc_ngs.experiments.electrodeform.simulate` (its potential steps,
        split where they fail) on a fresh problem, keeping the states at the stops."""
        from ... import coupling
        from ...coupling.problem import ElectroDeformation, State
        from ...experiments.electrodeform.settings import schedule
        from ...mechanics.newton import ConvergenceError

        self._retire()
        self.problem = problem = ElectroDeformation(settings)
        zero = np.zeros_like(problem.surface.vertices)
        kept = {}

        def keep(state, scheduled):
            if scheduled:
                kept[state.voltage] = state

        coupling.continuation(problem.step, State(0.0, zero, zero), schedule(settings, self.stops),
                              max_splits=settings.max_splits, on_step=keep,
                              failures=(coupling.FixedPointError, coupling.MeshQualityError,
                                        ConvergenceError))
        self.states = [kept[float(v)] for v in self.stops]
        self.counts["ramps"] += 1   # (an anchor stays: its states and mesh are still valid)

    def _warm(self, settings, fitted) -> None:
        """The solves at the stops from the anchor's states, each predicted to first order."""
        from ...coupling.problem import State

        fitted_a, states, du, mesh = self.anchor
        # every evaluation from the anchor's mesh, so that the diameters are a function of ϑ
        # (a mesh moved from another base is another discretisation)
        self.problem.electric.revert(mesh)
        self.problem.set_parameters(settings.membrane, settings.electrical)
        new = []
        for k, state in enumerate(states):
            start = State(state.voltage, state.u, state.load)
            predicted = state.u + np.tensordot(fitted - fitted_a, du[k], axes=1)
            new.append(self.problem.step(start, state.voltage, predicted=predicted))
            self.counts["warm_solves"] += 1
        self.states = new

    def sensitivities(self, fitted, directions) -> np.ndarray:
        """d(axial, transverse)/dϑ_j (n_stops, 2, n_dir) at the current states (those of the
        last :meth:`observe`, at `fitted`) along the
        :class:`~rbc_ngs.coupling.sensitivity.Direction` of each fitted variable; the states
        become the anchor of the next evaluations."""
        from ...coupling.sensitivity import equilibrium_sensitivities

        problem = self.problem
        X = problem.surface.vertices
        axes = self._axes()
        du_all, out = [], []
        for state in self.states:
            du, residuals = equilibrium_sensitivities(problem, state.u, state.voltage, directions)
            self.counts["largest_krylov_residual"] = max(self.counts["largest_krylov_residual"],
                                                         *residuals)
            du_all.append(du)
            out.append(diameter_derivatives(X + state.u, du, axes).T)
        # the mesh motion based where the next warm solve starts (as its step would make it)
        problem.electric.prepare(self.states[0].u)
        self.anchor = (np.asarray(fitted, dtype=float), list(self.states), du_all,
                       problem.electric.snapshot())
        return np.array(out)

    def _axes(self) -> np.ndarray:
        """The axial and transverse directions of the reported diameters
        (:func:`rbc_ngs.geometry.diameters`)."""
        a = np.eye(3)[self.problem.domain.field_axis]
        t = np.cross(self.problem.polar_axis, a)
        return np.array([a, t / np.linalg.norm(t)])

    def _reference(self) -> tuple:
        from ...geometry import diameters

        problem = self.problem
        return diameters(problem.surface.vertices, np.eye(3)[problem.domain.field_axis],
                         problem.polar_axis)

    def _retire(self) -> None:
        """Add the solver counts of the problem about to be replaced to the totals."""
        if self.problem is not None:
            for key in self.solver_counts:
                self.solver_counts[key] += self.problem.counts[key]

    def report(self) -> dict:
        """The counts so far: ramps, warm solves (and their failures, with the reasons), electric
        and shell solves, the load-derivative solves among the electric ones, and the largest
        relative residual a sensitivity solve was left with (above
        :data:`~rbc_ngs.coupling.sensitivity.KRYLOV_TOLERANCE`: it stopped at
        :data:`~rbc_ngs.coupling.sensitivity.MAX_KRYLOV`, near a critical point)."""
        counts = dict(self.solver_counts)
        if self.problem is not None:
            for key in counts:
                counts[key] += self.problem.counts[key]
        return {**self.counts, **counts, "warm_failure_reasons": list(self.failures)}


class CoupledSensitivityForward(ElectrodeformForward):
    """:class:`~rbc_ngs.inverse.forwards.electrodeform.ElectrodeformForward` with warm starts and
    sensitivities (module docstring): one :class:`FrequencyModel` per measured frequency, as
    actors of `client` when given. No `cache`."""

    jacobian_kind = COUPLED_SENSITIVITIES
    jacobian_method = ("sensitivities (implicit function theorem on the coupled equilibrium at "
                       "each measured voltage; evaluations warm-started from the last Jacobian's "
                       "states)")

    def __init__(self, measurement, parameters, membrane, electrical, base: dict, client=None,
                 progress: bool = False):
        super().__init__(measurement, parameters, membrane, electrical, base, client,
                         progress=progress)
        self.models = None
        self.wall = 0.0

    def _start_models(self, runs) -> None:
        if self.client is None:
            self.models = [FrequencyModel(*run) for run in runs]
            return
        workers = sorted(self.client.scheduler_info()["workers"])
        futures = [self.client.submit(FrequencyModel, *run, 1, actor=True,
                                      workers=[workers[k % len(workers)]])
                   for k, run in enumerate(runs)]
        self.models = [future.result() for future in futures]

    def _call(self, method: str, arguments) -> list:
        """`method` of every frequency's model with its arguments (a list, one tuple per model),
        on the actors in parallel when a client is given."""
        t0 = time.perf_counter()
        out = self._gather(method, arguments)
        self.wall += time.perf_counter() - t0
        return out

    def _gather(self, method: str, arguments) -> list:
        calls = [getattr(model, method)(*args) for model, args in zip(self.models, arguments)]
        return calls if self.client is None else [call.result() for call in calls]

    def _evaluate(self, points) -> list[np.ndarray]:
        out = []
        for fitted in points:
            runs = self.runs(fitted)
            if self.models is None:
                self._start_models(runs)
            results = self._call("observe", [(fitted, s.membrane, s.electrical) for s, _ in runs])
            self.solves += len(results)
            if self.progress:
                counts = self.counts()
                counts.pop("warm_failure_reasons")
                print(f"fit: evaluation {self.solves // len(runs)} done ({counts})",
                      file=sys.stderr, flush=True)
            out.append(self._predict(results))
        return out

    def jacobian(self, fitted) -> np.ndarray:
        """d(observations)/dϑ (n_obs, n_par) by the sensitivities of the coupled equilibria at
        `fitted` (that of the last :meth:`predict`, else a new one)."""
        fitted, _ = self._at(fitted)
        arguments = [(fitted, directions(self.parameters, fitted, self.membrane,
                                         dataclasses.replace(self.electrical, frequency=float(f))))
                     for f in self.frequencies]
        derivatives = self._call("sensitivities", arguments)
        m = self.measurement
        J = {n: np.empty((m.load.size, fitted.size)) for n in m.diameters}
        for k, d in enumerate(derivatives):
            order = np.searchsorted(np.sort(self._stops(k)), self._stops(k))
            for n in m.diameters:
                J[n][self.rows[k]] = d[order, DIAMETERS.index(n), :]
        return np.concatenate([J[n] for n in m.diameters])

    def counts(self) -> dict:
        """The summed counts of the frequencies' models (:meth:`FrequencyModel.report`) and the
        wall time spent in them (s)."""
        reports = self._gather("report", [()] * len(self.models)) if self.models else []
        total = {key: sum(r[key] for r in reports) for key in (reports[0] if reports else {})
                 if key not in ("warm_failure_reasons", "largest_krylov_residual")}
        total["largest_krylov_residual"] = max((r["largest_krylov_residual"] for r in reports),
                                               default=0.0)
        total["warm_failure_reasons"] = {f"{f:g}": r["warm_failure_reasons"]
                                         for f, r in zip(self.frequencies, reports)
                                         if r["warm_failure_reasons"]}
        return {**total, "model_wall_s": self.wall}
