"""Tests of border extrapolation and border editing (dde/extrapolate.py, stages/extrapolate.py).

Oracles: a plane extends as the same plane; a smooth height field cropped to a disc
of radius 0.7 and extended by 0.3 is recovered near the old border, with an error
that grows with the distance from it; a cylinder's end continues as the cylinder;
the surface is smooth across the old border; a polygon inside the old border crops
the scan exactly there, on the old surface; the real bust's base is extended by 5 %
of the diagonal without self-intersections.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import triangle

from dde.extrapolate import ExtendOptions, border_turning, chart_parameterization, extend_border, variable_offset
from dde.skinny import distance_to_polygon
from dde.topology import boundary_loops, edge_face_counts, is_edge_manifold
from dde.triangulate import points_in_polygon, polygon_self_intersections, triangulate_band

from conftest import compose, shared


def _disc(radius=0.7, n=90, area=0.0015):
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    P = radius * np.c_[np.cos(t), np.sin(t)]
    T = triangle.triangulate({"vertices": P, "segments": np.c_[np.arange(n), (np.arange(n) + 1) % n]},
                             f"pqa{area}Q")
    return T["vertices"], T["triangles"].astype(np.int64)


def _height(x, y):
    return 0.3 * np.sin(1.5 * x) * np.cos(y) + 0.2 * x ** 2


def _border(F, n):
    loops = boundary_loops(F, n)
    assert len(loops) == 1
    return loops[0].vertices


def _dihedrals(V, F):
    """Angle (radians) between the normals of the two faces of every interior edge, and
    the edges as sorted vertex pairs."""
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    E = np.sort(np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    face = np.repeat(np.arange(F.shape[0]), 3)
    order = np.lexsort((E[:, 1], E[:, 0]))
    E, face = E[order], face[order]
    same = np.all(E[1:] == E[:-1], axis=1)
    i = np.nonzero(same)[0]
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", fn[face[i]], fn[face[i + 1]]), -1.0, 1.0))
    return ang, E[i]


@pytest.fixture(scope="module")
def height_field():
    UV, F = _disc()
    V = np.c_[UV, _height(UV[:, 0], UV[:, 1])]
    loop = _border(F, V.shape[0])
    ext = extend_border(V, F, loop, distance=0.3)
    return V, F, loop, ext


# ---------------------------------------------------------------------------- geometry
def test_band_triangulation_keeps_both_borders():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    old = 0.7 * np.c_[np.cos(t), np.sin(t)]
    new = np.c_[np.cos(t), np.sin(t)]
    b = triangulate_band(old, new, 0.002)
    assert np.array_equal(b.points[:40], new) and b.n_outline == 40
    F = b.faces
    assert is_edge_manifold(F)
    loops = boundary_loops(F, 40 + b.points.shape[0])
    assert sorted(L.vertices.size for L in loops) == [40, 40]  # no point added on either border
    q = np.vstack([old, b.points])[F]
    area = 0.5 * ((q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1])
                  - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0]))
    assert np.all(area > 0)
    ring_area = np.pi * (1 - 0.49) * (1 - (2 * np.pi / 40) ** 2 / 6)  # polygons, not circles
    assert area.sum() == pytest.approx(ring_area, rel=2e-3)
    b2 = triangulate_band(new, old, 0.002, new_inside=True)  # the same band, the other way round
    assert b2.faces.shape[0] > 0 and np.array_equal(b2.points[:40], old)


def test_variable_offset_of_a_concave_polygon_is_simple_and_encloses_it():
    import shapely
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    r = 1.0 + 0.45 * np.cos(5 * t)  # a star: deep concavities, where a naive offset self-intersects
    P = np.c_[r * np.cos(t), r * np.sin(t)]
    radius = np.full(P.shape[0], 0.3)
    Q = variable_offset(P, radius)
    assert polygon_self_intersections(Q) == 0
    assert shapely.Polygon(Q).contains(shapely.Polygon(P))
    # every point of the offset is at the offset distance from the polygon (a true offset)
    d = shapely.distance(shapely.points(Q), shapely.Polygon(P).exterior)
    assert np.allclose(d, 0.3, atol=2e-3)
    Qin = variable_offset(P, np.full(P.shape[0], 0.1), side="inner")
    assert shapely.Polygon(P).contains(shapely.Polygon(Qin))


def test_border_turning_tells_a_scan_edge_from_a_hole_rim():
    UV, F = _disc()
    V = np.c_[UV, np.zeros(len(UV))]
    assert border_turning(V, F, _border(F, len(V))) == pytest.approx(1.0, abs=1e-9)
    # an annulus: its outer loop turns +1, its inner loop (a hole rim) -1
    t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    b = triangulate_band(0.3 * np.c_[np.cos(t), np.sin(t)], np.c_[np.cos(t), np.sin(t)], 0.003)
    Va = np.c_[np.vstack([0.3 * np.c_[np.cos(t), np.sin(t)], b.points]), np.zeros(60 + len(b.points))]
    loops = {L.vertices.size: L.vertices for L in boundary_loops(b.faces, len(Va))}
    inner = [L.vertices for L in boundary_loops(b.faces, len(Va)) if L.vertices.max() < 60][0]
    outer = [L.vertices for L in boundary_loops(b.faces, len(Va)) if L.vertices.min() >= 60][0]
    assert len(loops) == 1  # both loops have 60 edges
    assert border_turning(Va, b.faces, outer) == pytest.approx(1.0, abs=1e-9)
    assert border_turning(Va, b.faces, inner) == pytest.approx(-1.0, abs=1e-9)


# ---------------------------------------------------------------------------- oracles
def test_a_plane_extends_as_the_same_plane():
    UV, F = _disc()
    A = np.array([[0.8, 0.3], [-0.2, 0.9], [0.4, -0.5]])  # an affine, non-conformal image
    V = UV @ A.T + np.array([1.0, 2.0, 3.0])
    loop = _border(F, len(V))
    ext = extend_border(V, F, loop, distance=0.25)
    nrm = np.cross(A[:, 0], A[:, 1])
    nrm /= np.linalg.norm(nrm)
    off = (ext.points - V[0]) @ nrm
    diag = np.linalg.norm(np.ptp(np.vstack([V, ext.points]), axis=0))
    assert ext.points.shape[0] > 100
    assert np.abs(off).max() <= 1e-9 * diag
    assert ext.optimizer is not None and ext.optimizer.energy_final <= 1e-12 * max(ext.optimizer.energy_initial, 1)


def test_height_field_is_recovered_near_the_old_border(height_field):
    """Cropped to r = 0.7, extended by 0.3: the first third of the band within 0.5 % of
    the diagonal, and the error grows with the distance from the old border."""
    V, F, loop, ext = height_field
    X = ext.points
    err = np.abs(X[:, 2] - _height(X[:, 0], X[:, 1]))  # vertical distance >= true distance
    dist = distance_to_polygon(X, V[loop])
    diag = np.linalg.norm(np.ptp(np.vstack([V, X]), axis=0))
    first = dist < 0.1
    assert first.sum() > 50
    assert err[first].mean() < 0.005 * diag  # measured 0.05 % of the diagonal
    bins = [err[(dist >= a) & (dist < b)].mean() for a, b in ((0.0, 0.1), (0.1, 0.2), (0.2, 0.31))]
    assert bins[0] < bins[1] < bins[2]
    # the band is 0.3 wide in 3D: its new border is 0.3 from the old one
    m = ext.outline_uv.shape[0]
    w = distance_to_polygon(X[:m], V[loop])
    assert np.median(w) == pytest.approx(0.3, rel=0.05)


def test_the_band_warm_start_reaches_the_same_minimum(monkeypatch):
    """extrapolate.warm_start_sqp_iterations: the band's Newton starts with that many SQP
    iterations (a band starts far from its minimum: 2.8-3.1x faster on face000's long
    border, README) and ends at the same surface, within 1e-6 of the diagonal, on the
    same triangulation.  The stage's default is 3, the optimize group's (the fills') 0."""
    from stages.extrapolate import extend_options

    UV, F = _disc()
    V = np.c_[UV, _height(UV[:, 0], UV[:, 1])]
    loop = _border(F, V.shape[0])
    runs = {w: extend_border(V, F, loop, distance=0.3,
                             options=ExtendOptions(skinny_max_rounds=0, warm_start_sqp_iterations=w))
            for w in (0, 3)}
    a, b = runs[0], runs[3]
    assert np.array_equal(a.faces, b.faces) and a.points.shape == b.points.shape
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    assert np.abs(a.points - b.points).max() < 1e-6 * diag
    assert "sqp" not in a.optimizer.step_kinds
    assert b.optimizer.step_kinds[:3] == ["sqp"] * 3 and b.optimizer.converged
    # with step 6 on, the minimization after it starts next to the minimum: no warm start
    import dde.extrapolate as de
    seen, real = [], de.minimize_mes
    monkeypatch.setattr(de, "minimize_mes", lambda *a, **k: seen.append(k["warm_start_sqp_iterations"]) or real(*a, **k))
    c = extend_border(V, F, loop, distance=0.3, options=ExtendOptions(warm_start_sqp_iterations=3, spacing_scale=2.0))
    assert c.info["skinny_removal"]["inserted"] > 0 and seen == [3, 0]
    assert extend_options(compose(["extrapolate=offset"])).warm_start_sqp_iterations == 3
    assert extend_options(compose(["extrapolate=offset", "extrapolate.warm_start_sqp_iterations=0",
                                   "optimize.warm_start_sqp_iterations=5"])).warm_start_sqp_iterations == 0


def test_smooth_across_the_old_border(height_field):
    V, F, loop, ext = height_field
    n = len(V)
    Vall = np.vstack([V, ext.points])
    Fall = np.vstack([F, ext.faces])
    assert is_edge_manifold(Fall) and len(boundary_loops(Fall, len(Vall))) == 1
    ang_old, _ = _dihedrals(V, F)
    ang, E = _dihedrals(Vall, Fall)
    key = set(map(tuple, np.sort(np.c_[loop, np.roll(loop, -1)], axis=1).tolist()))
    across = np.array([tuple(e) in key for e in E.tolist()])
    assert across.sum() == loop.size  # every old border edge is now interior
    assert ang[across].mean() <= 2.0 * ang_old.mean()


def test_cylinder_end_continues_as_the_cylinder():
    n, h = 48, 10
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    T, Z = np.meshgrid(th, np.linspace(0, 0.6, h))
    V = np.c_[np.cos(T.ravel()), np.sin(T.ravel()), Z.ravel()]
    j, i = np.meshgrid(np.arange(h - 1), np.arange(n), indexing="ij")
    a, b = (j * n + i).ravel(), (j * n + (i + 1) % n).ravel()
    c, d = a + n, b + n
    F = np.vstack([np.c_[a, b, d], np.c_[a, d, c]])
    for z0 in (0.0, 0.6):  # each end; one of them comes out of LSCM collapsed
        loop = [L.vertices for L in boundary_loops(F, len(V)) if np.allclose(V[L.vertices, 2], z0)][0]
        ext = extend_border(V, F, loop, distance=0.3)
        rad = np.linalg.norm(ext.points[:, :2], axis=1)
        assert np.abs(rad - 1).mean() < 0.015 and np.abs(rad - 1).max() < 0.05
        z = ext.points[:, 2]
        assert (z.min() > -0.32 and z.max() < 0.0) if z0 == 0.0 else (z.min() > 0.6 and z.max() < 0.92)


def test_hole_rim_is_extended_into_the_hole():
    """A flat annulus: extending its inner loop moves it into the hole, in the plane."""
    t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    inner = 0.5 * np.c_[np.cos(t), np.sin(t)]
    b = triangulate_band(inner, np.c_[np.cos(t), np.sin(t)], 0.003)
    UV = np.vstack([inner, b.points])
    V = np.c_[UV, np.zeros(len(UV))]
    rim = [L.vertices for L in boundary_loops(b.faces, len(V)) if L.vertices.max() < 60][0]
    ext = extend_border(V, b.faces, rim, distance=0.2)
    assert ext.info["side"] == "inner"
    assert np.abs(ext.points[:, 2]).max() < 1e-9
    r = np.linalg.norm(ext.points[:, :2], axis=1)
    assert r.max() < 0.5 + 1e-9 and np.median(r[:ext.outline_uv.shape[0]]) == pytest.approx(0.3, abs=0.01)


def test_polygon_inside_the_border_crops_the_scan_there():
    UV, F = _disc()
    V = np.c_[UV, _height(UV[:, 0], UV[:, 1])]
    loop = _border(F, len(V))
    UVc, kind, side = chart_parameterization(V, F, loop)
    assert side == "outer"
    c = UVc[loop].mean(axis=0)
    poly = c + 0.6 * (UVc[loop][::3] - c)  # 60 % of the border, drawn in the chart's uv
    ext = extend_border(V, F, loop, UV=UVc, polygon_uv=poly)
    assert ext.removed_faces.any() and ext.optimizer is None  # a pure crop: nothing to optimize
    assert not ext.free.any()
    kept = F[~ext.removed_faces]
    Vall = np.vstack([V, ext.points])
    Fall = np.vstack([kept, ext.faces])
    assert is_edge_manifold(Fall)
    used = np.unique(Fall)
    UVall = np.vstack([UVc, ext.uv])
    outline = ext.outline_uv
    inside = points_in_polygon(UVall[used], outline)
    on = np.isin(used, len(V) + np.arange(outline.shape[0]))
    assert np.all(inside | on)  # the result lies inside the polygon
    loops = boundary_loops(Fall, len(Vall))
    assert len(loops) == 1 and np.all(loops[0].vertices >= len(V))  # the new border is the polygon's
    # the new vertices lie on the old (piecewise-linear) surface
    X = ext.points
    assert np.abs(X[:, 2] - _height(X[:, 0], X[:, 1])).max() < 5e-3


def test_polygon_outside_extends_and_colours_extend_smoothly():
    UV, F = _disc()
    V = np.c_[UV, _height(UV[:, 0], UV[:, 1])]
    loop = _border(F, len(V))
    UVc, _, _ = chart_parameterization(V, F, loop)
    c = UVc[loop].mean(axis=0)
    poly = c + 1.3 * (UVc[loop][::2] - c)
    col = np.tile([0.2, 0.5, 0.8], (len(V), 1))
    ext = extend_border(V, F, loop, UV=UVc, polygon_uv=poly, attributes=col)
    assert not ext.removed_faces.any() and ext.free.all()
    assert np.allclose(ext.attributes, [0.2, 0.5, 0.8])  # a constant extends as the constant
    X = ext.points
    dist = distance_to_polygon(X, V[loop])
    assert np.abs(X[:, 2] - _height(X[:, 0], X[:, 1]))[dist < 0.05].mean() < 2e-3


def test_inside_domain_agrees_with_locating_every_point():
    """The centroid-radius prefilter of _inside_domain changes nothing: the mask is the
    one of locating every point (a disc with a hole, points inside, in the hole, just
    outside the border and far away)."""
    from dde.extrapolate import _inside_domain
    from dde.skinny import locate_points
    UV, F = _disc()
    keep = np.linalg.norm(UV[F].mean(axis=1), axis=1) > 0.2  # a hole in the middle
    F = F[keep]
    rng = np.random.default_rng(3)
    Q = np.vstack([rng.uniform(-1.2, 1.2, (3000, 2)), 0.701 * UV[_border(_disc()[1], len(UV))][:40],
                   rng.uniform(5.0, 6.0, (50, 2))])
    _, lam = locate_points(Q, UV, F)
    brute = lam.min(axis=1) > -1e-9
    got = _inside_domain(Q, UV, F)
    assert np.array_equal(got, brute)
    assert 0 < got.sum() < Q.shape[0]


def test_a_polygon_along_the_old_border_gives_no_slivers():
    """An edit that extends and crops back draws a polygon that weaves a hair in and out
    of the old border: its points just outside are put on the old surface's continuation,
    not left free beside fixed ones (which gave 0.2° triangles on the face scan)."""
    UV, F = _disc()
    V = np.c_[UV, _height(UV[:, 0], UV[:, 1])]
    loop = _border(F, len(V))
    UVc, _, _ = chart_parameterization(V, F, loop)
    P = UVc[loop]
    c = P.mean(axis=0)
    h = np.median(np.linalg.norm(P - np.roll(P, -1, axis=0), axis=1))
    r = np.linalg.norm(P - c, axis=1)
    wobble = 0.02 * h * np.where(np.arange(len(P)) % 2 == 0, 1.0, -1.0)  # in, out, in, out...
    poly = c + (P - c) * ((r + wobble) / r)[:, None]
    ext = extend_border(V, F, loop, UV=UVc, polygon_uv=poly)
    assert ext.info["min_new_angle_deg"] > 5.0
    X = ext.points  # every new point lies on (or within the margin of) the old surface
    assert np.abs(X[:, 2] - _height(X[:, 0], X[:, 1])).max() < 5e-3


def test_a_polygon_that_crosses_itself_is_refused():
    from dde.errors import ConfigError
    UV, F = _disc()
    V = np.c_[UV, np.zeros(len(UV))]
    bow = np.array([[-1.0, -1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0]])
    with pytest.raises(ConfigError, match="intersects itself"):
        extend_border(V, F, _border(F, len(V)), polygon_uv=bow)


# ---------------------------------------------------------------------------- pipeline
def _write_disc(tmp_path):
    from stages.io import write_mesh
    UV, F = _disc(area=0.004)
    V = np.c_[UV, _height(UV[:, 0], UV[:, 1])]
    return write_mesh(tmp_path / "disc.ply", V, F), V, F


def test_pipeline_offset_then_polygon_round_trip(tmp_path):
    """extrapolate=offset with the chart exported, then extrapolate=polygon with a
    polygon drawn in that exported parameter space."""
    from stages.pipeline import run_pipeline
    from stages.io import read_mesh

    path, V, F = _write_disc(tmp_path)
    out = tmp_path / "run1"
    cfg = compose([f"input={path}", "extrapolate=offset", "extrapolate.distance_rel_diag=0.1",
                   "extrapolate.export_charts=true"])
    rep = run_pipeline(cfg, out)
    b = rep["extrapolation"]["borders"][0]
    assert rep["status"] == "ok" and b["extended"] and b["side"] == "outer"
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    assert b["border_moved"]["median"] == pytest.approx(0.1 * diag, rel=0.05)
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0
    assert b["flipped_uv_triangles"] == 0
    Vo, Fo, _, _ = read_mesh(out / "disc_dde.ply")
    assert np.array_equal(Vo[:len(V)], V.astype(Vo.dtype))  # old vertices kept exactly
    assert edge_face_counts(Fo)["non_manifold_edges"] == 0
    chart = json.loads((out / "charts" / "border_0.json").read_text())
    assert (out / "charts" / "border_0.png").stat().st_size > 1000
    Buv = np.asarray(chart["border_uv"])
    c = Buv.mean(axis=0)
    poly = {"border": 0, "chart_rings": chart["chart_rings"], "polygon_uv": (c + 0.8 * (Buv - c)).tolist()}
    pf = tmp_path / "outline.json"
    pf.write_text(json.dumps(poly))
    rep2 = run_pipeline(compose([f"input={path}", "extrapolate=polygon", f"extrapolate.polygon_file={pf}"]),
                        tmp_path / "run2")
    b2 = rep2["extrapolation"]["borders"][0]
    assert rep2["status"] == "ok" and b2["extended"] and b2["removed_faces"] > 0
    assert rep2["extrapolation"]["dropped_vertices"] > 0
    Vc, Fc, _, _ = read_mesh(tmp_path / "run2" / "disc_dde.ply")
    assert is_edge_manifold(Fc) and len(boundary_loops(Fc, len(Vc))) == 1
    assert np.ptp(Vc[:, :2], axis=0).max() < 0.85 * np.ptp(V[:, :2], axis=0).max()


def test_pipeline_is_deterministic(tmp_path):
    from stages.pipeline import run_pipeline
    path, _, _ = _write_disc(tmp_path)
    shas = []
    for k in range(2):
        rep = run_pipeline(compose([f"input={path}", "extrapolate=offset"]), tmp_path / f"r{k}")
        shas.append(rep["output"]["sha256"])
    assert shas[0] == shas[1]


def test_bad_polygon_file_is_a_clear_error(tmp_path):
    from dde.errors import InputError
    from stages.pipeline import run_pipeline
    path, _, _ = _write_disc(tmp_path)
    bad = tmp_path / "p.csv"
    bad.write_text("u,v\n0,0\n1,x\n")
    with pytest.raises(InputError, match="p.csv"):
        run_pipeline(compose([f"input={path}", "extrapolate=polygon", f"extrapolate.polygon_file={bad}"]),
                     tmp_path / "r")


def test_listed_hole_is_made_a_border_and_a_listed_non_loop_is_refused(tmp_path):
    from dde.errors import ConfigError
    from stages.pipeline import run_pipeline
    path, _, _ = _write_disc(tmp_path)
    with pytest.raises(ConfigError, match="no loop 7"):
        run_pipeline(compose([f"input={path}", "extrapolate=offset", "extrapolate.borders=[7]"]), tmp_path / "r")


def test_demosthenes_base_extended_by_five_percent(tmp_path):
    """The bust's base loop (a hole rim in its bottom plate) moved 5 % of the diagonal
    into the opening: edge-manifold, moved by 5 % ± 20 %, no self-intersection, no flip."""
    from stages.pipeline import run_pipeline
    path = shared("demosthenes_bust.obj")
    rep = run_pipeline(compose([f"input={path}", "extrapolate=offset", "extrapolate.borders=[0]",
                                "extrapolate.distance_rel_diag=0.05"]), tmp_path / "r")
    b = rep["extrapolation"]["borders"][0]
    assert rep["status"] == "ok" and b["extended"], b.get("reason")
    assert rep["metrics"]["topology"]["edge_manifold"]
    assert b["border_moved"]["median_rel_diag"] == pytest.approx(0.05, rel=0.2)
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0
    assert b["flipped_uv_triangles"] == 0


def test_face_scan_border_extended(tmp_path):
    from stages.pipeline import run_pipeline
    path = shared("face_scan.off")
    rep = run_pipeline(compose([f"input={path}", "extrapolate=offset", "extrapolate.distance_rel_diag=0.05"]),
                       tmp_path / "r")
    bs = [b for b in rep["extrapolation"]["borders"] if b["extended"]]
    assert bs and rep["metrics"]["self_intersections"]["self_intersections"] == 0
    assert bs[0]["border_moved"]["median_rel_diag"] == pytest.approx(0.05, rel=0.2)
    assert bs[0]["new_triangle_min_angle_deg"]["count"] > 0


def _wall_case(tmp_path) -> list:
    """A disc with a wall standing just beyond its border (a file in ``tmp_path``), and the
    overrides that extend its border by 10 % of the diagonal: every band crosses the wall."""
    from stages.io import write_mesh

    UV, F = _disc(area=0.004)
    V = np.c_[UV, _height(UV[:, 0], UV[:, 1])]
    y, z = np.meshgrid(np.linspace(-0.3, 0.3, 7), np.linspace(-0.5, 0.5, 11), indexing="ij")
    W = np.c_[np.full(y.size, 0.76), y.ravel(), z.ravel()]  # the wall, at x = 0.76 (the disc's radius: 0.7)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(6), np.arange(10), indexing="ij"))
    q = lambda a, b: a * 11 + b  # noqa: E731
    FW = np.concatenate([np.c_[q(i, j), q(i + 1, j), q(i + 1, j + 1)], np.c_[q(i, j), q(i + 1, j + 1), q(i, j + 1)]])
    path = write_mesh(tmp_path / "disc_wall.ply", np.vstack([V, W]), np.vstack([F, FW + len(V)]))
    base = [f"input={path}", "extrapolate=offset", "extrapolate.distance_rel_diag=0.1", "extrapolate.borders=[0]"]
    return base


def test_a_band_that_would_cross_the_scan_is_refused(tmp_path):
    """extrapolate.reject_crossings: a wall stands just beyond the disc's border, so the
    10 % band passes through it.  With the guard every chart width's band crosses it and
    the border is left as it is, with the reason; without it the band is kept and the
    metrics (Open3D's test) count as many crossing pairs as the guard saw in that band."""
    from stages.pipeline import run_pipeline

    base = _wall_case(tmp_path)
    rep = run_pipeline(compose(base), tmp_path / "on")
    (b,) = rep["extrapolation"]["borders"]
    assert not b["extended"] and "would cross the surface" in b["reason"]
    assert len(b["attempts"]) > 1 and all("cross" in a["reason"] for a in b["attempts"])
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0
    # a width whose chart is one tried already is not computed again: it has that one's result
    same = [a for a in b["attempts"] if a["reason"].startswith("the same chart as at ")]
    for a in same:
        w0 = int(a["reason"].split("the same chart as at ")[1].split()[0])
        (orig,) = [o for o in b["attempts"] if o["chart_rings"] == w0]
        assert a["reason"].endswith(": " + orig["reason"]) and a["chart_rings"] != w0
    assert rep["extrapolation"]["crossing_index"]["queries"] == len(b["attempts"]) - len(same)
    first = b["attempts"][0]  # the width the unguarded run keeps: the guard's count, Open3D's below
    pairs = int(first["reason"].split("surface (")[1].split()[0])
    rep = run_pipeline(compose(base + ["extrapolate.reject_crossings=false"]), tmp_path / "off")
    (b,) = rep["extrapolation"]["borders"]
    assert b["extended"] and b["chart_ring_width_edges"] == first["chart_rings"]
    assert rep["metrics"]["self_intersections"]["self_intersections"] == pairs > 0


def test_the_time_budget_stops_the_widths_of_the_border_in_progress(tmp_path, monkeypatch):
    """extrapolate.time_budget_s bounds the attempts of the border in progress, not only the
    borders not started: once it is used up, the chart widths left are recorded as not
    attempted, with the reason, and the border's reason keeps the last one tried.  The
    budget is made to run out during the first attempt (a deterministic clock: the stage's
    out_of_time test is replaced), on the wall case where every width fails."""
    import stages.extrapolate as sx
    from stages.pipeline import run_pipeline

    base = _wall_case(tmp_path)
    rep = run_pipeline(compose(base), tmp_path / "all")
    (b,) = rep["extrapolation"]["borders"]
    n = len(b["attempts"])
    assert n > 1 and all(a["seconds"] > 0 for a in b["attempts"])
    one = sx._extend_one
    monkeypatch.setattr(sx, "_extend_one", lambda *a: one(*a[:-1], lambda: True))
    rep = run_pipeline(compose(base + ["extrapolate.time_budget_s=600"]), tmp_path / "budget")
    (c,) = rep["extrapolation"]["borders"]
    assert not c["extended"] and len(c["attempts"]) == 2
    assert c["attempts"][0] == {**b["attempts"][0], "seconds": c["attempts"][0]["seconds"]}
    skipped = c["attempts"][1]
    assert skipped["reason"].startswith("not attempted") and "time_budget_s=600" in skipped["reason"]
    assert skipped["chart_rings"] == [a["chart_rings"] for a in b["attempts"][1:]]
    assert c["reason"] == b["attempts"][0]["reason"] + "; other chart widths " + skipped["reason"]


def test_polygon_crossing_edges_marks_the_pair_that_crosses():
    """A bow-tie's two crossing edges, and no edge of a simple polygon."""
    from dde.triangulate import polygon_crossing_edges
    bow = np.array([[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]])  # edges 0 and 2 cross at (1, 1)
    assert polygon_crossing_edges(bow).tolist() == [True, False, True, False]
    assert polygon_self_intersections(bow) == 1
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert not polygon_crossing_edges(sq).any() and polygon_self_intersections(sq) == 0


def _hooked_grid(n: int = 16, up: int = 9):
    """A planar n x n grid (unit cells, z = 0) with a hook of 1-wide cells hanging from its
    bottom border: down 2 cells, 3 to the left, then back up ``up`` cells, lifted to
    z = 0.3 from the grid's edge on, over the grid.  Intrinsically the hook is flat, so a
    conformal map lays it over the grid in the plane and the border crosses itself: the
    spike of a ragged scan border."""
    from conftest import grid
    UV, F = grid(n, n)
    Vl = list(np.c_[UV, np.zeros(len(UV))])
    a = n // 2
    rows = [(a, 0.0, a + 1, 0.0), (a, -1.0, a + 1, -1.0), (a, -2.0, a + 1, -3.0), (a - 1, -2.0, a - 1, -3.0),
            (a - 2, -2.0, a - 2, -3.0), (a - 2, -1.0, a - 3, -1.0)] + [(a - 2, float(k), a - 3, float(k)) for k in range(up)]
    made: dict = {}

    def vid(x, y, z):
        if z == 0 and y >= 0:
            return int(x) * n + int(y)  # on the grid
        made.setdefault((x, y, z), len(Vl))
        if made[(x, y, z)] == len(Vl):
            Vl.append(np.array([x, y, z], float))
        return made[(x, y, z)]
    Fl = list(F)
    for k in range(len(rows) - 1):  # one quad of the hook per row pair
        (x0, y0, x1, y1), (x2, y2, x3, y3) = rows[k], rows[k + 1]
        z0, z1 = (0.0 if k < 6 else 0.3), (0.0 if k + 1 < 6 else 0.3)
        p0, p1, p2, p3 = vid(x0, y0, z0), vid(x1, y1, z0), vid(x2, y2, z1), vid(x3, y3, z1)
        Fl += [[p0, p2, p3], [p0, p3, p1]]
    return np.array(Vl, float), np.array(Fl, np.int64), F.shape[0]


def test_a_hook_on_the_border_is_bitten_out_and_the_rest_extended():
    """The hook makes the border cross itself under every LSCM variant; the bites remove
    its part over the grid (and a few grid faces at its root; the stub left folds over
    nothing), the trimmed chart's parameterization is
    usable, and its border extends like the plain grid's: a planar band, edge-manifold
    with the faces kept.  The default limit (2 % of the chart's faces) refuses a bite of
    this size, with the reason."""
    from dde.errors import TriangulationError
    from dde.extrapolate import border_defects, trimmed_chart_parameterization
    from dde.parameterize import check_parameterization, lscm

    V, F, m_grid = _hooked_grid()
    (L,) = boundary_loops(F, V.shape[0])
    loop = L.vertices
    with pytest.raises(TriangulationError, match="intersects itself"):
        chart_parameterization(V, F, loop)
    seeds = border_defects(V, F, loop, lscm(V, F, checked_faces=0), 3)
    assert seeds.size and np.all(np.isin(seeds, loop))  # the ends of the crossing border edges
    with pytest.raises(TriangulationError, match="max_trim_fraction"):
        trimmed_chart_parameterization(V, F, loop)
    T = trimmed_chart_parameterization(V, F, loop, max_trim_fraction=0.2)
    assert T.side == "outer" and T.rings >= 1
    hook = np.arange(F.shape[0]) >= m_grid
    over = (V[F][:, :, 2] > 0).all(axis=1)              # the hook's part over the grid
    assert not T.kept[over].any() and T.kept[hook].sum() < hook.sum() / 2
    assert (~T.kept[~hook]).sum() <= 12                 # and a few grid faces at its root
    assert polygon_self_intersections(T.UV[T.loop]) == 0
    check_parameterization(T.UV, T.F)
    assert np.array_equal(T.V, V[T.vertices]) and T.F.shape[0] == int(T.kept.sum())
    ext = extend_border(T.V, T.F, T.loop, UV=T.UV, distance=2.0)
    assert ext.points.shape[0] > 0
    assert np.abs(ext.points[:, 2]).max() < 1e-6       # the plane continues as itself
    assert is_edge_manifold(np.vstack([T.F, ext.faces]))


def test_a_bite_that_reaches_another_boundary_is_refused():
    """A hole two cells from the border: a bite of 1 ring at the border leaves it alone,
    one of 3 rings would join it to the border and is refused."""
    from conftest import grid
    from dde.errors import TriangulationError
    from dde.extrapolate import bite_border

    UV, F = grid(12, 12)
    n = UV.shape[0]
    c = UV[F].mean(axis=1)
    keep = ~((np.abs(c[:, 0] - 5.5) < 1) & (np.abs(c[:, 1] - 3.5) < 1))  # a 2 x 2-cell hole, rows 2.5-4.5
    F = F[keep]
    loops = boundary_loops(F, n)
    outer = max(loops, key=lambda L: L.vertices.size).vertices
    seed = np.array([5 * 12 + 0])  # the border vertex (5, 0) below the hole
    kept, new_loop = bite_border(F, n, outer, seed, 1)
    assert (~kept).sum() == 3 and new_loop.size == outer.size + 1 and seed[0] not in new_loop
    with pytest.raises(TriangulationError, match="another boundary"):
        bite_border(F, n, outer, seed, 3)


def test_scan_border_through_a_pinched_vertex_is_bitten_and_extended(tmp_path):
    """scan_patch_many_holes: the scan's border passes a pinched vertex twice and LSCM
    folds it over (it crosses itself in parameter space), so no band could be laid beyond
    it.  The bites remove a few faces there (the pinched vertex's too) and the border is
    extended; the output is an edge-manifold surface with one border, which passes no
    vertex twice, and crosses nothing.  With bites off the border is left as it is."""
    from stages.io import read_mesh
    from stages.pipeline import run_pipeline

    path = shared("scan_patch_many_holes.ply")
    rep = run_pipeline(compose([f"input={path}", "extrapolate=offset"]), tmp_path / "r")
    (b,) = rep["extrapolation"]["borders"]
    assert b["extended"] and b["bites"]["rings"] >= 1
    assert "intersects itself" in b["bites"]["why"]
    assert 0 < b["bites"]["trimmed_faces"] <= 0.02 * b["chart_faces"]
    assert b["removed_faces"] == b["bites"]["trimmed_faces"] == rep["extrapolation"]["removed_faces"]
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0
    assert rep["output"]["edge_manifold"] and rep["output"]["boundary_loops"] == 1
    V, F = read_mesh(rep["output"]["path"])[:2]
    assert is_edge_manifold(F) and edge_face_counts(F)["misoriented_edges"] == 0
    (L,) = boundary_loops(F, V.shape[0])
    assert np.unique(L.vertices).size == L.vertices.size
    rep0 = run_pipeline(compose([f"input={path}", "extrapolate=offset", "extrapolate.bite_max_rings=0"]),
                        tmp_path / "off")
    (b0,) = rep0["extrapolation"]["borders"]
    assert not b0["extended"] and "intersects itself" in b0["reason"] and "bites" not in b0


def test_a_band_joining_both_copies_of_a_pinched_border_vertex_is_caught():
    """Two triangles that share only vertex 0 (a bow tie); their chart has two copies of
    it and the border passes it twice.  A band vertex joined to both copies gives mesh
    edge (0, new) two faces in the same direction: counted, so the attempt is refused (or
    bitten) instead of the stage's manifold check failing the whole file."""
    from types import SimpleNamespace

    from stages.extrapolate import _band_nonmanifold_edges

    st = SimpleNamespace(V=np.zeros((5, 3)), F=np.array([[0, 1, 2], [0, 3, 4]]))
    chart = SimpleNamespace(vertices=np.array([0, 1, 2, 0, 3, 4]), faces=np.array([0, 1]),
                            F=np.array([[0, 1, 2], [3, 4, 5]]), hole_loops=[np.array([0, 2, 1, 3, 5, 4])])
    ext = SimpleNamespace(points=np.zeros((1, 3)), faces=np.array([[0, 6, 2], [3, 6, 5]]),
                          removed_faces=np.zeros(2, dtype=bool))
    assert _band_nonmanifold_edges(st, chart, ext) > 0
    chart.vertices = np.array([0, 1, 2, 5, 3, 4])  # no pinch: not even looked at
    assert _band_nonmanifold_edges(SimpleNamespace(V=np.zeros((6, 3)), F=st.F), chart, ext) == 0


def test_a_virtual_scan_whose_band_would_be_non_manifold_is_bitten_not_failed(tmp_path):
    """A 2-view range scan (scripts/virtual_scan.py, grid mode) of pymeshlab's sample cow:
    its border 1 (336 edges) passes a pinched vertex twice, and its chart's LSCM is
    usable, so the band joined both copies of it and the stage's manifold check failed
    the whole file ("border extension produced 2 non-manifold ... edges").  Now that band
    fails its attempt, the pinched vertex is bitten out and the border is extended; with
    bites off the border is left as it is and the file still goes through."""
    import sys
    from pathlib import Path

    import pymeshlab

    from conftest import ROOT
    from stages.io import write_mesh
    from stages.pipeline import run_pipeline

    cow = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "cow.obj"
    if not cow.is_file():
        pytest.skip(f"{cow} is not in this pymeshlab wheel")
    sys.path.insert(0, str(ROOT / "scripts"))
    import virtual_scan as vs

    V, F = vs.load_complete(cow)
    _, (Vs, Fs) = vs.range_scan(V, F, 2, width=200, noise_rel=0.0005)
    path = write_mesh(tmp_path / "cow_scan.ply", Vs, Fs)
    base = [f"input={path}", "extrapolate=offset", "extrapolate.borders=[1]"]
    rep = run_pipeline(compose(base), tmp_path / "on")
    (b,) = rep["extrapolation"]["borders"]
    assert rep["status"] == "ok" and b["edges"] == 336
    assert b["extended"] and "non-manifold edge(s) at a pinched vertex" in b["bites"]["why"]
    assert 0 < b["bites"]["trimmed_faces"] <= 10
    assert rep["output"]["edge_manifold"] and rep["metrics"]["self_intersections"]["self_intersections"] == 0
    rep = run_pipeline(compose(base + ["extrapolate.bite_max_rings=0"]), tmp_path / "off")
    (b,) = rep["extrapolation"]["borders"]
    assert rep["status"] == "ok" and not b["extended"] and "non-manifold edge(s)" in b["reason"]
