"""Electro-deformation benchmark (§5.3): cost of the coupled fixed point and electric refinement.

Table 1 — per resolution and acceleration, the full experiment (8 quadratic steps to 2.5 V):
electric ndof, mean wall time per electric solve, per mechanical (Newton) solve, per mesh update
and per traction transfer, total, fixed-point iterations (total and mean per step), the coupling
overhead (mesh update + transfer) / total, and the results (half-cell force, diameters).

Table 2 — the electric refinement study at the `paper` membrane resolution (the membrane
triangulation, hence the shell, is fixed): the whole coupled experiment with Aitken acceleration
for refined electric discretisations (order p, far-field mesh size), and the change of the 2.5 V
half-cell force and diameters against the finest one.

Table 3 (``--end-point``) — the §5.3 end point (2.5 V, Aitken) per resolution: before the
consistent load transfer (runs of commit b63133d, stored in ``electrodeform_runs/b63133d/``:
vertex-averaged traction integrated over the flat facets), with the consistent loads
∫ f_Γ λ_i dA on the curved membrane, and with the electrostatic tension of eq. (5) added.

Every run is stored as ``benchmarks/coupled/electrodeform_runs/<resolution>_<acceleration>_p<order>_h<far h µm>[_tension].json`` (the JSON of
``rbc-ngs electrodeform --json``); ``--from-json`` rebuilds the tables from those files. The tables
are printed and replace their sections of ``docs/validation/results/electrodeform.md`` (the other
sections kept; ``--default`` and ``--fidelity`` only print theirs, whose sections hold discussion written by hand).

    .venv/bin/python -m benchmarks.coupled.electrodeform [--resolutions coarse medium paper]
        [--accelerations none aitken anderson] [--refine] [--end-point] [--from-json]
        [--compare REVISION [--repeat N]] [--quick] [--out DIR]

``--quick``: the coupled table of one run (coarse, Aitken, two steps to 1 V), a smoke run.

``--compare b63133d`` runs that commit's code (``git archive``) and this code side by side and
writes its section ``## Against b63133d`` of ``docs/validation/results/speed.md``.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from benchmarks.common import ROOT, Outputs, add_output_options, write_results_section
from rbc_ngs import coupling
from rbc_ngs.experiments.electrodeform import RESOLUTIONS, Settings, simulate
from rbc_ngs.io import write_json
from rbc_ngs.mechanics.newton import ConvergenceError

HERE = Path(__file__).resolve().parent
RUNS = HERE / "electrodeform_runs"  # where the runs go: main sets it (--out)
PAGE = "electrodeform"
#: the settings of the --quick run (over the coupled table's)
QUICK = {"steps": 2, "voltage_max": 1.0}
HEAD = ["# Electro-deformation (paper §5.3): cost, fixed-point iterations, electric refinement", "",
        "Produced by `benchmarks/coupled/electrodeform.py`; 8 quadratic potential steps to 2.5 V at 500 kHz, "
        "δ = 1e-3, Table 1 and Table 3 parameters. Overhead = (mesh update + traction transfer) / "
        "total."]
# electric discretisations of the refinement study: (order p, far-field mesh size in m)
REFINEMENTS = [(2, 2.5e-6), (2, 1.5e-6), (3, 2.5e-6), (3, 1.5e-6)]


COMPUTED = set()  # names of the runs computed by this invocation
FAILURES = (coupling.FixedPointError, coupling.MeshQualityError, ConvergenceError)


def run(settings: Settings, from_json: bool, suffix: str = "") -> dict:
    """The result of `settings`, computed once per set of inputs (cached in RUNS; `suffix` tells
    runs of other chamber meshes apart)."""
    mesh = settings.mesh
    name = (f"{settings.resolution}_{settings.acceleration}_p{mesh['order']}_"
            f"h{mesh['far_h'] * 1e6:g}{suffix}")
    path = RUNS / f"{name}.json"
    if from_json and not path.exists():
        return {"failed": "not run"}
    if not (from_json or name in COMPUTED):
        print(f"running {name} ...", flush=True)
        try:
            write_json(path, simulate(settings).to_dict())
        except FAILURES as error:  # a run that stops short is a result too (end-point table)
            write_json(path, {"failed": f"failed: {type(error).__name__}: {error}"})
        COMPUTED.add(name)
    return json.loads(path.read_text())


def coupled_table(results: dict) -> list[str]:
    lines = ["| resolution | acceleration | membrane triangles | electric ndof | electric solve (s) | "
             "mechanical solve (s) | mesh update (s) | transfer (s) | total (s) | fixed-point "
             "iterations | per step | overhead | F½ at Ψmax (pN) | axial / transverse / polar (µm) "
             "| area / volume change |",
             "|---" * 15 + "|"]
    for (resolution, acceleration), r in results.items():
        if "failed" in r:  # or not run (--from-json)
            lines.append(f"| {resolution} | {acceleration} | {r['failed']} |" + " |" * 12)
            continue
        t, c, last = r["wall_times_s"], r["counts"], r["steps"][-1]
        iterations = sum(s["fixed_point_iterations"] for s in r["steps"])
        lines.append(
            f"| {resolution} | {acceleration} | {r['mesh']['membrane_triangles']:,} | "
            f"{last['electric_ndof']:,} | {t['electric'] / c['electric_solves']:.2f} | "
            f"{t['mechanics'] / max(c['mechanical_solves'], 1):.2f} | "
            f"{t['motion'] / c['mesh_updates']:.2f} | {t['transfer'] / c['mesh_updates']:.2f} | "
            f"{t['total']:.0f} | {iterations} | {r['average_fixed_point_iterations']:.2f} | "
            f"{100 * r['coupling_overhead']:.1f} % | {last['half_force_x_N'] * 1e12:.1f} | "
            f"{last['axial_m'] * 1e6:.3f} / {last['transverse_m'] * 1e6:.3f} / "
            f"{last['polar_m'] * 1e6:.3f} | {100 * r['area_change']:+.2f} % / "
            f"{100 * r['volume_change']:+.3f} % |")
    return lines


def refinement_table(results: dict) -> list[str]:
    finest = results[REFINEMENTS[-1]]["steps"][-1]
    lines = ["| p | far-field h (µm) | electric ndof | F½ at 2.5 V (pN) | change vs finest | axial "
             "/ transverse / polar (µm) | fixed-point iterations per step | total (s) |",
             "|---" * 8 + "|"]
    for (order, far_h), r in results.items():
        last = r["steps"][-1]
        lines.append(
            f"| {order} | {far_h * 1e6:g} | {last['electric_ndof']:,} | "
            f"{last['half_force_x_N'] * 1e12:.2f} | "
            f"{100 * (last['half_force_x_N'] / finest['half_force_x_N'] - 1):+.2f} % | "
            f"{last['axial_m'] * 1e6:.3f} / {last['transverse_m'] * 1e6:.3f} / "
            f"{last['polar_m'] * 1e6:.3f} | {r['average_fixed_point_iterations']:.2f} | "
            f"{r['wall_times_s']['total']:.0f} |")
    return lines


BEFORE = RUNS / "b63133d"  # the runs of commit b63133d (loads from vertex-averaged tractions)


def _end_state(r: dict) -> list[str]:
    """Table cells of a run's last step: F½, applied F½ (pN), diameters (µm), area and volume
    change, and the extent along the cell's axis z max / z min (µm)."""
    last = r["steps"][-1]
    applied, z = last.get("applied_half_force_x_N"), last.get("polar_extent_m")
    return [f"{last['half_force_x_N'] * 1e12:.2f}",
            "—" if applied is None else f"{applied * 1e12:.2f}",
            f"{last['axial_m'] * 1e6:.3f} / {last['transverse_m'] * 1e6:.3f} / "
            f"{last['polar_m'] * 1e6:.3f}",
            f"{100 * last['area_change']:+.3f} %", f"{100 * last['volume_change']:+.4f} %",
            f"{z[1] * 1e6:+.4f} / {z[0] * 1e6:+.4f}" if z else "—"]


