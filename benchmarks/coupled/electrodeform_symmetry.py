"""Mid-plane symmetry of the 2.5 V cell (issue 7, point 6): artefact of the mesh or bifurcation?

On the mirror-symmetric chamber mesh (:func:`rbc_ngs.geometry.mirrored_chamber_domain`) the §5.3
path (8 quadratic steps to 2.5 V, Aitken) is followed; after every converged step the same step is
solved once more from a perturbed start: the converged state plus an imperfection that breaks the
mid-plane symmetry, u_z += ε (1 − r²/R²) (both dimples pushed the same way, ε = 0.05 µm). If the
symmetric state is stable, the perturbed solve returns to it (asymmetry z_max + z_min → 0); on an
unstable symmetric branch (a bifurcation) it leaves it. The table prints, per step, the polar
extent (z min / z max) and diameters of the symmetric path and of the perturbed solve.

    python -m benchmarks.coupled.electrodeform_symmetry [--resolution coarse] [--epsilon 5e-8]
        [--quick]  (prints; --quick: two steps to 1 V)
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from benchmarks.common import add_output_options
from rbc_ngs import coupling
from rbc_ngs.experiments.electrodeform import Settings
from rbc_ngs.experiments.electrodeform_step import ElectroDeformation, State
from rbc_ngs.geometry import RBC_RADIUS


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", default="coarse")
    parser.add_argument("--epsilon", type=float, default=5e-8, help="imperfection amplitude (m)")
    parser.add_argument("--chamber-mesh", default="mirrored")
    add_output_options(parser, "two steps to 1 V (prints; writes nothing)")
    args = parser.parse_args(argv)
    settings = Settings(resolution=args.resolution, acceleration="aitken",
                        chamber_mesh=args.chamber_mesh,
                        **({"steps": 2, "voltage_max": 1.0} if args.quick else {}))
    problem = ElectroDeformation(settings)
    x = problem.surface.vertices
    mode = np.zeros_like(x)
    mode[:, 2] = args.epsilon * np.clip(1.0 - (x[:, 0] ** 2 + x[:, 1] ** 2) / RBC_RADIUS ** 2, 0, 1)
    state = State(0.0, np.zeros_like(x), np.zeros_like(x))
    print(f"| Ψ (V) | symmetric path: z min / z max (µm) | polar (µm) | perturbed start "
          f"(ε = {args.epsilon * 1e6:g} µm): z min / z max (µm) | polar (µm) | "
          f"asymmetry z max + z min (µm) |")
    print("|---" * 6 + "|")
    for voltage in coupling.voltage_schedule(settings.voltage_max, settings.steps):
        # the perturbed solve may move or remesh the electric mesh: back to the path's afterwards
        saved = (problem.domain, problem.membrane, problem.motion, problem.remeshed)
        base = problem.motion.state()
        perturbed = problem.step(dataclasses.replace(state, u=state.u + mode), voltage)
        problem.domain, problem.membrane, problem.motion, problem.remeshed = saved
        problem.motion.restore(base)
        state = problem.step(state, voltage)
        a, b = state.record, perturbed.record
        print(f"| {voltage:.4f} | {a['polar_extent_m'][0] * 1e6:+.4f} / "
              f"{a['polar_extent_m'][1] * 1e6:+.4f} | {a['polar_m'] * 1e6:.4f} | "
              f"{b['polar_extent_m'][0] * 1e6:+.4f} / {b['polar_extent_m'][1] * 1e6:+.4f} | "
              f"{b['polar_m'] * 1e6:.4f} | {sum(b['polar_extent_m']) * 1e6:+.2e} |", flush=True)


if __name__ == "__main__":
    main()
