"""LSCM with natural boundaries (§2.1) and the conformal-distortion metric."""
import numpy as np
import pytest

from conftest import disc, grid
from dde.errors import ParameterizationError
from dde.metrics import conformal_distortion
from dde.parameterize import check_parameterization, lscm, signed_areas


def test_lscm_of_planar_patch_is_conformal():
    UV0, F = disc(1.0, 0.01)
    rng = np.random.default_rng(0)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    V = np.c_[UV0, np.zeros(len(UV0))] @ R.T * 3.0 + 1.0  # a plane in general position
    UV = lscm(V, F)
    d = conformal_distortion(V, UV, F)
    assert np.max(d) == pytest.approx(1.0, abs=1e-6)  # libigl's solve is accurate to ~1e-8
    assert np.all(signed_areas(UV, F) > 0)


def test_lscm_is_scaled_to_3d_units():
    UV0, F = grid(6, 5, 0.3, 0.3)
    V = np.c_[UV0, np.zeros(len(UV0))]
    UV = lscm(V, F)
    s = np.sqrt(np.sum(np.abs(signed_areas(UV, F))) / np.sum(np.abs(signed_areas(UV0, F))))
    assert s == pytest.approx(1.0, rel=1e-9)


def test_distortion_of_known_stretch():
    UV, F = grid(4, 4)
    V = np.c_[2.0 * UV[:, 0], 0.5 * UV[:, 1], np.zeros(len(UV))]
    assert np.allclose(conformal_distortion(V, UV, F), 4.0)


def test_flipped_and_nan_parameterizations_are_rejected():
    UV, F = grid(3, 3)
    bad = UV.copy()
    bad[4] = [5.0, 5.0]  # folds the centre vertex over its neighbours
    with pytest.raises(ParameterizationError, match="flipped"):
        check_parameterization(bad, F)
    nan = UV.copy()
    nan[0] = np.nan
    with pytest.raises(ParameterizationError, match="non-finite"):
        check_parameterization(nan, F)


@pytest.mark.parametrize("backend", ["superlu", "cholespy"])
def test_pinned_solve_of_lscm_matrix_is_libigls_lscm(backend):
    # two independent solves of the same strictly convex problem: the conformal energy
    # with two pinned vertices has one minimizer
    import igl

    from dde.linalg import is_available
    from dde.parameterize import farthest_boundary_pair, lscm_matrix, lscm_pinned_solve
    from dde.topology import boundary_loops

    if not is_available(backend):
        pytest.skip(f"backend {backend} is not installed")
    UV0, F = disc(1.0, 0.01)
    V = np.c_[UV0, 0.4 * np.sin(2.0 * UV0[:, 0]) * np.cos(1.5 * UV0[:, 1])]  # curved: not conformal to the disc
    i, j = farthest_boundary_pair(V, boundary_loops(F, len(V))[0].vertices)
    bc = np.array([[0.0, 0.0], [np.linalg.norm(V[i] - V[j]), 0.0]])
    out = igl.lscm(V, F, np.array([i, j]), bc)
    ref = np.asarray(out[0] if isinstance(out, tuple) else out)
    got = lscm_pinned_solve(lscm_matrix(V, F, len(V)).tocsc(), np.array([i, j]), bc, backend=backend)
    assert np.max(np.abs(got - ref)) <= 1e-8 * np.max(np.abs(ref))
    assert np.max(conformal_distortion(V, got, F)) > 1.01  # the surface is not developable
