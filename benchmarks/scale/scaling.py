"""Cost of the coupled experiment (§5.3) against the mesh size: where the time goes, per part.

Each level is the full experiment of ``rbc_ngs/data/electrodeform_default.toml`` (8 quadratic
steps to 2.5 V at 500 kHz, Aitken, δ = 1e-3) at a membrane mesh size: a resolution preset
(coarse, medium, paper, fine) or a number, the membrane h in µm with the `paper` preset's
far-field size and order (``0.18`` is ``--resolution paper --membrane-h 1.8e-7``). Every run is
a fresh process (its peak resident memory is its own). Per level: membrane triangles, electric
and shell dofs, the wall time of each part (``wall_times_s``: mesh, electric, mechanics, mesh
motion, transfer), Newton iterations and seconds per iteration, the shell's factorisations and
preconditioned CG iterations (:class:`rbc_ngs.mechanics.model.SparseLDLT`), the mesh motion's
extension operators built (one per rebase or remesh: :meth:`rbc_ngs.coupling.MeshMotion._assemble`)
with their seconds, its extension solves (:meth:`~rbc_ngs.coupling.MeshMotion.apply`, with the
quality check) with seconds per solve, the remeshes with their seconds, peak RSS, and the end
point (half-cell force, axial and transverse diameters at 2.5 V).

    .venv/bin/python -m benchmarks.scale.scaling [--levels coarse medium paper 0.18] [--repeat N]
        [--compare REVISION] [--from-json]

``--compare REVISION`` runs that commit's code (``git archive``) and this code level by level,
the pairs alternating their order (REVISION first in the first pair); the table then shows both,
the ratios of each part from `paper` to the finer levels, and the change of the end point. Runs
are stored in ``benchmarks/scale/scaling_runs/<code>_<level>_<k>.json``; the tables are printed and
written to ``docs/validation/results/scaling.md`` (and ``benchmarks/scale/scaling.json``).

``--quick``: the level `coarse`, two steps to 1 V (a smoke run); ``--out DIR``: the runs, the page
and the JSON there. The worker process imports nothing of the package ``benchmarks`` (it also runs
with the code of ``--compare``).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent  # the repository
RUNS = HERE / "scaling_runs"  # where the runs are stored: main sets it (--out)
#: the settings of --quick over the default configuration
QUICK = {"steps": 2, "voltage_max": 1.0}
PARTS = ("mesh", "electric", "mechanics", "motion", "transfer", "total")


# ---------------------------------------------------------------------------------------------
# the worker: one level in this process, instrumented
# ---------------------------------------------------------------------------------------------

def _timed(owner, name: str, record: dict):
    """Wrap ``owner.name`` so that its calls and seconds add up in ``record[name]``."""
    original = getattr(owner, name)
    record[name] = {"calls": 0, "seconds": 0.0}

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            record[name]["calls"] += 1
            record[name]["seconds"] += time.perf_counter() - start

    setattr(owner, name, wrapper)


def worker(level: str, path: Path, quick: bool = False) -> None:
    """Run one level with the code on ``sys.path`` and write its numbers to `path`."""
    from rbc_ngs import config, coupling
    from rbc_ngs.experiments import electrodeform
    from rbc_ngs.io import write_json
    from rbc_ngs.mechanics import model

    parts: dict = {}
    _timed(coupling.MeshMotion, "_assemble", parts)     # extension operator built, factorised
    _timed(coupling.MeshMotion, "apply", parts)         # extension solve + quality check
    _timed(coupling.MeshMotion, "quality", parts)
    _timed(coupling.MovingDomain, "remesh", parts)            # every remesh of a run goes through it
    _timed(model.ShellModel, "tangent", parts)          # element stiffness + scatter
    solves = {"factorising": {"calls": 0, "seconds": 0.0}, "krylov": {"calls": 0, "seconds": 0.0}}
    original = model.SparseLDLT.__call__

    def call(self, *args, **kwargs):
        solve = original(self, *args, **kwargs)

        def timed_solve(b):
            before, start = self.counts["factorisations"], time.perf_counter()
            try:
                return solve(b)
            finally:
                kind = "factorising" if self.counts["factorisations"] > before else "krylov"
                solves[kind]["calls"] += 1
                solves[kind]["seconds"] += time.perf_counter() - start
        return timed_solve

    model.SparseLDLT.__call__ = call
    flat = config.layered("electrodeform", file=ROOT / "rbc_ngs/data/electrodeform_default.toml")
    if level in electrodeform.RESOLUTIONS:
        flat["resolution"] = level
    else:
        flat.update(resolution="paper", membrane_h=float(level) * 1e-6)
    if quick:
        flat.update(QUICK)
    settings = config.make_settings("electrodeform", flat)
    start = time.perf_counter()
    result = electrodeform.simulate(settings)
    wall = time.perf_counter() - start
    data = result.to_dict()
    factorisation = result.problem.model._factorisation.counts
    write_json(path, {
        "level": level, "wall_s": wall, "result": data, "parts": parts, "shell_solves": solves,
        "shell_counts": dict(factorisation), "shell_dofs": 3 * data["mesh"]["membrane_vertices"]})


# ---------------------------------------------------------------------------------------------
# the driver
# ---------------------------------------------------------------------------------------------

def _checkout(revision: str) -> Path:
    """`revision`'s files (``git archive``) in a temporary folder."""
    import io
    import tarfile

    folder = Path(tempfile.mkdtemp(prefix=f"rbc_ngs_{revision}_"))
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision], check=True,
                             capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    return folder


