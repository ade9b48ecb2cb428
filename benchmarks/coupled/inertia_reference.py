"""The inertia count of the coupled tangent K − L at one converged state, against a reference.

The state: the potential steps of one point of ``rbc_ngs/data/studies/stability_map.toml``
(coarse, the defaults) up to its last converged step (cached, ``inertia_reference/<case>.npz``).
There, with K_r = TᵀKT (dense) and L the load stiffness (the forward difference of the electric
load, as the Newton–Krylov solve's action), the eigenvalues of K_r − Tᵀ L T:
- reference: L applied to the `--modes` eigenvectors W of K_r of smallest eigenvalue (one
  electric solve each; all reduced dofs if `--modes` ≥ their number), the matrix
  K_r − Tᵀ L W Wᵀ (exact where L's action on the stiffer modes of K_r is negligible against
  their stiffness, and exact with all modes);
- the Arnoldi counts (:func:`rbc_ngs.coupling.stability.projected_tangent`) with 20, 40 and 80
  steps, without and with the rigid motions deflated, and the count of
  :class:`rbc_ngs.coupling.stability.CoupledPath` (its Arnoldi space doubled until it repeats);
- for the eigenvalues nearest zero: the share of their eigenvector (in displacements) in the
  six rigid-body motions of the deformed cell, and how far each rigid motion lies from the
  constrained space (range T).

Usage: python -m benchmarks.coupled.inertia_reference [--frequency 1.2e5] [--modes 200]
       [--quick] [--out DIR]

Writes its section of docs/validation/results/eds_stability.md (or DIR/eds_stability.md) and
the numbers (``inertia_reference/<case>_<modes>.json``); the columns L W are cached beside
(``<case>_L<modes>.npz``, not committed: a rerun resumes from them).
``--quick``: the 300 kHz point to 1 V in 2 steps, 20 modes. ``--frequency``: a point of the
study (Hz).
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from benchmarks.common import Outputs, add_output_options, relative, write_results_section
from benchmarks.coupled.critical_path import steps
from benchmarks.coupled.stability_map import STUDY, case_name

KRYLOVS = (20, 40, 80)


def converged_state(settings, cache):
    """The problem and its last converged state of the potential steps of `settings` (cached)."""
    from rbc_ngs.coupling.problem import ElectroDeformation, State

    problem = ElectroDeformation(settings)
    if not cache.exists():
        converged, error, seconds = steps(problem, settings)
        last = converged[-1]
        np.savez(cache, voltage=last.voltage, u=last.u, load=last.load, seconds=seconds,
                 error=str(error))
    data = np.load(cache)
    return problem, State(float(data["voltage"]), data["u"], data["load"]), data


def analyse(problem, state, modes: int, cache):
    """The numbers of the module docstring at `state` (L W cached column blocks)."""
    from rbc_ngs.coupling import newton, stability

    problem._prepare_mesh(state.u)
    system = stability.CoupledPath(problem, state, state.voltage ** 2)
    u = state.u.ravel() / system.size
    x, g, mech, voltage = system._map(u, 1.0)
    T = problem.constraints.T
    K = problem.model.tangent(g).toarray()
    Kr = T.T @ (T.T @ K).T
    shell, W = np.linalg.eigh(0.5 * (Kr + Kr.T))
    W = W[:, :min(modes, len(shell))]

    def load(y, electric=None):
        return problem.electric_load(y, voltage, electric)

    action = newton.load_derivative(load, x, load(x, mech["electric"]), system.size)
    done = dict(np.load(cache)) if cache.exists() else {}
    LW = done.get("LW", np.zeros((len(shell), 0)))
    cached = LW.shape[1]
    t0 = time.perf_counter()
    for k in range(LW.shape[1], W.shape[1]):
        LW = np.column_stack([LW, T.T @ action(T @ W[:, k])])
        if k % 20 == 19 or k == W.shape[1] - 1:
            np.savez(cache, LW=LW)
    reference = Kr - LW @ W.T
    scale = float(np.max(np.abs(np.diag(Kr))))
    Q = np.linalg.qr(T.T @ stability.rigid_motions(problem.surface.vertices + g))[0]
    out = {"voltage_V": voltage, "reduced_dofs": len(shell), "modes": W.shape[1],
           "reference_s": time.perf_counter() - t0, "cached_columns": cached, "scale_N_per_m": scale,
           "shell_smallest_N_per_m": shell[:6].tolist(),
           "reference_raw": summary(np.linalg.eigvals(reference), 0.0),
           "reference": summary(np.linalg.eigvals(stability.deflated(reference, Q, scale)),
                                scale), "arnoldi_raw": {}, "arnoldi": {}}
    start = T @ (T.T @ x.ravel())
    apply, _ = system._linear(u, 1.0)
    for krylov in KRYLOVS:
        V, H = stability.arnoldi(apply, start, krylov)
        coupled = stability.projected_tangent(Kr, T.T @ V, H)
        out["arnoldi_raw"][krylov] = summary(np.linalg.eigvals(coupled), 0.0)
        out["arnoldi"][krylov] = summary(
            np.linalg.eigvals(stability.deflated(coupled, Q, scale)), scale)
    out["count"] = summary(system._analysis(u, 1.0)[0], scale)
    R = np.linalg.qr(stability.rigid_motions(problem.surface.vertices + g))[0]
    values, vectors = np.linalg.eig(reference)
    order = np.argsort(np.abs(values))[:6]
    out["near_zero"] = [{"eigenvalue": values[k].real,
                         "rigid_share": rigid_share(R, T @ np.real(vectors[:, k]))}
                        for k in order]
    P = T @ np.diag(1.0 / (T.T @ T).diagonal()) @ T.T   # the orthogonal projection on range T
    out["rigid_outside_T"] = np.linalg.norm(R - P @ R, axis=0).tolist()
    return out


def rigid_share(R, v):
    """The shares (squared, of ‖v‖²) of v in the six orthonormal rigid motions R."""
    return ((R.T @ v) ** 2 / (v @ v)).tolist()


def summary(values, scale):
    """The count (real parts below −NULL·`scale`) and the five eigenvalues nearest zero."""
    from rbc_ngs.coupling.stability import NULL

    near = values[np.argsort(np.abs(values))[:5]]
    return {"count": int(np.sum(values.real < -NULL * scale)),
            "nearest": [[v.real, v.imag] for v in near]}


def main(argv=None) -> None:
    import dataclasses

    from rbc_ngs.config import make_settings
    from rbc_ngs.study.definition import expand, load

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frequency", type=float, default=1.2e5)
    parser.add_argument("--modes", type=int, default=200)
    add_output_options(parser, "300 kHz to 1 V in 2 steps, 20 modes")
    args = parser.parse_args(argv)
    points = {p["config"]["frequency"]: p["config"] for p in expand(load(STUDY))}
    settings = make_settings("electrodeform", points[args.frequency])
    if args.quick:
        settings = dataclasses.replace(make_settings("electrodeform", points[3e5]),
                                       voltage_max=1.0, steps=2)
        args.modes = 20
    outputs = Outputs(__file__, args.out)
    outputs.data("inertia_reference").mkdir(parents=True, exist_ok=True)
    case = case_name(settings)
    problem, state, stored = converged_state(settings, outputs.data(
        f"inertia_reference/{case}.npz"))
    out = analyse(problem, state, args.modes,
                  outputs.data(f"inertia_reference/{case}_L{args.modes}.npz"))
    data = outputs.data(f"inertia_reference/{case}_{args.modes}.json")
    data.write_text(json.dumps(out, indent=1, default=float))
    command = (f"python -m benchmarks.coupled.inertia_reference --frequency {settings.frequency:g}"
               f" --modes {args.modes}" + (" --quick" if args.quick else ""))
    lines = page_lines(out, settings, stored, command) + [f"\nData: `{relative(data)}`."]
    write_results_section(outputs.page("eds_stability"),
                          [f"## Inertia count against a reference: {case}"] + lines)
    print("\n".join(lines))


def page_lines(out, settings, stored, command) -> list:
    """The results page's lines of one reference (module docstring)."""
    def row(name, s):
        near = ", ".join(f"{v[0]:.3g}" for v in s["nearest"][:3])
        return f"| {name} | {s['count']} | {near} |"

    axes = ["translation x", "translation y", "translation z", "rotation x", "rotation y",
            "rotation z"]
    lines = ["", f"`{command}`", "",
             f"State: the last converged potential step at Ψ = {out['voltage_V']:.4g} V of "
             f"{settings.frequency / 1e3:g} kHz (coarse, the defaults, {settings.steps} steps to "
             f"{settings.voltage_max:g} V; {float(stored['seconds']):.0f} s). Reduced dofs "
             f"{out['reduced_dofs']}, stiffness scale s = max|diag K_r| = "
             f"{out['scale_N_per_m']:.3g} N/m; smallest eigenvalues of K_r: "
             + ", ".join(f"{v:.3g}" for v in out["shell_smallest_N_per_m"][:4]) + " N/m. "
             f"Reference: L on {out['modes']} eigenvectors of K_r "
             f"({out['modes'] - out['cached_columns']} electric solves in {out['reference_s']:.0f}"
             f" s, {out['cached_columns']} columns from the cache of an earlier run).", "",
             "| matrix | count (Re < −NULL·s) | eigenvalues nearest zero (N/m) |",
             "|---|---|---|", row("reference K_r − TᵀLT", out["reference_raw"]),
             row("reference, rigid motions deflated", out["reference"])]
    for krylov in out["arnoldi"]:
        lines += [row(f"Arnoldi {krylov}, K_r − TᵀL̃T", out["arnoldi_raw"][krylov]),
                  row(f"Arnoldi {krylov}, rigid motions deflated", out["arnoldi"][krylov])]
    lines.append(row(f"the count (`CoupledPath.inertia`: Arnoldi from {KRYLOVS[0]} steps, "
                     "doubled until the count repeats; deflated)", out["count"]))
    lines += ["", "Eigenvectors of the reference K_r − TᵀLT nearest zero: their share (of the "
              "squared norm) in the rigid motions of the deformed cell (above 1 %):", ""]
    for z in out["near_zero"]:
        shares = [f"{a} {v:.2f}" for a, v in zip(axes, z["rigid_share"]) if v > 0.01]
        lines.append(f"- {z['eigenvalue']:.3g} N/m: " + (", ".join(shares) or "none"))
    lines += ["", "Distance of each unit rigid motion from the constrained space (range T): "
              + ", ".join(f"{a} {v:.3f}" for a, v in zip(axes, out["rigid_outside_T"]))
              + " — none lies in it, each is near it (its pinned part is small)."]
    return lines


if __name__ == "__main__":
    main()
