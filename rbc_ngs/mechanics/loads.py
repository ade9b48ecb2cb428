"""Loads on the membrane triangulation and the energy of a frozen membrane stress.

Nodal loads work-conjugate to a traction on the current triangles (eq. (42)), the area gradients
and Hessians of flat triangles, the nodal loads of an isotropic in-plane membrane stress (eqs. (1),
(3), (5)) and :class:`MembraneTension`, a shell model plus that stress's work on the area change
(its stiffness part of the tangent). The coupled problem (:mod:`rbc_ngs.coupling`) and the
tweezers experiment use them; they depend on the triangulation alone.
"""
from __future__ import annotations

import numpy as np

from .model import ShellTangent


def consistent_nodal_loads(vertices, triangles, traction) -> np.ndarray:
    """Nodal loads work-conjugate to the P1-interpolated traction on the current triangles, eq. (42).

    With f = Σ_j N_j f_j on triangle e of current area A_e, q_i = ∫ N_i f dA = Σ_j M_ij f_j and
    ∫ N_i N_j dA = A_e (1 + δ_ij)/12, i.e. q_i = A_e (f_i + f_a + f_b + f_c)/12. `vertices` (n, 3)
    in m, `traction` (n, 3) in N/m² at the vertices; the result (n, 3) is in N.
    """
    x = np.asarray(vertices, dtype=float)
    tri = np.asarray(triangles, dtype=np.int64)
    f = np.asarray(traction, dtype=float)
    if f.shape != x.shape:
        raise ValueError(f"traction must have the shape of vertices {x.shape}, got {f.shape}")
    area = 0.5 * np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]),
                                axis=1)
    total = f[tri].sum(axis=1)
    loads = np.zeros_like(f)
    for k in range(3):
        np.add.at(loads, tri[:, k], (area / 12.0)[:, None] * (f[tri[:, k]] + total))
    return loads


def area_gradients(vertices, triangles) -> np.ndarray:
    """∂A_e/∂x_k (m) of the flat triangles' areas, shape (m, 3, 3): for triangle (x0, x1, x2) with
    unit normal n̂, ∂A/∂x_k = ½ n̂ × (x_{k+2} − x_{k+1}) (indices mod 3) — half the in-plane
    outward normal of the edge opposite vertex k times its length."""
    x = np.asarray(vertices, dtype=float)[np.asarray(triangles, dtype=np.int64)]
    normal = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    unit = normal / np.linalg.norm(normal, axis=1, keepdims=True)
    opposite = np.roll(x, -2, axis=1) - np.roll(x, -1, axis=1)       # x_{k+2} − x_{k+1}
    return 0.5 * np.cross(unit[:, None, :], opposite)


def tension_nodal_loads(vertices, triangles, tension) -> np.ndarray:
    """Nodal loads (N, shape (n, 3)) of an isotropic in-plane membrane stress t_e (N/m, one value
    per triangle) on the current triangles: q_i = −Σ_e t_e ∂A_e/∂x_i.

    Eqs. (1) and (3): the membrane term of the electric energy varies as
    δE = ∫_Γ t_Γ div_τ δs dA, and div_τ δs dA = δ(dA), so with t frozen (the fixed point
    re-evaluates it on every geometry, as it does the tractions) δE = Σ_e t_e δA_e; by eq. (42)
    −q·δa = δE, i.e. q_i = −Σ_e t_e ∂A_e/∂x_i. A negative t (eq. (5): ⟨t_Γ⟩ = −¼ C ``|[Ψ]|²`` < 0)
    therefore pushes the vertices towards larger area. Each element's loads are those of a
    function of its area, so they have zero resultant and zero moment (rigid-motion invariance);
    on a closed triangulation inscribed in a sphere of radius R with uniform t,
    Σ_i q_i·x_i/R = −2tA/R (A is homogeneous of degree 2 in x): the pressure-equivalent −2t/R.
    """
    t = np.asarray(tension, dtype=float)
    tri = np.asarray(triangles, dtype=np.int64)
    if t.shape != (len(tri),) or not np.all(np.isfinite(t)):
        raise ValueError(f"tension must be a finite array of one value per triangle "
                         f"({len(tri)},) in N/m, got shape {t.shape}")
    element = -t[:, None, None] * area_gradients(vertices, tri)
    loads = np.zeros(np.shape(vertices))
    for k in range(3):
        np.add.at(loads, tri[:, k], element[:, k])
    return loads


def _cross_matrices(a) -> np.ndarray:
    """S(a) with S(a) b = a × b, for a of shape (..., 3): shape (..., 3, 3)."""
    z = np.zeros(a.shape[:-1])
    return np.stack([np.stack([z, -a[..., 2], a[..., 1]], axis=-1),
                     np.stack([a[..., 2], z, -a[..., 0]], axis=-1),
                     np.stack([-a[..., 1], a[..., 0], z], axis=-1)], axis=-2)


