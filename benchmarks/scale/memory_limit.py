"""The single-machine limit of the coupled experiment (issue 21): the peak memory and the time of
its first potential step at membrane mesh sizes below the `fine` preset, and the mesh size at
which the peak memory would reach the machine's 24 GiB.

Per membrane h (µm; the `paper` preset's far field and order, as ``benchmarks/scale/scaling.py``'s
numeric levels) a fresh process builds the chamber and the cell
(:class:`rbc_ngs.experiments.electrodeform_step.ElectroDeformation`) and solves the first potential
step of ``rbc_ngs/data/electrodeform_default.toml`` (8 quadratic steps to 2.5 V: the first is
0.31 V), recording the meshes' sizes, the wall time of each part and the process's peak resident
memory (``ru_maxrss``). A first step has all of a run's matrices — the electric problem on the
chamber mesh, the shell's tangent and its factorisation, the mesh motion's extension — but none
of its remeshes: the full runs of ``benchmarks/scale/scaling_runs/`` (shown beside) say how much a
whole run adds.

The peak memory is fitted as a + b·N in the membrane triangles N (least squares over the probed
levels) and solved for the machine's memory; the time of a first step as c·N^k (log-log fit), the
full run's as the first step's times the ratio of the largest full run measured.

    .venv/bin/python -m benchmarks.scale.memory_limit [--levels 0.13 0.09 0.065 0.045] [--from-json]

Runs are stored in ``benchmarks/scale/memory_limit_runs/h_<level>.json``; the table is printed and
written to ``docs/validation/results/memory_limit.md`` (and ``benchmarks/scale/memory_limit.json``).
``--quick``: the levels 1.0 and 0.7 µm (a smoke run); ``--out DIR``: the runs, the page and the
JSON there (the full runs beside are read from the committed ``scaling_runs/``).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent  # the repository
RUNS = HERE / "memory_limit_runs"  # where the runs are stored: main sets it (--out)
SCALING_RUNS = HERE / "scaling_runs"
MACHINE_BYTES = 24 * 2**30
LEVELS = ("0.13", "0.09", "0.065", "0.045")
QUICK_LEVELS = ("1.0", "0.7")


def worker(level: str, path: Path) -> None:
    """The first potential step at membrane h = `level` µm in this process; its numbers to `path`."""
    from rbc_ngs import config
    from rbc_ngs.experiments import electrodeform
    from rbc_ngs.experiments.electrodeform_step import ElectroDeformation, State
    from rbc_ngs.io import peak_rss_bytes, write_json

    flat = config.layered("electrodeform", file=ROOT / "rbc_ngs/data/electrodeform_default.toml")
    flat.update(resolution="paper", membrane_h=float(level) * 1e-6)
    settings = config.make_settings("electrodeform", flat)
    start = time.perf_counter()
    problem = ElectroDeformation(settings)
    built = time.perf_counter() - start
    zero = np.zeros_like(problem.surface.vertices)
    voltage = float(electrodeform.schedule(settings)[0])
    state = problem.step(State(0.0, zero, zero), voltage)
    wall = time.perf_counter() - start
    write_json(path, {
        "level": level, "voltage_V": voltage, "wall_s": wall, "build_s": built,
        "wall_times_s": dict(problem.timings), "counts": dict(problem.counts),
        "membrane_triangles": len(problem.surface.triangles),
        "shell_dofs": 3 * len(problem.surface.vertices), "tetrahedra": problem.domain.mesh.ne,
        "electric_ndof": state.record["electric_ndof"],
        "fixed_point_iterations": state.record["fixed_point_iterations"],
        "newton_iterations": state.record["newton_iterations"],
        "peak_rss_bytes": peak_rss_bytes()})


def run_level(level: str, from_json: bool) -> dict:
    path = RUNS / f"h_{level}.json"
    if not from_json:
        RUNS.mkdir(exist_ok=True)
        print(f"membrane h = {level} µm ...", flush=True)
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", level,
                        "--output", str(path)], check=True, cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    return json.loads(path.read_text())


def full_runs() -> list[dict]:
    """The full runs of benchmarks/scale/scaling.py by this code: triangles, total s, peak bytes."""
    rows = []
    for path in sorted(SCALING_RUNS.glob("this_*_0.json")):
        run = json.loads(path.read_text())
        result = run["result"]
        rows.append({"level": run["level"], "membrane_triangles":
                     result["mesh"]["membrane_triangles"], "wall_s": run["wall_s"],
                     "peak_rss_bytes": result["peak_rss_bytes"]})
    return sorted(rows, key=lambda r: r["membrane_triangles"])


def fits(probes: list[dict], full: list[dict]) -> dict:
    """Peak memory a + b·N, first-step time c·N^k, and N and the times at the machine's memory."""
    n = np.array([p["membrane_triangles"] for p in probes], dtype=float)
    peak = np.array([p["peak_rss_bytes"] for p in probes], dtype=float)
    wall = np.array([p["wall_s"] for p in probes], dtype=float)
    b, a = np.polyfit(n, peak, 1)
    k, log_c = np.polyfit(np.log(n), np.log(wall), 1)
    n_limit = (MACHINE_BYTES - a) / b
    first = float(np.exp(log_c) * n_limit ** k)
    largest = full[-1] if full else None
    ratio = None
    if largest is not None:  # the full run against the first step at the same level, if probed
        same = [p for p in probes if p["membrane_triangles"] == largest["membrane_triangles"]]
        ratio = largest["wall_s"] / same[0]["wall_s"] if same else None
    return {"bytes_per_triangle": float(b), "bytes_offset": float(a), "time_exponent": float(k),
            "limit_triangles": float(n_limit),
            "limit_first_step_s": first, "full_over_first_step": ratio,
            "limit_full_run_s": None if ratio is None else first * ratio}


