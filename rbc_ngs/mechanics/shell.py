"""Rotation-free corotational shell element (§4.2.2, App. A): numba kernels and a plain-numpy reference.

Patch (Fig. 3).  Element V1V2V3 plus the vertices opposite its edges: V4 across V2V3, V5 across V3V1,
V6 across V1V2 (patch order 0..5).  The element energy is a scalar function of the 18 current patch
coordinates::

    W_e = A0 w(E) + A kc/2 (J - J0)^2                               eqs (19), (31), (34), (41)

(the Gaussian term kg K is handled globally, see :mod:`rbc_ngs.mechanics.model`).

Corotational filter as invariants.  The filter of App. A removes the element's rigid motion
(polar-decomposition rotation R, centroid reference point, mean-displacement translation; conditions
(49)).  Everything the element needs is invariant under that motion, and we exploit two facts (both
verified against :func:`reference_element`, which follows App. A literally):

(i)  The CST strain (50)-(53) in the corotated frame is E = 1/2 (F^T F - I), F the 3x2 map from the
     reference triangle's local 2-D frame (g1 along the REFERENCE V2 - V1, eq. 48) to the current
     triangle -- independent of R.  Lattice angles theta of eq. (31) are measured from g1.  With
     a = x2 - x1, b = x3 - x1, F^T F is linear in the Gram entries a.a, a.b, b.b.
(ii) The paraboloid (55)-(57) fitted to the 6 nodes in a frame at the current centroid with z along
     the current normal has J = tr chi and K = det chi independent of the frame's in-plane orientation
     (the basis {1, x, y, x^2, y^2, xy} is closed under in-plane rotation).  The interpolant vanishes
     at V1, V2, V3 (eq. 49: z1 = z2 = z3 = 0), so it is z = sum_i alpha_i L_j L_k with barycentric
     coordinates L of the current triangle ((i, j, k) cyclic); the fit (56) at V4, V5, V6 is the 3x3
     system Phi alpha = z and chi = sum_i alpha_i (g_j g_k + g_k g_j), g_i = grad L_i, so
     J = 2 sum_i alpha_i g_j.g_k with ``g_i.g_j = u_i.u_j / |a x b|^2`` (u_i the edge opposite V_i).

Hence the element energy is a function of 12 rigid-motion invariants of the patch vectors
f_k = x_k - x1 (a = f_2, b = f_3)::

    pi = (a.a, a.b, b.b, a.f4, a.f5, a.f6, b.f4, b.f5, b.f6, [a b f4], [a b f5], [a b f6])

([.] the triple product; the normal heights are ``z_m = [a b f_m] / |a x b|``, the projected
barycentric coordinates follow from the Gram system).  Invariance under rigid motions is exact by
construction.

Differentiation.  Stage 1: pi(x) are polynomials (quadratic, cubic) with closed-form gradient
d pi/dx (12x18) and Hessians.  Stage 2: W_e(pi) is evaluated in second-order forward-mode numbers
(value, gradient, Hessian in the 12 invariants); the 3x3 fit is differentiated implicitly
(d alpha = Phi^-1 (dz - dPhi alpha)).  The chain rule gives
grad_x W = (dpi/dx)^T grad_pi W and hess_x W = (dpi/dx)^T hess_pi W (dpi/dx) + sum_a dW/dpi_a hess pi_a,
the same forces and tangent as the projector route (A.13)-(A.16) with its geometric stiffness
(A.16), since both differentiate the same function of the 18 coordinates.

Units inside the kernels: lengths in um, energies in aJ = pN um (see ``model.py``).

Sign convention: z is measured along the normal of V1V2V3 (outward for an outward-oriented closed
mesh), so a sphere of radius R has J = -2/R and K = 1/R^2.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .laws import in_plane_energy, in_plane_response

N_INV = 12  # number of invariants pi

# invariant a -> its vectors (p, q[, r]) as 0-based patch rows v = 1..5, i.e. f_v = x[v] - x[0]
# (a = row 1, b = row 2, f4..f6 = rows 3..5)
_DOTS = np.array([[1, 1], [1, 2], [2, 2], [1, 3], [1, 4], [1, 5], [2, 3], [2, 4], [2, 5]])
_TRIPLES = np.array([[1, 2, 3], [1, 2, 4], [1, 2, 5]])


# ---------------------------------------------------------------------------------------------
# Second-order forward-mode numbers (value, gradient, Hessian), stored in an arena ws = (value (c,),
# gradient (c, n), Hessian (c, nh, nh), top) and referred to by slot index, so that no operation
# allocates.  n = 0 or nh = 0 switches that order off: the same code gives value / gradient / both.
# ---------------------------------------------------------------------------------------------
ARENA = 96  # slots per element evaluation (the element uses < 80)


@numba.njit(cache=True)
def arena(n, nh):
    return (np.empty(ARENA), np.empty((ARENA, n)), np.empty((ARENA, nh, nh)), np.zeros(1, np.int64))


@numba.njit(cache=True)
def _new(ws):
    k = ws[3][0]
    ws[3][0] = k + 1
    return k


@numba.njit(cache=True)
def _var(ws, value, i):
    """Independent variable number i."""
    v, g, H, _ = ws
    k = _new(ws)
    v[k] = value
    g[k, :] = 0.0
    if i < g.shape[1]:
        g[k, i] = 1.0
    H[k] = 0.0
    return k


@numba.njit(cache=True)
def _lin(ws, a, ca, b, cb, c0):
    """ca a + cb b + c0."""
    v, g, H, _ = ws
    k = _new(ws)
    v[k] = ca * v[a] + cb * v[b] + c0
    for i in range(g.shape[1]):
        g[k, i] = ca * g[a, i] + cb * g[b, i]
    for i in range(H.shape[1]):
        for j in range(H.shape[2]):
            H[k, i, j] = ca * H[a, i, j] + cb * H[b, i, j]
    return k


@numba.njit(cache=True)
def _mul(ws, a, b):
    v, g, H, _ = ws
    k = _new(ws)
    v[k] = v[a] * v[b]
    for i in range(g.shape[1]):
        g[k, i] = v[a] * g[b, i] + v[b] * g[a, i]
    for i in range(H.shape[1]):
        for j in range(H.shape[2]):
            H[k, i, j] = v[a] * H[b, i, j] + v[b] * H[a, i, j] + g[a, i] * g[b, j] + g[b, i] * g[a, j]
    return k


@numba.njit(cache=True)
def _fn(ws, a, f0, f1, f2):
    """f(a) given f(a), f'(a), f''(a)."""
    v, g, H, _ = ws
    k = _new(ws)
    v[k] = f0
    for i in range(g.shape[1]):
        g[k, i] = f1 * g[a, i]
    for i in range(H.shape[1]):
        for j in range(H.shape[2]):
            H[k, i, j] = f1 * H[a, i, j] + f2 * g[a, i] * g[a, j]
    return k


