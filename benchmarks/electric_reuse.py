"""Electric solve reuse in the coupled experiment (issue 11): cost per electric solve, same answer.

1. The whole experiment (`rbc-ngs electrodeform`, 8 quadratic steps to 2.5 V, Aitken) is run
   with the electric solver of the experiment before the reuse (``before``: every solve from zero
   with a new two-level Jacobi preconditioner, in the TaskManager — the algorithm of
   :func:`~rbc_ngs.electric.solve_potential`) and with ``electrodeform.ELECTRIC_SOLVER``
   (``after``); the run ``before`` records the geometry (the mesh deformation) and the potentials
   of every electric solve.
2. Replay: the recorded solves are repeated, in order, with each configuration of
   :class:`rbc_ngs.electric.PotentialSolver` in :data:`CONFIGURATIONS`, the configurations taking
   turns solve by solve (so that a change of the machine's load hits all of them alike). Each
   configuration keeps its own solver per mesh (warm start, kept preconditioner), as the
   experiment does.

Every configuration stops CG at the same threshold, 1e-10 × the preconditioned residual norm of
a zero start. Table 1 gives per electric solve the wall time of the assembly, of the
preconditioner builds and of CG, the CG iterations, the preconditioner builds, the total and its
ratio to ``before``, and the largest difference of the solution from the ``before`` one,
relative to its largest value. Table 2 compares the two coupled runs: electric, transfer + post
(the traction evaluations: the ``after`` run evaluates the traction once per fixed-point
iteration) and total wall times, and the 2.5 V end point.

    PYTHONPATH=. .venv/bin/python benchmarks/electric_reuse.py --resolution coarse [--write]

``--write`` puts the tables in ``benchmarks/RESULTS_electric_reuse.md`` (replacing the section
of the same resolution).
"""
from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import numpy as np

import rbc_ngs.electric as electric
from rbc_ngs.experiments import electrodeform
from rbc_ngs.experiments.electrodeform import RESOLUTIONS, Settings, simulate

RESULTS = Path(__file__).resolve().parent / "RESULTS_electric_reuse.md"
BEFORE = dict(solver="cg", warm_start=False, preconditioner="two_level", refresh_iterations=0,
              parallel=True)
KEPT = 10 ** 6  # refresh_iterations: keep the preconditioner of the first solve on a mesh
CONFIGURATIONS = {
    "before: cold, two-level Jacobi, TaskManager": BEFORE,
    "cold, two-level Jacobi": dict(BEFORE, parallel=False),
    "warm, two-level Jacobi": dict(BEFORE, parallel=False, warm_start=True),
    "warm, kept two-level Jacobi": dict(BEFORE, parallel=False, warm_start=True,
                                        refresh_iterations=KEPT),
    "warm, two-level patches": dict(BEFORE, parallel=False, warm_start=True,
                                    preconditioner="two_level_patches"),
    "warm, kept two-level patches": dict(BEFORE, parallel=False, warm_start=True,
                                         preconditioner="two_level_patches",
                                         refresh_iterations=KEPT),
    "warm, kept two-level patches, TaskManager": dict(BEFORE, warm_start=True,
                                                      preconditioner="two_level_patches",
                                                      refresh_iterations=KEPT),
    "warm, kept factorisation": dict(BEFORE, parallel=False, warm_start=True,
                                     preconditioner="factorisation", refresh_iterations=KEPT),
}


class RecordingSolver(electric.PotentialSolver):
    """A PotentialSolver that records the geometry and potentials of each of its solves."""

    made: list = []

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.record = []
        RecordingSolver.made.append(self)

    def solve(self, electrode_potentials):
        deformation = self.domain.mesh.deformation
        self.record.append((deformation.space, deformation.vec.FV().NumPy().copy(),
                            dict(electrode_potentials)))
        solution = super().solve(electrode_potentials)
        self.solutions.append(solution.gfu.vec.FV().NumPy().copy())
        return solution


def coupled(resolution: str, options: dict) -> tuple[dict, list]:
    """One coupled run with the electric solver `options`: (numbers, its solvers)."""
    RecordingSolver.made = []
    RecordingSolver.solutions = []
    electrodeform.ELECTRIC_SOLVER, chosen = options, electrodeform.ELECTRIC_SOLVER
    electric.PotentialSolver = RecordingSolver
    try:
        t0 = time.perf_counter()
        result = simulate(Settings(resolution=resolution, acceleration="aitken")).to_dict()
        wall = time.perf_counter() - t0
    finally:
        electric.PotentialSolver = RecordingSolver.__base__
        electrodeform.ELECTRIC_SOLVER = chosen
    last, times = result["steps"][-1], result["wall_times_s"]
    numbers = {"wall": wall, "electric": times["electric"],
               "traction": times["transfer"] + times["post"], "ndof": last["electric_ndof"],
               "solves": result["counts"]["electric_solves"],
               "fixed_point": result["average_fixed_point_iterations"],
               "force": last["half_force_N"],
               "diameters": np.array([last["axial_m"], last["transverse_m"], last["polar_m"]])}
    return numbers, list(RecordingSolver.made)


