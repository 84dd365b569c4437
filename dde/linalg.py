"""Sparse linear solves: factorize once, solve many right-hand sides.

Backends of :func:`factorize`:

``"superlu"``
    scipy's SuperLU (``scipy.sparse.linalg.splu``), always available.  An LU
    factorization: it also solves symmetric indefinite (and non-symmetric) systems.
``"cholespy"``
    ``cholespy.CholeskySolverD`` (PyPI ``cholespy``, wheels with CHOLMOD inside).
``"cholmod"``
    ``sksparse.cholmod.cholesky`` (PyPI ``scikit-sparse``, built from source against
    the system SuiteSparse: ``apt-get install libsuitesparse-dev``).
``"cvxopt"``
    ``cvxopt.cholmod`` (PyPI ``cvxopt``, wheels with CHOLMOD and OpenBLAS inside; GPL-3,
    so an optional extra of this MIT package): supernodal CHOLMOD on an optimized BLAS.
    On the Newton Hessians of the largest holes of ``scripts/bench_scale.py`` it is 4x as
    fast as cholespy at 12,757 unknowns and 2.8x at 49,958 (cholespy's wheel bundles the
    reference BLAS).
``"auto"``
    the first of :data:`AUTO_ORDER` whose package imports, so SuperLU when no
    optional package is installed.

The two Cholesky backends need a symmetric positive-definite matrix and read only its
lower triangle (the matrix is assumed symmetric, not checked).  A matrix that is not
positive definite, singular ones included, raises :class:`OptimizationError`, where
SuperLU may still factorize it: that is what sends Newton's exact step to its PSD
fallback in :mod:`dde.optimize`.  The optional packages are imported only when their
backend is first used.

:func:`factorize_spd` factorizes an SPD matrix once for many solves (a preconditioner):
as a band after reverse Cuthill-McKee (LAPACK ``dpbtrf``, :func:`factorize_banded`,
optionally in single precision) when the band is narrow enough
(:data:`BANDED_MAX_FLOPS`), else with a backend above.  On a hole fill's system of
1,683 unknowns (band 97) the banded route takes 2.5 ms, ordering included, where cholespy
(whose wheel bundles the reference BLAS) takes 8.3 ms; a solve then costs 0.085 ms instead of
0.049 ms.

The order of :data:`AUTO_ORDER` was chosen by measurement, on the cotangent Laplacian of
a 35k-vertex scan and on the SQP matrix and Newton Hessian of a 4k-vertex hole fill: see
``scripts/bench_solvers.py``, ``benchmarks/solvers.md`` and the README.
"""
from __future__ import annotations

import contextlib
import importlib
import os
import sys
from functools import lru_cache
from typing import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from scipy.linalg import lapack
from scipy.sparse.csgraph import reverse_cuthill_mckee

from .errors import ConfigError, OptimizationError, ResourceError

BACKENDS = ("superlu", "cholespy", "cholmod", "cvxopt", "auto")
# fastest first, as measured by scripts/bench_solvers.py (benchmarks/solvers.md)
AUTO_ORDER = ("cvxopt", "cholmod", "cholespy", "superlu")
# the module each optional backend imports, and how to install it
_PACKAGES = {
    "cholespy": ("cholespy", "pip install cholespy"),
    "cvxopt": ("cvxopt.cholmod", "pip install '.[cvxopt]' (or pip install cvxopt; GPL-3)"),
    "cholmod": ("sksparse.cholmod",
                "apt-get install libsuitesparse-dev, then pip install 'scikit-sparse<0.5' "
                "(0.5.0 needs SuiteSparse 7; Debian 12 ships 5.12)"),
}

Solve = Callable[[np.ndarray], np.ndarray]


class MissingBackendError(ConfigError, ImportError):
    """An optional sparse backend was asked for by name and its package does not import.

    A :class:`ConfigError` (the CLI prints it on one line) and an ImportError; deliberately
    not an :class:`OptimizationError`, which the optimizers catch to try a fallback step.
    """


@lru_cache(maxsize=None)
def _import(backend: str):
    """The module of an optional backend, or the ImportError met importing it."""
    try:
        return importlib.import_module(_PACKAGES[backend][0])
    except ImportError as exc:  # not installed, or built against a missing library
        return exc


