"""The electrostatic tension of eq. (5) at the §5.3 end point (issue 7, point 5): without → with.

Per resolution, the coupled experiment (8 quadratic steps to 2.5 V, Aitken, the default mirrored
chamber mesh) without and with ``electrostatic_tension``, each in its run folder
``<work>/<resolution>_<off|tension>`` (what ``rbc-ngs electrodeform --out`` writes; an existing
folder is read, not re-run). From the last converged step of each run:

- the reported numbers: F½, the applied F½ (sum of the Maxwell nodal loads of the half), the
  axial / transverse / polar diameters, the total area change;
- the largest local area change A_e/A0_e − 1 over the shell's triangles and the centroid of that
  triangle in the reference configuration (µm; x the field axis, z the cell's axis);
- max −t/K: the membrane stress ⟨t_Γ⟩ = −¼ C ``|[Ψ]|²`` of eq. (5) at the vertices against the
  small-strain area modulus K of Table 3 (448 µN/m), whose ratio is the local area growth
  dA/A ≈ |t|/K that a uniform t of that size would cause;
- the smallest eigenvalues of the constrained tangent Tᵀ K T (the six minimal constraints of the
  experiment) at that state, of the shell alone and with the tension's stiffness Σ t_e ∂²A_e/∂x²
  (t_e the mean of the vertex values over the triangle): negative means the equilibrium with the
  frozen tension is unstable;
- fixed-point iterations (total, per step) and Newton iterations (total), steps (splits included).

The rows are printed (markdown) and stored in ``electrodeform_runs/tension_end_point.json``;
``--from-json`` prints them from there.

    .venv/bin/python -m benchmarks.coupled.electrodeform_tension [--resolutions coarse medium paper]
        [--work DIR] [--from-json] [--quick] [--out DIR]

``--quick``: coarse, two steps to 1 V, the run folders and rows under ``--out`` (a smoke run).
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.common import Outputs, add_output_options

SUMMARY = "electrodeform_runs/tension_end_point.json"  # beside the script (or under --out)
#: the settings of --quick
QUICK = {"steps": 2, "voltage_max": 1.0}


def run_folder(work: Path, resolution: str, tension: bool, extra: dict | None = None) -> Path:
    """The run's folder, computed unless it holds a finished (to Ψ_max) or failed run."""
    from rbc_ngs import coupling
    from rbc_ngs.experiments.electrodeform import Settings, simulate
    from rbc_ngs.mechanics.newton import ConvergenceError

    settings = Settings(resolution=resolution, acceleration="aitken",
                        electrostatic_tension=tension, **(extra or {}))
    folder = work / f"{resolution}_{'tension' if tension else 'off'}"
    state = folder / "state.json"
    done = (folder / "failed.txt").is_file() or (state.is_file() and json.loads(
        state.read_text())["steps"][-1]["voltage_V"] == settings.voltage_max)
    if not done:
        print(f"running {folder.name} ...", flush=True)
        try:
            simulate(settings, out=folder, overwrite=True)
        except (coupling.FixedPointError, coupling.MeshQualityError, ConvergenceError) as error:
            (folder / "failed.txt").write_text(f"{type(error).__name__}: {error}\n")
    return folder


def smallest_eigenvalues(tangent, constraints, count: int = 3) -> np.ndarray:
    """The `count` smallest eigenvalues (N/m) of Tᵀ K T, K = sparse part + rank-one volume term
    (dense: ≤ 6,100 dofs here, where Lanczos for the lowest end of this spectrum is slower)."""
    T = constraints.T
    h = T.T @ tangent.volume_gradient
    A = (T.T @ tangent.sparse @ T).toarray() + tangent.volume_coefficient * np.outer(h, h)
    return np.linalg.eigvalsh(A)[:count]