def _end_rows(res: str, rows, cells) -> list[str]:
    """Table rows `| res | label | cells(r) |` of (label, run) pairs; a run that failed (or is
    None: not run) gets its message in the first cell."""
    lines = []
    for label, r in rows:
        if r is None or "failed" in r:
            lines.append(f"| {res} | {label} | {'not run' if r is None else r['failed'][:160]} |")
        else:
            lines.append(f"| {res} | {label} | {' | '.join(cells(r))} |")
    return lines


def end_point_table(resolutions, from_json: bool) -> list[str]:
    """The 2.5 V end point before → after the consistent loads → with the tension of eq. (5)."""
    lines = ["| resolution | loads | F½ (pN) | applied F½ (pN) | axial / transverse / polar (µm) "
             "| area change | volume change | fixed-point iterations per step | total (s) |",
             "|---" * 9 + "|"]
    for res in resolutions:
        mesh = Settings(resolution=res).mesh
        before = BEFORE / f"{res}_aitken_p{mesh['order']}_h{mesh['far_h'] * 1e6:g}.json"
        rows = [("before (b63133d)", json.loads(before.read_text()))] if before.exists() else []
        rows += [("consistent", run(Settings(resolution=res, acceleration="aitken",
                                             chamber_mesh="netgen"), from_json, "_loads")),
                 ("consistent + tension (5)",
                  run(Settings(resolution=res, acceleration="aitken", chamber_mesh="netgen",
                               electrostatic_tension=True), from_json, "_loads_tension"))]
        lines += _end_rows(res, rows, lambda r: [*_end_state(r)[:5],
                                                  f"{r['average_fixed_point_iterations']:.2f}",
                                                  f"{r['wall_times_s']['total']:.0f}"])
    return lines