def is_available(backend: str) -> bool:
    """True when ``backend`` can be used here (``"superlu"`` and ``"auto"`` always can)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown sparse backend {backend!r}; one of {BACKENDS}")
    return backend in ("superlu", "auto") or not isinstance(_import(backend), ImportError)


def available_backends() -> tuple[str, ...]:
    """The concrete backends usable here, in the order of :data:`BACKENDS`."""
    return tuple(b for b in BACKENDS if b != "auto" and is_available(b))


def resolve_backend(backend: str) -> str:
    """The concrete backend ``backend`` stands for (``"auto"``: first available of AUTO_ORDER)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown sparse backend {backend!r}; one of {BACKENDS}")
    if backend == "auto":
        return next(b for b in AUTO_ORDER if is_available(b))
    return backend


def _module(backend: str):
    mod = _import(backend)
    if isinstance(mod, ImportError):
        raise MissingBackendError(f"sparse backend {backend!r} needs the optional package "
                          f"{_PACKAGES[backend][0].split('.')[0]!r}, which does not import "
                          f"({mod}); install it with: {_PACKAGES[backend][1]}, or use "
                          f"backend='superlu' or 'auto'") from None
    return mod


def _checked(x: np.ndarray) -> np.ndarray:
    if not np.isfinite(x).all():  # the method: np.all's dispatch costs as much as the test
        raise OptimizationError("sparse solve returned non-finite values")
    return x


def _check_rhs(b: np.ndarray, n: int) -> None:
    """A solve's right-hand side must be ``(n,)`` or ``(n, k)``."""
    if b.ndim not in (1, 2) or b.shape[0] != n:
        raise ValueError(f"right-hand side of shape {b.shape} for a {n}×{n} matrix")


def _check_square(A: sp.spmatrix) -> None:
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"factorize needs a square matrix, got shape {A.shape}")


def _superlu(A) -> Solve:
    A = sp.csc_matrix(A)
    try:
        lu = sla.splu(A)
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise OptimizationError(f"sparse factorization failed: {exc}") from None

    def solve(b: np.ndarray) -> np.ndarray:
        return _checked(lu.solve(np.asarray(b, dtype=np.float64)))

    return solve


def _cholmod(A) -> Solve:
    cholmod = _module("cholmod")
    A = sp.csc_matrix(A, dtype=np.float64)
    try:
        # supernodal is always LL': its simplicial "auto" choice for sparse factors is LDL',
        # which factorizes indefinite matrices without complaint
        factor = cholmod.cholesky(A, mode="supernodal")
    except cholmod.CholmodError as exc:  # CholmodNotPositiveDefiniteError included
        raise OptimizationError(f"Cholesky factorization (cholmod) failed: {exc}") from None

    def solve(b: np.ndarray) -> np.ndarray:
        return _checked(np.asarray(factor(np.asarray(b, dtype=np.float64))))

    return solve


@contextlib.contextmanager
def _c_stdout_silenced():
    """Send the C library's stdout to /dev/null for the duration of the block.

    cholespy's CHOLMOD prints "CHOLMOD warning: not positive definite" with printf before
    it raises; Newton meets indefinite Hessians on purpose, so this would flood the log.
    Process-wide while it lasts (a factorization); a no-op when fd 1 cannot be redirected.
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        sys.stdout.flush()
        libc.fflush(None)
        saved = os.dup(1)
    except (OSError, AttributeError, ValueError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def lower_triangle_csr(A) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The lower triangle of the symmetric matrix ``A`` as CSR arrays ``(indptr, indices,
    data)`` (int32, int32, float64; sorted, no duplicates), by one mask over the entries.

    ``scipy.sparse.tril`` goes through COO and back: 138 µs against 17 µs on the 129
    unknowns of a hole fill's system, where CHOLMOD's factorization itself takes 130 µs.
    A CSC matrix's arrays are read as the CSR arrays of ``Aᵀ``, which is ``A``."""
    if not (sp.issparse(A) and A.format in ("csr", "csc") and A.has_canonical_format):
        A = sp.csr_matrix(A, dtype=np.float64, copy=True)
        A.sum_duplicates()  # sorted, duplicates summed (on the copy)
    n = A.shape[0]
    rows = np.repeat(np.arange(n, dtype=A.indices.dtype), np.diff(A.indptr))
    keep = A.indices <= rows
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(rows[keep], minlength=n), out=indptr[1:])
    return (indptr, np.ascontiguousarray(A.indices[keep], dtype=np.int32),
            np.ascontiguousarray(A.data[keep], dtype=np.float64))