def _launch(code: Path, level: str, path: Path, quick: bool = False) -> dict:
    print(f"running {path.stem} ...", flush=True)
    subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", level,
                    "--output", str(path)] + (["--quick"] if quick else []), check=True,
                   env=dict(os.environ, PYTHONPATH=str(code)), cwd=code)
    return json.loads(path.read_text())


def _warm_up(code: Path) -> None:
    """Compile (or load) the numba kernels of `code` before anything is timed."""
    subprocess.run([sys.executable, "-c", "from rbc_ngs.mechanics.model import compile_kernels; "
                    "compile_kernels()"], check=True, env=dict(os.environ, PYTHONPATH=str(code)),
                   cwd=code)


def _numbers(run: dict) -> dict:
    """The table's numbers of one run."""
    r, parts = run["result"], run["parts"]
    t, c, last = r["wall_times_s"], r["counts"], r["steps"][-1]
    newton = sum(s["newton_iterations"] for s in r["steps"])
    apply = parts["apply"]
    return {
        "triangles": r["mesh"]["membrane_triangles"], "electric_ndof": r["mesh"]["electric_ndof"],
        "shell_dofs": run["shell_dofs"], **{part: t[part] for part in PARTS},
        "newton": newton, "s_per_newton": t["mechanics"] / max(newton, 1),
        "tangent_s": parts["tangent"]["seconds"],
        "factorisations": run["shell_counts"]["factorisations"],
        "factorising_s": run["shell_solves"]["factorising"]["seconds"],
        "krylov_iterations": run["shell_counts"]["krylov_iterations"],
        "krylov_s": run["shell_solves"]["krylov"]["seconds"],
        "extensions": parts["_assemble"]["calls"], "extension_build_s": parts["_assemble"]["seconds"],
        "extension_solves": apply["calls"],
        "s_per_extension": (apply["seconds"] - parts["quality"]["seconds"]) / max(apply["calls"], 1),
        "quality_s": parts["quality"]["seconds"],
        "remeshes": c["remeshes"], "remesh_s": parts["remesh"]["seconds"],
        "peak_rss_GiB": r["peak_rss_bytes"] / 2**30,
        "force_pN": last["half_force_x_N"] * 1e12, "axial_um": last["axial_m"] * 1e6,
        "transverse_um": last["transverse_m"] * 1e6,
        "fixed_point_iterations": sum(s["fixed_point_iterations"] for s in r["steps"])}


COLUMNS = [  # (heading, key, format)
    ("level", "level", "{}"), ("code", "code", "{}"), ("membrane triangles", "triangles", "{:,}"),
    ("electric dofs", "electric_ndof", "{:,}"), ("shell dofs", "shell_dofs", "{:,}"),
    ("total (s)", "total", "{:.1f}"), ("mesh", "mesh", "{:.1f}"),
    ("electric", "electric", "{:.1f}"), ("mechanics", "mechanics", "{:.1f}"),
    ("motion", "motion", "{:.1f}"), ("transfer", "transfer", "{:.1f}"),
    ("fixed-point its", "fixed_point_iterations", "{}"), ("Newton its", "newton", "{}"),
    ("s / Newton it", "s_per_newton", "{:.3f}"), ("tangents (s)", "tangent_s", "{:.1f}"),
    ("shell factorisations (s)", ("factorisations", "factorising_s"), "{} ({:.1f})"),
    ("shell CG its (s)", ("krylov_iterations", "krylov_s"), "{} ({:.1f})"),
    ("extension operators (s)", ("extensions", "extension_build_s"), "{} ({:.1f})"),
    ("extension solves", "extension_solves", "{}"),
    ("s / extension solve", "s_per_extension", "{:.3f}"), ("quality checks (s)", "quality_s",
                                                             "{:.1f}"),
    ("remeshes (s)", ("remeshes", "remesh_s"), "{} ({:.1f})"),
    ("peak RSS (GiB)", "peak_rss_GiB", "{:.2f}"),
    ("F½ (pN)", "force_pN", "{:.2f}"), ("axial (µm)", "axial_um", "{:.3f}"),
    ("transverse (µm)", "transverse_um", "{:.3f}")]