@numba.njit(cache=True)
def _inv3(A):
    """Inverse of a 3x3 matrix (adjugate / determinant)."""
    B = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            i1, i2, j1, j2 = (j + 1) % 3, (j + 2) % 3, (i + 1) % 3, (i + 2) % 3
            B[i, j] = A[i1, j1] * A[i2, j2] - A[i1, j2] * A[i2, j1]
    return B / (A[0, 0] * B[0, 0] + A[0, 1] * B[1, 0] + A[0, 2] * B[2, 0])


@numba.njit(cache=True)
def _solve3(ws, Phi, z):
    """alpha = Phi^-1 z for a 3x3 system of forward-mode numbers (slots Phi[m, i], z[m]), differentiated
    implicitly: d alpha = Phi^-1 (dz - dPhi alpha), d2 alpha = Phi^-1 (d2z - d2Phi alpha - 2 dPhi d alpha)."""
    v, g, H, _ = ws
    P = np.empty((3, 3))
    for m in range(3):
        for i in range(3):
            P[m, i] = v[Phi[m, i]]
    Pinv = _inv3(P)
    al = np.empty(3, np.int64)
    for i in range(3):
        al[i] = _new(ws)
        v[al[i]] = Pinv[i, 0] * v[z[0]] + Pinv[i, 1] * v[z[1]] + Pinv[i, 2] * v[z[2]]
        g[al[i], :] = 0.0
        H[al[i]] = 0.0
    for m in range(3):
        for k in range(g.shape[1]):
            s = g[z[m], k]
            for j in range(3):
                s -= g[Phi[m, j], k] * v[al[j]]
            for i in range(3):
                g[al[i], k] += Pinv[i, m] * s
    for m in range(3):
        for k in range(H.shape[1]):
            for l in range(H.shape[2]):
                s = H[z[m], k, l]
                for j in range(3):
                    f, a = Phi[m, j], al[j]
                    s -= H[f, k, l] * v[a] + g[f, k] * g[a, l] + g[a, k] * g[f, l]
                for i in range(3):
                    H[al[i], k, l] += Pinv[i, m] * s
    return al


