"""Tests of dde/linalg.py: every sparse backend solves SPD systems and agrees with SuperLU.

Backends whose optional package is not installed are skipped with the reason
(``pytest.importorskip``).  No timing assertions: see ``scripts/bench_solvers.py``.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from dde import linalg
from dde.errors import ConfigError, OptimizationError, ResourceError
from dde.linalg import BACKENDS, MissingBackendError, factorize

MODULES = {"cholespy": "cholespy", "cholmod": "sksparse.cholmod", "cvxopt": "cvxopt.cholmod"}


def _require(backend: str) -> None:
    if backend in MODULES:
        pytest.importorskip(MODULES[backend], reason=f"backend {backend!r} is optional")


def _spd(n: int = 400, seed: int = 0) -> sp.csr_matrix:
    """A random sparse SPD matrix with a condition number far from 1."""
    rng = np.random.default_rng(seed)
    R = sp.random(n, n, density=0.01, random_state=rng, format="csr")
    return (R @ R.T + sp.diags(rng.uniform(1e-3, 1.0, n))).tocsr()


def _rel_residual(A, x, b) -> float:
    return float(np.linalg.norm(A @ x - b) / np.linalg.norm(b))


def test_backends_list_names_every_backend():
    assert set(BACKENDS) == {"superlu", "cholespy", "cholmod", "cvxopt", "auto"}
    assert "superlu" in linalg.available_backends()
    assert linalg.resolve_backend("auto") in linalg.available_backends()


@pytest.mark.parametrize("backend", BACKENDS)
def test_backend_solves_spd_system_and_agrees_with_superlu(backend):
    _require(backend)
    A = _spd()
    rng = np.random.default_rng(1)
    b1 = rng.standard_normal(A.shape[0])
    b3 = rng.standard_normal((A.shape[0], 3))
    ref = factorize(A, backend="superlu")
    solve = factorize(A, backend=backend)
    x1, x3 = solve(b1), solve(b3)
    assert x1.shape == b1.shape and x3.shape == b3.shape
    assert _rel_residual(A, x1, b1) < 1e-10
    assert _rel_residual(A, x3, b3) < 1e-10
    np.testing.assert_allclose(x1, ref(b1), rtol=1e-8, atol=1e-10 * np.abs(x1).max())
    np.testing.assert_allclose(x3, ref(b3), rtol=1e-8, atol=1e-10 * np.abs(x3).max())


@pytest.mark.parametrize("backend", BACKENDS)
def test_backend_leaves_the_right_hand_side_alone_and_accepts_any_layout(backend):
    _require(backend)
    A = _spd(200, seed=2).tocoo()  # not CSR/CSC: the backend converts
    b = np.asfortranarray(np.random.default_rng(3).standard_normal((200, 3)))
    b0 = b.copy()
    x = factorize(A, backend=backend)(b)
    assert np.array_equal(b, b0)
    assert _rel_residual(A.tocsr(), x, b) < 1e-10


def test_lower_triangle_is_scipys_tril_for_every_layout():
    """``lower_triangle_csr`` (what the Cholesky backend reads) equals ``sp.tril`` for CSR,
    CSC and COO input, with unsorted indices and duplicate entries, and leaves the input
    unchanged."""
    A = _spd(150, seed=4)
    ref = sp.tril(A, format="csr")
    ref.sort_indices()
    coo = A.tocoo()
    half = coo.nnz // 2  # the same matrix with its entries split into duplicates
    dup = sp.coo_matrix((np.r_[coo.data[:half], 0.5 * coo.data[half:], 0.5 * coo.data[half:]],
                         (np.r_[coo.row, coo.row[half:]], np.r_[coo.col, coo.col[half:]])), shape=A.shape)
    unsorted = A.copy()
    for r in range(0, A.shape[0], 3):  # reverse the column order of every third row
        a, b = unsorted.indptr[r], unsorted.indptr[r + 1]
        unsorted.indices[a:b] = unsorted.indices[a:b][::-1].copy()
        unsorted.data[a:b] = unsorted.data[a:b][::-1].copy()
    unsorted.has_sorted_indices = False
    for M in (A, A.tocsc(), coo, dup, unsorted, dup.tocsr()):
        before = M.copy()
        indptr, indices, data = linalg.lower_triangle_csr(M)
        assert indptr.dtype == indices.dtype == np.int32 and data.dtype == np.float64
        L = sp.csr_matrix((data, indices, indptr), shape=A.shape)
        assert L.has_sorted_indices and np.array_equal(L.indptr, ref.indptr)
        assert np.array_equal(L.indices, ref.indices)
        np.testing.assert_allclose(L.data, ref.data, rtol=1e-15)
        assert (abs(M - before)).nnz == 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_singular_matrix_raises_optimization_error(backend):
    _require(backend)
    n = 50
    d = np.ones(n)
    d[17] = 0.0  # one zero row and column
    with pytest.raises(OptimizationError):
        factorize(sp.diags(d).tocsr(), backend=backend)(np.ones(n))


@pytest.mark.parametrize("backend", ["cholespy", "cholmod", "cvxopt"])
def test_cholesky_backend_rejects_indefinite_matrix(backend, capfd):
    """Newton's exact Hessian may be indefinite: the factorization must raise
    OptimizationError, so that dde.optimize falls back to the PSD projection,
    and must not print CHOLMOD's warning."""
    _require(backend)
    A = (_spd(100, seed=4) - 5.0 * sp.identity(100)).tocsr()
    with pytest.raises(OptimizationError, match="Cholesky"):
        factorize(A, backend=backend)
    assert "CHOLMOD" not in capfd.readouterr().out