def _gib(x: float) -> str:
    return f"{x / 2**30:.2f}"


def table(probes: list[dict], full: list[dict], fit: dict) -> list[str]:
    lines = ["| membrane h (µm) | membrane triangles | shell dofs | tetrahedra | electric dofs | "
             "first step (s) | build / electric / mechanics / motion (s) | fixed-point its | "
             "Newton its | peak RSS (GiB) |", "|" + "---|" * 10]
    for p in probes:
        t = p["wall_times_s"]
        lines.append(f"| {p['level']} | {p['membrane_triangles']:,} | {p['shell_dofs']:,} | "
                     f"{p['tetrahedra']:,} | {p['electric_ndof']:,} | {p['wall_s']:.1f} | "
                     f"{p['build_s']:.1f} / {t['electric']:.1f} / {t['mechanics']:.1f} / "
                     f"{t['motion']:.1f} | {p['fixed_point_iterations']} | "
                     f"{p['newton_iterations']} | {_gib(p['peak_rss_bytes'])} |")
    lines += ["", "Full runs (8 steps to 2.5 V, ``benchmarks/scale/scaling.py``):", "",
              "| level | membrane triangles | total (s) | peak RSS (GiB) |", "|---|---|---|---|"]
    lines += [f"| {r['level']} | {r['membrane_triangles']:,} | {r['wall_s']:.1f} | "
              f"{_gib(r['peak_rss_bytes'])} |" for r in full]
    lines += ["", f"Fitted: peak RSS = {_gib(fit['bytes_offset'])} GiB + "
              f"{fit['bytes_per_triangle'] / 2**20:.3f} MiB per membrane triangle; a first step "
              f"∝ N^{fit['time_exponent']:.2f}. At {_gib(MACHINE_BYTES)} GiB: "
              f"N ≈ {fit['limit_triangles']:,.0f} membrane triangles, a first step of "
              f"≈ {fit['limit_first_step_s'] / 60:.0f} min"
              + ("" if fit["limit_full_run_s"] is None else
                 f" and a full run of ≈ {fit['limit_full_run_s'] / 3600:.1f} h (the first step × "
                 f"{fit['full_over_first_step']:.1f}, the ratio at the largest full run)")
              + " — extrapolated beyond the probed sizes."]
    return lines


def main(argv=None) -> None:
    global RUNS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", nargs="+", default=list(LEVELS), help="membrane h in µm")
    parser.add_argument("--from-json", action="store_true", help="table from the stored runs")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--output", help=argparse.SUPPRESS)
    parser.add_argument("--quick", action="store_true",
                        help="the levels 1.0 and 0.7 µm (a smoke run)")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="write the runs, the page and the JSON into DIR")
    args = parser.parse_args(argv)
    if args.worker:
        worker(args.worker, Path(args.output))
        return
    from benchmarks.common import Outputs  # the driver only: the worker runs as a file

    out = Outputs(__file__, args.out)
    if args.quick:
        args.levels = list(QUICK_LEVELS)
    if not args.from_json:
        RUNS = out.data("memory_limit_runs")
    probes = sorted((run_level(level, args.from_json) for level in args.levels),
                    key=lambda p: p["membrane_triangles"])
    full = full_runs()
    fit = fits(probes, full)
    command = " ".join(["python -m benchmarks.scale.memory_limit", "--levels", *args.levels])
    text = ["# The single-machine limit (§5.3, first potential step)", "", " ".join(__doc__.split("\n\n")[1].split()), "",
            f"Machine: {os.cpu_count()} cores, 24 GiB. Produced by `{command}`.", "",
            *table(probes, full, fit)]
    out.page("memory_limit").write_text("\n".join(text) + "\n")
    out.data("memory_limit.json").write_text(json.dumps({"probes": probes, "fit": fit},
                                                       indent=1) + "\n")
    print("\n".join(text))


if __name__ == "__main__":
    main()