def _cholespy(A) -> Solve:
    cholespy = _module("cholespy")
    n = A.shape[0]
    indptr, indices, data = lower_triangle_csr(A)  # CHOLMOD reads the lower half
    try:
        with _c_stdout_silenced():
            chol = cholespy.CholeskySolverD(n, indptr, indices, data, cholespy.MatrixType.CSR)
    except (ValueError, RuntimeError) as exc:  # "Matrix is not positive definite!"
        raise OptimizationError(f"Cholesky factorization (cholespy) failed: {exc}") from None

    def solve(b: np.ndarray) -> np.ndarray:
        b = np.ascontiguousarray(b, dtype=np.float64)
        _check_rhs(b, n)
        x = np.empty_like(b)
        chol.solve(b, x)  # in place into x; b is not modified
        return _checked(x)

    return solve


def _cvxopt(A) -> Solve:
    cholmod = _module("cvxopt")
    import cvxopt

    n = A.shape[0]
    indptr, indices, data = lower_triangle_csr(A)  # CSR of the lower half = CSC of the upper
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    # CHOLMOD reads the lower triangle (uplo "L"): the entries (row, col) with row >= col
    M = cvxopt.spmatrix(cvxopt.matrix(data), cvxopt.matrix(rows), cvxopt.matrix(indices.astype(np.int64)),
                        (n, n))
    try:
        with _c_stdout_silenced():
            cholmod.options["supernodal"] = 2  # always LL' (a simplicial LDL' takes indefinite matrices)
            factor = cholmod.symbolic(M)
            cholmod.numeric(M, factor)
    except (ArithmeticError, ValueError) as exc:  # "not positive definite"
        raise OptimizationError(f"Cholesky factorization (cvxopt) failed: {exc}") from None

    def solve(b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=np.float64)
        _check_rhs(b, n)
        B = cvxopt.matrix(np.asfortranarray(b.reshape(n, -1)))  # a copy: b is not modified
        cholmod.solve(factor, B)
        return _checked(np.array(B).reshape(b.shape))

    return solve


_FACTORIZERS = {"superlu": _superlu, "cholmod": _cholmod, "cholespy": _cholespy, "cvxopt": _cvxopt}

# bytes per stored entry of the factor: the Cholesky backends keep L (8-byte values and
# indices), SuperLU keeps L and U with their row indices; the resident memory a
# factorization of the MES systems of scripts/bench_memory_estimate.py adds
# (benchmarks/memory_estimate.md) was 7.6-12.1 B (cholespy) and 25-27 B (SuperLU) per
# entry of the minimum-degree L
_BYTES_PER_FACTOR_ENTRY = {"superlu": 30.0, "cholespy": 14.0, "cholmod": 14.0, "cvxopt": 14.0}
_FACTOR_BASE_BYTES = 8e6  # workspace and allocator granularity (measured: about 4 MB for small systems)


def factor_fill_ratio(n: int) -> float:
    """The estimated ``nnz(L) / nnz(tril(A))`` of a sparse Cholesky factorization of an
    ``n x n`` matrix with the sparsity of a triangle mesh (a 2-manifold's vertex or
    coordinate graph) under a minimum-degree ordering: ``max(2, 2.9 log2 n - 23)``.

    Fitted, as an upper envelope, to the fill of SuperLU's symmetric minimum-degree
    ordering on MES systems of grid patches from 784 to 451 584 unknowns (measured
    ratios 4.7 to 29.8; the fit is 4-28% above them,
    ``benchmarks/memory_estimate.md``).  Nested dissection on planar graphs gives
    ``O(n log n)`` fill, so this grows like ``log n``.
    """
    return max(2.0, 2.9 * float(np.log2(max(n, 2))) - 23.0)


