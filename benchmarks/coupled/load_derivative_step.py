"""The step of the load stiffness's forward difference (rbc_ngs.coupled.FD_STEP).

At one state of the coupled problem (coarse, 500 kHz, 1.5 V: x the equilibrium under the
reference geometry's loads, v the deformation it makes, scaled to a unit largest nodal
displacement) the action G'(x) v = K(g)⁻¹ L(x) v with L v a forward difference of the electric
load of step |h v|_∞ = s ℓ, for s = 1e-3, 1e-4, 1e-5, against the one of 1e-4 ℓ, and against
central differences of the whole map G (each a full electric solve and shell equilibrium) of
steps 8e-3, 2e-3, 5e-4 ℓ. Prints relative differences.

Usage: python -m benchmarks.coupled.load_derivative_step [--quick]
(prints; --quick: the central difference of one step only)
"""
from __future__ import annotations

import argparse

import numpy as np

from benchmarks.common import add_output_options
from rbc_ngs import coupled
from rbc_ngs.experiments.electrodeform import Settings
from rbc_ngs.experiments.electrodeform_step import ElectroDeformation, State


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_options(parser, "the central difference of one step only (prints; writes nothing)")
    args = parser.parse_args(argv)
    problem = ElectroDeformation(Settings(resolution="coarse", frequency=5e5))
    zero = np.zeros_like(problem.surface.vertices)
    G, mech = problem.fixed_point_map(State(0.0, zero, zero), 1.5)
    x = G(zero)
    g = G(x)
    electric = mech["electric"]
    v = x / np.max(np.linalg.norm(x, axis=1))
    actions = {}
    for step in (1e-3, 1e-4, 1e-5):
        coupled.FD_STEP = step
        mech["electric"] = electric  # q(x) of the solve at x for every step
        actions[step] = problem.map_derivative(1.5, mech)(x, g)(v.ravel())
    ref = actions[1e-4]
    for step in (1e-3, 1e-5):
        print(f"forward difference {step:g} ℓ against 1e-4 ℓ: "
              f"{np.linalg.norm(actions[step] - ref) / np.linalg.norm(ref):.2e}")
    for h in (8e-3,) if args.quick else (8e-3, 2e-3, 5e-4):
        step = h * problem.cell_size
        central = (G(x + step * v) - G(x - step * v)).ravel() / (2 * step)
        for s in (1e-3, 1e-4):
            print(f"central difference of G, {h:g} ℓ, against the action at {s:g} ℓ: "
                  f"{np.linalg.norm(central - actions[s]) / np.linalg.norm(central):.2e}")


if __name__ == "__main__":
    main()