def default_table(resolutions, from_json: bool) -> list[str]:
    """The 2.5 V end point (Aitken) of the default model against commit b63133d.

    before: the stored runs of b63133d (netgen chamber mesh, loads from vertex-averaged tractions
    on the flat facets, straight elements after a remesh); after: the default of this code
    (mirror-symmetric chamber mesh, consistent loads ∫ f λ_i dA, membrane kept curved through
    motion and remesh; electrostatic tension off, as in the paper).
    """
    lines = ["| resolution | code | F½ (pN) | applied F½ (pN) | axial / transverse / polar (µm) | "
             "area change | volume change | z max / z min (µm) | fixed-point its per step | "
             "remeshes |", "|---" * 10 + "|"]
    for res in resolutions:
        mesh = Settings(resolution=res).mesh
        name = f"{res}_aitken_p{mesh['order']}_h{mesh['far_h'] * 1e6:g}.json"
        before = BEFORE / name
        rows = [("b63133d", json.loads(before.read_text()) if before.exists() else None),
                ("default", run(Settings(resolution=res, acceleration="aitken"), from_json))]
        lines += _end_rows(res, rows, lambda r: [*_end_state(r),
                                                  f"{r['average_fixed_point_iterations']:.2f}",
                                                  str(r["counts"].get("remeshes", 0))])
    return lines


