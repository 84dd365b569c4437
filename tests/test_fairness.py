"""Inner fairness (§2.4): uniform Laplacian smoothing in uv, then MES again."""
import numpy as np
import pytest

from _hole_case import filled_hole, height_error
from dde.fairness import signed_areas, smooth_parameterization
from dde.fill import FillOptions
from dde.metrics import triangle_min_angles
from dde.optimize import minimize_mes
from dde.triangulate import triangulate_polygon


@pytest.mark.parametrize("iterations", [20, None])
def test_smoothing_improves_uv_angles_and_the_surface_stays(iterations):
    # no quality bound in the fill: Triangle leaves slivers, smoothing has work to do
    c = filled_hole(0.0, FillOptions(min_angle_deg=0.0, skinny_max_rounds=0, dof="xyz", weighting="paper"))
    r, nl = c.fill, c.n_old_local
    free = np.zeros(len(r.local_uv), bool)
    free[nl:] = True
    UV2 = smooth_parameterization(r.local_uv, r.local_faces, free, iterations=iterations)
    assert np.array_equal(UV2[~free], r.local_uv[~free])  # locked
    Fn = r.local_faces[c.n_old_faces:]
    assert np.all(signed_areas(UV2, r.local_faces) > 0)  # no flip
    a0 = triangle_min_angles(r.local_uv, Fn)
    a1 = triangle_min_angles(UV2, Fn)
    # measured: min 1.8° -> 17°, p5 32° -> 37.5°, std 8.6° -> 6.1°
    assert a1.min() > a0.min() + 10
    assert np.percentile(a1, 5) > np.percentile(a0, 5) + 3
    assert a1.std() < 0.8 * a0.std()
    # §2.4 step 3: MES again with the smoothed uv; the vertices slide, the shape stays
    X0 = np.vstack([c.V[r.local_vertices], r.points])
    res = minimize_mes(X0, UV2, r.local_faces, free, method="newton")
    assert res.converged
    Xn = res.X[nl:]
    diag = float(np.linalg.norm(np.ptp(c.V, axis=0)))
    e0, e1 = height_error(r.points), height_error(Xn)  # measured 8.8e-4 -> 6.4e-4
    assert e1 < 1e-3 * diag and e1 < e0 + 1e-4 * diag
    slide = np.linalg.norm(Xn - r.points, axis=1).max()
    assert slide > 10 * e1  # the vertices really moved along the surface


