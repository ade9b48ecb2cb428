"""Load transfer from the electric mesh to the shell (issue 7, point 1): before → after.

On the coated ellipsoid with semi-axes 3 × 2 × 1.5 µm (p = 2, Appendix B admittance, exact
boundary potential, paper's field) the half-cell force is the traction integrated over the curved
membrane. The shell receives nodal loads; the table compares their sum over the half with that
force:

- before (commit b63133d): the traction averaged at the vertices (``vertex_values``) and its
  P1 interpolant integrated over the flat facets (``coupling.consistent_nodal_loads``);
- after: ``electric.nodal_loads``, q_i = ∫_Γ f_Γ λ_i dA at the quadrature points of the curved
  membrane (eqs. (7)₂, (10), (42)).

Both sums are taken over the loads assembled from the elements of the half (one-eighth model:
4 × the octant's x sum, or the positive-x faces of the full model split at x = 0).

    python -m benchmarks.electric.load_transfer [--full] [--membrane-h 1.0e-6 0.6e-6 0.3e-6]
"""
from __future__ import annotations

import argparse

import numpy as np

from benchmarks.common import add_output_options
from rbc_ngs.coupling import consistent_nodal_loads
from rbc_ngs.electric import nodal_loads, vertex_values
from rbc_ngs.experiments.ellipsoid import Settings, simulate
from rbc_ngs.geometry import membrane_elements, membrane_surface

SEMI_AXES = (3e-6, 2e-6, 1.5e-6)


def half_sums(result) -> tuple[int, float, float, float]:
    """(membrane triangles, integrated half force, before, after) in N, x components."""
    domain, traction = result.domain, result.fields.traction()
    mesh = domain.mesh
    surface = membrane_surface(mesh)
    faces = np.asarray(domain.positive_faces)
    half = np.isin(membrane_elements(mesh.ngmesh)[2], faces)   # triangles of the half
    factor = 4.0 if domain.symmetric else 1.0
    averaged = vertex_values(traction, mesh, surface)
    before = consistent_nodal_loads(surface.vertices, surface.triangles[half], averaged)
    after = nodal_loads(traction, mesh, surface, faces, order=2 * domain.order + 2)
    return (len(surface.triangles), result.data["half_force_x_N"],
            factor * before[:, 0].sum(), factor * after[:, 0].sum())


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="full model split at x = 0")
    parser.add_argument("--membrane-h", nargs="*", type=float, default=[1.0e-6, 0.6e-6, 0.3e-6])
    add_output_options(parser, "the coarsest membrane only (prints; writes nothing)")
    args = parser.parse_args(argv)
    if args.quick:
        args.membrane_h = args.membrane_h[:1]
    model = "full model, split at x = 0" if args.full else "one-eighth model"
    print(f"ellipsoid {' × '.join(f'{a * 1e6:g}' for a in SEMI_AXES)} µm, p = 2, {model}")
    print("| membrane h (µm) | membrane triangles | half force (pN) | before: Σ loads (pN) | "
          "before − force | after: Σ loads (pN) | after − force |")
    print("|---" * 7 + "|")
    for h in args.membrane_h:
        result = simulate(Settings(semi_axes=SEMI_AXES, order=2, membrane_h=h, bc="exact",
                                   symmetric=not args.full))
        n, force, before, after = half_sums(result)
        print(f"| {h * 1e6:g} | {n:,} | {force * 1e12:.3f} | {before * 1e12:.3f} | "
              f"{before / force - 1:+.2e} | {after * 1e12:.3f} | {after / force - 1:+.1e} |",
              flush=True)


if __name__ == "__main__":
    main()
