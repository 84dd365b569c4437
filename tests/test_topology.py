"""Boundary loops, pinched vertices, orientation and components on real scans."""
import numpy as np
import pytest

from conftest import grid, shared
from dde.errors import TopologyError
from dde.topology import (boundary_loops, count_pinched_vertices, edge_face_counts, orient_faces,
                          split_pinched_vertices, topology_summary, twins)
from stages.io import read_mesh


def _clean(path):
    V, F, _, _ = read_mesh(path)
    used = np.unique(F)
    m = -np.ones(len(V), np.int64)
    m[used] = np.arange(used.size)
    return V[used], m[F]


def test_demo_scan_has_five_holes(demo_scan):
    V, F = _clean(demo_scan)
    loops = boundary_loops(F, len(V))
    assert [L.vertices.size for L in loops] == [22, 17, 16, 12, 6]
    t = topology_summary(F, len(V))
    assert (t.components, t.boundary_loops, t.genus, t.euler_characteristic) == (1, 5, 0, -3)


def test_loops_are_closed_chains_of_boundary_halfedges(demo_scan):
    V, F = _clean(demo_scan)
    src = F.reshape(-1)
    dst = F[:, [1, 2, 0]].reshape(-1)
    for L in boundary_loops(F, len(V)):
        h = L.halfedges
        assert np.array_equal(dst[h], src[np.roll(h, -1)])


def test_pinched_vertices_neither_split_nor_merge_loops():
    """MANIFEST: 32 loops, 6 pinched vertices (libigl's boundary_loop_all over-counts)."""
    V, F = _clean(shared("scan_patch_many_holes.ply"))
    loops = boundary_loops(F, len(V))
    assert len(loops) == 32
    assert loops[0].vertices.size == 228
    assert count_pinched_vertices(F, len(V)) == 6
    t = topology_summary(F, len(V))
    assert t.genus == 0 and t.euler_characteristic == -36


def test_drill_loops_with_pinched_vertices():
    V, F = _clean(shared("drill_vrip.ply"))
    assert [L.vertices.size for L in boundary_loops(F, len(V))] == [28, 22, 8, 3, 3, 3]
    assert count_pinched_vertices(F, len(V)) == 3


def test_split_pinched_vertices_makes_vertex_manifold_disc():
    # two triangles sharing only vertex 0: a bow-tie
    F = np.array([[0, 1, 2], [0, 3, 4]])
    F2, origin = split_pinched_vertices(F, 5)
    assert origin.size == 6 and origin[5] == 0
    assert count_pinched_vertices(F2, 6) == 0
    assert len(boundary_loops(F, 5)) == 2  # two triangles, two loops, even through the pinch


def test_orient_faces_restores_random_flips(demo_scan):
    V, F = _clean(demo_scan)
    rng = np.random.default_rng(0)
    flip = rng.random(len(F)) < 0.3
    Fb = np.where(flip[:, None], F[:, [0, 2, 1]], F)
    assert edge_face_counts(Fb)["misoriented_edges"] > 0
    F2, conflicts = orient_faces(Fb, len(V))
    assert conflicts.shape[0] == 0
    assert np.array_equal(F2, F) or np.array_equal(F2, F[:, [0, 2, 1]])


def test_orient_faces_reports_a_moebius_strip():
    n = 12  # a strip of 2n triangles closed with a half twist
    top, bot = np.arange(n), np.arange(n, 2 * n)
    F = []
    for i in range(n - 1):  # test construction only
        F += [[top[i], bot[i], top[i + 1]], [top[i + 1], bot[i], bot[i + 1]]]
    F += [[top[n - 1], bot[n - 1], bot[0]], [bot[0], bot[n - 1], top[0]]]
    F = np.array(F)
    _, conflicts = orient_faces(F, 2 * n)
    assert conflicts.shape[0] >= 1


def test_grid_has_one_loop_and_no_pinch():
    UV, F = grid(5, 4)
    L = boundary_loops(F, len(UV))
    assert len(L) == 1 and L[0].vertices.size == 2 * (4 + 3)


