"""Sparse linear algebra shared by the mechanics and the coupling: a sparse LDLᵀ with a rank-one
term and reuse from one matrix to the next (:class:`SparseLDLT`, eq. (46)), preconditioned conjugate
gradients (:func:`_pcg`) and the vector reductions they use (:func:`vector_dot`,
:func:`vector_norm`).

Numpy and scipy only, apart from NGSolve's sparse factorisation (imported where it is used).
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp


def vector_dot(a, b) -> float:
    """a·b of two vectors without BLAS: OpenBLAS splits a dot product of more than 10,000
    entries over its threads, whose start and synchronisation cost far more than the product
    itself on shared cores (a fine shell has more dofs than that; docs/validation/scaling.md)."""
    return float(np.einsum("i,i->", a, b))


def vector_norm(a) -> float:
    """‖a‖ (Euclidean) without BLAS, as :func:`vector_dot`."""
    return math.sqrt(vector_dot(a, a))


def _pcg(matvec, precondition, b, tol: float, max_iterations: int):
    """Preconditioned conjugate gradients for a symmetric positive definite operator from x = 0,
    to ‖b − A x‖ ≤ tol ‖b‖ (the recursive residual); returns (x, iterations, converged). Its
    reductions are :func:`vector_dot`'s."""
    x, r = np.zeros_like(b), b.copy()
    stop = tol * vector_norm(b)
    z = precondition(r)
    p, rz = z.copy(), vector_dot(r, z)
    for k in range(1, max_iterations + 1):
        q = matvec(p)
        alpha = rz / vector_dot(p, q)
        x += alpha * p
        r -= alpha * q
        if vector_norm(r) <= stop:
            return x, k, True
        z = precondition(r)
        rz, previous = vector_dot(r, z), rz
        p = z + (rz / previous) * p
    return x, max_iterations, False


class SingularTangent(ValueError):
    """Raised by :meth:`rbc_ngs.mechanics.model.ShellTangent.solver` when the constrained tangent
    T^T K_sparse T is singular (rigid-body motions left free, or a singular state of the
    membrane)."""