def factor_memory_estimate(A: sp.spmatrix, backend: str = "superlu") -> float:
    """Estimated memory of :func:`factorize` on ``A`` in bytes, before factorizing: the
    factor's entries (``nnz(tril(A))`` × :func:`factor_fill_ratio`, capped by a dense
    triangle) times the backend's bytes per entry, plus the matrix itself and 8 MB of
    workspace.  O(1): it needs only ``A``'s shape and number of entries.  The resident
    memory the factorizations of ``scripts/bench_memory_estimate.py`` added stayed below
    it from 784 to 451 584 unknowns (cholespy: 60-77% of it from 57 600 unknowns on, 52-59% on block systems;
    SuperLU: 73-81%; ``benchmarks/memory_estimate.md``); on 3x3-block (``dof=xyz``)
    systems the fill is overestimated 1.4-1.9 times."""
    n = int(A.shape[0])
    nnz_low = (int(A.nnz) + n) / 2.0
    entries = min(nnz_low * factor_fill_ratio(n), n * (n + 1) / 2.0)
    return entries * _BYTES_PER_FACTOR_ENTRY[resolve_backend(backend)] + 12.0 * A.nnz + _FACTOR_BASE_BYTES


def check_factor_memory(A: sp.spmatrix, backend: str, max_memory_gb: float | None) -> float:
    """:func:`factor_memory_estimate` of ``A`` in bytes; raises :class:`ResourceError`
    when it is above ``max_memory_gb`` (GB = 1e9 bytes; ``None``: no limit)."""
    est = factor_memory_estimate(A, backend)
    if max_memory_gb is not None and est > float(max_memory_gb) * 1e9:
        raise ResourceError(f"the sparse factorization of a {A.shape[0]}x{A.shape[1]} system "
                            f"({A.nnz} entries, {resolve_backend(backend)}) would need about "
                            f"{est / 1e9:.3g} GB (estimate), above optimize.max_memory_gb={max_memory_gb}")
    return est


def factorize(A: sp.spmatrix, *, backend: str = "superlu", max_memory_gb: float | None = None,
              stats: dict | None = None) -> Solve:
    """Factorize a square sparse matrix and return ``solve(b)`` for ``(n,)`` or ``(n, k)`` b.

    Parameters
    ----------
    A : (n, n) sparse matrix; symmetric positive definite for ``"cholespy"``,
        ``"cholmod"`` and ``"auto"`` when it resolves to one of them.
    backend : one of :data:`BACKENDS` (see the module docstring).
    max_memory_gb : the resource guard: refuse, before factorizing, a matrix whose
        :func:`factor_memory_estimate` is above this many GB (``None``: no limit).
    stats : optional dict; its ``"memory_estimate_mb"`` is raised to this matrix's
        estimate (the largest factorization of a solve, for the report).

    Returns
    -------
    solve : callable, ``(n,)`` or ``(n, k)`` float array -> solution of the same shape.

    Raises
    ------
    OptimizationError
        when the matrix is singular, or not positive definite for a Cholesky backend,
        and when a solve returns non-finite values.
    ResourceError
        when the memory estimate is above ``max_memory_gb``.
    MissingBackendError
        (an ImportError and a ConfigError) when ``backend`` names an optional package
        that does not import; never for ``"auto"``.
    ValueError
        for an unknown backend or a non-square matrix.
    """
    name = resolve_backend(backend)
    _check_square(A)
    est = check_factor_memory(A, name, max_memory_gb)
    if stats is not None:
        stats["memory_estimate_mb"] = max(stats.get("memory_estimate_mb", 0.0), est / 1e6)
    return _FACTORIZERS[name](A)


# the banded route of factorize_spd: LAPACK's banded Cholesky costs about n·b² flops
# (b the bandwidth after reverse Cuthill-McKee); measured against cholespy on 2D mesh
# matrices (1 BLAS thread): n·b² = 1.1e7 (n = 1681) 1.9 vs 5.9 ms, 5.1e7 6 vs 22 ms,
# 5.8e8 (n = 12100) 49 vs 99 ms, 2.0e9 144 vs 220 ms, 6.4e9 (n = 40000) 416 vs 443 ms
BANDED_MAX_FLOPS = 1e9


@lru_cache(maxsize=None)
def _openblas_thread_setters() -> tuple:
    """``openblas_set_num_threads_local`` (OpenBLAS >= 0.3.27: the calling thread only)
    of every OpenBLAS loaded in this process (scipy's LAPACK, numpy's BLAS), found
    through ``/proc/self/maps``; empty where that does not exist (not Linux, another
    BLAS, an older OpenBLAS)."""
    import ctypes

    from scipy.linalg import lapack as _  # noqa: F401 -- loads scipy's LAPACK first
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.rsplit("/", 1)[-1].lower()})
    except OSError:
        return ()
    out = []
    for path in paths:
        try:
            fn = ctypes.CDLL(path).openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        fn.argtypes, fn.restype = [ctypes.c_int], ctypes.c_int
        out.append(fn)
    return tuple(out)


