"""The electro-deformation forward (``jacobian = "finite differences"``): the coupled problem
(§4.3) has no consistent tangent of the electric load, so forward differences, n_params more
forward runs per frequency at each accepted point, run in parallel with ``client.map`` when a
dask.distributed client is given (package docstring of :mod:`rbc_ngs.inverse`)."""
from __future__ import annotations

import dataclasses
import sys

import numpy as np

from ... import config as configuration
from ..cache import RunCache
from ..data import DIAMETERS, Measurement
from ..forward import FORWARD_DIFFERENCES, LastPoint, forward_differences
from ..parameters import apply_parameters

#: The solver controls of a fit's coupled runs unless its configuration gives them: a fixed-point
#: tolerance of 1e-6, so that the differences are not swamped by the iteration error.
RUN_DEFAULTS = {"tolerance": 1e-6, "max_iterations": 40}


def simulate_record(experiment: str, settings, stops=None) -> dict:
    """What a fit reads of the run of `settings` stopping at `stops`
    (:func:`rbc_ngs.experiments.electrodeform.simulate`): its reference diameters and its
    converged steps. `experiment` ("electrodeform"): the runner's signature of
    :func:`rbc_ngs.study.run_point`, whose tasks run it on the workers of a client."""
    from ...experiments import electrodeform

    data = electrodeform.simulate(settings, stops=stops).to_dict()
    return {"reference_diameters_m": data["reference_diameters_m"], "steps": data["steps"]}


