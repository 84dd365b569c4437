"""Cotangent Laplacian and harmonic interpolation, for 2D or 3D triangulations."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .linalg import factorize


def cotangent_laplacian(P: np.ndarray, F: np.ndarray, n: int | None = None) -> sp.csr_matrix:
    """Symmetric cotangent Laplacian ``L`` (negative semi-definite, rows sum to 0).

    ``L[i, j] = (cot α_ij + cot β_ij) / 2`` for an edge ``(i, j)``; works on
    ``(n, 2)`` parameter-space or ``(n, 3)`` positions.
    """
    P = np.asarray(P, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = P.shape[0] if n is None else n
    if P.shape[1] == 2:
        P = np.c_[P, np.zeros(P.shape[0])]
    q = P[F]
    rows, cols, vals = [], [], []
    for p in range(3):  # the three corners of every face
        a, b, c = q[:, p], q[:, (p + 1) % 3], q[:, (p + 2) % 3]
        u, v = b - a, c - a
        cr = np.linalg.norm(np.cross(u, v), axis=1)
        cot = np.einsum("ij,ij->i", u, v) / np.maximum(cr, 1e-300)
        i, j = F[:, (p + 1) % 3], F[:, (p + 2) % 3]
        rows += [i, j]
        cols += [j, i]
        vals += [0.5 * cot, 0.5 * cot]
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    v = np.concatenate(vals)
    W = sp.csr_matrix((v, (r, c)), shape=(n, n))
    return (W - sp.diags(np.asarray(W.sum(axis=1)).ravel())).tocsr()


def harmonic_interpolation(P: np.ndarray, F: np.ndarray, values: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Solve ``L x = 0`` on the free vertices with the others fixed at ``values``.

    ``P`` gives the geometry of the Laplacian (parameter space for the paper's
    setting), ``values`` is ``(n, d)``; returns a copy with the free rows replaced.
    One factorization, ``d`` right-hand sides.
    """
    n = P.shape[0]
    L = cotangent_laplacian(P, F, n)
    free = np.asarray(free)
    fidx = np.nonzero(free)[0] if free.dtype == bool else free.astype(np.int64)
    fixed = np.ones(n, dtype=bool)
    fixed[fidx] = False
    out = np.array(values, dtype=np.float64, copy=True)
    if fidx.size == 0:
        return out
    Lff = L[fidx][:, fidx]
    rhs = -(L[fidx][:, np.nonzero(fixed)[0]] @ out[fixed])
    out[fidx] = factorize(-Lff)(-rhs).reshape(fidx.size, -1) if out.ndim > 1 else factorize(-Lff)(-rhs)
    return out