@contextlib.contextmanager
def _one_blas_thread():
    """Run the block with one OpenBLAS thread in the calling thread (best effort, see
    :func:`_openblas_thread_setters`).  A band of ~100 columns is too small for BLAS
    threads to pay: measured, ``dpbtrf`` of n = 1683, b = 97 takes 1.0 ms on one
    thread, and a median 5.7 ms on two with the other CPU busy."""
    setters = _openblas_thread_setters()
    old = [fn(1) for fn in setters]
    try:
        yield
    finally:
        for fn, n in zip(setters, old):
            fn(n)


def rcm_band(A: sp.spmatrix) -> tuple[np.ndarray, int]:
    """A reverse Cuthill-McKee ordering ``perm`` of the symmetric matrix ``A`` (scipy's
    ``reverse_cuthill_mckee``) and the half-bandwidth ``b`` of ``A[perm][:, perm]``
    (``|i - j| <= b`` for every stored entry)."""
    A = sp.csr_matrix(A)
    perm, r, c = _rcm_positions(A.indptr, A.indices, A.shape[0])
    return perm, int(np.abs(r - c).max()) if r.size else 0


def _rcm_positions(indptr: np.ndarray, indices: np.ndarray, n: int):
    """Scipy's reverse Cuthill-McKee ordering ``perm`` of the symmetric ``n x n`` pattern
    ``(indptr, indices)`` (CSR), and the row and column of every stored entry after the
    permutation."""
    if indices.size == 0:  # scipy's RCM fails on a matrix without entries (an empty system)
        return np.arange(n), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    P = sp.csr_matrix((np.ones(indices.size), indices, indptr), shape=(n, n))
    perm = reverse_cuthill_mckee(P, symmetric_mode=True)
    inv = np.empty(n, dtype=np.int64)
    inv[perm] = np.arange(n)
    return perm, inv[np.repeat(np.arange(n), np.diff(indptr))], inv[indices]


def band_flops(n: int, band: int) -> float:
    """About the flops of a banded Cholesky factorization of ``n`` unknowns with
    half-bandwidth ``band``: ``n·(b+1)²``."""
    return float(n) * (band + 1) ** 2


def factorize_banded(A: sp.spmatrix, order: tuple[np.ndarray, int] | None = None, *,
                     max_memory_gb: float | None = None, single_precision: bool = False) -> Solve:
    """Cholesky factorization of a symmetric positive-definite ``A`` as a band matrix:
    permuted by :func:`rcm_band` (or ``order``, its result), its lower band stored in
    LAPACK's ``(b+1, n)`` layout and factorized by ``dpbtrf``; ``solve`` runs ``dpbtrs``.

    Dense inside the band: ``n·(b+1)`` entries and about ``n·b²`` flops, so it pays off
    only for a narrow band (see :func:`factorize_spd`), where it avoids the analysis
    and supernodal overheads of a general sparse factorization.  Reads the lower
    triangle.  Raises :class:`OptimizationError` when ``A`` is not positive definite,
    :class:`ResourceError` when the band (twice: the matrix and its factor) is above
    ``max_memory_gb``.

    ``single_precision``: factor and solves in float32 (``spbtrf``, ``spbtrs``), half
    the band's memory traffic; ``solve`` still takes and returns float64.  Its result
    is then exact for a matrix within about ``1e-7 |A|`` of ``A`` (rounding of the
    factorization) and accurate to about ``κ(A)·6e-8`` relative: for a preconditioner,
    not for a linear solve.  When the float32 factorization fails (not positive
    definite once rounded), the float64 one is made instead.
    """
    _check_square(A)
    n = A.shape[0]
    perm, band = rcm_band(A) if order is None else order
    _check_band_memory(n, band, max_memory_gb)
    inv = np.empty(n, dtype=np.int64)
    inv[perm] = np.arange(n)
    C = sp.coo_matrix(A)
    r, c = inv[C.row], inv[C.col]
    low = np.flatnonzero(r >= c)  # indices, not a mask: a mask's gather is 10 times slower here
    r, c = r[low], c[low]
    # ab[i - j, j] = A[i, j] for i >= j (duplicates summed, as a sparse matrix does)
    ab = np.bincount((r - c) * n + c, weights=C.data[low], minlength=(band + 1) * n).reshape(band + 1, n)
    return _band_cholesky(ab, perm, single_precision=single_precision, thread_solves=True)


