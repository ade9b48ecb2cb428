"""Shell assembly benchmark: time per energy / force / tangent assembly and per constrained solve, and
the spurious reference force the paper's element-wise Gaussian term kg sum_e A_e K_e would cause.

Meshes: icosphere mapped onto the biconcave cell of eq. (58) (Table 2), `geometry.icosphere_cell`.
Run: .venv/bin/python -m benchmarks.mechanics.shell_assembly [--levels 3 4 5] [--gauss-level 3]
     [--quick]  (prints; --quick: level 2, one repeat)
Times are wall-clock seconds, best of `--repeat`, numba kernels already compiled.
"""
import argparse
import time

import numpy as np

from benchmarks.common import add_output_options
from rbc_ngs import MembraneParameters
from rbc_ngs.experiments.electrodeform_step import minimal_constraints
from rbc_ngs.geometry import icosphere_cell as rbc_mesh
from rbc_ngs.mechanics import ShellModel
from rbc_ngs.mechanics import shell


def best(fun, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fun()
        times.append(time.perf_counter() - t)
    return min(times), out


def timing_table(levels, repeat):
    print(f"{'elements':>9} {'dofs':>7} {'setup':>7} {'energy':>8} {'force':>8} {'tangent':>8} "
          f"{'solve':>8}   (s)")
    for level in levels:
        X, f = rbc_mesh(level)
        t_setup, model = best(lambda: ShellModel(X, f, MembraneParameters()), 1)
        u = 0.01 * X
        model.tangent(u)                                           # compile / warm up
        t_e, _ = best(lambda: model.energy(u), repeat)
        t_f, _ = best(lambda: model.internal_force(u), repeat)
        t_k, K = best(lambda: model.tangent(u), repeat)
        r = model.internal_force(u).ravel()
        t_s, _ = best(lambda: K.solve(r, transform=minimal_constraints(X).T), repeat)
        print(f"{len(f):9d} {3 * len(X):7d} {t_setup:7.2f} {t_e:8.4f} {t_f:8.4f} {t_k:8.4f} {t_s:8.4f}")


def gaussian_reference_force(level):
    """Gradient at u = 0 of kg sum_e A_e K_e (paper's element-wise Gaussian term, K = det chi from the
    numpy reference) by central differences per element, vs the force of a 1 % uniaxial stretch."""
    X, f = rbc_mesh(level)
    params = MembraneParameters()
    model = ShellModel(X, f, params)
    h = 1e-4 * np.abs(X).max()
    grad = np.zeros_like(X)
    for P in model.patches:
        for k in range(6):
            for c in range(3):
                d = np.zeros((6, 3))
                d[k, c] = h
                ep = shell.reference_element(X[P], X[P] + d, params)["gaussian"]
                em = shell.reference_element(X[P], X[P] - d, params)["gaussian"]
                grad[P[k], c] += (ep - em) / (2 * h)
    stretch = np.column_stack([0.01 * X[:, 0], np.zeros(len(X)), np.zeros(len(X))])
    membrane = ShellModel(X, f, MembraneParameters(volume_penalty=1e-30))
    f1 = membrane.internal_force(stretch)
    f0 = model.internal_force(np.zeros_like(X))
    print(f"\nelements {len(f)}: max |force| of a 1 % uniaxial stretch (no volume term) "
          f"{np.abs(f1).max():.3e} N")
    print(f"  reference force, this model (kg 2 pi chi_Euler)      {np.abs(f0).max():.3e} N  "
          f"ratio {np.abs(f0).max() / np.abs(f1).max():.2e}")
    print(f"  reference force of kg sum_e A_e K_e (paper, per element) {np.abs(grad).max():.3e} N  "
          f"ratio {np.abs(grad).max() / np.abs(f1).max():.2e} (max), "
          f"{np.linalg.norm(grad) / np.linalg.norm(f1):.2e} (2-norm)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=int, nargs="+", default=[3, 4, 5],
                        help="icosphere refinement levels (1280, 5120, 20480 elements)")
    parser.add_argument("--gauss-level", type=int, nargs="*", default=[3, 4],
                        help="levels for the Gaussian-term measurement (none: skip)")
    parser.add_argument("--repeat", type=int, default=3)
    add_output_options(parser, "level 2 (320 elements) only, one repeat (prints; writes nothing)")
    args = parser.parse_args()
    if args.quick:
        args.levels, args.gauss_level, args.repeat = [2], [2], 1
    timing_table(args.levels, args.repeat)
    for level in args.gauss_level:
        gaussian_reference_force(level)