class SparseLDLT:
    """Solves with symmetric sparse matrices plus a rank-one term, A + c h h^T (A scipy CSR), one
    after another, as Newton needs them (the rank-one term: the volume penalty, eq. 46).

    Factorisation: NGSolve's sparse LDL^T (``sparsecholesky``: minimum-degree ordering) of A, in
    place of SuperLU's LU (benchmarks/coupled/electrodeform.py --compare prints the cost per mechanical
    solve), and its triangular solves, on the calling thread: in NGSolve's TaskManager the
    threads' start and synchronisation cost a triangular solve of the `paper` tangent several
    times its own time on shared cores (docs/validation/results/scaling.md), and the factorisation
    gained nothing (UMFPACK's LU and SuperLU's were slower); the rank-one term by
    Sherman-Morrison,
    (A + c h h^T)^-1 b = A^-1 b - A^-1 h c h^T A^-1 b / (1 + c h^T A^-1 h).  The NGSolve matrix
    is refilled, not rebuilt, while the pattern stays; :meth:`reduce` gives the constrained
    matrices T^T K T on one fixed pattern, so that it is built once.
    Reuse: Newton's tangents change little from one iteration (or solve) to the next, so a new
    matrix is first solved by conjugate gradients (on A + c h h^T) preconditioned with the last
    factorisation (and its rank-one term); if that needs more than `max_krylov` iterations the new
    A is factorised (and then used for later ones), and after a solve that needed more than half
    of them the next A is factorised directly.
    Every solve is checked: a relative residual above `tol` after CG, or after one step of
    iterative refinement of a direct solve (LDL^T does not pivot), or a non-finite one (a zero
    pivot, a singular matrix) raises :class:`SingularTangent`.  `counts`: factorisations and CG
    iterations so far.
    """

    def __init__(self, tol: float = 1e-8, max_krylov: int = 20):
        self.tol = float(tol)
        self.max_krylov = int(max_krylov)
        self._matrix = None
        self._pattern = None    # (indptr, indices) of the NGSolve matrix
        self._reduction = None  # (K.indptr, K.indices, T, A's indptr, indices, map): see reduce
        self.counts = {"factorisations": 0, "krylov_iterations": 0}
        self.forget()

    def forget(self) -> None:
        """Solve the next matrix afresh: no earlier factorisation preconditions it (the patterns
        and :meth:`reduce`'s map, which do not depend on the matrices' values, are kept)."""
        self._inverse = None    # the last factorisation (of an earlier matrix, perhaps) ...
        self._rank_one = None   # ... and its rank-one term (h, c, A^-1 h)
        self._stale = False     # the last CG solve was slow: factorise the next matrix

    def reduce(self, K, T) -> sp.csr_matrix:
        """T^T K T (CSR) for a sparse K and a constraint transform T (3n x k), on the pattern of
        T^T S T, S the pattern of K: an entry that cancels to zero stays (scipy's product would
        drop it and change the pattern). The map from K's values is built once per pattern of K
        and T."""
        K, T = sp.csr_matrix(K), sp.csr_matrix(T)
        cached = self._reduction
        if cached is None or not (np.array_equal(cached[0], K.indptr)
                                  and np.array_equal(cached[1], K.indices)
                                  and cached[2].shape == T.shape and (cached[2] != T).nnz == 0):
            rows = np.repeat(np.arange(K.shape[0]), np.diff(K.indptr))
            entry = np.arange(K.nnz)
            # every K entry (i, j) contributes T[i, a] T[j, b] to (a, b)
            first = np.diff(T.indptr)[rows]
            i_entry = np.repeat(entry, first)
            offset = np.arange(i_entry.size) - np.repeat(np.cumsum(first) - first, first)
            a = T.indptr[rows[i_entry]] + offset                      # position in T of (i, a)
            cols = K.indices[i_entry]
            second = np.diff(T.indptr)[cols]
            pair = np.repeat(np.arange(i_entry.size), second)
            offset = np.arange(pair.size) - np.repeat(np.cumsum(second) - second, second)
            b = T.indptr[cols[pair]] + offset                         # position in T of (j, b)
            k = T.shape[1]
            keys, slot = np.unique(T.indices[a[pair]].astype(np.int64) * k + T.indices[b],
                                   return_inverse=True)
            weights = T.data[a[pair]] * T.data[b]
            values = sp.csr_matrix((weights, (slot, i_entry[pair])), shape=(keys.size, K.nnz))
            r, c = np.divmod(keys, k)
            indptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=k))])
            cached = self._reduction = (K.indptr.copy(), K.indices.copy(), T.copy(), indptr,
                                        c.astype(np.int32), values)
        return sp.csr_matrix((cached[5] @ K.data, cached[4], cached[3]), shape=(T.shape[1],) * 2)

    def _refill(self, A) -> None:
        """Put A's entries into the NGSolve matrix, built anew only when A's pattern differs from
        the last one (the tangents of :meth:`reduce` all have one)."""
        from ngsolve.la import SparseMatrixd

        if self._pattern is None or not (np.array_equal(self._pattern[0], A.indptr)
                                         and np.array_equal(self._pattern[1], A.indices)):
            n = A.shape[0]
            rows = np.repeat(np.arange(n), np.diff(A.indptr))
            self._matrix = SparseMatrixd.CreateFromCOO(rows, A.indices, np.zeros(A.nnz), n, n)
            self._pattern = (A.indptr.copy(), A.indices.copy())
        # a canonical CSR matrix lists its entries in the NGSolve matrix's order (row, column)
        self._matrix.AsVector().FV().NumPy()[:] = A.data

    def _inverse_of(self, b):
        """A⁻¹ b by the factorisation (its triangular solves, on the calling thread)."""
        rhs, x = self._matrix.CreateColVector(), self._matrix.CreateColVector()
        rhs.FV().NumPy()[:] = b
        x.data = self._inverse * rhs
        return x.FV().NumPy().copy()

    def _apply(self, b):
        """The factorised matrix's inverse, its rank-one term by Sherman–Morrison."""
        y = self._inverse_of(b)
        h0, c0, z0 = self._rank_one
        return y - (c0 * vector_dot(h0, y) / (1.0 + c0 * vector_dot(h0, z0))) * z0

    def __call__(self, A, h=None, c: float = 0.0):
        """solve(b) -> (A + c h h^T)^-1 b for the symmetric CSR matrix `A` (h None: A^-1 b)."""
        A = sp.csr_matrix(A)
        A.sum_duplicates()
        h = np.zeros(A.shape[0]) if h is None else np.asarray(h, dtype=float)
        c = float(c)
        state = {"factorised": False}
        if self._stale:
            self.forget()
        if self._matrix is not None and self._matrix.height != A.shape[0]:  # other constraints
            self._matrix = self._pattern = None
            self.forget()

        def matvec(y):
            return A @ y + c * h * vector_dot(h, y)

        apply = self._apply

        def converged(b, y):
            return vector_norm(b - matvec(y)) <= self.tol * vector_norm(b)

        def solve(b):
            b = np.asarray(b, dtype=float)
            if not state["factorised"] and self._inverse is not None:
                with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                    y, iterations, done = _pcg(matvec, apply, b, self.tol, self.max_krylov)
                self.counts["krylov_iterations"] += iterations
                if done and converged(b, y):
                    self._stale |= 2 * iterations > self.max_krylov
                    return y
            if not state["factorised"]:
                self._refill(A)
                self._inverse = self._matrix.Inverse(inverse="sparsecholesky")
                self._rank_one = (h, c, self._inverse_of(h))
                self.counts["factorisations"] += 1
                state["factorised"] = True
            # a zero pivot gives non-finite values: the residual check below reports it
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                y = apply(b)
                if not converged(b, y):
                    y += apply(b - matvec(y))
                solved = converged(b, y)
            if not solved:
                error = vector_norm(b - matvec(y)) / vector_norm(b)
                raise SingularTangent(f"the constrained tangent is singular or too ill-conditioned "
                                      f"to factorise (relative residual {error:.1e}); remove the "
                                      "rigid-body motions")
            return y

        return solve