def band_memory_bytes(n: int, band: int) -> float:
    """The memory of a banded factorization of ``n`` unknowns with half-bandwidth ``band``:
    the band and its factor, 16 bytes per band entry."""
    return 16.0 * n * (band + 1)


def _check_band_memory(n: int, band: int, max_memory_gb: float | None) -> None:
    """Raise :class:`ResourceError` when :func:`band_memory_bytes` is above ``max_memory_gb``."""
    need = band_memory_bytes(n, band)
    if max_memory_gb is not None and need > float(max_memory_gb) * 1e9:
        raise ResourceError(f"the banded Cholesky factorization of a {n}x{n} system (bandwidth {band}) "
                            f"would need {need / 1e9:.3g} GB, above optimize.max_memory_gb={max_memory_gb}")


def _band_cholesky(ab: np.ndarray, perm: np.ndarray, *, single_precision: bool = False,
                   thread_solves: bool = False) -> Solve:
    """Factorize the lower band ``ab`` (LAPACK's ``(b+1, n)`` layout of a matrix permuted
    by ``perm``; overwritten) by ``dpbtrf`` on one BLAS thread, or ``spbtrf`` with
    ``single_precision`` (``dpbtrf`` again when that fails), and return ``solve(b)`` in
    the original order.  ``thread_solves``: the solves on one BLAS thread too.  Raises
    :class:`OptimizationError` when the band is not positive definite."""
    n = ab.shape[1]
    info = 1
    if single_precision:
        with _one_blas_thread():
            cb, info = lapack.spbtrf(ab.astype(np.float32), lower=1, overwrite_ab=1)
        single_precision = info == 0
    if info != 0:
        with _one_blas_thread():
            cb, info = lapack.dpbtrf(ab, lower=1, overwrite_ab=1)
    if info != 0:
        raise OptimizationError(f"banded Cholesky factorization failed (dpbtrf info {info}: "
                                f"{'not positive definite' if info > 0 else 'bad argument'})")
    guard = _one_blas_thread if thread_solves else contextlib.nullcontext

    def solve(b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=np.float64)
        _check_rhs(b, n)
        with guard():
            if single_precision:
                y, info = lapack.spbtrs(cb, b[perm].astype(np.float32), lower=1)
            else:
                y, info = lapack.dpbtrs(cb, b[perm], lower=1)
        if info != 0:
            raise OptimizationError(f"banded Cholesky solve failed (pbtrs info {info})")
        x = np.empty(y.shape)
        x[perm] = y
        return _checked(x)

    return solve


def factorize_spd(A: sp.spmatrix, *, backend: str = "superlu", max_memory_gb: float | None = None,
                  stats: dict | None = None, max_banded_flops: float = BANDED_MAX_FLOPS,
                  single_precision: bool = False) -> Solve:
    """Factorize a symmetric positive-definite ``A`` once, the cheaper way by estimate:
    :func:`factorize_banded` when the band after reverse Cuthill-McKee makes it cost at
    most ``max_banded_flops`` (``n·(b+1)²``; the systems of a few thousand unknowns of
    a hole fill), else :func:`factorize` with ``backend``.  For a matrix factorized once
    and solved many times (the L-BFGS preconditioner of :mod:`dde.optimize`); raises as
    :func:`factorize` does.  ``single_precision``: the banded route in float32 (see
    :func:`factorize_banded`; a preconditioner's choice)."""
    _check_square(A)
    order = rcm_band(A)
    n, band = A.shape[0], order[1]
    if band_flops(n, band) <= max_banded_flops:
        if stats is not None:
            stats["memory_estimate_mb"] = max(stats.get("memory_estimate_mb", 0.0), band_memory_bytes(n, band) / 1e6)
        return factorize_banded(A, order, max_memory_gb=max_memory_gb, single_precision=single_precision)
    return factorize(A, backend=backend, max_memory_gb=max_memory_gb, stats=stats)


