"""Electric solve reuse in the coupled experiment (issue 11): cost per electric solve, same answer.

1. The whole experiment (`rbc-ngs electrodeform`, 8 quadratic steps to 2.5 V, Aitken) is run
   by the code of ``--compare`` (``before``, from ``git archive``, in a subprocess) and by this
   code (``after``, ``electrodeform_step.ELECTRIC_SOLVER``), which records the geometry (the mesh
   deformation) and the potentials of every electric solve.
2. Replay: the recorded solves are repeated, in order, with each configuration of
   :class:`rbc_ngs.electric.PotentialSolver` in :data:`CONFIGURATIONS`, the configurations taking
   turns solve by solve (so that a change of the machine's load hits all of them alike). Each
   configuration keeps its own solver per mesh (warm start, kept preconditioner), reset when the
   potential changes (a new step), as the experiment does.

The first configuration is the electric solver before the reuse (every solve from zero with a new
two-level Jacobi preconditioner, in the TaskManager — :func:`~rbc_ngs.electric.solve_potential`).
Every configuration stops CG at the same threshold, 1e-10 × the preconditioned residual norm of
a zero start. Table 1 gives per electric solve the wall time of the assembly, of the
preconditioner builds and of CG, the CG iterations, the preconditioner builds, the total and its
ratio to the first, and the largest difference of the solution from the first one, relative to
its largest value. Table 2: the traction evaluation as before (one-shot functions) and now (one
sample). Table 3 compares the two coupled runs: electric, transfer + post (the traction
evaluations) and total wall times, and the 2.5 V end point.

    PYTHONPATH=. .venv/bin/python -m benchmarks.electric.electric_reuse --resolution coarse [--write]

``--write`` puts the tables in ``docs/validation/results/electric_reuse.md`` (replacing the section
of the same resolution). ``--quick``: both coupled runs to 1 V in two steps (a smoke run).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import rbc_ngs.electric as electric
from rbc_ngs.experiments import electrodeform_step
from rbc_ngs.experiments.electrodeform import RESOLUTIONS, Settings, simulate
from benchmarks.common import ROOT, Outputs, add_output_options
from rbc_ngs.geometry import membrane_surface

PAGE = "electric_reuse"
#: the coupled runs of --quick (the default: the whole experiment)
QUICK = {"steps": 2, "voltage_max": 1.0}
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
        return super().solve(electrode_potentials)


def coupled(resolution: str, extra: dict | None = None) -> tuple[dict, list]:
    """One coupled run of this code (``ELECTRIC_SOLVER``): (numbers, its recording solvers)."""
    RecordingSolver.made = []
    electric.PotentialSolver = RecordingSolver
    try:
        t0 = time.perf_counter()
        result = simulate(Settings(resolution=resolution, acceleration="aitken",
                                   **(extra or {}))).to_dict()
        wall = time.perf_counter() - t0
    finally:
        electric.PotentialSolver = RecordingSolver.__base__
    return numbers(result, wall), list(RecordingSolver.made)


def numbers(result: dict, wall: float) -> dict:
    last, times = result["steps"][-1], result["wall_times_s"]
    return {"wall": wall, "electric": times["electric"],
            "traction": times["transfer"] + times["post"], "ndof": last["electric_ndof"],
            "solves": result["counts"]["electric_solves"],
            "fixed_point": result["average_fixed_point_iterations"],
            # a revision before the signed outputs reported the force's norm as half_force_N
            "force": last.get("half_force_x_N", last.get("half_force_N")),
            "diameters": [last["axial_m"], last["transverse_m"], last["polar_m"]]}


OLD_RUN = """
import json, sys, time
from rbc_ngs.experiments.electrodeform import Settings, simulate
t0 = time.perf_counter()
result = simulate(Settings(resolution=sys.argv[1], acceleration="aitken",
                           **json.loads(sys.argv[2]))).to_dict()
print(json.dumps({"result": {"steps": [result["steps"][-1]],
                             "wall_times_s": result["wall_times_s"], "counts": result["counts"],
                             "average_fixed_point_iterations":
                                 result["average_fixed_point_iterations"]},
                  "wall": time.perf_counter() - t0},
                 default=lambda value: value.tolist() if hasattr(value, "tolist") else float(value)))