def fidelity_table(resolutions, from_json: bool) -> list[str]:
    """The 2.5 V end point (Aitken) before → after the curved remesh and the mirrored chamber.

    before: the stored runs ``<resolution>_aitken_p2_h<h>.json`` of the code at commit b63133d
    (netgen chamber mesh, straight elements after a remesh); after: this code on the netgen
    chamber mesh (membrane kept curved through the remesh) and on the mirrored one (the default).
    z max / z min: the extent of the membrane along the cell's axis at 2.5 V (mid-plane
    symmetry: z min = −z max).
    """
    lines = ["| resolution | code / chamber mesh | remeshes | F½ (pN) | axial / transverse / polar "
             "(µm) | area change | volume change | z max / z min (µm) | fixed-point its | "
             "total (s) |", "|---" * 10 + "|"]
    for res in resolutions:
        old = BEFORE / f"{res}_aitken_p2_h{RESOLUTIONS[res]['far_h'] * 1e6:g}.json"
        rows = [("b63133d / netgen", json.loads(old.read_text()) if old.exists() else None)]
        for chamber in ("netgen", "mirrored"):
            try:
                rows.append((f"this / {chamber}", run(Settings(resolution=res,
                                                               acceleration="aitken",
                                                               chamber_mesh=chamber),
                                                      from_json, f"_{chamber}")))
            except FileNotFoundError:  # --from-json: not run (yet)
                continue
        for label, r in rows:
            if r is None or "failed" in r:
                continue
            last = r["steps"][-1]
            z = last.get("polar_extent_m")
            lines.append(
                f"| {res} | {label} | {r['counts'].get('remeshes', 0)} | "
                f"{last['half_force_x_N'] * 1e12:.1f} | {last['axial_m'] * 1e6:.3f} / "
                f"{last['transverse_m'] * 1e6:.3f} / {last['polar_m'] * 1e6:.3f} | "
                f"{100 * r['area_change']:+.3f} % | {100 * r['volume_change']:+.3f} % | "
                + (f"{z[1] * 1e6:+.4f} / {z[0] * 1e6:+.4f} | " if z else "— | ")
                + f"{sum(s['fixed_point_iterations'] for s in r['steps'])} | "
                f"{r['wall_times_s']['total']:.0f} |")
    return lines