def test_newton_still_converges_with_the_auto_backend():
    from dde.optimize import Convergence, minimize_mes
    import triangle

    t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    T = triangle.triangulate({"vertices": np.c_[np.cos(t), np.sin(t)],
                              "segments": np.c_[np.arange(48), (np.arange(48) + 1) % 48]}, "pqa0.01Q")
    UV, F = np.asarray(T["vertices"], float), np.asarray(T["triangles"], np.int64)
    X = np.c_[UV, 0.3 * np.sin(1.5 * UV[:, 0]) * np.cos(UV[:, 1])]
    free = np.linalg.norm(UV, axis=1) < 0.5
    X0 = X.copy()
    X0[free, 2] = 0.0
    conv = Convergence(rel_decrease=1e-14, rel_gradient=1e-10, max_iterations=50)
    ref = minimize_mes(X0, UV, F, free, method="newton", convergence=conv, backend="superlu")
    out = minimize_mes(X0, UV, F, free, method="newton", convergence=conv, backend="auto")
    assert out.converged
    assert out.energy_final <= ref.energy_final * (1 + 1e-8) + 1e-12
    np.testing.assert_allclose(out.X, ref.X, atol=1e-6)


def test_missing_backend_raises_a_clear_error(monkeypatch):
    def missing(backend):
        return ImportError(f"No module named {MODULES[backend]!r}")

    monkeypatch.setattr(linalg, "_import", missing)
    A = _spd(20)
    for backend in MODULES:
        assert not linalg.is_available(backend)
        with pytest.raises(MissingBackendError, match="pip install") as info:
            factorize(A, backend=backend)
        assert isinstance(info.value, ImportError) and isinstance(info.value, ConfigError)
        assert not isinstance(info.value, OptimizationError)  # never swallowed by a fallback
    assert linalg.resolve_backend("auto") == "superlu"  # auto falls back
    x = factorize(A, backend="auto")(np.ones(20))
    assert _rel_residual(A, x, np.ones(20)) < 1e-10