# ---------------------------------------------------------------------------------------------
# Stage 1: invariants pi(x) of the patch, their gradient and their weighted Hessians.
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _cross(p, q):
    return np.array([p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0]])


@numba.njit(cache=True)
def _invariants(x):
    """pi (12,) and d pi / dx (12, 18) of the patch coordinates x (6, 3) (module docstring)."""
    f = np.empty((6, 3))
    for k in range(6):
        for c in range(3):
            f[k, c] = x[k, c] - x[0, c]
    pi = np.empty(N_INV)
    D = np.zeros((N_INV, 18))
    for a in range(9):
        p, q = _DOTS[a, 0], _DOTS[a, 1]
        pi[a] = f[p, 0] * f[q, 0] + f[p, 1] * f[q, 1] + f[p, 2] * f[q, 2]
        for c in range(3):          # d(p.q)/dx_k = P_k q + Q_k p, P_k = delta_kp - delta_k0
            D[a, 3 * p + c] += f[q, c]
            D[a, 3 * q + c] += f[p, c]
            D[a, c] -= f[p, c] + f[q, c]
    for t in range(3):
        a = 9 + t
        p, q, r = _TRIPLES[t, 0], _TRIPLES[t, 1], _TRIPLES[t, 2]
        qr, rp, pq = _cross(f[q], f[r]), _cross(f[r], f[p]), _cross(f[p], f[q])
        pi[a] = f[p, 0] * qr[0] + f[p, 1] * qr[1] + f[p, 2] * qr[2]
        for c in range(3):
            D[a, 3 * p + c] += qr[c]
            D[a, 3 * q + c] += rp[c]
            D[a, 3 * r + c] += pq[c]
            D[a, c] -= qr[c] + rp[c] + pq[c]
    return pi, D


@numba.njit(cache=True)
def _add_triple_hessian(P, Q, R, p, q, r, weight, H):
    """H += weight * d2 [p q r] / dx2 for linear vectors p = sum_k P[k] x_k (same for q, r)."""
    n = P.size
    for k in range(n):
        for l in range(n):
            for i in range(3):
                for j in range(3):
                    if i == j:
                        continue
                    c = 3 - i - j
                    eps = 1.0 if (j - i) % 3 == 1 else -1.0  # eps_{i j c}
                    # d2/dp_i dq_j = eps_ijc r_c, d2/dq_i dr_j = eps_ijc p_c, d2/dr_i dp_j = eps_ijc q_c
                    s = (P[k] * Q[l] - Q[k] * P[l]) * r[c] + (Q[k] * R[l] - R[k] * Q[l]) * p[c] \
                        + (R[k] * P[l] - P[k] * R[l]) * q[c]
                    H[3 * k + i, 3 * l + j] += weight * eps * s