def analyse(folder: Path) -> dict:
    """The end-point numbers of a run folder (its state.json and last membrane_NNN.vtp)."""
    import pyvista

    from rbc_ngs import io
    from rbc_ngs.coupling import MembraneTension
    from rbc_ngs.experiments.electrodeform_step import minimal_constraints
    from rbc_ngs.mechanics import ShellModel
    from rbc_ngs.mechanics.constitutive import small_strain_moduli
    from rbc_ngs.params import ElectricalParameters, MembraneParameters

    data = json.loads((folder / "state.json").read_text())
    steps, inputs = data["steps"], data["inputs"]
    last = steps[-1]
    surface = pyvista.read(str(folder / last["vtk"]))
    u = np.asarray(surface.point_data[io.DISPLACEMENT])
    X = np.asarray(surface.points) - u
    triangles = surface.faces.reshape(-1, 4)[:, 1:]
    model = ShellModel(X, triangles, MembraneParameters())
    stretch = model.element_areal_stretch(u) - 1.0
    worst = int(np.argmax(stretch))
    capacitance = inputs.get("electrical.membrane_capacitance",
                             ElectricalParameters().membrane_capacitance)
    jump = [np.asarray(surface.point_data[f"{io.TRANSMEMBRANE_POTENTIAL}_{part}"])
            for part in ("re", "im")]  # [Ψ], complex, stored as its two parts
    t_vertex = -0.25 * capacitance * (jump[0] ** 2 + jump[1] ** 2)
    t_element = t_vertex[triangles].mean(axis=1)
    K = small_strain_moduli(MembraneParameters())["area_modulus"]
    constraints = minimal_constraints(X)
    failed = folder / "failed.txt"
    return {
        "voltage_V": last["voltage_V"],
        "failed": failed.read_text().strip() if failed.is_file() else None,
        "electrostatic_tension": inputs["electrostatic_tension"],
        "half_force_x_N": last["half_force_x_N"], "applied_half_force_x_N": last["applied_half_force_x_N"],
        "diameters_m": [last["axial_m"], last["transverse_m"], last["polar_m"]],
        "area_change": last["area_change"], "volume_change": last["volume_change"],
        "max_local_area_change": float(stretch[worst]),
        "max_local_area_change_at_m": X[triangles[worst]].mean(axis=0).tolist(),
        "max_tension_over_area_modulus": float(np.abs(t_vertex).max() / K),
        "mean_tension_N_per_m": float(np.sum(t_element * model._A0) / model._A0.sum()),
        "smallest_eigenvalues_shell_N_per_m": smallest_eigenvalues(model.tangent(u),
                                                                   constraints).tolist(),
        "smallest_eigenvalues_with_tension_N_per_m": smallest_eigenvalues(
            MembraneTension(model, triangles, t_element).tangent(u), constraints).tolist(),
        "fixed_point_iterations": sum(s["fixed_point_iterations"] for s in steps),
        "steps": len(steps),
        "newton_iterations": sum(s["newton_iterations"] for s in steps),
        "wall_time_s": data["wall_times_s"]["total"],
    }


def table(rows: dict) -> list[str]:
    lines = ["| resolution | tension (5) | Ψ (V) | F½ (pN) | applied F½ (pN) | axial / transverse "
             "/ polar (µm) | area change | largest local area change (at x, y, z µm) | max "
             "−t/K | λ_min shell / + tension (N/m) | fixed-point its (per step) | Newton its "
             "| steps |", "|---" * 13 + "|"]
    for (resolution, on), r in rows.items():
        where = ", ".join(f"{c * 1e6:+.2f}" for c in r["max_local_area_change_at_m"])
        lines.append(
            f"| {resolution} | {'on' if on else 'off'} | {r['voltage_V']:.4g} | "
            f"{r['half_force_x_N'] * 1e12:.2f} | {r['applied_half_force_x_N'] * 1e12:.2f} | "
            + " / ".join(f"{d * 1e6:.3f}" for d in r["diameters_m"]) + " | "
            f"{100 * r['area_change']:+.2f} % | {100 * r['max_local_area_change']:+.1f} % "
            f"({where}) | {r['max_tension_over_area_modulus']:.3f} | "
            f"{r['smallest_eigenvalues_shell_N_per_m'][0]:.3g} / "
            f"{r['smallest_eigenvalues_with_tension_N_per_m'][0]:.3g} | "
            f"{r['fixed_point_iterations']} ({r['fixed_point_iterations'] / r['steps']:.2f}) | "
            f"{r['newton_iterations']} | {r['steps']} |")
        if r["failed"]:
            lines.append(f"| {resolution} | {'on' if on else 'off'} | failed: "
                         f"{r['failed'][:200]} |")
    return lines


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolutions", nargs="*", default=["coarse", "medium", "paper"])
    parser.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "rbc_ngs_tension",
                        help="folder of the run folders (read if present, else computed)")
    parser.add_argument("--from-json", action="store_true",
                        help=f"print the rows stored in benchmarks/coupled/{SUMMARY}")
    add_output_options(parser, "coarse, two steps to 1 V, the run folders under --out")
    args = parser.parse_args(argv)
    out = Outputs(__file__, args.out)
    summary = out.data(SUMMARY)
    extra = QUICK if args.quick else None
    if args.quick:
        args.resolutions = ["coarse"]
        if args.out is not None:
            args.work = out.data("work")
    stored = json.loads(summary.read_text()) if summary.is_file() else {}
    rows = {}
    for resolution in args.resolutions:
        for on in (False, True):
            key = f"{resolution}_{'tension' if on else 'off'}"
            if args.from_json:
                if key in stored:
                    rows[resolution, on] = stored[key]
                continue
            stored[key] = rows[resolution, on] = analyse(run_folder(args.work, resolution, on,
                                                                    extra))
    if not args.from_json:
        summary.write_text(json.dumps(stored, indent=1) + "\n")
    print("\n".join(table(rows)))


if __name__ == "__main__":
    main()