# c[k, j] = ∂e_k/∂x_j for the edge e_k = x_{k+2} − x_{k+1} opposite vertex k
_EDGE_SIGNS = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])


def area_hessians(vertices, triangles) -> np.ndarray:
    """∂²A_e/∂x_k∂x_j (dimensionless) of the flat triangles' areas, shape (m, 9, 9), rows and
    columns (vertex k, component a) as 3 k + a.

    With n = (x1 − x0) × (x2 − x0) = 2A n̂, ∂n/∂x_j = S(e_j) (S(a) b = a × b, e_j the edge
    x_{j+2} − x_{j+1} opposite vertex j) and ∂A/∂x_k = −½ S(e_k) n̂ (:func:`area_gradients`):
    ∂²A/∂x_k∂x_j = −S(e_k) (I − n̂ n̂ᵀ) S(e_j) / (4A) + ½ c_kj S(n̂), c_kj = ∂e_k/∂x_j = ±1, 0.
    """
    x = np.asarray(vertices, dtype=float)[np.asarray(triangles, dtype=np.int64)]
    normal = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    twice_area = np.linalg.norm(normal, axis=1)
    unit = normal / twice_area[:, None]
    edges = _cross_matrices(np.roll(x, -2, axis=1) - np.roll(x, -1, axis=1))   # S(e_k)
    projector = np.eye(3) - unit[:, :, None] * unit[:, None, :]
    hessian = -np.einsum("ekab,ebc,ejcd->ekajd", edges, projector, edges) \
        / (2.0 * twice_area)[:, None, None, None, None]
    hessian += 0.5 * _EDGE_SIGNS[None, :, None, :, None] \
        * _cross_matrices(unit)[:, None, :, None, :]
    return hessian.reshape(len(x), 9, 9)


class MembraneTension:
    """`model` plus the work of a frozen isotropic membrane stress t_e (N/m, one value per
    triangle) on the area change, E_t(u) = Σ_e t_e (A_e(x) − A_e(X)), x = X + u: the energy of the
    stress of eq. (5), δE_t = ∫_Γ t_Γ div_τ δs dA (eq. (3)), whose force −∂E_t/∂x is
    :func:`tension_nodal_loads`.

    As a dead load those forces miss their stiffness ∂²E_t/∂x² = Σ_e t_e ∂²A_e/∂x²
    (:func:`area_hessians`), which for t < 0 is negative (the stress grows the area; with it
    frozen, an in-plane compression); here it is part of the tangent, so Newton and its line
    search see the total potential energy. The fixed point re-evaluates t_e on each new geometry,
    as it does the tractions. Provides the interface of
    :func:`rbc_ngs.mechanics.newton.solve_load_steps`: ``vertices``, ``energy(u)`` (the model's
    terms, ``'tension'`` and ``'total'``), ``internal_force(u)``, ``tangent(u)`` (the model's
    tangent with the tension's Hessian added to its sparse part); ``loads(u)`` are the tension's
    nodal loads q_t (N), so that internal_force = model.internal_force − q_t.
    """

    def __init__(self, model, triangles, tension):
        self.model = model
        self.vertices = model.vertices
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.tension = np.asarray(tension, dtype=float)
        if self.tension.shape != (len(self.triangles),) or not np.all(np.isfinite(self.tension)):
            raise ValueError(f"tension must be a finite array of one value per triangle "
                             f"({len(self.triangles)},) in N/m, got shape {self.tension.shape}")
        self._reference_areas = self._areas(np.zeros_like(self.vertices))
        dofs = (3 * self.triangles[:, :, None] + np.arange(3)).reshape(-1, 9)
        self._rows = np.repeat(dofs, 9, axis=1).ravel()
        self._cols = np.tile(dofs, (1, 9)).ravel()

    def _areas(self, u):
        x = (self.vertices + u)[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)

    def loads(self, u) -> np.ndarray:
        """The tension's nodal loads q_t = −∂E_t/∂x (N, (n, 3)) at u."""
        return tension_nodal_loads(self.vertices + u, self.triangles, self.tension)

    def energy(self, u) -> dict:
        energies = dict(self.model.energy(u))
        energies["tension"] = float(self.tension @ (self._areas(u) - self._reference_areas))
        energies["total"] += energies["tension"]
        return energies

    def internal_force(self, u) -> np.ndarray:
        return self.model.internal_force(u) - self.loads(u)

    def tangent(self, u):
        import scipy.sparse as sp

        K = self.model.tangent(u)
        values = self.tension[:, None, None] * area_hessians(self.vertices + u, self.triangles)
        n = K.sparse.shape[0]
        stiffness = sp.csr_matrix((values.ravel(), (self._rows, self._cols)), shape=(n, n))
        # the stiffness's pattern lies in the shell's (a triangle's vertices are in its patch):
        # the model's factorisation, which reuses that pattern, serves the sum as well
        return ShellTangent(K.sparse + stiffness, K.volume_coefficient, K.volume_gradient,
                            K.factorisation)