@numba.njit(cache=True)
def _add_invariant_hessians(x, weights, H):
    """H += sum_a weights[a] d2 pi_a / dx2 (18x18)."""
    f = np.empty((6, 3))
    C = np.zeros((6, 6))           # C[v, k] = coefficient of node k in f_v = x_v - x_0
    for v in range(6):
        f[v] = x[v] - x[0]
        if v > 0:
            C[v, v] = 1.0
            C[v, 0] = -1.0
    for a in range(9):
        p, q = _DOTS[a, 0], _DOTS[a, 1]
        for k in range(6):
            for l in range(6):
                s = weights[a] * (C[p, k] * C[q, l] + C[q, k] * C[p, l])
                for i in range(3):
                    H[3 * k + i, 3 * l + i] += s
    for t in range(3):
        p, q, r = _TRIPLES[t, 0], _TRIPLES[t, 1], _TRIPLES[t, 2]
        _add_triple_hessian(C[p], C[q], C[r], f[p], f[q], f[r], weights[9 + t], H)


# ---------------------------------------------------------------------------------------------
# Stage 2: element energy as a function of the invariants (slots 0..11 of the arena).
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _curvature(ws):
    """Total curvature J (eq. 57) of the paraboloid (55)-(56) and the current area A = |a x b|/2,
    as forward-mode numbers in the invariants (module docstring, fact ii)."""
    aa, ab, bb = 0, 1, 2
    gram = _lin(ws, _mul(ws, aa, bb), 1.0, _mul(ws, ab, ab), -1.0, 0.0)    # |a x b|^2 = 4 A^2
    q = ws[0][gram]
    idet = _fn(ws, gram, 1.0 / q, -1.0 / q**2, 2.0 / q**3)
    isq = _fn(ws, gram, q**-0.5, -0.5 * q**-1.5, 0.75 * q**-2.5)
    Phi = np.empty((3, 3), np.int64)
    z = np.empty(3, np.int64)
    for m in range(3):                 # nodes V4, V5, V6
        af, bf, t = 3 + m, 6 + m, 9 + m
        L2 = _mul(ws, _lin(ws, _mul(ws, bb, af), 1.0, _mul(ws, ab, bf), -1.0, 0.0), idet)  # projected
        L3 = _mul(ws, _lin(ws, _mul(ws, aa, bf), 1.0, _mul(ws, ab, af), -1.0, 0.0), idet)  # barycentric
        L1 = _lin(ws, L2, -1.0, L3, -1.0, 1.0)
        Phi[m, 0] = _mul(ws, L2, L3)   # bubbles L2 L3, L3 L1, L1 L2 at node m (eq. 56)
        Phi[m, 1] = _mul(ws, L3, L1)
        Phi[m, 2] = _mul(ws, L1, L2)
        z[m] = _mul(ws, t, isq)        # height along the current normal
    alpha = _solve3(ws, Phi, z)
    # J = 2 sum alpha_i g_j.g_k: g2.g3 = -a.b/|axb|^2, g3.g1 = (a.b - a.a)/.., g1.g2 = (a.b - b.b)/..
    J = _lin(ws, _mul(ws, alpha[0], ab), -2.0, _mul(ws, alpha[1], _lin(ws, ab, 1.0, aa, -1.0, 0.0)), 2.0, 0.0)
    J = _mul(ws, _lin(ws, J, 1.0, _mul(ws, alpha[2], _lin(ws, ab, 1.0, bb, -1.0, 0.0)), 2.0, 0.0), idet)
    area = _lin(ws, _mul(ws, gram, isq), 0.5, gram, 0.0, 0.0)
    return J, area


@numba.njit(cache=True)
def _in_plane(ws, M, coeffs, w_scale):
    """w_scale * w(E) (eq. 31, or the law of `coeffs`: :mod:`rbc_ngs.mechanics.laws`) with
    E = M (a.a, a.b, b.b) - (1/2, 1/2, 0) (fact i), as a forward-mode number; S and D of the law
    give its gradient and Hessian (E is linear in the invariants)."""
    v, g, H, _ = ws
    Ev = np.empty(3)
    for I in range(3):
        Ev[I] = M[I, 0] * v[0] + M[I, 1] * v[1] + M[I, 2] * v[2] - (0.5 if I < 2 else 0.0)
    w, S, D = in_plane_response(Ev, coeffs)
    k = _new(ws)
    v[k] = w_scale * w
    g[k, :] = 0.0
    H[k] = 0.0
    if math.isfinite(w):
        for a in range(min(3, g.shape[1])):
            for I in range(3):
                g[k, a] += w_scale * S[I] * M[I, a]
        for a in range(min(3, H.shape[1])):
            for b in range(3):
                for I in range(3):
                    for K in range(3):
                        H[k, a, b] += w_scale * M[I, a] * D[I, K] * M[K, b]
    return k