def replay(recorded: list, reference: list) -> dict:
    """The recorded solves again with every configuration, taking turns; summed statistics and
    the largest relative difference from the `reference` solutions."""
    from ngsolve import GridFunction

    totals = {name: {"solves": 0, "cg_iterations": 0, "preconditioner_builds": 0,
                     "assemble": 0.0, "preconditioner": 0.0, "cg": 0.0, "difference": 0.0}
              for name in CONFIGURATIONS}
    k = 0
    for made in recorded:
        solvers = {name: electric.PotentialSolver(made.domain, made.params, **options)
                   for name, options in CONFIGURATIONS.items()}
        for space, vector, potentials in made.record:
            deformation = GridFunction(space)
            deformation.vec.FV().NumPy()[:] = vector
            made.domain.mesh.SetDeformation(deformation)
            ref = reference[k]
            k += 1
            for name, solver in solvers.items():
                x = solver.solve(potentials).gfu.vec.FV().NumPy()
                totals[name]["difference"] = max(totals[name]["difference"],
                                                 np.abs(x - ref).max() / np.abs(ref).max())
        for name, solver in solvers.items():
            for key, value in solver.stats.items():
                totals[name][key] += value
    return totals


def tables(resolution: str, totals: dict, before: dict, after: dict) -> str:
    base = totals[next(iter(CONFIGURATIONS))]
    per_base = (base["assemble"] + base["preconditioner"] + base["cg"]) / base["solves"]
    lines = [f"### `{resolution}` ({before['ndof']:,} electric dofs, p = "
             f"{RESOLUTIONS[resolution]['order']}, {base['solves']} electric solves)", "",
             "| electric solver | assembly (s/solve) | preconditioner (s/solve) | CG (s/solve) "
             "| CG iterations/solve | preconditioner builds | total (s/solve) | ratio "
             "| max rel. difference |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, t in totals.items():
        k = t["solves"]
        per = (t["assemble"] + t["preconditioner"] + t["cg"]) / k
        lines.append(f"| {name} | {t['assemble'] / k:.3f} | {t['preconditioner'] / k:.3f} "
                     f"| {t['cg'] / k:.3f} | {t['cg_iterations'] / k:.1f} "
                     f"| {t['preconditioner_builds']} | {per:.3f} | {per_base / per:.2f} "
                     f"| {t['difference']:.1e} |")
    options = ", ".join(f"{key}={value!r}" for key, value in electrodeform.ELECTRIC_SOLVER.items())
    lines += ["", f"Coupled runs, `before` and `after` ({options}):", "",
              "| run | electric solves | electric (s) | transfer + post (s) | total (s) "
              "| F½ at 2.5 V (pN) | axial / transverse / polar (µm) | fixed-point iterations/step |",
              "|---|---|---|---|---|---|---|---|"]
    for name, r in (("before", before), ("after", after)):
        lines.append(f"| {name} | {r['solves']} | {r['electric']:.1f} | {r['traction']:.1f} "
                     f"| {r['wall']:.1f} | {r['force'] * 1e12:.3f} "
                     f"| {' / '.join(f'{d * 1e6:.4f}' for d in r['diameters'])} "
                     f"| {r['fixed_point']:.2f} |")
    difference = max(abs(after["force"] / before["force"] - 1),
                     *np.abs(after["diameters"] / before["diameters"] - 1))
    lines += ["", f"Largest relative difference of the end point (force, diameters): "
              f"{difference:.1e}."]
    return "\n".join(lines) + "\n"


HEADER = """\
# Electric solve reuse in the coupled experiment

`rbc-ngs electrodeform --acceleration aitken` (8 steps to 2.5 V). The electric solves of one
coupled run replayed with each configuration of `PotentialSolver`, taking turns solve by solve
(2 cores shared with other work: compare the ratios within a table). Every configuration stops
CG at 1e-10 × the preconditioned residual norm of a zero start (the criterion of the cold
solves before). Written by `benchmarks/electric_reuse.py --resolution R --write`.
"""


def write(resolution: str, text: str) -> None:
    """Put `text` in RESULTS as the section of `resolution` (replacing an older one)."""
    sections = {}
    if RESULTS.exists():
        for part in RESULTS.read_text().split("\n### ")[1:]:
            sections[re.match(r"`(\w+)`", part).group(1)] = "### " + part.rstrip("\n") + "\n"
    sections[resolution] = text
    body = "\n".join(sections[r] for r in RESOLUTIONS if r in sections)
    RESULTS.write_text(HEADER + "\n" + body)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--resolution", choices=tuple(RESOLUTIONS), default="coarse")
    parser.add_argument("--write", action="store_true", help=f"write the tables to {RESULTS.name}")
    args = parser.parse_args()
    print(f"coupled run {args.resolution}, before ...", flush=True)
    before, recorded = coupled(args.resolution, BEFORE)
    reference = list(RecordingSolver.solutions)
    print("replay ...", flush=True)
    totals = replay(recorded, reference)
    print(f"coupled run {args.resolution}, after ...", flush=True)
    after, _ = coupled(args.resolution, electrodeform.ELECTRIC_SOLVER)
    text = tables(args.resolution, totals, before, after)
    print(text)
    if args.write:
        write(args.resolution, text)


if __name__ == "__main__":
    main()
