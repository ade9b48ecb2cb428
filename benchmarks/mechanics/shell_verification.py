"""Shell element verification figures quoted in the README (§ "Membrane law and shell element").

Prints: the small-strain moduli of the Table 3 law; on the perturbed cell mesh of the tests
(`geometry.icosphere_cell(3)`, 1,280 elements, smooth displacement of 5 % of the diameter) the
O(h⁴) central-difference errors of the internal force (vs the energy) and of the tangent (vs the
force), with and without the volume term; the numba kernel vs the plain-numpy reference element;
the rigid-motion invariance of energy and forces; the reference force; the Helfrich sphere errors
and their fitted rate; the uniform-stretch error. tests/test_shell.py asserts the same quantities
against their acceptance bounds.

Run: .venv/bin/python -m benchmarks.mechanics.shell_verification [--quick]
(prints; --quick: the Helfrich sphere on levels 2-4 only)
"""
import argparse
import math

import numpy as np

from benchmarks.common import add_output_options
from rbc_ngs import MembraneParameters
from rbc_ngs.geometry import RBC_RADIUS, icosphere, icosphere_cell, smooth_displacement
from rbc_ngs.mechanics import ShellModel, shell
from rbc_ngs.mechanics.constitutive import in_plane_energy, small_strain_moduli


def central(fun, h):
    """Fourth-order central difference of t -> fun(t) at t = 0 (truncation O(h^4))."""
    return (-fun(2 * h) + 8 * fun(h) - 8 * fun(-h) + fun(-2 * h)) / (12 * h)


def perturbed_cell():
    X, f = icosphere_cell(3)
    return X, f, smooth_displacement(X, 0.05 * 2 * RBC_RADIUS, seed=1)


def moduli():
    params = MembraneParameters()
    m = small_strain_moduli(params)
    print("small-strain moduli (µN/m): " + ", ".join(
        f"{k} {v * 1e6:.4g}" if k != "poisson_ratio" else f"{k} {v:.4f}" for k, v in m.items())
        + f" (area penalty k_surf {params.area_penalty * 1e6:.4g})")


def finite_differences(X, f, u):
    h = 3e-4 * 2 * RBC_RADIUS
    for label, k_vol in (("with the volume term", MembraneParameters().volume_penalty),
                         ("without (k_vol = 1e-30)", 1e-30)):
        model = ShellModel(X, f, MembraneParameters(volume_penalty=k_vol))
        force, K = model.internal_force(u), model.tangent(u)
        rng = np.random.default_rng(2)
        e_force, e_tangent = [], []
        for _ in range(3):
            v = smooth_displacement(X, 1.0, rng.integers(1 << 30)) + 0.1 * rng.standard_normal(X.shape)
            fd = central(lambda t: model.energy(u + t * v)["total"], h)
            e_force.append(abs(fd - np.sum(force * v)) / abs(fd))
            fd = central(lambda t: model.internal_force(u + t * v).ravel(), h)
            e_tangent.append(np.linalg.norm(K @ v.ravel() - fd) / np.linalg.norm(fd))
        print(f"  {label:26s} force vs energy gradient {max(e_force):.1e}, tangent · v vs force "
              f"derivative {max(e_tangent):.1e} (relative, max of 3 directions)")


def kernel_vs_reference(X, f, u):
    params = MembraneParameters()
    model = ShellModel(X, f, params)
    x = (X + u) / 1e-6
    worst = {"in_plane": 0.0, "bending": 0.0, "J": 0.0}
    for e in (0, 17, 500, 1000):
        P = model.patches[e]
        ws = shell.arena(0, 0)
        wm, wb, J = shell.element_energy(x[P], model._M[e], model._A0[e], model._J0[e],
                                         model._coeffs, model._w_scale, model._kc, ws,
                                         np.zeros(0), np.zeros((0, 0)))
        ref = shell.reference_element(X[P], X[P] + u[P], params, J0=model._J0[e] / 1e-6)
        for key, value in (("in_plane", wm * 1e-18), ("bending", wb * 1e-18), ("J", J / 1e-6)):
            worst[key] = max(worst[key], abs(value / ref[key] - 1))
    print("  numba kernel vs numpy reference element (elements 0, 17, 500, 1000): "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))


def invariance(X, f, u):
    model = ShellModel(X, f, MembraneParameters())
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    A = np.cross(np.eye(3), axis)
    rot = np.eye(3) + math.sin(2.5) * A + (1 - math.cos(2.5)) * A @ A
    moved = (X + u) @ rot.T + np.array([5e-6, -3e-6, 8e-6]) - X
    e0, e1 = model.energy(u), model.energy(moved)
    f0, f1 = model.internal_force(u), model.internal_force(moved)
    print(f"  rotation by 2.5 rad + translation: energy {max(abs(e1[k] / e0[k] - 1) for k in ('in_plane', 'bending', 'total')):.1e}, "
          f"forces {np.abs(f1 - f0 @ rot.T).max() / np.abs(f0).max():.1e} (relative)")
    stretch = np.column_stack([0.01 * X[:, 0], np.zeros(len(X)), np.zeros(len(X))])
    f_ref = np.abs(model.internal_force(np.zeros_like(X))).max()
    f_stretch = np.abs(ShellModel(X, f, MembraneParameters(volume_penalty=1e-30))
                       .internal_force(stretch)).max()
    print(f"  reference state (J0 = reference curvature): max internal force {f_ref / f_stretch:.1e} "
          "of that of a 1 % stretch")


def helfrich(finest: int = 5):
    params = MembraneParameters(spontaneous_curvature=0.0)
    exact = 4 * np.pi * (2 * params.bending_modulus + params.gaussian_modulus)
    levels = np.arange(2, finest + 1)
    errors, elements = [], []
    for level in levels:
        v, f = icosphere(level, 3e-6)
        errors.append(abs(ShellModel(v, f, params).energy(np.zeros_like(v))["bending"] / exact - 1))
        elements.append(len(f))
    rate = -np.polyfit(levels * np.log(2.0), np.log(errors), 1)[0]
    print("Helfrich sphere (J0 = 0), relative error of the bending energy vs 4π(2k_c + k_g): "
          + ", ".join(f"{e:.3g} ({n} el.)" for e, n in zip(errors, elements))
          + f"; fitted rate h^{rate:.2f}")


def uniform_stretch():
    params = MembraneParameters()
    v, f = icosphere(2, 3e-6)
    model = ShellModel(v, f, params)
    worst = 0.0
    for eps in (0.05, 0.1, 0.2):
        E = 0.5 * ((1 + eps) ** 2 - 1) * np.eye(2)
        expected = model.reference_area * in_plane_energy(E, params)
        worst = max(worst, abs(model.energy(eps * v)["in_plane"] / expected - 1))
    print(f"uniform stretch of a sphere (ε = 0.05, 0.1, 0.2): in-plane energy vs reference area × "
          f"w(E), relative error {worst:.1e}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_options(parser, "the Helfrich sphere on levels 2-4 only (prints; writes nothing)")
    args = parser.parse_args()
    moduli()
    X, f, u = perturbed_cell()
    print(f"perturbed cell mesh: {len(f)} elements")
    finite_differences(X, f, u)
    kernel_vs_reference(X, f, u)
    invariance(X, f, u)
    helfrich(4 if args.quick else 5)
    uniform_stretch()