def test_splitting_pinched_vertices_keeps_twins_so_local_chart_shares_them():
    """local_chart computes twins() once, before the split, for the split and the loops:
    on a scan with 6 pinched vertices the twins after the split are the same array, and
    the chart's loops, components and Euler characteristic are those computed afresh."""
    from dde.topology import face_components, local_chart, twins, unique_edges
    V, F = _clean(shared("scan_patch_many_holes.ply"))
    F2, origin = split_pinched_vertices(F, len(V))
    assert origin.size > len(V)  # some vertices were split
    assert np.array_equal(twins(F2, origin.size), twins(F, len(V)))
    lc = local_chart(F, np.arange(len(F)))
    fresh = boundary_loops(lc.F, lc.vertices.size)
    assert [L.vertices.tolist() for L in lc.loops] == [L.vertices.tolist() for L in fresh]
    assert lc.components == face_components(lc.F, lc.vertices.size)[0]
    assert lc.euler == lc.vertices.size - unique_edges(lc.F)[0].shape[0] + len(lc.F)


def test_twins_pair_every_half_edge_with_its_reverse(demo_scan):
    """twins() against a dictionary of directed edges on the demo scan, and the
    TopologyError for a directed edge used twice (a flipped face; three faces on an
    edge)."""
    V, F = _clean(demo_scan)
    src = F.reshape(-1)
    dst = F[:, [1, 2, 0]].reshape(-1)
    where = {(int(a), int(b)): h for h, (a, b) in enumerate(zip(src, dst))}
    expected = np.array([where.get((int(b), int(a)), -1) for a, b in zip(src, dst)])
    tw = twins(F, len(V))
    assert np.array_equal(tw, expected) and (tw >= 0).any() and (tw < 0).any()
    flipped = np.array([[0, 1, 2], [0, 1, 3]])  # both faces traverse 0 -> 1
    three = np.array([[0, 1, 2], [1, 0, 3], [1, 0, 4]])  # 1 -> 0 twice
    for bad in (flipped, three):
        with pytest.raises(TopologyError):
            twins(bad)
    assert np.array_equal(twins(np.array([[0, 1, 2], [1, 0, 3]])), [3, -1, -1, 0, -1, -1])


@pytest.mark.parametrize("rings", [0, 1, 3, 5])
def test_ring_face_ids_match_iterated_incidence_products(demo_scan, rings):
    from dde.topology import ring_face_ids, ring_faces, vertex_face_incidence
    V, F, _, _ = read_mesh(demo_scan)
    n = V.shape[0]
    seeds = boundary_loops(F, n)[0].vertices
    VF = vertex_face_incidence(F, n)
    vmask = np.zeros(n, dtype=bool)
    vmask[seeds] = True
    fmask = np.zeros(F.shape[0], dtype=bool)
    for _ in range(rings):  # the definition: faces at the ring's vertices, then their vertices
        fmask = (VF.T @ vmask.astype(float)) > 0
        vmask = np.zeros(n, dtype=bool)
        vmask[F[fmask].reshape(-1)] = True
    ids = ring_face_ids(F, n, seeds, rings, VF)
    assert np.array_equal(ids, np.nonzero(fmask)[0])
    assert np.array_equal(ring_faces(F, n, seeds, rings), fmask)
    if rings:
        assert 0 < ids.size < F.shape[0]


def test_large_meshes_group_their_edges_by_counting_sorts_with_the_same_results(monkeypatch):
    """Above ``SPARSE_EDGES_MIN_HALFEDGES`` the edges are grouped through scipy.sparse and
    paired by scatters (no argsort): unique_edges, twins, misoriented_edges and
    orient_faces must give exactly what the sort-based path gives, errors included."""
    import dde.topology as T

    UV, F = grid(110, 110)  # 23,762 faces: 71,286 half-edges, the sparse path
    n = UV.shape[0]
    assert 3 * F.shape[0] >= T.SPARSE_EDGES_MIN_HALFEDGES
    rng = np.random.default_rng(3)
    G = F.copy()
    flip = rng.random(F.shape[0]) < 0.3
    G[flip] = G[flip][:, [0, 2, 1]]
    nm = np.vstack([F, [[F[10, 0], F[10, 1], n - 1]]])  # a third face on an edge

    def results():
        out = [T.unique_edges(F), T.unique_edges(G), T.twins(F, n), T.misoriented_edges(G), T.orient_faces(G, n),
               T.topology_summary(F, n), T.edge_face_counts(nm)]
        for bad in (G, nm):
            with pytest.raises(TopologyError):
                T.twins(bad, n)
        return out

    fast = results()
    monkeypatch.setattr(T, "SPARSE_EDGES_MIN_HALFEDGES", 10**12)
    slow = results()
    flat = lambda r: [x for item in r for x in (item if isinstance(item, tuple) else (item,))]
    for a, b in zip(flat(fast), flat(slow)):
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b)
        else:
            assert a == b