"""


def old_coupled(resolution: str, commit: str, extra: dict | None = None) -> dict:
    """The coupled run of the code of `commit` (``git archive``), in a subprocess."""
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(f"git -C {ROOT} archive {commit} rbc_ngs | tar -x -C {tmp}", shell=True,
                       check=True)
        run = subprocess.run([sys.executable, "-c", OLD_RUN, resolution,
                              json.dumps(extra or {})], cwd=tmp,
                             env=dict(os.environ, PYTHONPATH=tmp), capture_output=True, text=True)
    if run.returncode:
        raise RuntimeError(f"the run of {commit} failed:\n{run.stderr[-3000:]}")
    data = json.loads(run.stdout.strip().splitlines()[-1])
    return numbers(data["result"], data["wall"])


def replay(recorded: list) -> tuple[dict, dict]:
    """The recorded solves again with every configuration, taking turns: summed statistics and
    the largest difference from the first configuration's solution, relative to its largest
    value. And the traction evaluation of each solve (first configuration) as before — one-shot
    loads per iteration, half-cell force and loads of the half again per converged step — and
    as now, from one sample: wall times and the largest relative differences."""
    from ngsolve import GridFunction

    totals = {name: {"solves": 0, "cg_iterations": 0, "preconditioner_builds": 0,
                     "assemble": 0.0, "preconditioner": 0.0, "cg": 0.0, "difference": 0.0}
              for name in CONFIGURATIONS}
    traction = {"before_loads": 0.0, "before_report": 0.0, "after_loads": 0.0,
                "after_report": 0.0, "difference": 0.0, "n": 0}
    for made in recorded:
        solvers = {name: electric.PotentialSolver(made.domain, made.params, **options)
                   for name, options in CONFIGURATIONS.items()}
        previous = None
        for space, vector, potentials in made.record:
            if potentials != previous and previous is not None:  # as the experiment does
                for solver in solvers.values():
                    solver.reset()
            previous = potentials
            deformation = GridFunction(space)
            deformation.vec.FV().NumPy()[:] = vector
            made.domain.mesh.SetDeformation(deformation)
            solutions = {name: solver.solve(potentials) for name, solver in solvers.items()}
            ref = next(iter(solutions.values()))
            y = ref.gfu.vec.FV().NumPy()
            for name, solution in solutions.items():
                x = solution.gfu.vec.FV().NumPy()
                totals[name]["difference"] = max(totals[name]["difference"],
                                                 np.abs(x - y).max() / np.abs(y).max())
            compare_traction(ref, traction)
        for name, solver in solvers.items():
            for key, value in solver.stats.items():
                totals[name][key] += value
    return totals, traction


def compare_traction(solution, traction: dict) -> None:
    domain = solution.domain
    mesh, order, half = domain.mesh, 2 * domain.order + 2, domain.positive_faces
    surface = membrane_surface(mesh)
    f = electric.MembraneFields(solution).traction()
    t0 = time.perf_counter()
    loads = electric.nodal_loads(f, mesh, surface, order=order)
    t1 = time.perf_counter()
    force = electric.half_cell_force(f, domain, order)
    applied = electric.nodal_loads(f, mesh, surface, half, order).sum(axis=0)
    t2 = time.perf_counter()
    sample = electric.membrane_sample(f, mesh, order)
    new_loads = sample.nodal_loads(surface)
    t3 = time.perf_counter()
    new_force = sample.half_cell_force(domain)
    new_applied = sample.nodal_loads(surface, half).sum(axis=0)
    t4 = time.perf_counter()
    traction["before_loads"] += t1 - t0
    traction["before_report"] += t2 - t1
    traction["after_loads"] += t3 - t2
    traction["after_report"] += t4 - t3
    traction["n"] += 1
    for new, old in ((new_loads, loads), (new_force, force), (new_applied, applied)):
        traction["difference"] = max(traction["difference"],
                                     np.abs(new - old).max() / np.abs(old).max())


def tables(resolution: str, totals: dict, traction: dict, runs: dict) -> str:
    base = totals[next(iter(CONFIGURATIONS))]
    per_base = (base["assemble"] + base["preconditioner"] + base["cg"]) / base["solves"]
    lines = [f"## `{resolution}` ({runs['after']['ndof']:,} electric dofs, p = "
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
    n = traction["n"]
    lines += ["", "Traction evaluation, per electric solve (s): loads of the iteration, and the "
              "half-cell force and loads of the half of a converged step:", "",
              "| | loads | report | largest relative difference |", "|---|---|---|---|",
              f"| before: one-shot functions | {traction['before_loads'] / n:.3f} "
              f"| {traction['before_report'] / n:.3f} | |",
              f"| after: one `membrane_sample` | {traction['after_loads'] / n:.3f} "
              f"| {traction['after_report'] / n:.3f} | {traction['difference']:.1e} |"]
    options = ", ".join(f"{key}={value!r}" for key, value in electrodeform_step.ELECTRIC_SOLVER.items())
    lines += ["", f"Coupled runs: `before` the code of {runs['commit']}, `after` this code "
              f"({options}):", "",
              "| run | electric solves | electric (s) | transfer + post (s) | total (s) "
              "| F½ at 2.5 V (pN) | axial / transverse / polar (µm) | fixed-point iterations/step |",
              "|---|---|---|---|---|---|---|---|"]
    for name in ("before", "after"):
        r = runs[name]
        lines.append(f"| {name} | {r['solves']} | {r['electric']:.1f} | {r['traction']:.1f} "
                     f"| {r['wall']:.1f} | {r['force'] * 1e12:.3f} "
                     f"| {' / '.join(f'{d * 1e6:.4f}' for d in r['diameters'])} "
                     f"| {r['fixed_point']:.2f} |")
    before, after = runs["before"], runs["after"]
    difference = max(abs(after["force"] / before["force"] - 1),
                     *np.abs(np.divide(after["diameters"], before["diameters"]) - 1))
    lines += ["", f"Largest relative difference of the end point (force, diameters): "
              f"{difference:.1e}."]
    return "\n".join(lines) + "\n"


HEADER = """\
# Electric solve reuse in the coupled experiment

