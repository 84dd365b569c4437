"""Point-in-polygon, point-to-polygon distance and a polygon's crossing edges
(dde.triangulate.points_in_polygon, dde.skinny.distance_to_polygon,
dde.triangulate.polygon_crossing_edges) against the all-pairs computation they replace:
the same answers, on polygons with many edges and points on and near them."""
from __future__ import annotations

import numpy as np
import pytest

from dde.skinny import distance_to_polygon
from dde.triangulate import _crossing_edge_pairs, _orient, points_in_polygon, polygon_crossing_edges


def _inside_all_pairs(Q, P):
    A, B = P[None], np.roll(P, -1, axis=0)[None]
    q = Q[:, None]
    straddle = (A[..., 1] > q[..., 1]) != (B[..., 1] > q[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = A[..., 0] + (q[..., 1] - A[..., 1]) * (B[..., 0] - A[..., 0]) / (B[..., 1] - A[..., 1])
    return (np.sum(straddle & (q[..., 0] < xint), axis=1) % 2) == 1


def _distance_all_pairs(Q, P):
    A, E = P[None], (np.roll(P, -1, axis=0) - P)[None]
    EE = np.maximum(np.sum(E * E, axis=2), 1e-300)
    q = Q[:, None]
    t = np.clip(np.sum((q - A) * E, axis=2) / EE, 0.0, 1.0)
    d = q - (A + t[..., None] * E)
    return np.sqrt(np.min(np.sum(d * d, axis=2), axis=1))


def _star(rng, L, d=2):
    """A star-shaped polygon with a ragged radius (a hole's outline), in 2D or lifted to 3D."""
    a = np.sort(rng.random(L)) * 2 * np.pi
    r = 1.0 + 0.4 * rng.random(L)
    P = np.c_[r * np.cos(a), r * np.sin(a)]
    return np.c_[P, 0.2 * np.sin(3 * a)] if d == 3 else P


@pytest.mark.parametrize("L", [3, 40, 600])
def test_points_in_polygon_agrees_with_every_edge_tested(L):
    rng = np.random.default_rng(L)
    P = _star(rng, L)
    Q = np.vstack([rng.uniform(-1.6, 1.6, (5000, 2)), P, 0.5 * (P + np.roll(P, -1, axis=0)),  # vertices, midpoints
                   np.c_[rng.uniform(-1.6, 1.6, 30), np.repeat(P[:3, 1], 10)]])             # at vertex heights
    want = _inside_all_pairs(Q, P)
    assert 0 < want.sum() < Q.shape[0]
    for max_pairs in (4_000_000, 1000, 1):  # one chunk, several, one edge at a time
        assert np.array_equal(points_in_polygon(Q, P, max_pairs=max_pairs), want)
    assert not points_in_polygon(np.array([[np.nan, 0.0]]), P)[0]


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("L", [3, 40, 600])
def test_distance_to_polygon_agrees_with_every_edge_tested(L, d):
    rng = np.random.default_rng(10 * L + d)
    P = _star(rng, L, d)
    P[L // 2] += 3.0  # one long spike: two long edges, so the tree's bound is often not enough
    Q = np.vstack([rng.uniform(-2, 4, (6000, d)), P, 0.5 * (P + np.roll(P, -1, axis=0))])
    want = _distance_all_pairs(Q, P)
    got = distance_to_polygon(Q, P)
    assert np.array_equal(got, want)
    assert np.all(got[6000:6000 + L] == 0.0)
    for budget in (1, 500):  # the ball queries in chunks: one point at a time, a few
        assert np.array_equal(distance_to_polygon(Q, P, budget=budget), want)


def _crossings_all_pairs(P):
    L = P.shape[0]
    a, b = P[:, None], np.roll(P, -1, axis=0)[:, None]
    c, d = P[None], np.roll(P, -1, axis=0)[None]
    cross = (_orient(a, b, c) * _orient(a, b, d) <= 0) & (_orient(c, d, a) * _orient(c, d, b) <= 0)
    box = np.ones_like(cross)
    for ax in (0, 1):
        box &= (np.minimum(a[..., ax], b[..., ax]) <= np.maximum(c[..., ax], d[..., ax]))
        box &= (np.minimum(c[..., ax], d[..., ax]) <= np.maximum(a[..., ax], b[..., ax]))
    i, j = np.meshgrid(np.arange(L), np.arange(L), indexing="ij")
    gap = (j - i) % L
    return np.argwhere(cross & box & (gap > 1) & (gap < L - 1) & (j > i))


@pytest.mark.parametrize("kind", ["star", "random", "lattice", "spiral"])
@pytest.mark.parametrize("L", [4, 40, 700])
def test_polygon_crossing_edges_agree_with_every_pair_tested(kind, L):
    """The grid's candidate pairs miss none: simple polygons (0 crossings), random ones
    (many), lattice points (collinear overlaps and touching vertices) and a spiral closed
    across itself."""
    rng = np.random.default_rng(L)
    if kind == "star":
        P = _star(rng, L)
    elif kind == "random":
        P = rng.random((L, 2))
    elif kind == "lattice":
        P = np.round(5 * rng.random((L, 2))) / 5
    else:
        t = np.linspace(0, 6 * np.pi, L, endpoint=False)
        P = np.c_[np.cos(t), np.sin(t)] * (1 + t[:, None] / 10)
    want = _crossings_all_pairs(P)
    got = _crossing_edge_pairs(P)
    assert np.array_equal(got, want)
    mask = np.zeros(L, dtype=bool)
    mask[want.reshape(-1)] = True
    assert np.array_equal(polygon_crossing_edges(P), mask)
    if kind == "star":
        assert want.shape[0] == 0
