"""Discrete membrane model (§4.2.1): assembly of the shell elements, volume penalty, tangent operator.

Total internal energy (eqs 18-20, 39)::

    W(u) = sum_e [A0 w(E) + A kc/2 (J - J0)^2]_e + kg 2 pi chi_Euler + 1/2 k_vol (V - V0)^2 / V0

Gaussian curvature term (deviation from the paper).  The paper integrates kg K element by element.
For a closed surface Gauss-Bonnet gives int K dA = 2 pi chi_Euler (chi_Euler = V - E + F = 2 for a
cell), so the exact variation of that term is zero; the element-wise sum sum_e A_e K_e is not a
topological invariant and its gradient at the reference state is pure discretisation error (measured
in ``benchmarks/mechanics/shell_assembly.py``).  We therefore use the exact value kg 2 pi chi_Euler: a constant,
with zero force and zero tangent, reported inside ``energy(u)['bending']``.

J0 (eq. 34): ``spontaneous_curvature="reference"`` takes J0_e = J_e of the reference mesh, so u = 0 is
stress-free; a number gives a constant J0 (1/m; sign convention: J = -2/R on an outward sphere).

V0 is the volume of the given mesh (DESIGN.md).  Internally lengths are in um and energies in
aJ = pN um (forces in pN, stiffness in pN/um); the public API is SI.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from ..params import MembraneParameters
from ..units import LENGTH_UNIT
from ..la import SparseLDLT, vector_dot
# the sparse LDLᵀ and the PCG live in rbc_ngs.la; their earlier names here stay importable
from ..la import SingularTangent, _pcg, vector_norm  # noqa: F401
from . import network, shell
from .laws import N_COEFFS, in_plane_response, law_coefficients, parameter_slots

ENERGY = 1e-18       # J per internal energy unit (aJ = pN um)
FORCE = ENERGY / LENGTH_UNIT
STIFFNESS = FORCE / LENGTH_UNIT


# Material vector (:func:`material_vector`): the law coefficients, then these slots.
MAT_KC = N_COEFFS        # k_c (aJ)
MAT_KVOL = N_COEFFS + 1  # k_vol (aJ/um^3)
MAT_J0 = N_COEFFS + 2    # a numeric J0 (1/um); 0 for "reference" (which no parameter changes)
N_MATERIAL = N_COEFFS + 3


def _material_slots(law: str) -> tuple[np.ndarray, np.ndarray]:
    """The slots of the material vector in which the internal force is linear (each scales one
    additive energy term) and those in which it is nonlinear: the law's
    (:func:`~rbc_ngs.mechanics.laws.dispatch.parameter_slots`), then k_c, k_vol and J0."""
    linear, nonlinear = parameter_slots(law)
    return np.concatenate([linear, [MAT_KC, MAT_KVOL]]), np.concatenate([nonlinear, [MAT_J0]])


def material_vector(params: MembraneParameters) -> np.ndarray:
    """Every constant of `params` that the element kernels see, in their units (slots: those of
    :func:`~rbc_ngs.mechanics.laws.dispatch.law_coefficients`, then MAT_KC, MAT_KVOL, MAT_J0).

    The model depends on a membrane parameter only through this vector, so a derivative with
    respect to any parameter is a derivative along it (:meth:`ShellModel.internal_force_derivative`).
    """
    z = np.zeros(N_MATERIAL)
    z[:N_COEFFS] = law_coefficients(params)
    z[MAT_KC] = params.bending_modulus / ENERGY
    z[MAT_KVOL] = params.volume_penalty * LENGTH_UNIT**3 / ENERGY
    if params.spontaneous_curvature != "reference":
        z[MAT_J0] = float(params.spontaneous_curvature) * LENGTH_UNIT
    return z


class InadmissibleState(ValueError):
    """Raised by forces/tangent when some element is inadmissible (energy = inf: a spectrin link
    beyond its contour length or a collapsed/inverted element)."""


def _patches(triangles, n_vertices):
    """Patch (Fig. 3) of every element: its vertices and those opposite its edges, (m, 6), after
    checking that the mesh is a closed, consistently oriented 2-manifold (ValueError 'triangles')."""
    m = len(triangles)
    tail = triangles.ravel()                                  # half-edge (i -> i+1) of triangle t
    head = np.roll(triangles, -1, axis=1).ravel()
    third = np.roll(triangles, -2, axis=1).ravel()
    key = tail * n_vertices + head
    order = np.argsort(key)
    if np.any(np.diff(key[order]) == 0):
        raise ValueError("triangles: an edge is used twice in the same direction (inconsistent "
                         "orientation or more than two triangles per edge)")
    twin_key = head * n_vertices + tail
    pos = np.searchsorted(key[order], twin_key)
    pos = np.minimum(pos, len(key) - 1)
    twin = order[pos]
    if np.any(key[twin] != twin_key):
        raise ValueError("triangles: the surface is not closed (an edge belongs to only one triangle)")
    opposite = third[twin].reshape(m, 3)   # across edges V1V2, V2V3, V3V1
    # patch order: V1 V2 V3, V4 (across V2V3), V5 (across V3V1), V6 (across V1V2)
    patches = np.column_stack([triangles, opposite[:, 1], opposite[:, 2], opposite[:, 0]])
    if np.any(np.diff(np.sort(patches, axis=1), axis=1) == 0):
        raise ValueError("triangles: a curvature patch (element + 3 opposite vertices, Fig. 3) repeats "
                         "a vertex (a vertex shared by only three triangles?)")
    return patches


def cst_reference(X, triangles):
    """Reference data of the constant-strain triangles (eqs 48, 50-53; fact i of shell.py): the
    maps M (m, 3, 3) with E = M (a.a, a.b, b.b) - (1/2, 1/2, 0) in the frame (48) of each
    reference triangle (a, b its current edges from V1) and the reference areas A0 (m,), in the
    units of `X`. ValueError for a degenerate triangle."""
    X = X[triangles]
    e1, e2 = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]
    nrm = np.cross(e1, e2)
    A0 = 0.5 * np.linalg.norm(nrm, axis=1)
    if np.any(A0 <= 1e-12 * np.max(A0)):
        raise ValueError("triangles: degenerate (zero-area) triangle in the reference mesh")
    g1 = e1 / np.linalg.norm(e1, axis=1)[:, None]                      # eq. (48)
    g2 = np.cross(nrm / (2 * A0)[:, None], g1)
    Dm = np.stack([np.stack([np.einsum("ij,ij->i", e, g) for e in (e1, e2)], axis=1)
                   for g in (g1, g2)], axis=1)                          # Dm[:, alpha, (a|b)]
    Bi = np.linalg.inv(Dm)                                              # F = [a b] Bi
    b2, b3 = Bi[:, 0, :], Bi[:, 1, :]                                   # rows: grad N2, grad N3
    M = np.empty((len(X), 3, 3))
    for I, (al, be, s) in enumerate(((0, 0, 0.5), (1, 1, 0.5), (0, 1, 1.0))):
        M[:, I, 0] = s * b2[:, al] * b2[:, be]
        M[:, I, 1] = s * (b2[:, al] * b3[:, be] + b3[:, al] * b2[:, be])
        M[:, I, 2] = s * b3[:, al] * b3[:, be]
    return M, A0


def cst_strain(x, triangles, M):
    """Green-Lagrange strain per triangle, Voigt (E11, E22, 2E12) in the frame (48) (eq. 53), of
    the current positions `x` (units of :func:`cst_reference`)."""
    t = x[triangles]
    a, b = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    gram = np.stack([np.einsum("ij,ij->i", a, a), np.einsum("ij,ij->i", a, b),
                     np.einsum("ij,ij->i", b, b)], axis=1)
    return np.einsum("eij,ej->ei", M, gram) - np.array([0.5, 0.5, 0.0])


class ShellTangent:
    """Consistent tangent K = K_sparse + c g g^T (eqs 44, 46), SI units (N/m).

    `sparse` (scipy CSR, 3n x 3n, node-major dofs) holds the element stiffness and the volume term
    k_vol (V - V0)/V0 hess V; the rank-one volume part has `volume_coefficient` c = k_vol/V0 and
    `volume_gradient` g = grad V (m^2).  ``K @ v`` applies both.
    """

    def __init__(self, sparse, volume_coefficient, volume_gradient, factorisation=None):
        self.sparse = sparse
        self.volume_coefficient = float(volume_coefficient)
        self.volume_gradient = volume_gradient
        self.shape = sparse.shape
        self.factorisation = factorisation

    def __matmul__(self, v):
        v = np.asarray(v, dtype=float)
        g = self.volume_gradient
        if v.ndim == 1:
            return self.sparse @ v + self.volume_coefficient * g * vector_dot(g, v)
        return self.sparse @ v + self.volume_coefficient * np.outer(g, g @ v)

    dot = __matmul__

    def toarray(self):
        """Dense matrix (small problems and tests only)."""
        g = self.volume_gradient
        return self.sparse.toarray() + self.volume_coefficient * np.outer(g, g)

    def solver(self, fixed=None, transform=None):
        """Factorise the constrained tangent once; returns solve(r) -> du (3n,), eqs (44)-(46).

        Constraints: `fixed` (int array of dofs with du = 0) or, more generally, du = T u~ with a
        sparse `transform` T (3n x k) (e.g. rigid beads sharing one dof); solve(r) returns
        T (T^T K T)^-1 T^T r, with T^T K T = A + c h h^T, A = T^T K_sparse T and h = T^T g, solved
        by `factorisation` (a :class:`~rbc_ngs.la.SparseLDLT`; the model passes its own, which reuses the
        sparsity pattern and the last factorisation from one tangent to the next).  Raises
        :class:`~rbc_ngs.la.SingularTangent` (a ValueError) if A is singular.
        """
        ndof = self.shape[0]
        if fixed is not None and transform is not None:
            raise ValueError("fixed, transform: give one of them, not both")
        if transform is None:
            fixed = np.zeros(0, int) if fixed is None else np.asarray(fixed, dtype=np.int64).ravel()
            if fixed.size and (fixed.min() < 0 or fixed.max() >= ndof):
                raise ValueError(f"fixed: dof indices must lie in [0, {ndof}), got "
                                 f"[{fixed.min()}, {fixed.max()}]")
            free = np.setdiff1d(np.arange(ndof), fixed)
            T = sp.csr_matrix((np.ones(free.size), (free, np.arange(free.size))), shape=(ndof, free.size))
        else:
            T = sp.csr_matrix(transform)
            if T.shape[0] != ndof:
                raise ValueError(f"transform: must have {ndof} rows, got shape {T.shape}")
        factorise = self.factorisation if self.factorisation is not None else SparseLDLT()
        solve_reduced = factorise(factorise.reduce(self.sparse, T), T.T @ self.volume_gradient,
                                  self.volume_coefficient)

        def solve(r):
            return T @ solve_reduced(T.T @ np.asarray(r, dtype=float).ravel())

        return solve

    def solve(self, r, fixed=None, transform=None):
        """du with K du = r under the constraints of :meth:`solver`."""
        return self.solver(fixed=fixed, transform=transform)(r)


class ShellModel:
    """Closed membrane discretised with the rotation-free corotational shell element (§4.2).

    ShellModel(vertices (n, 3) m, triangles (m, 3) int, params: MembraneParameters).  The surface must
    be a closed, consistently and outward oriented 2-manifold.  Displacements u are (n, 3) in m.
    """

    def __init__(self, vertices, triangles, params: MembraneParameters | None = None):
        params = MembraneParameters() if params is None else params
        X = np.asarray(vertices, dtype=float)
        if X.ndim != 2 or X.shape[1] != 3 or len(X) < 4:
            raise ValueError(f"vertices: expected shape (n >= 4, 3), got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("vertices: must be finite")
        tri = np.asarray(triangles)
        if tri.ndim != 2 or tri.shape[1] != 3 or len(tri) < 4 or not np.issubdtype(tri.dtype, np.integer):
            raise ValueError(f"triangles: expected an integer array of shape (m >= 4, 3), got "
                             f"{tri.dtype} {tri.shape}")
        tri = tri.astype(np.int64)
        n = len(X)
        if tri.min() < 0 or tri.max() >= n:
            raise ValueError(f"triangles: vertex indices must lie in [0, {n})")
        if np.any((tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 2] == tri[:, 0])):
            raise ValueError("triangles: a triangle repeats a vertex")
        if np.unique(tri).size != n:
            raise ValueError("vertices: every vertex must belong to a triangle")
        self.params = params
        self.vertices = X            # reference positions (m)
        self.triangles = tri
        self.patches = _patches(tri, n)
        self.n_vertices = n
        self.euler_characteristic = n - (3 * len(tri)) // 2 + len(tri)
        self._X = X / LENGTH_UNIT
        self._setup_reference()
        self._setup_pattern()
        self._factorisation = SparseLDLT()  # the tangents share one sparsity pattern
        self._kept = None                   # see _first_order
        self.reference_volume = self.volume(np.zeros_like(X))
        if not self.reference_volume > 0.0:
            raise ValueError("triangles: the enclosed volume is not positive (orientation must be outward)")
        self.reference_area = self.area(np.zeros_like(X))
        self._V0 = self.reference_volume / LENGTH_UNIT**3
        self._kvol = self._material[MAT_KVOL]
        self._J0 = np.zeros(len(tri))
        J_ref = self._run(self._X, 0)[1]
        if not np.all(np.isfinite(J_ref)):
            raise ValueError("triangles: degenerate curvature patch (the paraboloid fit (56) is "
                             "singular, e.g. at a vertex shared by only three triangles)")
        if params.spontaneous_curvature == "reference":
            self._J0 = J_ref
        else:
            self._J0 = np.full(len(tri), float(params.spontaneous_curvature) * LENGTH_UNIT)

    # ----------------------------------------------------------------------------- set-up
    def _setup_reference(self):
        """Reference CST data (fact i of shell.py, :func:`cst_reference`) and the material."""
        self._M, self._A0 = cst_reference(self._X, self.triangles)
        self._material = material_vector(self.params)
        self.contour_lengths, self._coeffs = network.element_coefficients(  # L_max (m), rows
            self.params, self.vertices, self.triangles)
        self._w_scale = LENGTH_UNIT**2 / ENERGY          # J/m^2 -> aJ/um^2
        self._kc = self._material[MAT_KC]

    def _setup_pattern(self):
        """Element dofs (m, 18) and the COO -> CSR map of the 18x18 element blocks (computed once)."""
        m = len(self.patches)
        ndof = 3 * self.n_vertices
        self._dofs = (3 * self.patches[:, :, None] + np.arange(3)).reshape(m, 18)
        rows = np.repeat(self._dofs, 18, axis=1).ravel()
        cols = np.tile(self._dofs, (1, 18)).ravel()
        keys, self._csr_map = np.unique(rows * ndof + cols, return_inverse=True)
        r, c = np.divmod(keys, ndof)
        self._indptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=ndof))])
        self._indices = c.astype(np.int32)
        self._csr_map = self._csr_map.astype(np.int64)

    # ----------------------------------------------------------------------------- kernels
    def _positions(self, u):
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n_vertices, 3):
            raise ValueError(f"u: expected shape ({self.n_vertices}, 3), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError("u: must be finite")
        return self._X + u / LENGTH_UNIT

    def _run(self, x, order, pressure=0.0, material=None):
        """Element loop; `material` (a material vector) replaces the model's own constants."""
        coeffs, kc, J0 = self._coeffs, self._kc, self._J0
        if material is not None:
            coeffs = network.repeated(self.params, material[:N_COEFFS], len(coeffs))
            kc = material[MAT_KC]
            J0 = J0 + (material[MAT_J0] - self._material[MAT_J0])
        m = len(self.patches)
        energies = np.empty((m, 2))
        J = np.empty(m)
        fe = np.empty((m, 18) if order >= 1 else (0, 18))
        Ke = np.empty((m, 18, 18) if order >= 2 else (0, 18, 18))
        shell.assemble_elements(x, self.patches, self._M, self._A0, J0, coeffs,
                                self._w_scale, kc, pressure, order, energies, J, fe, Ke)
        return energies, J, fe, Ke

    def _volume(self, x):
        """V = sum (1/6) x1 . (x2 x x3) (internal units) and grad V (3n,)."""
        t = x[self.triangles]
        V = np.einsum("ij,ij->", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0
        g = np.stack([np.cross(t[:, 1], t[:, 2]), np.cross(t[:, 2], t[:, 0]),
                      np.cross(t[:, 0], t[:, 1])], axis=1) / 6.0
        dofs = (3 * self.triangles[:, :, None] + np.arange(3)).ravel()
        return V, np.bincount(dofs, g.ravel(), minlength=3 * self.n_vertices)

    def _pressure(self, V):
        """k_vol (V - V0)/V0, eq. (43)."""
        return self._kvol * (V - self._V0) / self._V0

    def _check(self, energies):
        if not np.all(np.isfinite(energies)):
            bad = np.flatnonzero(~np.isfinite(energies).all(axis=1))
            raise InadmissibleState(f"u: {bad.size} inadmissible element(s) (energy = inf), e.g. "
                                    f"element {bad[0]}: a link beyond its contour length or an "
                                    "inverted element")

    # ----------------------------------------------------------------------------- public API
    def _first_order(self, x):
        """(V, energies, element forces) at positions x, the last ones kept: Newton's line search
        evaluates the energy at the state whose force it needs next, so both come from one pass."""
        kept = self._kept
        if kept is None or not np.array_equal(kept[0], x):
            V, _ = self._volume(x)
            energies, _, fe, _ = self._run(x, 1, self._pressure(V))
            kept = self._kept = (x.copy(), V, energies, fe)
        return kept[1:]

    def energy(self, u):
        """Energies (J): 'in_plane' (eq. 19, 31), 'bending' (eq. 34: kc part + kg 2 pi chi_Euler),
        'volume' (eq. 20), 'total'.  inf if some element is inadmissible."""
        x = self._positions(u)
        V, energies, _ = self._first_order(x)
        energies = energies.copy()
        energies[~np.isfinite(energies)] = np.inf
        w_in = energies[:, 0].sum() * ENERGY
        w_b = energies[:, 1].sum() * ENERGY + 2.0 * math.pi * self.euler_characteristic \
            * self.params.gaussian_modulus
        w_v = 0.5 * self._kvol * (V - self._V0) ** 2 / self._V0 * ENERGY
        return {"in_plane": float(w_in), "bending": float(w_b), "volume": float(w_v),
                "total": float(w_in + w_b + w_v)}

    def internal_force(self, u):
        """Gradient of energy(u)['total'] (eqs 40-43), (n, 3) in N."""
        _, energies, fe = self._first_order(self._positions(u))
        self._check(energies)
        f = np.bincount(self._dofs.ravel(), fe.ravel(), minlength=3 * self.n_vertices)
        return f.reshape(-1, 3) * FORCE

    def internal_force_derivative(self, u, direction):
        """d q_int / dt at fixed u (n, 3) along a path z(t) of material vectors with
        ``direction`` = dz/dt (:func:`material_vector`), e.g. dz/dp for a membrane parameter p.

        q_int is linear in the slots that scale one additive energy term (the WLC and hydrostatic
        constants, k_surf, the moduli of a phenomenological law, k_c, k_vol): their part is the
        force of the material vector holding ``direction`` there and the model's values elsewhere
        -- exact, one force evaluation.  Along x0, q and a numeric J0 it is a central difference of the force at fixed u, with the step
        that changes these slots by 1e-6 of their size (truncation ~1e-12, rounding ~1e-10, relative).
        """
        direction = np.asarray(direction, dtype=float)
        if direction.shape != (N_MATERIAL,) or not np.all(np.isfinite(direction)):
            raise ValueError(f"direction: expected {N_MATERIAL} finite values")
        x = self._positions(u)
        V, _ = self._volume(x)
        z = self._material

        def force(material):
            energies, _, fe, _ = self._run(x, 1, material[MAT_KVOL] * (V - self._V0) / self._V0,
                                           material)
            self._check(energies)
            return np.bincount(self._dofs.ravel(), fe.ravel(), minlength=3 * self.n_vertices)

        linear_slots, nonlinear_slots = _material_slots(self.params.law)
        linear = z.copy()
        linear[linear_slots] = direction[linear_slots]
        df = force(linear)
        nonlinear = np.zeros(N_MATERIAL)
        nonlinear[nonlinear_slots] = direction[nonlinear_slots]
        if np.any(nonlinear):
            size = np.maximum(np.abs(z[nonlinear_slots]), 1.0)
            t = 1e-6 / np.max(np.abs(nonlinear[nonlinear_slots]) / size)
            df += (force(z + t * nonlinear) - force(z - t * nonlinear)) / (2.0 * t)
        return df.reshape(-1, 3) * FORCE

    def forget_factorisation(self) -> None:
        """Start the next tangent solves afresh: no factorisation of an earlier tangent is kept to
        precondition them (:class:`~rbc_ngs.la.SparseLDLT`), e.g. so that a run resumed from a checkpoint
        repeats the uninterrupted one."""
        self._factorisation.forget()

    def tangent(self, u):
        """Consistent tangent (eqs 44-46, A.15-A.16) as a :class:`ShellTangent` (SI)."""
        x = self._positions(u)
        V, gV = self._volume(x)
        energies, _, _, Ke = self._run(x, 2, self._pressure(V))
        self._check(energies)
        data = np.empty(self._indices.size)
        shell.scatter_add(self._csr_map, Ke.ravel(), data)
        ndof = 3 * self.n_vertices
        K = sp.csr_matrix((data * STIFFNESS, self._indices, self._indptr), shape=(ndof, ndof))
        return ShellTangent(K, self._kvol / self._V0 * ENERGY / LENGTH_UNIT**6, gV * LENGTH_UNIT**2,
                            self._factorisation)

    def volume(self, u):
        """Enclosed volume (m^3)."""
        return self._volume(self._positions(u))[0] * LENGTH_UNIT**3

    def _element_areas(self, x):
        t = x[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)

    def area(self, u):
        """Surface area (m^2)."""
        return self._element_areas(self._positions(u)).sum() * LENGTH_UNIT**2

    def element_areal_stretch(self, u):
        """alpha = A/A0 per element (eq. 26/30)."""
        return self._element_areas(self._positions(u)) / self._A0

    def _strain(self, u):
        """Green-Lagrange strain per element, Voigt (E11, E22, 2E12) in the frame (48) (eq. 53)."""
        return cst_strain(self._positions(u), self.triangles, self._M)

    def element_principal_stretches(self, u):
        """Principal stretches (lambda1 >= lambda2) per element, (m, 2)."""
        E = self._strain(u)
        C = np.stack([1 + 2 * E[:, 0], E[:, 2], E[:, 2], 1 + 2 * E[:, 1]], axis=1).reshape(-1, 2, 2)
        return np.sqrt(np.linalg.eigvalsh(C)[:, ::-1])

    def element_tension(self, u):
        """Principal Cauchy membrane tensions (N/m, descending) per element: eigenvalues of
        sigma = F S F^T / alpha with S from eq. (32) (or the law of the parameters)."""
        E = self._strain(u)
        S = np.array([in_plane_response(e, c)[1] for e, c in zip(E, self._coeffs)])
        C = np.stack([1 + 2 * E[:, 0], E[:, 2], E[:, 2], 1 + 2 * E[:, 1]], axis=1).reshape(-1, 2, 2)
        Sm = np.stack([S[:, 0], S[:, 2], S[:, 2], S[:, 1]], axis=1).reshape(-1, 2, 2)
        # eigenvalues of F S F^T / alpha equal those of C S / alpha (similar matrices)
        alpha = np.sqrt(np.linalg.det(C))
        ev = np.linalg.eigvals(C @ Sm).real / alpha[:, None]
        return np.sort(ev, axis=1)[:, ::-1]

    def element_curvature(self, u):
        """Total curvature J (1/m) per element (eq. 57; J = -2/R on an outward sphere)."""
        return self._run(self._positions(u), 0)[1] / LENGTH_UNIT


def compile_kernels() -> float:
    """Compile (or load from numba's on-disk cache) every shell kernel by evaluating the energy,
    the internal force and the tangent of a small sphere; returns the seconds it took. The first
    call after an installation compiles them, which takes a while; ``make`` does it once at
    install time so that no run pays for it."""
    import time

    from ..geometry import icosphere
    from ..params import MembraneParameters

    start = time.perf_counter()
    vertices, triangles = icosphere(1, radius=4e-6)
    model = ShellModel(vertices, triangles, MembraneParameters())
    u = 1e-9 * vertices / 4e-6
    model.energy(u), model.internal_force(u), model.tangent(u)
    return time.perf_counter() - start