def table(rows: list[dict]) -> list[str]:
    lines = ["| " + " | ".join(c[0] for c in COLUMNS) + " |", "|---" * len(COLUMNS) + "|"]
    for row in rows:
        cells = []
        for _, key, fmt in COLUMNS:
            keys = key if isinstance(key, tuple) else (key,)
            cells.append(fmt.format(*(row[k] for k in keys)))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def ratios(rows: list[dict], codes: list[str]) -> list[str]:
    """Each part's cost at a level over that at `paper`, per code (the first run of each)."""
    first = {}
    for row in rows:
        first.setdefault((row["code"], row["level"]), row)
    keys = ("triangles", "electric_ndof", "total", "electric", "mechanics", "motion", "transfer",
            "s_per_newton", "s_per_extension")
    lines = ["| code | level / paper | " + " | ".join(keys) + " |", "|---" * (len(keys) + 2) + "|"]
    for code in codes:
        base = first.get((code, "paper"))
        if base is None:
            continue
        for (c, level), row in first.items():
            if c != code or level == "paper":
                continue
            lines.append(f"| {code} | {level} | " + " | ".join(
                f"{row[k] / base[k]:.2f}" if base[k] else "—" for k in keys) + " |")
    return lines


def end_points(rows: list[dict], codes: list[str]) -> list[str]:
    """The end point of each level by each code against the first code's (relative change)."""
    first = {}
    for row in rows:
        first.setdefault((row["code"], row["level"]), row)
    lines = ["| level | " + " | ".join(f"{c}: F½ (pN) / axial / transverse (µm)" for c in codes)
             + " | relative change F½ / axial / transverse |", "|---" * (len(codes) + 2) + "|"]
    for level in dict.fromkeys(level for _, level in first):
        found = [first.get((c, level)) for c in codes]
        cells = ["—" if r is None else f"{r['force_pN']:.3f} / {r['axial_um']:.4f} / "
                 f"{r['transverse_um']:.4f}" for r in found]
        change = "—"
        if len(codes) > 1 and all(r is not None for r in found):
            change = " / ".join(f"{abs(found[-1][k] / found[0][k] - 1):.1e}"
                                for k in ("force_pN", "axial_um", "transverse_um"))
        lines.append(f"| {level} | " + " | ".join(cells) + f" | {change} |")
    return lines


def run_levels(levels, repeat: int, revision: str | None, from_json: bool,
               this_only=(), quick: bool = False) -> list[dict]:
    codes = [("this", ROOT)] if revision is None else [(revision, None), ("this", ROOT)]
    RUNS.mkdir(exist_ok=True)
    if not from_json:
        codes = [(name, _checkout(name) if code is None else code) for name, code in codes]
        for _, code in codes:
            _warm_up(code)
    rows = []
    for level in levels:
        for k in range(repeat):
            order = codes if k % 2 == 0 else codes[::-1]
            if level in this_only:
                order = [c for c in codes if c[0] == "this"]
            for name, code in order:
                path = RUNS / f"{name}_{level}_{k}.json"
                run = (json.loads(path.read_text()) if from_json
                       else _launch(code, level, path, quick))
                rows.append(dict(_numbers(run), level=level, code=name, k=k))
    rows.sort(key=lambda r: (levels.index(r["level"]), r["k"], [c[0] for c in codes].index(r["code"])))
    return rows


def main() -> None:
    global RUNS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", nargs="*", default=["coarse", "medium", "paper", "0.18"],
                        help="resolution presets, or membrane h in µm (paper's far field)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per level (and code)")
    parser.add_argument("--compare", metavar="REVISION", help="also run REVISION's code")
    parser.add_argument("--this-only", nargs="*", default=[],
                        help="levels (of --levels) run by this code alone (with --compare)")
    parser.add_argument("--from-json", action="store_true", help="tables from scaling_runs/")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--output", help=argparse.SUPPRESS)
    parser.add_argument("--quick", action="store_true",
                        help="the level coarse, two steps to 1 V (a smoke run)")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="write the runs, the page and the JSON into DIR")
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, Path(args.output), args.quick)
        return
    if args.repeat < 1:
        parser.error("--repeat must be ≥ 1")
    from benchmarks.common import Outputs  # the driver only (module docstring)

    out = Outputs(__file__, args.out)
    if args.quick:
        args.levels = ["coarse"]
    if not args.from_json:
        RUNS = out.data("scaling_runs")
    rows = run_levels(args.levels, args.repeat, args.compare, args.from_json, args.this_only,
                      args.quick)
    codes = list(dict.fromkeys(r["code"] for r in rows))
    command = " ".join(["python -m benchmarks.scale.scaling", "--levels", *args.levels, "--repeat",
                        str(args.repeat)] + (["--compare", args.compare] if args.compare else [])
                       + (["--this-only", *args.this_only] if args.this_only else [])
                       + (["--from-json"] if args.from_json else []))
    text = ["# Cost against the mesh size (§5.3 at 2.5 V)", "",
            " ".join(__doc__.split("\n\n")[1].split()), "",
            f"Machine: {os.cpu_count()} cores, shared with other jobs. Produced by `{command}`.", "",
            "## Per level", "", *table(rows), "",
            "## Ratios to `paper`", "", *ratios(rows, codes), "",
            "## End point", "", *end_points(rows, codes)]
    out.page("scaling").write_text("\n".join(text) + "\n")
    out.data("scaling.json").write_text(json.dumps(rows, indent=1) + "\n")
    print("\n".join(text))


if __name__ == "__main__":
    main()