@numba.njit(cache=True)
def element_energy(x, M, A0, J0, coeffs, w_scale, kc, ws, grad, hess):
    """Element energies (in-plane A0 w(E), bending A kc/2 (J - J0)^2, eqs 19, 41) and J of the patch
    coordinates x (6, 3); adds the gradient to grad (18,) and the Hessian to hess (18, 18) for the
    orders the arena ws carries (n, nh = 12 or 0; grad, hess then of size 0)."""
    pi, Dpi = _invariants(x)
    v, g, H, top = ws
    top[0] = 0
    for a in range(N_INV):
        _var(ws, pi[a], a)
    w = _in_plane(ws, M, coeffs, w_scale)
    J, area = _curvature(ws)
    dJ = _lin(ws, J, 1.0, J, 0.0, -J0)
    wb = _lin(ws, _mul(ws, area, _mul(ws, dJ, dJ)), 0.5 * kc, area, 0.0, 0.0)
    e = _lin(ws, w, A0, wb, 1.0, 0.0)
    if math.isfinite(v[e]):
        for a in range(g.shape[1]):
            for i in range(18):
                grad[i] += Dpi[a, i] * g[e, a]
        if H.shape[1] > 0:
            HD = H[e] @ Dpi                      # (12, 18)
            for a in range(N_INV):
                for i in range(18):
                    for j in range(18):
                        hess[i, j] += Dpi[a, i] * HD[a, j]
            _add_invariant_hessians(x, g[e], hess)
    return A0 * v[w], v[wb], v[J]


@numba.njit(cache=True)
def _add_volume(x, pressure, grad, hess):
    """Adds pressure * d/dx (x1 . (x2 x x3) / 6) (the element's share of V, eq. 43) and, if hess is
    allocated, its Hessian (eq. 46, sparse part) to the first three patch nodes."""
    c = pressure / 6.0
    cols = (_cross(x[1], x[2]), _cross(x[2], x[0]), _cross(x[0], x[1]))
    for i in range(3):
        grad[3 * i:3 * i + 3] += c * cols[i]
    if hess.shape[0] > 0:
        E = np.eye(6)
        _add_triple_hessian(E[0], E[1], E[2], x[0], x[1], x[2], c, hess)


