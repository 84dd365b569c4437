"""Peer hole fillers (scripts/peers.py): each available peer closes one cut hole.

Peers are optional (the ``bench`` extra): a missing one is skipped with the reason."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import peers  # noqa: E402


def _boundary_edges(F: np.ndarray, n: int) -> np.ndarray:
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]).astype(np.int64)
    k, rk = E[:, 0] * n + E[:, 1], E[:, 1] * n + E[:, 0]
    return E[~np.isin(k, rk)]


@pytest.fixture(scope="module")
def capped_sphere():
    """Open3D's sphere (radius 1, resolution 30) with the faces above z = 0.8 removed: one loop."""
    o3d = pytest.importorskip("open3d")
    m = o3d.geometry.TriangleMesh.create_sphere(1.0, 30)
    V = np.asarray(m.vertices, np.float64)
    F = np.asarray(m.triangles, np.int64)
    F = F[V[F].mean(axis=1)[:, 2] < 0.8]
    used = np.unique(F)
    mp = -np.ones(len(V), np.int64)
    mp[used] = np.arange(len(used))
    V, F = V[used], mp[F]
    B = _boundary_edges(F, len(V))
    nxt = dict(map(tuple, B))
    loop = [int(B[0, 0])]
    while nxt[loop[-1]] != loop[0]:
        loop.append(nxt[loop[-1]])
    assert len(loop) == len(B)  # one simple loop
    return V, F, np.array(loop, np.int64)


def test_interface():
    assert set(peers.PEERS) == set(peers.available())
    r = peers.fill("no_such_peer", np.zeros((3, 3)), np.array([[0, 1, 2]]), [np.array([0, 1, 2])])
    assert r.error and r.V is None


@pytest.mark.parametrize("name", sorted(peers.PEERS))
def test_peer_closes_hole(name, capped_sphere):
    why = peers.available()[name]
    if why is not None:
        pytest.skip(f"{name} unavailable: {why}")
    V, F, loop = capped_sphere
    n = len(V)
    r = peers.fill(name, V, F, [loop], timeout_s=60)
    assert r.error is None, f"{name}: {r.error} ({r.notes})"
    assert r.V is not None and r.F is not None
    assert np.isfinite(r.V).all()
    assert r.F.min() >= 0 and r.F.max() < len(r.V)
    # the hole is closed: no output boundary edge touches it (the sphere had no other loop)
    near = np.linalg.norm(r.V[_boundary_edges(r.F, len(r.V))].mean(axis=1) - [0, 0, 0.8], axis=1)
    assert not (near < 0.7).any(), f"{name}: boundary edges left near the hole"
    assert len(_boundary_edges(r.F, len(r.V))) == 0
    # new geometry stays near the sphere (loose: flat fills are allowed)
    assert np.abs(np.linalg.norm(r.V, axis=1) - 1).max() < 0.5
    # keeps_old_vertices is reported truthfully
    def canon(X):  # rotate each face so its smallest index is first (orientation kept)
        r_ = np.argmin(X, axis=1)
        return {tuple(row) for row in np.take_along_axis(X, (r_[:, None] + np.arange(3)) % 3, axis=1)}

    truth = len(r.V) >= n and np.array_equal(r.V[:n], V) and canon(F) <= canon(r.F)
    assert r.keeps_old_vertices == truth
    assert r.seconds >= 0
