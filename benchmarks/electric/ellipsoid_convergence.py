"""Convergence of the electric module on the coated ellipsoid of §5.1 (Appendix B).

h-refinement (uniform refinement of one mesh: an exact h-family), p-refinement on a fixed mesh,
netgen's curvature-based refinement at p = 4 (the `--resolution` presets), the effect of the
finite box with the paper's face conditions, and the full model. Every row is the one-eighth
model with the exact potential on the outer faces unless marked; the solver is CG with the
two-level additive Schwarz preconditioner, so that iterations are comparable. Each row reports
both tractions: E_n from eq. (36) and from the direct −∇Ψ·n (§4.1), and three potential errors:
over the whole domain (the paper's metric, dominated by the far field), over the near field
(cell and medium with Σ (x_i/(2a_i))² < 1) and of the transmembrane potential [Ψ] over Γ.

Prints a Markdown table (also its section of docs/validation/results/ellipsoid.md) and saves a log-log
plot to results/ellipsoid_convergence.png.
Usage: python -m benchmarks.electric.ellipsoid_convergence [--small] [--moved] [--quick] [--out DIR]
(--small: the rows up to ~70k dofs; --quick: three small rows, a smoke run)
``--moved``: only the table of direct, moved and moved + remeshed meshes at coarse and medium, the
traction errors and their ratios to the direct mesh (replaces that section of the results page).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, Outputs, add_output_options, write_results_section
from rbc_ngs.experiments.ellipsoid import PAPER_SEMI_AXES, RESOLUTIONS, Settings, simulate

# the paper's COMSOL meshes (§5.1), quadratic Lagrange elements: nodal points = dofs
PAPER = [("paper, COMSOL coarse", 7_089, 7.1e-3, 6.7e-2),
         ("paper, COMSOL fine", 510_051, 4.5e-4, 2.1e-2)]

RUNS = [  # (series, fields of rbc_ngs.experiments.ellipsoid.Settings over BASE)
    *[("h, p = 2", dict(order=2, refinements=r)) for r in range(3)],
    *[("h, p = 3", dict(order=3, refinements=r)) for r in range(2)],
    *[("p", dict(order=p)) for p in (2, 3, 4, 5)],
    *[("curvature, p = 4", dict(order=4, curvature_safety=c)) for c in (3.0, 4.0, 5.0, 6.0)],
    *[(f"preset {name}", dict(RESOLUTIONS[name])) for name in ("coarse", "medium", "fine")],
    ("faces, box 80", dict(order=4, curvature_safety=5.0, bc="faces")),
    ("faces, box 160", dict(order=4, curvature_safety=5.0, bc="faces", box_factor=160.0)),
    ("full model", dict(order=2, symmetric=False)),
]
BASE = dict(membrane_h=0.5e-6, curvature_safety=2.0, bc="exact", solver="cg")
QUICK = {"h, p = 2": 1, "h, p = 3": 1, "p": 4, "curvature, p = 4": 3.0}  # largest row kept
# the smoke run (--quick): an h-series of two and a preset on a coarser membrane
SMOKE = [("h, p = 2", dict(order=2, refinements=r, membrane_h=1.0e-6)) for r in range(2)] + [
    ("preset coarse", dict(RESOLUTIONS["coarse"]))]


def _quick(series, kwargs) -> bool:
    """The coarse/medium rows (≤ ~70k dofs): for a shared machine."""
    if series.startswith("faces") or series == "preset fine":
        return False
    key = {"h, p = 2": "refinements", "h, p = 3": "refinements", "p": "order",
           "curvature, p = 4": "curvature_safety"}.get(series)
    return key is None or kwargs.get(key, 0) <= QUICK[series]


def run_all(quick: bool = False, smoke: bool = False):
    rows = []
    for series, kwargs in SMOKE if smoke else RUNS:
        if quick and not _quick(series, kwargs):
            continue
        t0 = time.perf_counter()
        result = simulate(Settings(**{**BASE, **kwargs})).to_dict()
        result["series"], result["total_s"] = series, time.perf_counter() - t0
        rows.append(result)
        print(f"  {series}: {result['ndof']} dofs, {result['total_s']:.1f} s", file=sys.stderr,
              flush=True)
    return rows


def table(rows) -> str:
    head = ("| series | p | refinements | curvaturesafety | bc | box | ndof | CG its | solve s | "
            "total s | error Ψ (domain, paper's) | error Ψ near | error [Ψ] | error f_Γ (36) | "
            "error f_Γ direct | half force pN | force error |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        i, m = r["inputs"], r["mesh"]
        lines.append(
            f"| {r['series']} | {m['order']} | {i['refinements']} | {m['curvature_safety']:g} | "
            f"{i['bc']}{'' if i['symmetric'] else ', full'} | {i['box_factor']:g} | "
            f"{r['ndof']:,} | "
            f"{r['iterations']} | {r['wall_times_s']['solve']:.1f} | {r['total_s']:.1f} | "
            f"{r['error_potential_l2']:.2e} | {r['error_potential_near_l2']:.2e} | "
            f"{r['error_jump_l2']:.2e} | {r['error_traction_l2']:.2e} | "
            f"{r['error_traction_l2_direct_En']:.2e} | {r['half_force_x_N'] * 1e12:.3f} | "
            f"{r['half_force_relative_error']:+.1e} |")
    for name, ndof, e_psi, e_f in PAPER:
        lines.append(f"| {name} | 2 | | | faces | 80 | {ndof:,} | | | | {e_psi:.1e} | | | "
                     f"{e_f:.1e} | | 231 (COMSOL) | |")
    return "\n".join(lines)


def rates(rows) -> str:
    """Least-squares slopes of log(error) against log h, h ∝ 2^(−refinements), per h-series."""
    out = []
    for series in ("h, p = 2", "h, p = 3"):
        sel = [r for r in rows if r["series"] == series]
        if len(sel) < 2:
            continue
        h = 0.5 ** np.array([r["inputs"]["refinements"] for r in sel], dtype=float)
        fit = {key: np.polyfit(np.log(h), np.log([r[key] for r in sel]), 1)[0]
               for key in ("error_potential_l2", "error_potential_near_l2", "error_jump_l2",
                           "error_traction_l2", "error_traction_l2_direct_En")}
        its, ndof = [r["iterations"] for r in sel], [r["ndof"] for r in sel]
        growth = ", ".join(f"{b / a:.2f}× for {n2 / n1:.1f}× ndof"
                           for a, b, n1, n2 in zip(its, its[1:], ndof, ndof[1:]))
        out.append(f"- {series}: error Ψ ~ h^{fit['error_potential_l2']:.2f} (near field "
                   f"h^{fit['error_potential_near_l2']:.2f}, [Ψ] h^{fit['error_jump_l2']:.2f}), "
                   f"f_Γ (36) ~ "
                   f"h^{fit['error_traction_l2']:.2f}, f_Γ direct ~ "
                   f"h^{fit['error_traction_l2_direct_En']:.2f}; CG iterations {its} "
                   f"(growth {growth})")
    return "\n".join(out)


def notes(rows) -> str:
    """What the table shows, with the numbers taken from it."""
    by = {r["series"]: r for r in rows}
    ratio = np.median([r["error_traction_l2_direct_En"] / r["error_traction_l2"] for r in rows])
    near = np.median([r["error_potential_near_l2"] / r["error_potential_l2"] for r in rows])
    jump = np.median([r["error_jump_l2"] / r["error_potential_l2"] for r in rows])
    lines = [
        f"- §4.1: E_n from eq. (36) gives a traction error {ratio:.1f}× smaller (median over the "
        "rows) than the direct −∇Ψ·n, at the same convergence rate.",
        f"- The domain-wide potential error (the paper's metric) is dominated by the far field: "
        f"the near-field error is {near:.0f}× and the error of the transmembrane potential [Ψ] "
        f"{jump:.0f}× larger (medians over the rows).",
    ]
    if "faces, box 80" not in by:
        return "\n".join(lines)
    f80, f160 = by["faces, box 80"], by["faces, box 160"]
    return "\n".join(lines + [
        f"- The paper's face conditions (finite box) add an error of their own: with box factor 80 "
        f"the potential error is {f80['error_potential_l2']:.1e} and the force error "
        f"{f80['half_force_relative_error']:+.1e} whatever the mesh; doubling the box divides "
        f"them by {f80['error_potential_l2'] / f160['error_potential_l2']:.1f} and "
        f"{f80['half_force_relative_error'] / f160['half_force_relative_error']:.1f} "
        "(∝ 1/volume: the cell's dipole against the box). `--bc exact` isolates the "
        "discretisation error.",
        f"- Preset fine (p = 4, curvaturesafety 5): traction error "
        f"{by['preset fine']['error_traction_l2']:.1e}, potential error "
        f"{by['preset fine']['error_potential_l2']:.1e}, force error "
        f"{by['preset fine']['half_force_relative_error']:+.1e}, in "
        f"{by['preset fine']['total_s']:.0f} s (mesh + solve + post).",
    ])


def plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for series, marker in (("h, p = 2", "o"), ("h, p = 3", "s"), ("p", "^"),
                           ("curvature, p = 4", "D")):
        sel = [r for r in rows if r["series"] == series]
        n = [r["ndof"] for r in sel]
        line, = ax.loglog(n, [r["error_traction_l2"] for r in sel], marker + "-",
                          label=f"f_Γ, {series}")
        ax.loglog(n, [r["error_traction_l2_direct_En"] for r in sel], marker + ":",
                  color=line.get_color(), alpha=0.6)
        ax.loglog(n, [r["error_potential_l2"] for r in sel], marker + "--",
                  color=line.get_color(), alpha=0.6)
    for name, ndof, e_psi, e_f in PAPER:
        ax.loglog([ndof], [e_f], "k*", ms=10)
        ax.loglog([ndof], [e_psi], "kx", ms=8)
    ax.set_xlabel("ndof")
    ax.set_ylabel("relative L² error")
    ax.set_title("coated ellipsoid: f_Γ (36) solid, direct E_n dotted, Ψ dashed; paper ★ ×")
    ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")


# the coupled experiment's mesh motion checked against Appendix B: each target ellipsoid meshed
# directly, and meshed with other semi-axes (10-20 % off) and moved onto it (then remeshed). The
# first pair is issue 17's; the next four were fixed before any of them was measured (held out
# for the projection of the moved membrane), the last two before the meshes sized for the
# target were measured on them (held out for that sizing, developed on the second pair).
MOVED_CASES = [  # (target semi-axes, meshed semi-axes), m
    ((5.0e-6, 3.0e-6, 2.0e-6), (4.4e-6, 3.3e-6, 2.3e-6)),
    ((6.0e-6, 2.5e-6, 1.5e-6), (5.4e-6, 2.8e-6, 1.7e-6)),
    ((4.0e-6, 3.5e-6, 2.5e-6), (4.6e-6, 3.2e-6, 2.2e-6)),
    (PAPER_SEMI_AXES, (6.0e-6, 2.55e-6, 1.35e-6)),
    (PAPER_SEMI_AXES, (8.0e-6, 2.1e-6, 1.05e-6)),
    ((5.5e-6, 2.2e-6, 1.3e-6), (4.8e-6, 2.5e-6, 1.5e-6)),
    ((4.5e-6, 3.0e-6, 1.8e-6), (4.0e-6, 3.3e-6, 2.0e-6)),
]
MOVED_BASE = dict(field=1e5, frequency=2e6, bc="exact")
MOVED_SECTION = "## Moved and remeshed meshes (mesh motion of the coupling)"
PAGE = "ellipsoid"  # its other sections kept
HEAD = ["# Coated ellipsoid (§5.1): convergence, iterations, timings"]
MOVED_MESHES = {  # label: (remesh, size_for_target)
    "moved": (False, True), "moved + remeshed": (True, True),
    "moved, not sized": (False, False), "moved + remeshed, not sized": (True, False)}


def _um(axes) -> str:
    return " × ".join(f"{a * 1e6:g}" for a in axes)


def moved_rows(resolutions=("coarse", "medium")) -> list:
    """One row per (resolution, target, mesh): the errors of the directly meshed target and of
    each of :data:`MOVED_MESHES` (moved, moved + remeshed; the meshed ellipsoid sized for the
    target or not)."""
    rows = []
    for resolution in resolutions:
        directs = {}
        for target, meshed in MOVED_CASES:
            base = dict(MOVED_BASE, semi_axes=target, resolution=resolution)
            if target not in directs:
                directs[target] = simulate(Settings(**base)).to_dict()
                rows.append(dict(resolution=resolution, target=target, mesh="direct",
                                 meshed=target, r=directs[target], direct=directs[target]))
            for label, (remesh, sized) in MOVED_MESHES.items():
                r = simulate(Settings(**base, moved_from=meshed, remesh=remesh,
                                      size_for_target=sized)).to_dict()
                rows.append(dict(resolution=resolution, target=target, mesh=label, meshed=meshed,
                                 r=r, direct=directs[target]))
            print(f"  {resolution} {_um(target)} from {_um(meshed)} done", file=sys.stderr,
                  flush=True)
    return rows


def moved_table(rows) -> str:
    head = ("| resolution | target (µm) | mesh | meshed semi-axes (µm) | curvature safety | "
            "quality | ndof | error f_Γ (36) | ratio to direct | error [Ψ] | error Ψ near | "
            "force error |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for row in rows:
        r, direct = row["r"], row["direct"]
        quality = "—" if r["mesh_quality"] is None else f"{r['mesh_quality']:.3f}"
        lines.append(
            f"| {row['resolution']} | {_um(row['target'])} | {row['mesh']} | {_um(row['meshed'])} "
            f"| {r['mesh']['curvature_safety']:.3g} | {quality} | {r['ndof']:,} | {r['error_traction_l2']:.3e} | "
            f"{r['error_traction_l2'] / direct['error_traction_l2']:.2f} | "
            f"{r['error_jump_l2']:.3e} | {r['error_potential_near_l2']:.3e} | "
            f"{r['half_force_relative_error']:+.2e} |")
    return "\n".join(lines)


def moved_summary(rows) -> str:
    """The largest ratio to the direct mesh, per resolution and kind of mesh."""
    out = []
    for resolution in dict.fromkeys(row["resolution"] for row in rows):
        for mesh in MOVED_MESHES:
            ratios = [row["r"]["error_traction_l2"] / row["direct"]["error_traction_l2"]
                      for row in rows if row["resolution"] == resolution and row["mesh"] == mesh]
            out.append(f"- {resolution}, {mesh}: traction error {min(ratios):.2f}–"
                       f"{max(ratios):.2f} × that of the direct mesh")
    return "\n".join(out)


def main_moved(out: Outputs) -> None:
    rows = moved_rows()
    text = (MOVED_SECTION + "\n\nGenerated by `python -m benchmarks.electric.ellipsoid_convergence "
            "--moved`. E∞ = 1e5 V/m, 2 MHz, exact potential on the outer faces (the "
            "discretisation error alone), one-eighth model, the coarse (p = 2) and medium (p = 3) "
            "presets. For each target ellipsoid: the direct mesh (the target meshed and curved "
            "by netgen); a moved mesh, the ellipsoid of the listed semi-axes meshed and moved by "
            "`rbc_ngs.coupling.MeshMotion` (one increment, symmetry planes slipping) so that its "
            "membrane vertices lie on the target (x → diag(target/meshed) x), then its curved "
            "membrane projected onto the target (`rbc_ngs.coupling.project_membrane`, the radial "
            "projection, interpolated at order p); moved + remeshed: `rbc_ngs.coupling.remesh` "
            "of that mesh (same surface triangles, new volume). The meshed ellipsoid is sized "
            "for the target (`size_for_target`, the default): netgen's curvature safety of the "
            "preset times κ_max(target)/κ_max(meshed) when that exceeds 1 (κ_max = a/c², at the "
            "ends of the long axis), so that the tips, once moved, have about the density netgen "
            "gives the target; 'not sized': meshed as for itself. (A moved mesh keeps its "
            "triangles: one made for a blunter ellipsoid is too coarse at the target's tips.) The "
            "rows without the projection of the moved membrane are in this file's version of "
            "commit 32fe09d. The first target is issue 17's case; the next four were held out "
            "for the projection, the last two (chosen before they were measured) for the sizing, "
            "which was developed on the second.\n\n"
            + moved_table(rows) + "\n\n" + moved_summary(rows) + "\n")
    print(text)
    write_results_section(out.page(PAGE), text.rstrip("\n").split("\n"), HEAD)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", action="store_true", help="the rows up to ~70k dofs")
    parser.add_argument("--moved", action="store_true", help="only the moved-mesh table")
    add_output_options(parser, "three small rows (two of an h-series and the coarse preset)")
    args = parser.parse_args(argv)
    out = Outputs(__file__, args.out)
    if args.moved:
        return main_moved(out)
    quick = args.small
    rows = run_all(quick, smoke=args.quick)
    text = (table(rows) + "\n\nFitted rates (uniform refinement, h ∝ 2^-refinements):\n\n"
            + rates(rows) + "\n\n" + notes(rows))
    print(text)
    section = ("## Uniform refinement\n\n"
               "Generated by `python -m benchmarks.electric.ellipsoid_convergence` (2 cores, shared machine: "
               "timings are indicative). One-eighth model, exact potential on the outer faces, "
               "membrane_h = 0.5 µm, curvaturesafety 2 unless stated; errors are relative L²: Ψ over "
               "the whole domain (the paper's metric), Ψ over the near field Σ (x_i/(2a_i))² < 1, the "
               "transmembrane potential [Ψ] and f_Γ over Γ."
               + (" Run with `--small` (rows up to ~70k dofs; the larger ones were not re-run on the "
                  "shared machine)." if quick else "") + "\n\n" + text)
    write_results_section(out.page(PAGE), section.split("\n"), HEAD)
    plot(rows, (ROOT / "results" if args.out is None else args.out) / "ellipsoid_convergence.png")


if __name__ == "__main__":
    main()