def compare(revision: str, resolutions, repeat: int, pause: float) -> list[str]:
    """This code against `revision` (extracted with ``git archive``), run one after the other in
    fresh processes of the same interpreter (``rbc-ngs electrodeform --resolution R
    --acceleration aitken --json``), plus this code at δ = 1e-5 as the reference answer. The
    machine slows down under sustained load (successive runs of the same code take longer), so
    every run starts after `pause` seconds of idle, and the pairs alternate their
    order (`revision` first in the first pair, this code first in the second, ...); the last
    ratio is that of the summed totals. The runs are stored in ``electrodeform_runs/compare/``."""
    import subprocess
    import sys
    import tarfile
    import tempfile

    store = RUNS / "compare"
    store.mkdir(parents=True, exist_ok=True)
    root = ROOT
    old = Path(tempfile.mkdtemp(prefix=f"rbc_ngs_{revision}_"))
    archive = subprocess.run(["git", "-C", str(root), "archive", revision], check=True,
                             capture_output=True).stdout
    with tarfile.open(fileobj=__import__("io").BytesIO(archive)) as tar:
        tar.extractall(old, filter="data")

    warm_up = ("import numpy as np; from rbc_ngs.geometry import cell_surface; "
               "from rbc_ngs.mechanics import ShellModel; s = cell_surface(maxh=1e-6); "
               "m = ShellModel(s.vertices, s.triangles); u = np.zeros_like(s.vertices); "
               "m.energy(u); m.internal_force(u); m.tangent(u)")
    for code in (old, root):  # compile (or load) the numba kernels before anything is timed
        subprocess.run([sys.executable, "-c", warm_up], check=True,
                       env=dict(os.environ, PYTHONPATH=str(code)), cwd=code)

    def launch(code: Path, resolution: str, label: str, *extra) -> dict:
        path = store / f"{resolution}_{label}.json"
        time.sleep(pause)
        print(f"running {label} at {resolution} ...", flush=True)
        subprocess.run([sys.executable, "-c", "import sys; from rbc_ngs.cli import main; "
                        "sys.exit(main(sys.argv[1:]))", "electrodeform", "--resolution",
                        resolution, "--acceleration", "aitken", "--json", str(path), *extra],
                       check=True, env=dict(os.environ, PYTHONPATH=str(code)), cwd=code)
        return json.loads(path.read_text())

    def per_call(r: dict) -> dict:
        t, c = r["wall_times_s"], r["counts"]
        return {"electric": t["electric"] / c["electric_solves"],
                "mechanics": t["mechanics"] / c["mechanical_solves"],
                "motion": t["motion"] / c["mesh_updates"],
                "newton": sum(s["newton_iterations"] for s in r["steps"])}

    lines = ["| resolution | code | electric solve (s) × calls | mechanical solve (s) × calls "
             "(Newton iterations) | mesh update (s) × calls | remeshes | total (s) | F½ (pN) | "
             "axial / transverse / polar (µm) |", "|---" * 9 + "|"]
    for res in resolutions:
        sums = {revision: 0.0, "this": 0.0}
        for k in range(repeat):
            order = [(revision, old), ("this", root)][::1 if k % 2 == 0 else -1]
            runs = {label: launch(code, res, f"{label}_{k}") for label, code in order}
            runs = {label: runs[label] for label in (revision, "this")}  # table order
            for label in sums:
                sums[label] += runs[label]["wall_times_s"]["total"]
            if k == 0:
                runs["this, δ = 1e-5"] = launch(root, res, "this_tol1e-5", "--tolerance", "1e-5")
            for label, r in runs.items():
                c, p, last = r["counts"], per_call(r), r["steps"][-1]
                # a revision before the signed outputs reported the force's norm as half_force_N
                force = last.get("half_force_x_N", last.get("half_force_N"))
                lines.append(
                    f"| {res} | {label} | {p['electric']:.2f} × {c['electric_solves']} | "
                    f"{p['mechanics']:.2f} × {c['mechanical_solves']} ({p['newton']}) | "
                    f"{p['motion']:.2f} × {c['mesh_updates']} | {c['remeshes']} | "
                    f"{r['wall_times_s']['total']:.1f} | {force * 1e12:.2f} | "
                    f"{last['axial_m'] * 1e6:.3f} / {last['transverse_m'] * 1e6:.3f} / "
                    f"{last['polar_m'] * 1e6:.3f} |")
            new, before = runs["this"], runs[revision]
            first = order[0][0]
            lines.append(f"| {res} | ratio {revision} / this ({first} ran first) | | | | | "
                         f"**{before['wall_times_s']['total'] / new['wall_times_s']['total']:.2f}** "
                         "| | |")
            if k == 0:
                ref, last = runs["this, δ = 1e-5"]["steps"][-1], new["steps"][-1]
                change = [abs(last[key] / ref[key] - 1) for key in
                          ("half_force_x_N", "axial_m", "transverse_m", "polar_m")]
                lines.append(f"| {res} | this vs δ = 1e-5 | | | | | | "
                             f"{100 * change[0]:.3f} % | " + " / ".join(
                                 f"{100 * c:.3f} %" for c in change[1:]) + " |")
        if repeat > 1:
            lines.append(f"| {res} | ratio of the summed totals, {repeat} pairs | | | | | "
                         f"**{sums[revision] / sums['this']:.2f}** | | |")
    return lines


