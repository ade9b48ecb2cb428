"""A flat membrane patch with the in-plane law only: the verification problem of the time schemes.

:class:`PlanarMembrane` is the in-plane part of the shell element (§4.2.2: the CST strain (53) and
the energy A0 w(E) of eq. (31), or of another law of :mod:`rbc_ngs.mechanics.laws`) on an open, flat triangulation, without bending and volume: under
uniform boundary tractions its strain is homogeneous, so that with the membrane viscosity
(:mod:`rbc_ngs.mechanics.viscosity`) a small shear creeps and recovers as one exponential with
the time eta_s / mu0 — an exact solution against which creep, recovery and the order of the time
schemes are measured. It has the interface that :func:`~rbc_ngs.mechanics.newton.solve_load_steps`
needs (``vertices``, ``energy``, ``internal_force``, ``tangent``); the normal displacements carry
no stiffness and must be constrained.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..params import MembraneParameters
from ..units import LENGTH_UNIT
from . import network
from .laws import in_plane_response
from .newton import LinearConstraints
from .model import ENERGY, FORCE, STIFFNESS, ShellTangent, cst_reference, cst_strain
from .viscosity import strain_terms


class DenseSolver:
    """The factorisation interface of :class:`~rbc_ngs.mechanics.model.SparseLDLT` by a dense
    solve: the patches have a few dozen dofs, where a sparse factorisation's set-up dominates."""

    @staticmethod
    def forget():
        """Nothing is kept from one solve to the next."""

    @staticmethod
    def reduce(K, T):
        return (T.T @ K @ T).toarray()

    @staticmethod
    def __call__(A, h=None, c: float = 0.0):
        A = np.asarray(A) if h is None else np.asarray(A) + c * np.outer(h, h)
        return lambda b: np.linalg.solve(A, b)


class PlanarMembrane:
    """In-plane energy sum_e A0 w(E_e) (eqs 19, 31, 53) of a flat triangulation (vertices (n, 3) m,
    triangles (m, 3)); displacements u (n, 3) in m."""

    def __init__(self, vertices, triangles, params: MembraneParameters | None = None):
        self.vertices = np.asarray(vertices, dtype=float)
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self._X = self.vertices / LENGTH_UNIT
        self._M, self._A0 = cst_reference(self._X, self.triangles)
        params = MembraneParameters() if params is None else params
        # each element's law coefficients (a random network's own, rbc_ngs.mechanics.network)
        self._coeffs = network.element_coefficients(params, self.vertices, self.triangles)[1]
        m, n = len(self.triangles), len(self.vertices)
        self._dofs = (3 * self.triangles[:, :, None] + np.arange(3)).reshape(m, 9)
        keys, self._map = np.unique(np.repeat(self._dofs, 9, axis=1).ravel() * 3 * n
                                    + np.tile(self._dofs, (1, 9)).ravel(), return_inverse=True)
        rows, self._indices = np.divmod(keys, 3 * n)
        self._indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=3 * n))])

    def _response(self, u):
        """(positions, energies (m,), A0 S (m, 3), A0 D (m, 3, 3)) in internal units."""
        x = self._X + np.asarray(u, dtype=float).reshape(-1, 3) / LENGTH_UNIT
        w_scale = LENGTH_UNIT**2 / ENERGY
        laws = [in_plane_response(E, c)
                for E, c in zip(cst_strain(x, self.triangles, self._M), self._coeffs)]
        A0 = self._A0 * w_scale
        return (x, A0 * np.array([w for w, _, _ in laws]),
                A0[:, None] * np.array([S for _, S, _ in laws]),
                A0[:, None, None] * np.array([D for _, _, D in laws]))

    def energy(self, u):
        total = float(np.sum(self._response(u)[1])) * ENERGY
        return {"in_plane": total, "bending": 0.0, "volume": 0.0, "total": total}

    def _terms(self, u, order):
        x, _, s, D = self._response(u)
        m = len(self.triangles)
        fe, Ke = np.empty((m, 9)), np.empty((m, 9, 9) if order >= 2 else (0, 9, 9))
        strain_terms(x, self.triangles, self._M, s, D, order, fe, Ke)
        return fe, Ke

    def internal_force(self, u):
        fe, _ = self._terms(u, 1)
        f = np.bincount(self._dofs.ravel(), fe.ravel(), minlength=self._X.size)
        return f.reshape(-1, 3) * FORCE

    def tangent(self, u):
        _, Ke = self._terms(u, 2)
        data = np.bincount(self._map, Ke.ravel(), minlength=self._indices.size) * STIFFNESS
        n = self._X.size
        K = sp.csr_matrix((data, self._indices.astype(np.int32), self._indptr), shape=(n, n))
        return ShellTangent(K, 0.0, np.zeros(n), DenseSolver())


def square_patch(side: float, divisions: int = 2):
    """A flat square [0, side]^2 (m) in the plane z = 0 cut into 2 divisions^2 right triangles
    (counter-clockwise): (vertices (n, 3), triangles (m, 3))."""
    k = divisions + 1
    xy = np.stack(np.meshgrid(np.linspace(0, side, k), np.linspace(0, side, k)), -1).reshape(-1, 2)
    i, j = np.meshgrid(np.arange(divisions), np.arange(divisions))
    v = (j * k + i).ravel()
    triangles = np.concatenate([np.stack([v, v + 1, v + k + 1], 1), np.stack([v, v + k + 1, v + k], 1)])
    return np.column_stack([xy, np.zeros(len(xy))]), triangles


def shear_patch(side: float, traction: float, params: MembraneParameters | None = None,
                divisions: int = 2):
    """The square patch of :func:`square_patch` in uniform pure shear: the traction `traction`
    (N/m) along the edges (t = tau (0, 1) on x = side, (1, 0) on y = side, opposite on the other
    two), lumped at the edge nodes (exact for a constant traction). Constraints: no normal
    displacement; the corner (0, 0) fixed and the corner (side, 0) held in y (the rigid motions;
    the state is then a simple shear, whose strain equals the pure shear's).
    Returns (PlanarMembrane, nodal load (n, 3) N, LinearConstraints)."""
    X, tri = square_patch(side, divisions)
    load = np.zeros_like(X)
    for axis, direction in ((0, 1), (1, 0)):
        for at, sign in ((side, 1.0), (0.0, -1.0)):
            nodes = np.flatnonzero(np.isclose(X[:, axis], at))
            nodes = nodes[np.argsort(X[nodes, 1 - axis])]
            length = np.diff(X[nodes, 1 - axis])
            share = np.concatenate([length, [0.0]]) / 2 + np.concatenate([[0.0], length]) / 2
            load[nodes, direction] += sign * traction * share
    corner = int(np.flatnonzero(np.isclose(X[:, 0], side) & np.isclose(X[:, 1], 0.0))[0])
    fixed = np.union1d(np.arange(2, X.size, 3), [0, 1, 3 * corner + 1])
    return PlanarMembrane(X, tri, params), load, LinearConstraints.from_dofs(X.size, fixed=fixed)


def shear_strain(E) -> np.ndarray:
    """The engineering shear strain of a pure shear, sqrt((E11 - E22)^2 + (2 E12)^2), per element
    of the Voigt strains E (m, 3): independent of the element's frame (48)."""
    E = np.asarray(E)
    return np.hypot(E[:, 0] - E[:, 1], E[:, 2])