def test_flip_guard_on_a_non_convex_outline():
    """A star with deep spikes: the uniform harmonic (Tutte) map folds there; the
    guarded smoothing never does."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from dde.fairness import umbrella_adjacency

    m = 12
    th = np.linspace(0, 2 * np.pi, 2 * m, endpoint=False)
    rad = np.where(np.arange(2 * m) % 2 == 0, 1.0, 0.15)
    P = np.c_[rad * np.cos(th), rad * np.sin(th)]
    t = triangulate_polygon(P, 0.0005, min_angle_deg=20)
    UV = np.vstack([P, t.points])
    F = t.faces
    n, L = len(UV), len(P)
    free = np.arange(L, n)
    # the oracle: the unguarded direct solve flips faces
    A = umbrella_adjacency(F, n)
    Lap = sp.diags(np.asarray(A.sum(1)).ravel()) - A
    tutte = UV.copy()
    tutte[free] = spla.spsolve(sp.csc_matrix(Lap[free][:, free]), A[free][:, :L] @ UV[:L])
    assert np.any(signed_areas(tutte, F) <= 0)
    for it in (None, 200):
        out = smooth_parameterization(UV, F, free, iterations=it, step=1.0)
        assert np.all(signed_areas(out, F) > 0)
        assert np.array_equal(out[:L], P)
        assert np.linalg.norm(out - UV) > 0  # it did move


def test_bad_arguments():
    th = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    P = np.c_[np.cos(th), np.sin(th)]
    t = triangulate_polygon(P, 0.05)
    UV = np.vstack([P, t.points])
    with pytest.raises(ValueError):
        smooth_parameterization(UV, t.faces, np.arange(8, len(UV)), weights="cotan")
    out = smooth_parameterization(UV, t.faces, np.zeros(len(UV), bool))
    assert np.array_equal(out, UV)


@pytest.mark.parametrize("warp", [0.0, 0.5])
def test_fill_with_inner_fairness_along_the_normals(warp):
    """The pipeline's fill (vertices moving along their normals, ``dof="normal"``) with
    §2.4 on: the new vertices slide along the minimized surface to their smoothed uv
    positions before MES is minimized again, so the shape stays and the triangles get
    better.  Kept at their 3D positions instead, they were tied to a parameterization
    that no longer matched them: the re-minimization started from a 4x higher energy,
    and on finer fills it folded and the hole fell back to the last resort."""
    base = dict(dof="normal", weighting="consistent", area_scale=0.5)
    off = filled_hole(warp, FillOptions(**base))
    on = filled_hole(warp, FillOptions(**base, inner_fairness=True))
    r0, r1 = off.fill, on.fill
    assert r1.parameterization == r0.parameterization and r1.points.shape == r0.points.shape
    steps = [s["step"] for s in r1.refinements]
    assert steps[-1] == "inner_fairness" and r1.refinements[-1]["converged"]
    # the re-minimization starts on the surface it was given (measured: 6 % above its
    # minimum at warp 0, 1 % at warp 0.5)
    assert r1.refinements[-1]["energy_initial"] < 1.2 * r1.refinements[-1]["energy_final"]
    diag = float(np.linalg.norm(np.ptp(on.V, axis=0)))
    assert height_error(r1.points) < 1e-3 * diag
    assert height_error(r1.points) < height_error(r0.points) + 2e-4 * diag
    Fn = r1.local_faces[on.n_old_faces:]
    X0 = np.vstack([off.V[r0.local_vertices], r0.points])
    X1 = np.vstack([on.V[r1.local_vertices], r1.points])
    a0 = triangle_min_angles(X0, r0.local_faces[off.n_old_faces:])
    a1 = triangle_min_angles(X1, Fn)
    # measured: min 15.9° -> 18.9°, p5 30.2° -> 36.6° (warp 0); 15.8° -> 17.4°, 29.4° -> 35.4°
    assert a1.min() > a0.min() and np.percentile(a1, 5) > np.percentile(a0, 5) + 3


def test_smoothing_never_makes_a_sliver():
    """A dart (reflex vertex D) with one free vertex X: the umbrella average of X's
    neighbours lies just above D, so plain smoothing would make A-D-X a 1.3° sliver
    without flipping anything.  The quality guard holds X back where a face's smallest
    angle would fall below min(its angle before, 20°)."""
    from dde.fairness import _min_angle_sines

    def uv_min_angles(UV, F):  # the 3D helper on the plane
        return triangle_min_angles(np.c_[UV, np.zeros(len(UV))], F)

    UV = np.array([[-1.0, 0.0], [0.0, 0.3], [1.0, 0.0], [0.0, 1.0], [0.0, 0.6]])  # A D C B X
    F = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    free = np.array([False, False, False, False, True])
    a0 = uv_min_angles(UV, F)
    plain = smooth_parameterization(UV, F, free, iterations=50, min_angle_floor_deg=0.0)
    assert np.allclose(plain[4], [0.0, 0.325], atol=1e-3)  # the umbrella average
    assert uv_min_angles(plain, F).min() < 2.0  # a 1.3° sliver, not caught by the flip guard
    guarded = smooth_parameterization(UV, F, free, iterations=50)
    a1 = uv_min_angles(guarded, F)
    assert np.all(a1 >= np.minimum(a0, 20.0) - 1e-9)
    # from X = (0, 0.6) every step toward the average narrows A-D-X (14.3°, under the
    # floor): X is held
    assert np.array_equal(guarded, UV)
    # a convex outline (D moved out to (0, -0.3)): X moves to the average, angles go up
    UV2 = UV.copy()
    UV2[1] = [0.0, -0.3]
    g2 = smooth_parameterization(UV2, F, free, iterations=50)
    assert np.allclose(g2[4], [0.0, 0.175], atol=1e-3)
    assert uv_min_angles(g2, F).min() > uv_min_angles(UV2, F).min()
    # the guard's measure, the sine of the smallest angle, agrees with the angles
    for X in (UV, plain, guarded, UV2, g2):
        assert np.allclose(np.sin(np.radians(uv_min_angles(X, F))), _min_angle_sines(X, F))


def test_a_refused_smoothed_fill_keeps_the_fill_of_step_6(monkeypatch):
    """§2.4 refines a fill that stands without it: when its smoothed fill fails (here the
    smoothing itself raises), the hole keeps the fill it had, with the reason, instead
    of failing the attempt and falling to the next parameterization."""
    import dde.fill as fill_mod
    from dde.errors import ParameterizationError

    base = dict(dof="normal", weighting="consistent", area_scale=0.5)
    off = filled_hole(0.0, FillOptions(**base)).fill

    def refuse(*args, **kwargs):
        raise ParameterizationError("smoothing refused (test)")
    monkeypatch.setattr(fill_mod, "smooth_parameterization", refuse)
    on = filled_hole(0.0, FillOptions(**base, inner_fairness=True)).fill
    assert on.parameterization == off.parameterization
    assert np.array_equal(on.points, off.points) and np.array_equal(on.faces, off.faces)
    assert "smoothing refused (test)" in on.fairness_note and not off.fairness_note
    assert [r["step"] for r in on.refinements] == [r["step"] for r in off.refinements]


def _safe_move_every_face(UV, fidx, d, F, faces_of, step, thr, max_halvings, angle_floor):
    """The guard of ``dde.fairness._safe_move`` as first written: every face tested again at
    every pass (the oracle of the incremental one)."""
    from dde.fairness import _min_angle_sines

    n = UV.shape[0]
    t = np.full(fidx.size, float(step))
    pos = np.full(n, -1, dtype=np.int64)
    pos[fidx] = np.arange(fidx.size)
    Ff = F[faces_of]
    keep = np.minimum(_min_angle_sines(UV, Ff), np.sin(np.radians(min(angle_floor, 60.0)))) * (1 - 1e-12)
    h = 0
    while True:
        cand = UV.copy()
        cand[fidx] += t[:, None] * d
        bad = (signed_areas(cand, Ff) <= thr) | (_min_angle_sines(cand, Ff) < keep)
        if not bad.any():
            return cand, t
        pv = pos[Ff[bad]].reshape(-1)
        pv = np.unique(pv[pv >= 0])
        t[pv] = 0.0 if h >= max_halvings else 0.5 * t[pv]
        h += 1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_guard_tests_only_the_faces_it_moved_and_gives_the_same_moves(seed):
    """``_safe_move`` re-tests only the faces of the vertices whose step it changed (a
    33k-vertex hole's §2.4 smoothing took 8.4 s of its 14 s, testing all its faces at every
    pass); the moves are bit-identical to testing every face every pass, here with steps
    large enough that most vertices are halved or held."""
    from dde.fairness import _face_incidence, _min_angle_sines, _safe_move

    rng = np.random.default_rng(seed)
    P = np.c_[np.cos(np.linspace(0, 2 * np.pi, 40, endpoint=False)), np.sin(np.linspace(0, 2 * np.pi, 40, endpoint=False))]
    tri = triangulate_polygon(P, max_area=0.002)
    UV, F = np.vstack([P, tri.points]), tri.faces
    free = np.ones(len(UV), bool)
    free[:40] = False
    fidx = np.nonzero(free)[0]
    faces_of = np.nonzero(free[F].any(axis=1))[0]
    d = rng.normal(scale=0.04, size=(fidx.size, 2))
    thr = 1e-6 * float(np.mean(np.abs(signed_areas(UV, F))))
    ref_UV, ref_t = _safe_move_every_face(UV, fidx, d, F, faces_of, 1.0, thr, 8, 20.0)
    new_UV, new_t, sines = _safe_move(UV, fidx, d, F, faces_of, 1.0, thr, 8, 20.0,
                                      _face_incidence(F[faces_of], fidx, len(UV)))
    assert 0.2 < np.mean(ref_t < 1.0) < 1.0  # the guard had work to do
    assert np.array_equal(new_UV, ref_UV) and np.array_equal(new_t, ref_t)
    assert np.array_equal(sines, _min_angle_sines(new_UV, F[faces_of]))