def test_unknown_backend_and_non_square_matrix_are_value_errors():
    with pytest.raises(ValueError, match="unknown sparse backend"):
        factorize(sp.identity(3), backend="pardiso")
    with pytest.raises(ValueError, match="square"):
        factorize(sp.csr_matrix((3, 4)))


def _mesh_matrix(m: int = 30, seed: int = 5) -> sp.csr_matrix:
    """An SPD matrix with the graph of an m x m grid with diagonals (a mesh's), its
    vertices shuffled so that the natural order has a wide band."""
    n = m * m
    T = sp.diags([np.ones(m - 1), np.ones(m), np.ones(m - 1)], [-1, 0, 1])
    G = sp.kron(T, T).tocsr()
    rng = np.random.default_rng(seed)
    W = sp.triu(G, 1).tocoo()
    W = sp.coo_matrix((rng.uniform(0.1, 1.0, W.nnz), (W.row, W.col)), shape=(n, n))
    L = sp.diags(np.asarray((W + W.T).sum(axis=1)).ravel()) - (W + W.T)  # a weighted graph Laplacian
    A = (L + sp.diags(rng.uniform(1e-3, 1e-2, n))).tocsr()
    p = rng.permutation(n)
    return A[p][:, p].tocsr()


def test_rcm_band_is_the_bandwidth_of_the_permuted_matrix():
    A = _mesh_matrix()
    perm, band = linalg.rcm_band(A)
    assert np.array_equal(np.sort(perm), np.arange(A.shape[0]))
    P = A[perm][:, perm].tocoo()
    assert band == int(np.abs(P.row - P.col).max())
    natural = A.tocoo()
    assert band < int(np.abs(natural.row - natural.col).max()) / 4  # the shuffled order is far wider


def test_banded_cholesky_solves_like_superlu_and_rejects_indefinite_matrices():
    A = _mesh_matrix()
    rng = np.random.default_rng(6)
    b1, b3 = rng.standard_normal(A.shape[0]), rng.standard_normal((A.shape[0], 3))
    ref = factorize(A, backend="superlu")
    for solve in (linalg.factorize_banded(A), linalg.factorize_spd(A),  # the banded route
                  linalg.factorize_spd(A, max_banded_flops=0.0)):      # the backend's
        b0 = b3.copy()
        x1, x3 = solve(b1), solve(b3)
        assert np.array_equal(b3, b0)
        assert _rel_residual(A, x1, b1) < 1e-10 and _rel_residual(A, x3, b3) < 1e-10
        np.testing.assert_allclose(x3, ref(b3), rtol=1e-8, atol=1e-10 * np.abs(x3).max())
    with pytest.raises(OptimizationError, match="not positive definite"):
        linalg.factorize_banded((A - 2.0 * sp.identity(A.shape[0])).tocsr())
    with pytest.raises(ResourceError):
        linalg.factorize_banded(A, max_memory_gb=1e-9)


def test_one_blas_thread_restores_the_thread_counts():
    setters = linalg._openblas_thread_setters()
    if not setters:
        pytest.skip("no OpenBLAS with openblas_set_num_threads_local in this process")
    before = [fn(3) for fn in setters]  # set 3, remember the old counts
    with linalg._one_blas_thread():
        assert all(fn(1) == 1 for fn in setters)
    assert all(fn(3) == 3 for fn in setters)
    for fn, n in zip(setters, before):
        fn(n)


def test_single_precision_band_is_a_preconditioner_and_falls_back_to_double():
    """factorize_banded(single_precision=True): float64 in and out, the solve accurate
    to the float32 rounding times the condition number; a matrix that float32 rounds to
    a singular one is factorized in float64 instead."""
    A = _mesh_matrix()
    rng = np.random.default_rng(8)
    b = rng.standard_normal((A.shape[0], 3))
    x32 = linalg.factorize_banded(A, single_precision=True)(b)
    x64 = linalg.factorize_banded(A)(b)
    assert x32.dtype == np.float64 and x32.shape == b.shape
    cond = np.linalg.cond(A.toarray())
    err = np.linalg.norm(x32 - x64) / np.linalg.norm(x64)
    assert 0 < err < 1e-6 * cond  # not the double result, but close to it
    # [[1, 1 - 1e-9], [1 - 1e-9, 1]] is positive definite; in float32 it is singular
    eps = 1e-9
    B = sp.csr_matrix(np.array([[1.0, 1 - eps], [1 - eps, 1.0]]))
    x = linalg.factorize_banded(B, single_precision=True)(np.array([1.0, 0.0]))
    np.testing.assert_allclose(B @ x, [1.0, 0.0], atol=1e-6)


