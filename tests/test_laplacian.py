"""The cotangent Laplacian and harmonic interpolation (dde/laplacian.py), against exact
properties: symmetry, zero row sums, linear precision on planar triangulations, and a
per-face reference assembly."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import disc
from dde.laplacian import cotangent_laplacian, harmonic_interpolation


def _reference_laplacian(P, F, n):
    """The textbook assembly, one face at a time (a slow oracle for small meshes)."""
    P = np.c_[P, np.zeros(len(P))] if P.shape[1] == 2 else P
    L = np.zeros((n, n))
    for f in F:  # test oracle only
        for p in range(3):
            a, b, c = P[f[p]], P[f[(p + 1) % 3]], P[f[(p + 2) % 3]]
            u, v = b - a, c - a
            cot = float(u @ v) / np.linalg.norm(np.cross(u, v))
            i, j = f[(p + 1) % 3], f[(p + 2) % 3]
            L[i, j] += 0.5 * cot
            L[j, i] += 0.5 * cot
    L -= np.diag(L.sum(axis=1))
    return L


@pytest.fixture(scope="module")
def planar():
    V, F = disc(max_area=0.01)[:2]
    return np.asarray(V, float), np.asarray(F, np.int64)


def test_the_laplacian_equals_the_per_face_assembly_and_is_symmetric_with_zero_row_sums(planar):
    V, F = planar
    rng = np.random.default_rng(1)
    P = np.c_[V[:, :2], 0.2 * np.sin(3 * V[:, 0]) + 0.05 * rng.standard_normal(len(V))]  # a bumpy 3D surface
    for X in (V[:, :2], P):
        L = cotangent_laplacian(X, F).toarray()
        np.testing.assert_allclose(L, _reference_laplacian(X, F, len(V)), atol=1e-12)
        np.testing.assert_allclose(L, L.T, atol=0)
        np.testing.assert_allclose(L.sum(axis=1), 0.0, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(L) < 1e-9)  # negative semi-definite


def test_linear_precision_on_a_planar_triangulation(planar):
    """The cotangent Laplacian of a planar mesh annihilates linear functions at interior
    vertices, so harmonic interpolation of boundary values of an affine map reproduces the
    map exactly inside, for every column."""
    V, F = planar
    uv = V[:, :2]
    A = np.array([[0.3, -1.2], [2.0, 0.7], [-0.4, 0.1]])
    vals = uv @ A.T + np.array([1.0, -2.0, 0.5])        # (n, 3): an affine map of the plane
    free = np.linalg.norm(uv, axis=1) < 0.9
    got = harmonic_interpolation(uv, F, np.where(free[:, None], 0.0, vals), free)
    np.testing.assert_allclose(got, vals, atol=1e-10)
    Lint = cotangent_laplacian(uv, F)[np.nonzero(free)[0]]
    np.testing.assert_allclose(Lint @ vals, 0.0, atol=1e-10)
    # a 1-D value array and free vertices given as indices give the same result
    one = harmonic_interpolation(uv, F, np.where(free, 0.0, vals[:, 0]), np.nonzero(free)[0])
    assert one.shape == (len(V),)
    np.testing.assert_allclose(one, vals[:, 0], atol=1e-10)


def test_harmonic_interpolation_keeps_the_fixed_values_and_solves_the_dirichlet_problem(planar):
    V, F = planar
    rng = np.random.default_rng(2)
    vals = rng.standard_normal((len(V), 2))
    free = np.linalg.norm(V[:, :2], axis=1) < 0.7
    before = vals.copy()
    got = harmonic_interpolation(V[:, :2], F, vals, free)
    np.testing.assert_array_equal(vals, before)                 # the input is not modified
    np.testing.assert_array_equal(got[~free], vals[~free])
    L = cotangent_laplacian(V[:, :2], F)
    np.testing.assert_allclose((L @ got)[free], 0.0, atol=1e-10)
    nothing = harmonic_interpolation(V[:, :2], F, vals, np.zeros(len(V), dtype=bool))
    np.testing.assert_array_equal(nothing, vals)


def test_harmonic_interpolation_routes_agree_spd_and_lu(monkeypatch):
    """From SPD_MIN_UNKNOWNS free vertices on the system is solved as SPD (banded
    Cholesky); the result equals the LU (SuperLU) solution, and a system that is not
    positive definite (strongly negative cotangent weights) falls back to LU."""
    import dde.laplacian as lp
    UV, F = disc(1.0, 0.003)
    free = np.linalg.norm(UV, axis=1) < 0.9
    assert free.sum() >= lp.SPD_MIN_UNKNOWNS
    vals = np.c_[np.cos(3 * UV[:, 0]), UV[:, 1] ** 2, UV[:, 0] * UV[:, 1]]
    spd = harmonic_interpolation(UV, F, vals, free)
    monkeypatch.setattr(lp, "SPD_MIN_UNKNOWNS", 10 ** 9)
    lu = harmonic_interpolation(UV, F, vals, free)
    assert np.allclose(spd, lu, rtol=0, atol=1e-10) and np.array_equal(spd[~free], vals[~free])
    monkeypatch.setattr(lp, "SPD_MIN_UNKNOWNS", 1)
    called = {}
    real = lp.factorize_spd

    def not_pd(A, **kw):  # as for a -L_ff that is not positive definite
        called["spd"] = True
        from dde.errors import OptimizationError
        raise OptimizationError("not positive definite (test)")
    monkeypatch.setattr(lp, "factorize_spd", not_pd)
    assert np.allclose(harmonic_interpolation(UV, F, vals, free), lu, rtol=0, atol=1e-12) and called["spd"]
    monkeypatch.setattr(lp, "factorize_spd", real)