def page_sections(args) -> list[list[str]]:
    """The sections of the results page electrodeform.md that this run writes: the end point
    (``--end-point``), else the coupled table and with ``--refine`` the refinement table."""
    if args.end_point:
        return [["## §5.3 end point (2.5 V, Aitken): load transfer and electrostatic tension", "",
                 *end_point_table(args.resolutions, args.from_json), "",
                 "Produced by `benchmarks/coupled/electrodeform.py --end-point --resolutions "
                 f"{' '.join(args.resolutions)}`."]]
    extra = QUICK if args.quick else {}
    coupled = {(res, acc): run(Settings(resolution=res, acceleration=acc, **extra), args.from_json)
               for res in args.resolutions for acc in args.accelerations}
    sections = [["## Coupled experiment per resolution and acceleration", "",
                 f"Machine: {os.cpu_count()} cores.", "", *coupled_table(coupled)]]
    if args.refine:
        refined = {(p, h): run(Settings(resolution="paper", acceleration="aitken", order=p,
                                        far_h=h), args.from_json)
                   for p, h in REFINEMENTS}
        sections.append(["## Electric refinement at the paper's membrane resolution (Aitken)", "",
                         *refinement_table(refined)])
    return sections


def main(argv=None) -> None:
    global RUNS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolutions", nargs="*", default=list(RESOLUTIONS))
    parser.add_argument("--accelerations", nargs="*", default=["none", "aitken", "anderson"])
    parser.add_argument("--refine", action="store_true",
                        help="also run the electric refinement study at paper resolution")
    parser.add_argument("--end-point", action="store_true",
                        help="only the §5.3 end point before → after the consistent loads → with "
                             "the electrostatic tension (Aitken, --resolutions)")
    parser.add_argument("--fidelity", action="store_true",
                        help="only the before → after table of the 2.5 V end point (Aitken)")
    parser.add_argument("--default", action="store_true",
                        help="only the 2.5 V end point of the default model against b63133d")
    parser.add_argument("--from-json", action="store_true",
                        help="rebuild the tables from benchmarks/coupled/electrodeform_runs/")
    parser.add_argument("--compare", metavar="REVISION",
                        help="only this code against REVISION (e.g. b63133d) side by side, and "
                             "at δ = 1e-5; the table goes to the results page speed.md")
    parser.add_argument("--repeat", type=int, default=1,
                        help="--compare: run the pair this many times (noisy machines)")
    parser.add_argument("--pause", type=float, default=60.0,
                        help="--compare: seconds of idle before each run (default 60)")
    add_output_options(parser, "the coupled table of one run: coarse, Aitken, 2 steps to 1 V")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.pause < 0:
        parser.error("--repeat must be ≥ 1 and --pause ≥ 0")
    if args.quick:
        args.resolutions, args.accelerations, args.refine = ["coarse"], ["aitken"], False
    out = Outputs(__file__, args.out)
    RUNS = out.data("electrodeform_runs")
    RUNS.mkdir(exist_ok=True)
    if args.compare:
        text = [f"## Against {args.compare}", "",
                " ".join(compare.__doc__.split()), f"Machine: {os.cpu_count()} cores.", "",
                *compare(args.compare, args.resolutions, args.repeat, args.pause), "",
                f"Produced by `benchmarks/coupled/electrodeform.py --compare {args.compare} "
                f"--resolutions {' '.join(args.resolutions)} --repeat {args.repeat} "
                f"--pause {args.pause:g}`."]
        write_results_section(out.page("speed"), text,
                              ["# The coupled experiment against earlier revisions: cost at the "
                               "same answer"])
        print("\n".join(text))
        return
    if args.default:
        print("\n".join(["## The 2.5 V end point of the default model against b63133d", "",
                         " ".join(default_table.__doc__.split("\n\n")[1].split()), "",
                         *default_table(args.resolutions, args.from_json)]))
        return
    if args.fidelity:
        text = ["## The 2.5 V end point before → after (curved remesh, mirrored chamber mesh)",
                "", fidelity_table.__doc__.split("\n\n")[1].strip(), "",
                *fidelity_table(args.resolutions, args.from_json)]
        print("\n".join(text))
        return
    for section in page_sections(args):  # the page's other sections (several by hand) are kept
        write_results_section(out.page(PAGE), section, HEAD)
        print("\n".join(section))


if __name__ == "__main__":
    main()
