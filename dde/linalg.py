"""Sparse linear solves: factorize once, solve many right-hand sides.

The default backend is scipy's SuperLU (always available).  Other backends can be
added behind :func:`factorize`; the choice is made by measurement (see the README).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from .errors import OptimizationError

BACKENDS = ("superlu",)


def factorize(A: sp.spmatrix, *, backend: str = "superlu") -> Callable[[np.ndarray], np.ndarray]:
    """Factorize a square sparse matrix and return ``solve(b)`` for ``(n,)`` or ``(n, k)`` b.

    Raises :class:`OptimizationError` when the matrix is singular.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown sparse backend {backend!r}; one of {BACKENDS}")
    A = sp.csc_matrix(A)
    try:
        lu = sla.splu(A)
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise OptimizationError(f"sparse factorization failed: {exc}") from None

    def solve(b: np.ndarray) -> np.ndarray:
        x = lu.solve(np.asarray(b, dtype=np.float64))
        if not np.all(np.isfinite(x)):
            raise OptimizationError("sparse solve returned non-finite values")
        return x

    return solve