`rbc-ngs electrodeform --acceleration aitken` (8 steps to 2.5 V). The electric solves of one
coupled run replayed with each configuration of `PotentialSolver`, taking turns solve by solve
(compare the ratios within a table). Every configuration of the replay stops CG at 1e-10 × the
preconditioned residual norm of a zero start (the criterion of the cold solves before); the
experiment itself stops at 1e-8 (`electrodeform_step.ELECTRIC_SOLVER`), hence the end point's
difference of up to 1e-6 from the code before. Measured on the idle 2-core machine, where the
experiment's choice, the warm start with the kept vertex-patch preconditioner in the
TaskManager, is the fastest; on cores shared with other work (an earlier version of this file)
the TaskManager lost 3-6x and one thread was faster, which is why a study gives each worker its
share of the threads (`ngsolve.SetNumThreads`). The kept full factorisation needs 5 CG
iterations but each costs the triangular solves of its fill-in. The two coupled runs (the code
before, this code) follow each other; the replay is the comparison. Written by
`benchmarks/electric/electric_reuse.py --resolution R --write`.
"""


def write(page: Path, resolution: str, text: str) -> None:
    """Put `text` in `page` as the section of `resolution` (replacing an older one)."""
    sections = {}
    if page.exists():
        for part in page.read_text().split("\n## ")[1:]:
            sections[re.match(r"`(\w+)`", part).group(1)] = "## " + part.rstrip("\n") + "\n"
    sections[resolution] = text
    body = "\n".join(sections[r] for r in RESOLUTIONS if r in sections)
    page.write_text(HEADER + "\n" + body)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--resolution", choices=tuple(RESOLUTIONS), default="coarse")
    parser.add_argument("--compare", default="c0d3c48",
                        help="commit whose coupled run is `before` (default: before the reuse)")
    parser.add_argument("--write", action="store_true",
                        help=f"write the tables to docs/validation/results/{PAGE}.md (or --out)")
    add_output_options(parser, "both coupled runs to 1 V in two steps")
    args = parser.parse_args(argv)
    extra = QUICK if args.quick else {}
    runs = {"commit": args.compare}
    print(f"coupled run {args.resolution}, code of {args.compare} ...", flush=True)
    runs["before"] = old_coupled(args.resolution, args.compare, extra)
    print(f"coupled run {args.resolution}, this code ...", flush=True)
    runs["after"], recorded = coupled(args.resolution, extra)
    print("replay ...", flush=True)
    totals, traction = replay(recorded)
    text = tables(args.resolution, totals, traction, runs)
    print(text)
    if args.write:
        write(Outputs(__file__, args.out).page(PAGE), args.resolution, text)


if __name__ == "__main__":
    main()
