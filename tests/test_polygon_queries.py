"""Point-in-polygon and point-to-polygon distance (dde.triangulate.points_in_polygon,
dde.skinny.distance_to_polygon) against the all-pairs computation they replace: the same
answers, on polygons with many edges and points on and near them."""
from __future__ import annotations

import numpy as np
import pytest

from dde.skinny import distance_to_polygon
from dde.triangulate import points_in_polygon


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