class PatternCholesky:
    """Cholesky factorizations of symmetric positive-definite matrices that share one
    sparsity pattern: the systems of one minimization (Newton's Hessians, SQP's
    ``2Q_ff``), a new matrix at every iteration on the same free vertices.

    What depends only on the pattern is done once, here (with a Cholesky backend; with
    SuperLU nothing, :meth:`factorize` is then :func:`factorize`): the reverse Cuthill-McKee
    ordering (as :func:`rcm_band`), the band, and the position of every lower-triangle
    entry in LAPACK's band layout.  When the band is cheap (``n·(b+1)² <=
    max_banded_flops``, :data:`BANDED_MAX_FLOPS`) and ``backend`` is a Cholesky one (the
    band route is one too: SPD only), :meth:`factorize` is then one scatter and ``dpbtrf``
    (one BLAS thread); otherwise it is :func:`factorize` with ``backend``.
    Measured on the Newton Hessians of ``scripts/bench_optimizers.py`` along the
    normals (best of 100; and the ``pattern-banded`` rows of ``scripts/bench_solvers.py``): 129 unknowns
    (band 36) 42 µs against cholespy's 221 µs; 1,683 (band 97) 1.3 against 8.4 ms;
    3,765 (band 104) 4.0 against 24.6 ms.  A solve costs about as much as cholespy's.

    Parameters
    ----------
    indptr, indices : the pattern as canonical CSR arrays (sorted, no duplicates) of a
        symmetric ``n x n`` matrix, both triangles stored.
    backend : the backend of :func:`factorize` for a pattern whose band is too wide.
    """

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, n: int, *, backend: str = "superlu",
                 max_banded_flops: float = BANDED_MAX_FLOPS):
        self.n, self.backend = int(n), backend
        self.indptr, self.indices = indptr, indices
        self.banded = False
        # a Cholesky backend's semantics (SPD only); SuperLU, an LU that also takes the
        # indefinite systems, is kept as it is, so it needs no ordering here
        if resolve_backend(backend) == "superlu":
            self.perm, self.band = None, None
            return
        # as rcm_band, with the permuted positions kept for the band layout below
        self.perm, r, c = _rcm_positions(indptr, indices, self.n)
        self.band = int((r - c).max()) if r.size else 0  # symmetric: the lower half's
        self.banded = band_flops(self.n, self.band) <= max_banded_flops
        if self.banded:
            self.low = np.flatnonzero(r >= c)  # the lower triangle after the permutation
            self.pos = (r[self.low] - c[self.low]) * self.n + c[self.low]  # ab[r - c, c]

    def factor_flops(self) -> float:
        """The cost of one :meth:`factorize` in flops, about ``n·(b+1)²`` for the band
        route (infinite for the backend's: not estimated, a sparse factorization)."""
        return band_flops(self.n, self.band) if self.banded else float("inf")

    def memory_bytes(self) -> float:
        """The band route's memory (:func:`band_memory_bytes`)."""
        return band_memory_bytes(self.n, self.band)

    def factorize(self, A: sp.csr_matrix, *, max_memory_gb: float | None = None,
                  stats: dict | None = None) -> Solve:
        """``solve(b)`` for ``A``, a matrix of this pattern (its ``data`` in the pattern's
        CSR order).  Raises as :func:`factorize` does: :class:`OptimizationError` when
        ``A`` is not positive definite (or has non-finite entries), :class:`ResourceError`
        above ``max_memory_gb``."""
        if not self.banded:
            return factorize(A, backend=self.backend, max_memory_gb=max_memory_gb, stats=stats)
        _check_band_memory(self.n, self.band, max_memory_gb)
        if stats is not None:
            stats["memory_estimate_mb"] = max(stats.get("memory_estimate_mb", 0.0), self.memory_bytes() / 1e6)
        data = A.data
        if data.shape != self.indices.shape:
            raise ValueError(f"a matrix with {data.size} entries for a pattern of {self.indices.size}")
        if not np.isfinite(data).all():
            raise OptimizationError("banded Cholesky factorization failed: the matrix has non-finite entries")
        ab = np.zeros((self.band + 1) * self.n)
        ab[self.pos] = data[self.low]
        # the solves unguarded: triangular solves, too small to thread, at every iteration
        return _band_cholesky(ab.reshape(self.band + 1, self.n), self.perm)
