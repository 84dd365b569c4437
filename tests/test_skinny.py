"""Step 6 (skinny-triangle removal): dde.skinny on a filled hole in a height field."""
import numpy as np
import pytest

from _hole_case import filled_hole, height_error
from dde.metrics import triangle_min_angles
from dde.optimize import Convergence
from dde.skinny import area_ratios, areas_3d, mes_reoptimizer, remove_skinny_triangles, uv_areas
from dde.topology import ring_faces
from dde.triangulate import polygon_signed_area


def _setup(warp):
    c = filled_hole(warp)
    r = c.fill
    nl = c.n_old_local
    target = float(np.mean(area_ratios(c.UV, c.V, c.F[ring_faces(c.F, len(c.V), c.loop, 3)])))
    reo = mes_reoptimizer(r.local_uv[:nl], c.V[r.local_vertices], r.local_faces[:c.n_old_faces],
                          c.polygon_local, method="newton", convergence=Convergence(max_iterations=30))
    return c, target, reo


def _outline_face(F, L):
    out = np.zeros(len(F), bool)
    for k in range(3):
        a, b = F[:, k], F[:, (k + 1) % 3]
        out |= (a < L) & (b < L) & ((np.abs(a - b) == 1) | (np.abs(a - b) == L - 1))
    return out


def test_compressed_hole_is_refined_to_the_3d_size_of_the_ring():
    c, target, reo = _setup(warp=1.0)  # the hole is compressed in uv: big 3D triangles
    r, L = c.fill, len(c.loop)
    P, Xb = c.UV[c.loop], c.V[c.loop]
    res = remove_skinny_triangles(P, r.uv, c.Fp, r.points, Xb, target,
                                  reference_area=r.target_area, reoptimize=reo)
    assert res.stop_reason in ("target_reached", "no_candidates"), res.stop_reason
    assert res.rounds >= 2 and sum(res.inserted) > 50
    # before: triangles up to ~6.6x the target size in 3D; after: only triangles on the
    # outline (which cannot be split without a Steiner point on it) are above it
    score0 = areas_3d(np.vstack([Xb, r.points]), c.Fp) / r.target_area
    score1 = areas_3d(np.vstack([Xb, res.X_points]), res.faces) / r.target_area
    assert score0.max() > 4.5 * target
    above = score1 > target * (1 + 1e-6)
    assert not np.any(above & ~_outline_face(res.faces, L))
    assert score1.max() < 0.3 * score0.max()
    assert res.score_history[0] == pytest.approx(score0.max())
    # the existing points are kept, in order, at the same uv
    assert np.array_equal(res.points_uv[:len(r.uv)], r.uv)
    # a valid triangulation of the hole: counter-clockwise, covering it exactly
    Q = np.vstack([P, res.points_uv])
    A = uv_areas(Q, res.faces)
    assert np.all(A > 0)
    assert A.sum() == pytest.approx(abs(polygon_signed_area(P)), rel=1e-12)
    assert np.array_equal(np.unique(res.faces), np.arange(len(Q)))
    # mesh quality in 3D is kept (the minimum angle does not improve: refinement in uv
    # does not change the map's anisotropy); measured 19.0° -> 18.4°, p5 25.0° -> 24.9°
    a0 = triangle_min_angles(np.vstack([Xb, r.points]), c.Fp)
    a1 = triangle_min_angles(np.vstack([Xb, res.X_points]), res.faces)
    assert a1.min() > a0.min() - 1.5
    assert np.percentile(a1, 5) > np.percentile(a0, 5) - 1.0
    # the surface stays on the height field (the uv is far from conformal, so the MES
    # fill is only this close: 3.1e-3 before, 5.2e-3 after, diagonal 2.9)
    diag = float(np.linalg.norm(np.ptp(c.V, axis=0)))
    e0, e1 = height_error(r.points), height_error(res.X_points)
    assert e1 < 2.5e-3 * diag and e1 < e0 + 1e-3 * diag


def test_paper_literal_ratio_stalls_and_keeps_the_surface():
    """A_3D/A_uv tends to the map's area factor under refinement: splitting a triangle
    of the piecewise-linear surface without moving the surface keeps every child's
    ratio, so the literal step-6 loop cannot make progress and says so."""
    c, target, _ = _setup(warp=0.5)
    r = c.fill
    P, Xb = c.UV[c.loop], c.V[c.loop]
    res = remove_skinny_triangles(P, r.uv, c.Fp, r.points, Xb, target, reoptimize=None)
    assert res.ratio_initial > 2 * target
    # stalled within two rounds (one from the harmonic guess, two from the biharmonic one)
    assert res.stop_reason == "stalled" and res.rounds <= 2 and res.inserted[0] > 0
    assert res.ratio_final > 0.95 * res.ratio_initial  # no real progress
    # without re-optimization the old points do not move and the new ones lie on the
    # old piecewise-linear surface: the total 3D area is unchanged
    k = len(r.points)
    assert np.array_equal(res.X_points[:k], r.points)
    a0 = areas_3d(np.vstack([Xb, r.points]), c.Fp).sum()
    a1 = areas_3d(np.vstack([Xb, res.X_points]), res.faces).sum()
    assert a1 == pytest.approx(a0, rel=1e-3)  # re-triangulation flips a few edges


def test_affine_map_is_left_alone_and_max_rounds_is_reported():
    from dde.triangulate import triangulate_polygon

    th = np.linspace(0, 2 * np.pi, 24, endpoint=False)[::-1]
    P = np.c_[np.cos(th), np.sin(th)]
    t = triangulate_polygon(P, 0.02)
    M = np.array([[1.0, 0.3], [0.0, 2.0], [0.5, -0.4]])
    Xb, Xp = P @ M.T, t.points @ M.T
    ratio = float(np.linalg.norm(np.cross(M[:, 0], M[:, 1])))  # constant A_3D/A_uv
    res = remove_skinny_triangles(P, t.points, t.faces, Xp, Xb, ratio * 1.001)
    assert res.stop_reason == "target_reached" and res.rounds == 0
    assert np.array_equal(res.faces, t.faces)
    # a target below the constant ratio with the 3D-area score: refines, and stops
    # after max_rounds (new points interpolated on the plane stay on it)
    res = remove_skinny_triangles(P, t.points, t.faces, Xp, Xb, ratio * 0.3,
                                  reference_area=0.02, max_rounds=2)
    assert res.rounds == 2 and res.stop_reason == "max_rounds"
    Q = np.vstack([P, res.points_uv])
    assert np.allclose(np.vstack([Xb, res.X_points]), Q @ M.T, atol=1e-12)
    assert len(res.score_history) == 3 and res.score_history[-1] < res.score_history[0]