@numba.njit(cache=True, parallel=True)
def assemble_elements(x, patches, M, A0, J0, coeffs, w_scale, kc, pressure, order,
                      energies, curvature, fe, Ke):
    """Loop over all elements: energies (m, 2) [in-plane, bending], curvature J (m,), for order >= 1
    element forces fe (m, 18) and for order 2 stiffness Ke (m, 18, 18), each including the volume
    term pressure * grad V_e / hess V_e. `coeffs` (m, N_COEFFS): each element's law coefficients
    (:func:`rbc_ngs.mechanics.network.element_coefficients`)."""
    m = patches.shape[0]
    chunks = min(m, 64)                # one arena per chunk of elements
    for c in numba.prange(chunks):
        ws = arena(N_INV if order >= 1 else 0, N_INV if order >= 2 else 0)
        xe = np.empty((6, 3))
        g0 = np.zeros(0)
        H0 = np.zeros((0, 0))
        for e in range(c * m // chunks, (c + 1) * m // chunks):
            for k in range(6):
                xe[k] = x[patches[e, k]]
            g = fe[e] if order >= 1 else g0
            H = Ke[e] if order >= 2 else H0
            g[:] = 0.0
            H[:] = 0.0
            energies[e, 0], energies[e, 1], curvature[e] = element_energy(
                xe, M[e], A0[e], J0[e], coeffs[e], w_scale, kc, ws, g, H)
            if order >= 1:
                _add_volume(xe, pressure, g, H)


@numba.njit(cache=True)
def scatter_add(index, values, out):
    """out[index[k]] += values[k] (assembly with a precomputed COO -> CSR map)."""
    out[:] = 0.0
    for k in range(index.size):
        out[index[k]] += values[k]


# ---------------------------------------------------------------------------------------------
# Plain-numpy reference: the paper's route, literally (App. A, eqs 48-57), SI units.
# ---------------------------------------------------------------------------------------------
def reference_element(X, x, params, J0=0.0):
    """Reference element computation following App. A and §4.2.2 step by step.

    X, x: (6, 3) reference and current patch coordinates (patch order of the module docstring).
    Returns a dict: E (2x2, eq. 53), J, K (eq. 57), areas A0, A and the energies 'in_plane'
    (A0 w, eq. 31 or the law of `params`, via :func:`rbc_ngs.mechanics.laws.dispatch.in_plane_energy`),
    'bending' (A kc/2 (J-J0)^2) and
    'gaussian' (A kg K, eq. 34).
    """
    X = np.asarray(X, float)
    x = np.asarray(x, float)
    # frame (48) of the reference triangle, origin at its centroid G
    g1 = (X[1] - X[0]) / np.linalg.norm(X[1] - X[0])
    g3 = np.cross(g1, X[2] - X[0])
    g3 /= np.linalg.norm(g3)
    g2 = np.cross(g3, g1)
    Q = np.array([g1, g2, g3])
    G = X[:3].mean(axis=0)
    # rotation: polar decomposition of the homogeneous map of the element nodes (App. A)
    def basis(Y):
        n = np.cross(Y[1] - Y[0], Y[2] - Y[0])
        return np.column_stack([Y[1] - Y[0], Y[2] - Y[0], n / np.linalg.norm(n)])
    F3 = basis(x) @ np.linalg.inv(basis(X))
    U, _, Vt = np.linalg.svd(F3)
    R = U @ Vt
    # filtered positions (A.8) with t = mean nodal displacement: xbar = G + R^T (x - (G + t))
    t = (x[:3] - X[:3]).mean(axis=0)
    xbar = G + (x - (G + t)) @ R
    loc = (xbar - G) @ Q.T          # (x, y, z) in the frame (48); z1 = z2 = z3 = 0 (49)
    Xloc = (X[:3] - G) @ Q.T
    # CST (50)-(53): in-plane displacements and their (constant) gradient
    uv = loc[:3, :2] - Xloc[:3, :2]
    Dm = np.column_stack([Xloc[1, :2] - Xloc[0, :2], Xloc[2, :2] - Xloc[0, :2]])
    Hgrad = np.column_stack([uv[1] - uv[0], uv[2] - uv[0]]) @ np.linalg.inv(Dm)
    F = np.eye(2) + Hgrad
    E = 0.5 * (F.T @ F - np.eye(2))
    # paraboloid (55) through the 6 patch nodes (56), curvature (57)
    px, py, pz = loc[:, 0], loc[:, 1], loc[:, 2]
    Mfit = np.column_stack([np.ones(6), px, py, px**2, py**2, px * py])
    c = np.linalg.solve(Mfit, pz)
    chi = np.array([[2 * c[3], c[5]], [c[5], 2 * c[4]]])
    J, K = np.trace(chi), np.linalg.det(chi)
    A0 = 0.5 * np.linalg.norm(np.cross(X[1] - X[0], X[2] - X[0]))
    A = 0.5 * np.linalg.norm(np.cross(x[1] - x[0], x[2] - x[0]))
    kc, kg = params.bending_modulus, params.gaussian_modulus
    return {"E": E, "J": J, "K": K, "A0": A0, "A": A,
            "in_plane": A0 * in_plane_energy(E, params),
            "bending": A * 0.5 * kc * (J - J0) ** 2,
            "gaussian": A * kg * K}