def test_banded_route_takes_an_empty_system():
    """A minimization with no free variable factorizes a 0 x 0 preconditioner (scipy's
    reverse Cuthill-McKee alone fails on it)."""
    assert linalg.rcm_band(sp.csr_matrix((0, 0)))[1] == 0
    assert linalg.factorize_spd(sp.csr_matrix((0, 0)), single_precision=True)(np.zeros(0)).shape == (0,)


def test_pattern_cholesky_factorizes_every_matrix_of_its_pattern():
    """PatternCholesky: one ordering for the pattern, then each matrix of that pattern
    solved as SuperLU solves it (banded, and through the backend when the band is
    refused); indefinite, non-finite and mis-sized matrices, and the memory guard, raise
    the typed errors of factorize."""
    A = _mesh_matrix()
    A.sort_indices()
    rng = np.random.default_rng(9)
    b1, b3 = rng.standard_normal(A.shape[0]), rng.standard_normal((A.shape[0], 3))
    # a second matrix of the same pattern: other values, still SPD (diagonally dominant)
    A2 = A.copy()
    A2.data = A.data * rng.uniform(0.5, 1.5, A.nnz)
    A2 = ((A2 + A2.T) * 0.5).tocsr()
    A2.sort_indices()
    rows = np.repeat(np.arange(A2.shape[0]), np.diff(A2.indptr))
    A2.data[rows == A2.indices] += np.abs(A2).sum(axis=1).A1
    assert np.array_equal(A2.indices, A.indices) and np.array_equal(A2.indptr, A.indptr)
    banded = linalg.PatternCholesky(A.indptr, A.indices, A.shape[0], backend="cholespy")
    assert not linalg.PatternCholesky(A.indptr, A.indices, A.shape[0], backend="superlu").banded
    wide = linalg.PatternCholesky(A.indptr, A.indices, A.shape[0], backend="cholespy", max_banded_flops=0.0)
    assert banded.banded and not wide.banded
    for M in (A, A2):
        ref = factorize(M, backend="superlu")
        for pc in (banded, wide):
            solve = pc.factorize(M)
            b0 = b3.copy()
            x1, x3 = solve(b1), solve(b3)
            assert np.array_equal(b3, b0)
            assert _rel_residual(M, x1, b1) < 1e-10 and _rel_residual(M, x3, b3) < 1e-10
            np.testing.assert_allclose(x3, ref(b3), rtol=1e-8, atol=1e-10 * np.abs(x3).max())
    bad = A.copy()
    bad.data = bad.data.copy()
    bad.data[rows == bad.indices] -= 2.0 * np.abs(A).sum(axis=1).A1  # the diagonal negative
    with pytest.raises(OptimizationError, match="not positive definite"):
        banded.factorize(bad)
    bad.data[0] = np.nan
    with pytest.raises(OptimizationError, match="non-finite"):
        banded.factorize(bad)
    with pytest.raises(ValueError, match="entries"):
        banded.factorize(sp.identity(A.shape[0], format="csr"))
    with pytest.raises(ResourceError):
        banded.factorize(A, max_memory_gb=1e-9)
    stats: dict = {}
    banded.factorize(A, stats=stats)
    assert stats["memory_estimate_mb"] == pytest.approx(banded.memory_bytes() / 1e6)
