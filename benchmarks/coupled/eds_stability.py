"""Stability of the coupled equilibrium along an electro-deformation path (issue: 100 kHz, 2.5 V).

Runs the coupled Newton solve (``coupling = "newton"``) step by step and, at every converged
state u (potential Ψ), computes
- the eigenvalues of the preconditioned coupled tangent I − G'(u) = K⁻¹(K − L) of smallest real
  part by Arnoldi (``rbc_ngs.coupled.gmres`` with no stopping tolerance, ``--krylov`` iterations
  from the state's deformation direction; G' v = K(g)⁻¹ L v as the solver uses it), against the
  cheap Ritz value the run reports (``coupled_stability``, from the GMRES of its last correction);
- the smallest eigenvalues of the constrained shell tangent TᵀKT (dense, coarse meshes only) —
  while they are positive, a real eigenvalue of I − K⁻¹L below zero means det(K − L) changed
  sign along the path: a limit point or bifurcation of the coupled equilibrium was passed, and the
  states beyond are unstable for the overdamped (viscous) membrane;
- the mode of the smallest eigenvalue: the rates of change of the three diameters along it (per
  unit largest nodal displacement) and the share of its norm in the x, y, z components.

Usage: python -m benchmarks.coupled.eds_stability [--frequency 1e5] [--voltage-max 2.5] [--steps 8]
       [--resolution coarse] [--krylov 25] [--quick] [--out DIR]

Appends its section to docs/validation/results/eds_stability.md (or DIR/eds_stability.md).
``--quick``: two steps to 1 V, Arnoldi 10 (a smoke run).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.common import Outputs, add_output_options


def stability(problem, state, voltage: float, krylov: int):
    """(Arnoldi eigenvalues of I − G' sorted by real part, their vectors, the 3 smallest
    eigenvalues of TᵀKT) at the converged `state`."""
    from rbc_ngs import coupled

    G, mech = problem.fixed_point_map(state, voltage)
    g = G(state.u)
    action = problem.map_derivative(voltage, mech)(state.u, g)
    start = state.u.ravel() if np.any(state.u) else np.ones(state.u.size)
    start = problem.constraints.T @ (problem.constraints.T.T @ start)
    _, _, values, vectors = coupled.gmres(lambda v: v - action(v), start, rtol=0.0,
                                          max_iterations=krylov)
    order = np.argsort(values.real)
    T = problem.constraints.T
    reduced = T.T @ (T.T @ problem.model.tangent(g).toarray()).T  # TᵀKT, K symmetric
    shell = np.linalg.eigvalsh(0.5 * (reduced + reduced.T))
    return values[order], vectors[:, order], shell


def main(argv=None) -> None:
    from rbc_ngs import coupling
    from rbc_ngs.experiments.electrodeform import Settings
    from rbc_ngs.experiments.electrodeform_step import ElectroDeformation, State

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frequency", type=float, default=1e5)
    parser.add_argument("--voltage-max", type=float, default=2.5)
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--resolution", default="coarse")
    parser.add_argument("--krylov", type=int, default=25)
    add_output_options(parser, "two steps to 1 V, Arnoldi 10")
    args = parser.parse_args(argv)
    if args.quick:
        args.voltage_max, args.steps, args.krylov = 1.0, 2, 10
    settings = Settings(frequency=args.frequency, voltage_max=args.voltage_max, steps=args.steps,
                        resolution=args.resolution, coupling="newton")
    problem = ElectroDeformation(settings)
    zero = np.zeros_like(problem.surface.vertices)
    state = State(0.0, zero, zero)
    rows = []
    for voltage in coupling.voltage_schedule(args.voltage_max, args.steps):
        t0 = time.perf_counter()
        state = problem.step(state, float(voltage))
        t1 = time.perf_counter()
        values, vectors, shell = stability(problem, state, float(voltage), args.krylov)
        # det(K − L) = det K · Π(1 − μ): the parity of the negative real eigenvalues of each
        # (complex pairs contribute a positive factor)
        negative_ritz = int(np.sum((values.real < 0) & (np.abs(values.imag) < 1e-9)))
        negative_shell = int(np.sum(shell < 0))
        r = state.record
        cheap = r["coupled_stability"]
        rows.append(
            f"| {voltage:.3f} | {r['half_force_x_N'] * 1e12:+.2f} | {r['axial_m'] * 1e6:.3f} / "
            f"{r['transverse_m'] * 1e6:.3f} / {r['polar_m'] * 1e6:.3f} | "
            f"{r['fixed_point_iterations']} | "
            f"{'—' if cheap is None else f'{cheap:.3g}'} | "
            + ", ".join(f"{v.real:.3g}" + (f"{v.imag:+.2g}i" if abs(v.imag) > 1e-9 else "")
                        for v in values[:3])
            + f" | {shell[0]:.3g}, {shell[1]:.3g} | {negative_shell} / {negative_ritz}: "
            f"{'+' if (negative_shell + negative_ritz) % 2 == 0 else '−'} "
            f"| {problem.describe_mode(state.u, vectors[:, 0])} | "
            f"{t1 - t0:.1f} / {time.perf_counter() - t1:.1f} |")
        print(rows[-1], flush=True)
    header = (f"\n## {args.resolution}, {args.frequency:g} Hz, to {args.voltage_max:g} V in "
              f"{args.steps} steps, coupled Newton, Arnoldi {args.krylov}\n\n"
              "`python -m benchmarks.coupled.eds_stability "
              f"--frequency {args.frequency:g} --voltage-max {args.voltage_max:g} --steps "
              f"{args.steps} --resolution {args.resolution} --krylov {args.krylov}`\n\n"
              "| Ψ (V) | F½,x (pN) | axial / transverse / polar (µm) | Newton corrections | "
              "run's Ritz value | Arnoldi: smallest Re λ(I − K⁻¹L) | smallest λ(TᵀKT) (N/m) | "
              "negative eigenvalues of TᵀKT / real negative Ritz values: sign of "
              "det(K − L)/det(K₀) | mode of the smallest | step / analysis (s) |\n"
              "|---|---|---|---|---|---|---|---|---|---|\n")
    out = Outputs(__file__, args.out).page("eds_stability")
    with out.open("a") as fh:
        if out.stat().st_size == 0:
            fh.write("# Stability of the coupled equilibrium (benchmarks/coupled/eds_stability.py)\n")
        fh.write(header + "\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
