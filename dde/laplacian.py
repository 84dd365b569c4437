"""Cotangent Laplacian and harmonic interpolation, for 2D or 3D triangulations."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .errors import OptimizationError
from .linalg import factorize, factorize_spd

# from this many free vertices on, the harmonic system is factorized as SPD (a banded
# LAPACK Cholesky after reverse Cuthill-McKee where the band is narrow,
# dde.linalg.factorize_spd): measured on refined squares, 95 unknowns 0.20 against
# SuperLU's 0.17 ms, 284: 0.31 against 0.64 ms, 1185: 1.3 against 3.1 ms
SPD_MIN_UNKNOWNS = 150


def cotangent_weights(P: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half the cotangent of every face corner, with the edge opposite to it.

    Returns ``(i, j, w)``, three ``(3m,)`` arrays: corner ``p`` of face ``f`` gives the
    edge ``(F[f, p+1], F[f, p+2])`` and ``w = cot(angle at p) / 2``, so the cotangent
    weight of an interior edge is the sum of its two entries.  ``P`` is ``(n, 2)``
    (parameter space) or ``(n, 3)``.
    """
    P = np.asarray(P, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    q = P[F]                                   # (m, 3, d)
    u = q[:, [1, 2, 0]] - q                    # corner p: to the next corner
    v = q[:, [2, 0, 1]] - q                    # corner p: to the previous corner
    dot = np.sum(u * v, axis=2)
    if P.shape[1] == 2:
        cr = np.abs(u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0])
    else:
        cr = np.linalg.norm(np.cross(u, v), axis=2)
    w = 0.5 * dot / np.maximum(cr, 1e-300)     # (m, 3)
    return F[:, [1, 2, 0]].T.reshape(-1), F[:, [2, 0, 1]].T.reshape(-1), w.T.reshape(-1)


def cotangent_laplacian(P: np.ndarray, F: np.ndarray, n: int | None = None) -> sp.csr_matrix:
    """Symmetric cotangent Laplacian ``L`` (negative semi-definite, rows sum to 0).

    ``L[i, j] = (cot α_ij + cot β_ij) / 2`` for an edge ``(i, j)``; works on
    ``(n, 2)`` parameter-space or ``(n, 3)`` positions.  One sparse construction: the
    off-diagonal entries of both half-edges and the diagonal (minus the row sums) together.
    """
    n = np.asarray(P).shape[0] if n is None else n
    i, j, w = cotangent_weights(P, F)
    d = np.bincount(i, weights=w, minlength=n) + np.bincount(j, weights=w, minlength=n)
    ar = np.arange(n)
    return sp.csr_matrix((np.concatenate([w, w, -d]), (np.concatenate([i, j, ar]), np.concatenate([j, i, ar]))),
                         shape=(n, n))


def _free_and_copy(free, values) -> tuple[np.ndarray, np.ndarray]:
    """The free vertices' indices (from a mask or indices, sorted) and a float copy of
    ``values`` to write the solution into."""
    free = np.asarray(free)
    fidx = np.nonzero(free)[0] if free.dtype == bool else np.unique(free.astype(np.int64))
    return fidx, np.array(values, dtype=np.float64, copy=True)


def _solve_free(A: sp.spmatrix, rhs: np.ndarray, backend: str = "superlu") -> np.ndarray:
    """``A⁻¹ rhs`` for the free-vertex system ``A`` (SPD in theory): factorized as SPD
    (:func:`~dde.linalg.factorize_spd`: a band where it is narrow, else ``backend``) from
    :data:`SPD_MIN_UNKNOWNS` unknowns on, by SuperLU below that or when the SPD
    factorization finds it not positive definite."""
    if A.shape[0] >= SPD_MIN_UNKNOWNS:
        try:
            return factorize_spd(A, backend=backend)(rhs)
        except OptimizationError:  # not positive definite: the general LU below
            pass
    return factorize(A)(rhs)


