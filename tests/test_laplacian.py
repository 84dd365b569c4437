"""The cotangent Laplacian, harmonic and biharmonic interpolation (dde/laplacian.py),
against exact properties: symmetry, zero row sums, linear precision on planar
triangulations, stationarity of the thin-plate energy, and a per-face reference
assembly."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import disc
from dde.laplacian import biharmonic_interpolation, cotangent_laplacian, harmonic_interpolation, vertex_areas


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


def test_biharmonic_interpolation_is_the_thin_plate_minimum_with_linear_precision(planar):
    """With the free vertices two rings or more inside the mesh, an affine map is
    reproduced exactly (the Laplacian vanishes on it wherever a free vertex sees it); in
    general the result is stationary for ``Σ (Lx)²/m`` (``L[f] M⁻¹ L x = 0``), no random
    change of the free rows lowers that energy, the fixed rows and the input are kept."""
    V, F = planar
    uv = V[:, :2]
    A = np.array([[0.3, -1.2], [2.0, 0.7], [-0.4, 0.1]])
    aff = uv @ A.T + np.array([1.0, -2.0, 0.5])
    free = np.linalg.norm(uv, axis=1) < 0.7
    got = biharmonic_interpolation(uv, F, np.where(free[:, None], 0.0, aff), free)
    np.testing.assert_allclose(got, aff, atol=1e-10)
    rng = np.random.default_rng(5)
    vals = rng.standard_normal((len(V), 3))
    before = vals.copy()
    got = biharmonic_interpolation(uv, F, vals, free)
    np.testing.assert_array_equal(vals, before)
    np.testing.assert_array_equal(got[~free], vals[~free])
    L = cotangent_laplacian(uv, F)
    m = vertex_areas(uv, F)
    e1, e2 = uv[F[:, 1]] - uv[F[:, 0]], uv[F[:, 2]] - uv[F[:, 0]]
    assert np.isclose(m.sum(), 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum())  # the disc's area
    grad = L[np.nonzero(free)[0]] @ ((L @ got) / m[:, None])
    assert np.abs(grad).max() < 1e-9 * np.abs(L @ got).max() / m.min()

    def energy(X):
        return float(np.sum((L @ X) ** 2 / m[:, None]))
    for _ in range(5):
        d = np.zeros_like(got)
        d[free] = 1e-3 * rng.standard_normal((int(free.sum()), 3))
        assert energy(got + d) > energy(got)


def test_biharmonic_fill_of_a_paraboloid_leaves_the_rim_tangentially(planar):
    """A hole cut in the height field ``z = x² + y²`` over the disc: the harmonic fill is a
    membrane (C⁰ at the rim: it sags below the surface by about the hole's depth), the
    biharmonic one reproduces the bowl to a small fraction of that (``Δ²z = 0``)."""
    V, F = planar
    uv = V[:, :2]
    z = (uv ** 2).sum(axis=1)
    free = np.linalg.norm(uv, axis=1) < 0.6
    start = np.where(free, 0.0, z)
    err_h = np.abs(harmonic_interpolation(uv, F, start, free) - z)[free].max()
    err_b = np.abs(biharmonic_interpolation(uv, F, start, free) - z)[free].max()
    assert err_h > 0.2  # measured 0.41: the membrane spans the rim at z = 0.36 over a bowl 0.36 deep
    assert err_b < 0.05 * err_h, (err_b, err_h)  # measured 0.0049
