"""Holes that no chart holds: every ring of faces around them fails the disc test, so
there is no parameterization and no DDE fill; the last resorts alone close them in the
faces around them (stages.charts.rim_chart, dde.fill.close_without_chart)."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import compose, shared


def _torus(n: int, m: int, R: float = 2.0, r: float = 0.7):
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    u, v = 2 * np.pi * i.ravel() / n, 2 * np.pi * j.ravel() / m
    V = np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)], axis=1)
    a, b = i.ravel(), j.ravel()
    idx = lambda p, q: (p % n) * m + (q % m)  # noqa: E731
    F = np.concatenate([np.stack([idx(a, b), idx(a + 1, b), idx(a + 1, b + 1)], axis=1),
                        np.stack([idx(a, b), idx(a + 1, b + 1), idx(a, b + 1)], axis=1)])
    return V, F


# rings of 6 faces around a hole of a coarse torus go round its handle: genus 1 at every width tried
FORCED = ["input=unused", "holes.fill_all=true", "charts.ring_width_edges=6", "charts.min_ring_width_edges=6"]


def _oriented_edges(F):
    return np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2) @ np.array([1, 1 << 20]))


@pytest.mark.parametrize("size", [(3, 3), (6, 4)])
def test_a_triangle_hole_without_a_chart_gets_back_its_triangle(size):
    """Oracle: the only triangulation of a 3-edge outline is the removed face, in the
    faces' orientation; the torus is closed again, and nothing else changed."""
    from stages.pipeline import repair_arrays

    V, F = _torus(*size)
    st, rep = repair_arrays(V, F[1:], compose(FORCED))
    (h,) = rep["holes"]
    assert h["filled"] and h["chart_strategy"] == "rim" and h["parameterization"] == "dihedral_patch", h
    assert "no chart" in h["fallback"] and h["new_vertices"] == 0
    assert st.V.shape == V.shape and np.array_equal(st.V, V)
    new = st.F[st.new_faces]
    assert new.shape == (1, 3) and np.array_equal(np.roll(new[0], -int(np.argmin(new[0]))),
                                                  np.roll(F[0], -int(np.argmin(F[0]))))
    assert np.array_equal(_oriented_edges(st.F), _oriented_edges(F))  # closed, oriented as before


def test_a_quad_hole_without_a_chart_is_closed_watertight():
    from dde.topology import boundary_loops
    from stages.pipeline import repair_arrays

    V, F = _torus(6, 4)
    st, rep = repair_arrays(V, np.delete(F, [0, 24], axis=0), compose(FORCED))
    (h,) = rep["holes"]  # faces 0 and 24 are the two halves of one quad
    assert h["filled"] and h["chart_strategy"] == "rim", h
    assert h["new_faces"] == 2 and h["new_vertices"] == 0
    assert boundary_loops(st.F, st.V.shape[0]) == []
    key = np.sort(st.F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1) @ np.array([1, 1 << 20])
    assert np.all(np.unique(key, return_counts=True)[1] == 2)  # every edge has two faces
    d = _oriented_edges(st.F)
    assert np.unique(d).size == d.size  # and each direction once: consistently oriented


def test_last_resort_none_leaves_it_open_with_the_reason():
    from stages.pipeline import repair_arrays

    V, F = _torus(3, 3)
    st, rep = repair_arrays(V, F[1:], compose(FORCED + ["fill.last_resort=none"]))
    (h,) = rep["holes"]
    assert not h["filled"] and "no chart" in h["reason"] and "last_resort=none" in h["reason"]
    assert st.F.shape[0] == F.shape[0] - 1


def test_decimated_scan_holes_without_a_chart_are_closed(tmp_path):
    """bunny_zipper_res4 (Stanford's own 453-vertex decimation, 70 non-manifold edges):
    7 of its 13 holes once had no chart and were closed by their outline's min-dihedral
    patch or a fan.  For 6 of them no ring was one piece: faces of other sheets touch
    the outline at pinched vertices; with those faces left out of the ring
    (``stages.charts.hole_ring``) they get per-hole charts and DDE fills.  The one left
    without a chart is still closed by the last resorts, with no crossing.  The 2 left
    open have charts, and every closure of theirs crosses the scan."""
    from conftest import run

    rep = run(shared("bunny_zipper_res4.ply"), tmp_path)
    rim = [h for h in rep["holes"] if h.get("chart_strategy") == "rim"]
    assert len(rim) == 1 and all(h["filled"] for h in rim)
    assert {h["parameterization"] for h in rim} <= {"dihedral_patch", "centroid_fan"}
    assert sum(h["filled"] for h in rep["holes"]) == 11
    lscm = [h for h in rep["holes"] if h["filled"] and h["parameterization"] == "lscm"]
    assert len(lscm) == 7 and sum(h["new_vertices"] for h in lscm) >= 10  # measured 7 holes, 11 new vertices
    for h in rep["holes"]:
        if not h["filled"]:
            assert h["chart"] is None and "cross the surface" in h["reason"]
    assert rep["output"]["edge_manifold"] is True
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0


