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
    7 of its 13 holes had no chart (every ring around them closes a handle) and stayed
    open; they are now closed by their outline's min-dihedral patch or a fan, with no
    crossing.  The 2 left open have charts, and every closure of theirs crosses the scan."""
    from conftest import run

    rep = run(shared("bunny_zipper_res4.ply"), tmp_path)
    rim = [h for h in rep["holes"] if h.get("chart_strategy") == "rim"]
    assert len(rim) == 7 and all(h["filled"] for h in rim)
    assert {h["parameterization"] for h in rim} <= {"dihedral_patch", "centroid_fan"}
    assert sum(h["filled"] for h in rep["holes"]) == 11
    for h in rep["holes"]:
        if not h["filled"]:
            assert h["chart"] is None and "cross the surface" in h["reason"]
    assert rep["output"]["edge_manifold"] is True
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0