class ElectrodeformForward(LastPoint):
    """Diameters of the electro-deformation experiment at the measured voltages (one coupled run
    per measured frequency, to that frequency's largest voltage, whose schedule stops at every
    measured voltage: ``stops`` of :func:`rbc_ngs.experiments.electrodeform.simulate`), their
    Jacobian by forward differences of step `step` in the fitted variables (only at the
    optimiser's accepted points), the runs mapped on a dask.distributed `client` when given (as
    the study engine's tasks, :func:`rbc_ngs.study.run_point`). `base`: the experiment's
    configuration (:mod:`rbc_ngs.config`), made into ``Settings`` once; its fixed-point
    `tolerance` and `max_iterations` default to :data:`RUN_DEFAULTS`. `cache`: a folder where
    each finished run is kept and found again (:class:`~rbc_ngs.inverse.cache.RunCache`).
    `progress`: a line on stderr per finished run."""

    jacobian_kind = FORWARD_DIFFERENCES
    jacobian_method = "finite differences (forward, n_params runs per frequency, accepted points)"

    def __init__(self, measurement: Measurement, parameters, membrane, electrical, base: dict,
                 client=None, step=1e-3, cache=None, progress: bool = False):
        self.measurement = measurement
        self.parameters = parameters
        self.membrane, self.electrical = membrane, electrical
        base = dict(base)
        for key, value in RUN_DEFAULTS.items():
            base.setdefault(key, value)
        self.settings = configuration.make_settings("electrodeform", base)
        self.frequencies = (np.unique(measurement.frequency) if measurement.frequency is not None
                            else np.array([self.electrical.frequency]))
        self.rows = [np.ones(measurement.load.size, bool) if measurement.frequency is None
                     else measurement.frequency == f for f in self.frequencies]
        self.client = client
        self.step = float(step)
        self.cache = None if cache is None else RunCache(cache, "electrodeform")
        self.progress = progress
        self.solves = self.cached = 0   # runs made, runs found in the cache
        self._last = None   # (fitted, prediction)

    def runs(self, fitted) -> list[tuple]:
        """(``Settings``, stops) of the coupled run of each measured frequency at `fitted`: the
        fitted values substituted, to that frequency's largest measured voltage, stopping at
        each measured one."""
        values = [p.from_fitted(v) for p, v in zip(self.parameters, fitted)]
        membrane, electrical = apply_parameters(self.parameters, values, self.membrane,
                                                self.electrical)
        # `frequency` None: the option (an alias of electrical.frequency) follows the section
        return [(dataclasses.replace(
            self.settings, membrane=membrane, frequency=None,
            electrical=dataclasses.replace(electrical, frequency=float(f)),
            voltage_max=float(self._stops(k).max())), self._stops(k))
            for k, f in enumerate(self.frequencies)]

    def _stops(self, k: int) -> np.ndarray:
        """The measured voltages at the `k`-th frequency."""
        return self.measurement.load[self.rows[k]]

    def _steps_at(self, steps: list, k: int) -> list:
        """The converged steps (records of the run's step table) at the measured voltages of the
        `k`-th frequency, in the order of the data."""
        voltages = np.array([s["voltage_V"] for s in steps])
        at = [np.flatnonzero(np.isclose(voltages, v, rtol=1e-12, atol=0.0)) for v in
              self._stops(k)]
        if any(len(i) == 0 for i in at):
            raise RuntimeError(f"electrodeform forward run at {self.frequencies[k]:g} Hz has "
                               "no step at a measured voltage")
        return [steps[i[-1]] for i in at]

    def _predict(self, results) -> np.ndarray:
        """The diameters (the steps' ``axial_m``, ``transverse_m``) of the converged steps at the
        measured voltages (minus the reference), from the run of each frequency
        (:func:`simulate_record`)."""
        m = self.measurement
        out = {n: np.empty(m.load.size) for n in m.diameters}
        for k, result in enumerate(results):
            steps = self._steps_at(result["steps"], k)
            for n in m.diameters:
                ref = result["reference_diameters_m"][DIAMETERS.index(n)] if m.reference else 0.0
                out[n][self.rows[k]] = [step[f"{n}_m"] - ref for step in steps]
        return np.concatenate([out[n] for n in m.diameters])

    def _evaluate(self, points) -> list[np.ndarray]:
        """The predicted observations at each of the fitted points `points` (one coupled run per
        point and frequency: from the cache, else run)."""
        runs = [run for p in points for run in self.runs(p)]
        results = [None if self.cache is None else self.cache.get(*run) for run in runs]
        todo = [i for i, r in enumerate(results) if r is None]
        self.cached += len(results) - len(todo)
        for done, (i, result) in enumerate(self._run_each(todo, runs), start=1):
            results[i] = result
            self.solves += 1
            if self.cache is not None:
                self.cache.put(*runs[i], result)
            if self.progress:
                frequency = self.frequencies[i % len(self.frequencies)]
                print(f"fit: forward run {done}/{len(todo)} of this evaluation done ({frequency:.4g}"
                      f" Hz; {self.solves} run, {self.cached} from the cache in all)",
                      file=sys.stderr, flush=True)
        nf = len(self.frequencies)
        return [self._predict(results[i * nf:(i + 1) * nf]) for i in range(len(points))]

    def _run_each(self, todo, runs):
        """(index, :func:`simulate_record`) of the coupled runs `todo` (indices into `runs`, the
        (settings, stops) pairs) as they finish: mapped on the client when given (the study
        engine's tasks), else one by one."""
        if self.client is None:
            for i in todo:
                yield i, simulate_record("electrodeform", *runs[i])
            return
        from distributed import as_completed

        from ...study import run_point

        futures = {self.client.submit(run_point, "electrodeform", *runs[i], runner=simulate_record,
                                      pure=False): i for i in todo}
        for future in as_completed(futures):
            record = future.result()
            if record["status"] != "ok":
                raise RuntimeError(f"electrodeform forward run failed: {record['error']}")
            yield futures[future], record["result"]

    def predict(self, fitted) -> np.ndarray:
        """The predicted observations at the fitted variables `fitted`."""
        fitted = np.array(fitted, dtype=float)
        self._last = (fitted, self._evaluate([fitted])[0])
        return self._last[1]

    def jacobian(self, fitted) -> np.ndarray:
        """Forward differences (n_obs, n_par) from the prediction at `fitted` (that of the last
        :meth:`predict`, else a new one): n_par more coupled runs per frequency."""
        fitted, last = self._at(fitted)
        return forward_differences(self._evaluate, fitted, last[1], self.step)