def harmonic_interpolation(P: np.ndarray, F: np.ndarray, values: np.ndarray, free: np.ndarray, *,
                           backend: str = "superlu") -> np.ndarray:
    """Solve ``L x = 0`` on the free vertices with the others fixed at ``values``.

    ``P`` gives the geometry of the Laplacian (parameter space for the paper's
    setting), ``values`` is ``(n, d)`` or ``(n,)``; returns a copy with the free rows
    replaced.  One factorization of ``-L_ff`` (assembled directly from the cotangent
    weights of the half-edges, without building and slicing the whole ``L``), ``d``
    right-hand sides ``L_fc x_c`` accumulated per free vertex.  From
    :data:`SPD_MIN_UNKNOWNS` free vertices on the factorization is an SPD one
    (:func:`~dde.linalg.factorize_spd`), SuperLU below that or when ``-L_ff`` is not
    positive definite.  ``backend``: :func:`~dde.linalg.factorize`'s, for an SPD system
    too wide for the band (tens of thousands of unknowns).
    """
    n = P.shape[0]
    fidx, out = _free_and_copy(free, values)
    if fidx.size == 0:
        return out
    k = fidx.size
    pos = np.full(n, -1, dtype=np.int64)
    pos[fidx] = np.arange(k)
    i, j, w = cotangent_weights(P, F)
    a = np.concatenate([i, j])                 # both half-edges: row a, column b
    b = np.concatenate([j, i])
    ww = np.concatenate([w, w])
    pa, pb = pos[a], pos[b]
    row = pa >= 0
    ff = row & (pb >= 0)
    fc = row & (pb < 0)
    diag = np.bincount(pa[row], weights=ww[row], minlength=k)
    A = sp.csc_matrix((np.concatenate([-ww[ff], diag]),
                       (np.concatenate([pa[ff], np.arange(k)]), np.concatenate([pb[ff], np.arange(k)]))),
                      shape=(k, k))
    X = out.reshape(n, -1)
    rhs = np.stack([np.bincount(pa[fc], weights=ww[fc] * X[b[fc], c], minlength=k) for c in range(X.shape[1])],
                   axis=1)                      # one column per value: no loop over vertices
    sol = _solve_free(A, rhs, backend)  # -L_ff is SPD unless negative cotangent weights dominate
    X[fidx] = sol.reshape(k, -1)
    return out


def vertex_areas(P: np.ndarray, F: np.ndarray, n: int | None = None) -> np.ndarray:
    """Barycentric (lumped) area of every vertex: a third of the area of each face
    around it, in the metric of ``P`` (``(n, 2)`` or ``(n, 3)``); 0 for an unused vertex."""
    P = np.asarray(P, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = P.shape[0] if n is None else n
    q = P[F]
    u, v = q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]
    if P.shape[1] == 2:
        a = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    else:
        a = 0.5 * np.linalg.norm(np.cross(u, v), axis=1)
    return np.bincount(F.reshape(-1), weights=np.repeat(a / 3.0, 3), minlength=n)


def biharmonic_interpolation(P: np.ndarray, F: np.ndarray, values: np.ndarray, free: np.ndarray, *,
                             backend: str = "superlu") -> np.ndarray:
    """Minimize the discrete thin-plate energy ``Σ_v (L x)_v² / m_v`` over the free
    vertices, the others fixed at ``values`` (``L`` the cotangent Laplacian and ``m`` the
    barycentric areas, both in the metric of ``P``): solve ``Q_ff x_f = -Q_fc x_c`` with
    ``Q = Lᵀ M⁻¹ L``.

    Unlike :func:`harmonic_interpolation`, the rows of ``L`` at the fixed vertices next to
    the free ones count, so the faces given beyond the free region (a ring of old faces
    around a hole) make the result leave it tangentially (C¹ in the limit) instead of
    with a crease.  ``L`` is symmetric, so the rows at the free vertices, ``B = L[f]``
    (``k x n``), give ``Q_ff = B M⁻¹ Bᵀ`` and ``Q_fc x_c = B M⁻¹ L x⁰`` (``x⁰``: ``values``
    with the free rows zeroed): two sparse products, no slicing of ``Q``.  ``Q_ff`` is SPD
    when every free vertex is connected to a fixed one; factorized as in
    :func:`harmonic_interpolation` (SPD from :data:`SPD_MIN_UNKNOWNS` unknowns on).
    """
    n = P.shape[0]
    fidx, out = _free_and_copy(free, values)
    if fidx.size == 0:
        return out
    k = fidx.size
    X = out.reshape(n, -1)
    L = cotangent_laplacian(P, F, n)
    m = vertex_areas(P, F, n)
    winv = np.divide(1.0, m, out=np.zeros(n), where=m > 0)
    B = L[fidx]                                  # (k, n): the rows at the free vertices
    X0 = X.copy()
    X0[fidx] = 0.0
    A = sp.csc_matrix(B @ sp.diags(winv) @ B.T)
    rhs = -(B @ (winv[:, None] * (L @ X0)))
    sol = _solve_free(A, rhs, backend)
    X[fidx] = sol.reshape(k, -1)
    return out