def _plane_with_an_arch(N: int = 20, K: int = 12):
    """A planar N x N grid with a 14-edge hole around (5, 5), and a strip of 2(K-1)+1
    triangles that leaves the plane at one outline vertex ``p`` (a pinched vertex: the
    strip meets the plane there at a vertex only), arches over it (up to z = 3) and lands
    on a border edge of the plane 12 edges away, so the strip and the plane are one
    edge-connected component.  Returns ``(V, F, loop, p)``."""
    from conftest import grid
    from dde.topology import boundary_loops

    UV, F = grid(N, N)
    V = np.c_[UV, np.zeros(len(UV))]
    F = F[np.linalg.norm(V[F].mean(axis=1)[:, :2] - [5.0, 5.0], axis=1) > 2.0]
    (L,) = [h for h in boundary_loops(F, len(V)) if h.vertices.size < 30]
    p = L.vertices[np.argmax(V[L.vertices, 0] - 1e-3 * V[L.vertices, 1])]  # the outline's +x end
    a, b = (N - 1) * N + 5, (N - 1) * N + 6  # (19, 5) -> (19, 6): a border half-edge of the plane
    t = np.arange(1, K + 1) / K
    x = V[p, 0] + (V[a, 0] - V[p, 0]) * t
    z = 3.0 * np.sin(np.pi * t)
    r1 = np.c_[x, V[p, 1] + (V[a, 1] - V[p, 1]) * t, z]
    r2 = np.c_[x, V[p, 1] + (V[b, 1] - V[p, 1]) * t + 0.5 * np.sin(np.pi * t), z]
    n = len(V)
    i1 = np.r_[n + np.arange(K - 1), a]
    i2 = np.r_[n + K - 1 + np.arange(K - 1), b]
    k = np.arange(K - 1)
    S = np.vstack([[p, i2[0], i1[0]], np.c_[i1[k], i2[k + 1], i1[k + 1]], np.c_[i1[k], i2[k], i2[k + 1]]])
    return np.vstack([V, r1[:-1], r2[:-1]]), np.vstack([F, S]), L, int(p)


def test_a_ring_leaves_out_the_faces_that_touch_it_at_a_pinched_vertex_only():
    """The faces within 3 rings of the outline's vertices include the strip's first faces
    (they use ``p``) but meet the plane's faces at ``p`` alone: the ring's edge-connected
    part that holds the hole's faces is exactly the plane's faces of the ring.  A ring
    that is one piece comes back as it was."""
    from dde.topology import count_pinched_vertices, edge_connected_part, face_components, ring_face_ids

    V, F, L, p = _plane_with_an_arch()
    assert count_pinched_vertices(F, len(V)) == 1 and face_components(F, len(V))[0] == 1
    ring = ring_face_ids(F, len(V), L.vertices, 3)
    strip = ring >= F.shape[0] - 23  # the 23 strip faces come last
    assert 0 < strip.sum() < 23
    got = edge_connected_part(F, ring, np.unique(L.halfedges // 3))
    assert np.array_equal(got, ring[~strip])
    assert edge_connected_part(F, got, np.unique(L.halfedges // 3)) is got


def test_a_hole_pinched_to_another_sheet_gets_its_chart_and_a_dde_fill():
    """Oracle: the hole is in a plane, so its DDE fill is planar (the MES energy is zero
    on an affine image of the parameterization).  Every ring around it used to hold two
    pieces (the strip's faces at ``p``), so the hole had no chart and only the last
    resorts closed it (a min-dihedral patch, no new vertex)."""
    from dde.topology import edge_face_counts
    from stages.pipeline import repair_arrays

    V, F, L, p = _plane_with_an_arch()
    st, rep = repair_arrays(V, F, compose(["input=unused"]))
    (h,) = rep["holes"]
    assert h["filled"] and h["chart_strategy"] == "per_hole" and h["parameterization"] == "lscm", h
    assert h["new_vertices"] >= 10  # measured 15
    new = st.V[st.n_old_vertices:]
    assert new.shape[0] == h["new_vertices"] and np.abs(new[:, 2]).max() < 1e-9 * 20
    ec = edge_face_counts(st.F)
    assert ec["non_manifold_edges"] == 0 and ec["misoriented_edges"] == 0
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0


def test_a_hole_that_is_its_charts_only_boundary_goes_on_to_the_next_parameterization():
    """A coarse sphere (26 vertices) with one face removed and 6-ring charts: the chart is
    the whole sphere but the hole, so the hole is its only boundary.  Capping that loop
    for the capped LSCM closed the chart, and an empty list of other loops raised a bare
    ValueError out of the dde stage (seen on a density-trimmed Poisson surface of
    pymeshlab's chameleon.pts with holes.fill_all=true); it is now a refusal like the
    others, and the next parameterization fills the hole."""
    import open3d as o3d
    from dde.topology import boundary_loops
    from stages.pipeline import repair_arrays

    m = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=4)
    V, F = np.asarray(m.vertices, np.float64), np.asarray(m.triangles, np.int64)
    st, rep = repair_arrays(V, F[1:], compose(["input=unused", "charts.ring_width_edges=6",
                                               "charts.min_ring_width_edges=6"]))
    (h,) = rep["holes"]
    assert h["filled"] and h["chart_strategy"] == "per_hole", h
    assert h["parameterization"] not in ("lscm", "lscm_capped")
    assert boundary_loops(st.F, st.V.shape[0]) == []  # closed again
