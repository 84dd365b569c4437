"""Holes whose every flattening folds: the min-dihedral triangulation of an outline
(dde/triangulate.py), the triangle-crossing test (dde/geometry.py), and the fill's use of
them (dde/fill.py: forced folds, the ``dihedral_lscm`` first patch, the ``dihedral_patch``
last resort)."""
from __future__ import annotations

import sys

import numpy as np
import pytest

from conftest import ROOT, disc, shared
from dde.geometry import new_face_intersections, triangle_pairs_intersect
from dde.errors import TriangulationError
from dde.triangulate import min_dihedral_triangulation


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _key(P, Nr, T, q=np.radians(0.1)):
    """(quantized largest angle between adjacent normals, area) of a triangulation given as
    faces (m, i, j) over outline positions, with the rim normals of the outline edges."""
    n = len(P)
    N = _unit(np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]]))
    area = 0.5 * np.linalg.norm(np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]]), axis=1).sum()
    edges = {}
    worst = 0.0
    for f, t in enumerate(T):  # test oracle: small n
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            k = (min(a, b), max(a, b))
            if k in edges:
                worst = max(worst, np.arccos(np.clip(N[f] @ N[edges[k]], -1, 1)))
            else:
                edges[k] = f
    for t in range(n):  # the rim: outline edge t -> t+1 against its old face
        a, b = t, (t + 1) % n
        f = edges[(min(a, b), max(a, b))]
        worst = max(worst, np.arccos(np.clip(N[f] @ Nr[t], -1, 1)))
    return np.round(worst / q), area


def _all_triangulations(i, j):
    """Every triangulation of the sub-polygon i..j as faces (m, i, j) (Catalan many)."""
    if j - i < 2:
        return [[]]
    out = []
    for m in range(i + 1, j):
        for left in _all_triangulations(i, m):
            for right in _all_triangulations(m, j):
                out.append(left + right + [(m, i, j)])
    return out


@pytest.mark.parametrize("seed", range(12))
def test_the_min_dihedral_triangulation_is_the_best_of_all_triangulations(seed):
    """Against brute force over all 132 triangulations of a non-planar octagon: the same
    largest angle between adjacent normals (rim included) as the best one; Liepa's
    one-apex-per-chord table (``exact_max_loop=0``, for long outlines) is an upper bound."""
    rng = np.random.default_rng(seed)
    n = 8
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)[::-1]      # clockwise: the old faces outside
    P = np.c_[np.cos(t), np.sin(t), 0.4 * rng.standard_normal(n)]
    Nr = _unit(np.c_[0.3 * rng.standard_normal((n, 2)), np.ones(n)])
    T = min_dihedral_triangulation(P, Nr)
    assert T.shape == (n - 2, 3)
    best = min(_key(P, Nr, np.array(c))[0] for c in _all_triangulations(0, n - 1))
    assert _key(P, Nr, T)[0] == best
    assert _key(P, Nr, min_dihedral_triangulation(P, Nr, exact_max_loop=0))[0] >= best


def test_a_planar_outline_gets_a_flat_patch_oriented_like_the_rim():
    n = 12
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)[::-1]
    P = np.c_[np.cos(t), 0.5 * np.sin(t), np.zeros(n)]
    T = min_dihedral_triangulation(P, np.tile([0.0, 0.0, 1.0], (n, 1)))
    N = np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]])
    assert np.all(N[:, 2] > 0) and np.allclose(N[:, :2], 0)
    half = {(int(a), int(b)) for f in T for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
    for s in range(n):  # every outline edge s -> s+1 appears reversed in the patch
        assert ((s + 1) % n, s) in half and (s, (s + 1) % n) not in half
    with pytest.raises(Exception, match="refused"):
        min_dihedral_triangulation(P, np.tile([0.0, 0.0, 1.0], (n, 1)), max_loop=10)


def test_triangle_crossings_agree_with_open3d_on_disjoint_pairs_and_see_a_crossing_at_a_shared_vertex():
    import open3d as o3d
    rng = np.random.default_rng(0)
    for _ in range(400):
        X = rng.standard_normal((6, 3))
        mine = bool(triangle_pairs_intersect(X, [[0, 1, 2]], [[3, 4, 5]])[0])
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(X), o3d.utility.Vector3iVector([[0, 1, 2], [3, 4, 5]]))
        assert mine == (len(np.asarray(m.get_self_intersecting_triangles())) > 0)
    # sharing vertex 0: the second triangle's far edge pierces the first one
    X = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, -1], [0.5, 0.5, 1.0]])
    assert triangle_pairs_intersect(X, [[0, 1, 2]], [[0, 3, 4]])[0]
    # touching only at the shared vertex; sharing an edge (a fold, never a crossing)
    Y = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, -1, 0.5], [-1, -2, 0.5]])
    assert not triangle_pairs_intersect(Y, [[0, 1, 2]], [[0, 3, 4]])[0]
    assert not triangle_pairs_intersect(Y, [[0, 1, 2]], [[1, 0, 3]])[0]


def test_new_faces_that_poke_through_the_surface_are_counted():
    UV, F = disc(max_area=0.01)[:2]
    V = np.c_[UV, np.zeros(len(UV))]
    n = len(V)
    X = np.vstack([V, [[-0.5, 0.0, -1.0], [0.5, 0.0, -1.0], [0.0, 0.0, 1.0], [0.0, 0.5, -1.0]]])
    assert new_face_intersections(X, F, [[n, n + 1, n + 3]]) == 0         # below the disc
    assert new_face_intersections(X, F, [[n, n + 1, n + 2]]) >= 2         # through it
    assert new_face_intersections(X, F, np.zeros((0, 3), np.int64)) == 0


def test_virtual_scan_holes_at_fins_are_filled_without_crossing_or_left_open_with_the_reason():
    """The 3-view virtual scans of three real meshes (issue 4): the holes whose outline folds
    back on itself (the ground truth folds by more than 120° there: fins of the original
    scan) or wraps around the kitten's handle.  Every hole is filled or reported; the fills
    whose folds were accepted say so, and no fill crosses the scan."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import accuracy_cases as ac
    import accuracy_metrics as am
    import bench_accuracy as ba
    for name in ac.VIRTUAL:
        shared(ac.MESHES[name]["file"])
    cases = ac.virtual_cases(list(ac.VIRTUAL))
    filled = {}
    for c in cases:
        V, F, mask, _, err = ba.dde_fill(c.V_holed, c.F_holed, c.holes)
        assert V is not None
        filled[c.name] = err
        assert am.self_intersections(V, F, mask)["self_intersections"] == 0
    assert filled["screwdriver_scan3"] is None and filled["kitten_scan3"] is None
    # maxplanck: 2 of its 17 holes stay open (every fill folds and crosses the scan; 3 before
    # the forced-fold rule and the min-dihedral patches)
    err = filled["maxplanck_scan3"]
    assert err is None or (err.endswith("of 17 holes not filled") and int(err.split()[0]) <= 2)


@pytest.mark.parametrize("exact_max_loop", [100, 0])
def test_forbidden_chords_are_not_used(exact_max_loop):
    """A chord the mesh already has is never used (the patch would not be edge-manifold),
    by either table; when every triangulation needs one, the call raises."""
    from dde.errors import TriangulationError
    n = 6
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)[::-1]
    P = np.c_[np.cos(t), np.sin(t), 0.2 * np.cos(2 * t)]
    Nr = np.tile([0.0, 0.0, 1.0], (n, 1))
    kw = dict(exact_max_loop=exact_max_loop)
    free = min_dihedral_triangulation(P, Nr, **kw)
    uses = lambda T, a, b: any(a in f and b in f for f in T.tolist())
    chord = next((a, b) for a in range(n) for b in range(a + 2, n) if (a, b) != (0, n - 1) and uses(free, a, b))
    ban = np.zeros((n, n), dtype=bool)
    ban[chord] = True
    T = min_dihedral_triangulation(P, Nr, forbidden=ban, **kw)
    assert T.shape == (n - 2, 3) and not uses(T, *chord)
    Q = P[:4]
    ban4 = np.zeros((4, 4), dtype=bool)
    ban4[0, 2] = ban4[1, 3] = True                     # both diagonals of a quadrilateral
    with pytest.raises(TriangulationError, match="already an edge"):
        min_dihedral_triangulation(Q, Nr[:4], forbidden=ban4, **kw)


def test_folds_away_from_given_vertices_are_counted_apart():
    """``folded_edges(..., exclude_vertices=outline)`` counts only the folds away from the
    outline: the forced-fold rule accepts folds at the rim, never inside the fill."""
    from dde.fill import folded_edges
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.9, 0.9, 0.05], [2, 1, 0.0]], float)
    # face 0 old; faces 1 and 2 new, folded against each other across the edge (1, 3)
    F = np.array([[0, 1, 2], [1, 3, 2], [1, 4, 3]])
    X[4] = [0.2, 0.5, 0.02]                          # turns face 2 back over face 1
    assert folded_edges(X, F, 1) >= 1
    assert folded_edges(X, F, 1, exclude_vertices=[1]) == 0
    assert folded_edges(X, F, 1, exclude_vertices=[0]) == folded_edges(X, F, 1)


def test_last_resorts_close_a_loop_through_a_vertex_twice_lobe_by_lobe():
    """Two square holes of a grid that touch at one vertex: one boundary loop through that
    vertex twice.  The min-dihedral patch and the centroid fan each close it lobe by lobe;
    made over the whole loop, two of their edges at the pinched vertex would each have
    four faces."""
    from conftest import grid
    from dde.fill import FillOptions, centroid_fan_fill, dihedral_patch_fill, edge_keys
    from dde.topology import boundary_loops, is_edge_manifold

    UV, F = grid(7, 7)
    cells = {(2, 2), (3, 3)}  # diagonal neighbours: they share the grid vertex (3, 3)
    i, j = np.meshgrid(np.arange(6), np.arange(6), indexing="ij")
    cell = np.r_[np.c_[i.ravel(), j.ravel()], np.c_[i.ravel(), j.ravel()]]
    F = F[[tuple(c) not in cells for c in cell]]
    V = np.c_[UV, 0.05 * np.sin(UV[:, 0]) * np.cos(UV[:, 1])]
    loops = boundary_loops(F, len(V))
    (hole,) = [L.vertices for L in loops if L.vertices.size == 8]
    assert np.unique(hole).size == 7  # through vertex 3 * 7 + 3 twice
    ids, keys = np.arange(len(V)), edge_keys(F)
    opt = FillOptions()
    for close in (lambda: dihedral_patch_fill(V, F, 0, hole, None, opt, ids, keys, "test", "test"),
                  lambda: centroid_fan_fill(V, F, 0, hole, None, opt, "test", "test", ids=ids, keys=keys)):
        r = close()
        assert r.faces.shape[0] == (4 if r.parameterization == "dihedral_patch" else 8)
        Fm = np.vstack([F, r.faces])
        assert is_edge_manifold(Fm)
        assert [L.vertices.size for L in boundary_loops(Fm, len(V) + r.points.shape[0])] == [24]  # the grid's border


def _liepa_reference(P, Nr, q, ban):
    """Liepa's table as first written (``dde.triangulate``, before its tables were stored by
    span): ``(i, j)``-indexed, children gathered by fancy indexing; the oracle of
    :func:`test_liepas_table_by_span_gives_the_same_triangles`."""
    n = P.shape[0]
    ang, area = np.zeros((n, n)), np.zeros((n, n))
    nadj, apex = np.zeros((n, n, 3)), np.full((n, n), -1, dtype=np.int64)
    i1 = np.arange(n - 1)
    nadj[i1, i1 + 1] = Nr[:-1]
    scale = float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1))) ** 2 + 1e-300
    for L in range(2, n):  # one pass per span length
        i = np.arange(n - L)[:, None]
        j = i + L
        m = i + 1 + np.arange(L - 1)[None, :]
        i_, j_ = np.broadcast_to(i, m.shape), np.broadcast_to(j, m.shape)
        cr = np.cross(P[i_] - P[m], P[j_] - P[m])
        a2 = np.linalg.norm(cr, axis=-1)
        nt = cr / np.maximum(a2, 1e-300)[..., None]
        c1 = np.einsum("sak,sak->sa", nt, nadj[i_, m])
        c2 = np.einsum("sak,sak->sa", nt, nadj[m, j_])
        worst = np.arccos(np.clip(np.minimum(c1, c2), -1.0, 1.0))
        if L == n - 1:
            worst = np.maximum(worst, np.arccos(np.clip(nt @ Nr[n - 1], -1.0, 1.0)))
        worst = np.where(a2 <= 1e-12 * scale, np.pi, worst)
        wa = np.maximum(np.maximum(ang[i_, m], ang[m, j_]), worst)
        ar = area[i_, m] + area[m, j_] + 0.5 * a2
        b = np.argmin(np.round(wa / q) + ar / (0.5 * scale + 1e-300), axis=1)
        r = np.arange(m.shape[0])
        ii, jj, mm = i[:, 0], j[:, 0], m[r, b]
        ang[ii, jj], area[ii, jj], apex[ii, jj], nadj[ii, jj] = wa[r, b], ar[r, b], mm, nt[r, b]
        if L < n - 1:
            ang[ii, jj] = np.where(ban[ii, jj], np.inf, ang[ii, jj])
    faces, stack = [], [(0, n - 1)]
    while stack:
        a, c = stack.pop()
        if c - a >= 2:
            mm = int(apex[a, c])
            faces.append((mm, a, c))
            stack += [(a, mm), (mm, c)]
    return np.array(faces, dtype=np.int64)


@pytest.mark.parametrize("seed", range(4))
def test_liepas_table_by_span_gives_the_same_triangles(seed):
    """The tables stored by span and start (slices and strided views instead of fancy
    indexing, 4x faster) give exactly the triangles of the ``(i, j)`` tables, chords the
    mesh has included."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(40, 90))
    t = np.sort(rng.uniform(0, 2 * np.pi, n))[::-1]
    P = np.c_[np.cos(t), np.sin(t), 0.1 * rng.standard_normal(n) + 0.3 * np.sin(3 * t)]
    Nr = _unit(rng.standard_normal((n, 3)) * 0.3 + [0, 0, 1])
    ban = np.triu(rng.random((n, n)) < 0.02, 2)
    ban[0, n - 1] = False
    got = min_dihedral_triangulation(P, Nr, forbidden=ban, exact_max_loop=0)
    np.testing.assert_array_equal(got, _liepa_reference(P, Nr, np.radians(0.1), ban))


def _exact_reference(P: np.ndarray, Nr: np.ndarray, q: float, ban: np.ndarray) -> np.ndarray:
    """The exact table as first written (``(i, j, m)``-indexed, gathered by fancy indexing):
    the oracle of :func:`test_the_exact_table_by_span_gives_the_same_triangles`."""
    n = P.shape[0]
    scale = float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1))) ** 2 + 1e-300
    W = np.full((n, n, n), np.inf)
    AR = np.zeros((n, n, n))
    NT = np.zeros((n, n, n, 3))
    CL = np.full((n, n, n), -1, dtype=np.int64)   # chosen apex on the left chord (i, m)
    CR = np.full((n, n, n), -1, dtype=np.int64)   # on the right chord (m, j)

    def child(a, b, nt):
        """Best (angle, area, apex) of chord (a, b) under a parent triangle of normal nt;
        a, b: (s, k) arrays; nt: (s, k, 3).  Chords that are outline edges face their old
        face."""
        span = b - a
        K = int(span.max()) - 1
        edge = span == 1
        ang_e = np.arccos(np.clip(np.einsum("skc,skc->sk", nt, Nr[a]), -1.0, 1.0))
        if K < 1:
            return ang_e, np.zeros(a.shape), np.full(a.shape, -1)
        m1 = a[..., None] + 1 + np.arange(K)                 # (s, k, K) candidate apexes
        ok = m1 < b[..., None]
        m1c = np.where(ok, m1, a[..., None] + 1)
        aa, bb = np.broadcast_to(a[..., None], m1.shape), np.broadcast_to(b[..., None], m1.shape)
        c = np.einsum("skc,skKc->skK", nt, NT[aa, bb, m1c])
        val = np.maximum(W[aa, bb, m1c], np.arccos(np.clip(c, -1.0, 1.0)))
        key = np.where(ok, np.round(val / q) + AR[aa, bb, m1c] / (0.5 * scale), np.inf)
        k = np.argmin(key, axis=-1)
        pick = lambda X: np.take_along_axis(X, k[..., None], -1)[..., 0]
        best, area, apex = pick(val), pick(AR[aa, bb, m1c]), pick(m1c)
        return np.where(edge, ang_e, best), np.where(edge, 0.0, area), np.where(edge, -1, apex)

    for L in range(2, n):  # one pass per span length
        i = np.arange(n - L)[:, None]
        j = i + L
        m = i + 1 + np.arange(L - 1)[None, :]
        i_, j_ = np.broadcast_to(i, m.shape), np.broadcast_to(j, m.shape)
        cr = np.cross(P[i_] - P[m], P[j_] - P[m])
        a2 = np.linalg.norm(cr, axis=-1)
        nt = cr / np.maximum(a2, 1e-300)[..., None]
        la, lar, lap = child(i_, m, nt)
        ra, rar, rap = child(m, j_, nt)
        W[i_, j_, m] = np.where(a2 <= 1e-12 * scale, np.pi, np.maximum(la, ra))
        if L < n - 1:
            W[i_, j_, m] = np.where(ban[i_, j_], np.inf, W[i_, j_, m])   # a chord the mesh has
        AR[i_, j_, m] = 0.5 * a2 + lar + rar
        NT[i_, j_, m] = nt
        CL[i_, j_, m], CR[i_, j_, m] = lap, rap
    m = np.arange(1, n - 1)
    close = np.arccos(np.clip(NT[0, n - 1, m] @ Nr[n - 1], -1.0, 1.0))
    key = np.round(np.maximum(W[0, n - 1, m], close) / q) + AR[0, n - 1, m] / (0.5 * scale)
    if not np.isfinite(key).any():
        raise TriangulationError("every triangulation of the outline uses a chord that is already an edge")
    top = int(m[np.argmin(key)])
    faces, stack = [], [(0, n - 1, top)]
    while stack:  # n - 2 pops: reading the triangles back from the table
        a, c, mm = stack.pop()
        faces.append((mm, a, c))
        if mm - a >= 2:
            stack.append((a, mm, int(CL[a, c, mm])))
        if c - mm >= 2:
            stack.append((mm, c, int(CR[a, c, mm])))
    return np.array(faces, dtype=np.int64)


@pytest.mark.parametrize("seed", range(4))
def test_the_exact_table_by_span_gives_the_same_triangles(seed):
    """The exact (chord and apex) table stored by span, start and apex offset (slices
    and strided views, 3.5x faster) gives exactly the triangles of the ``(i, j, m)`` one."""
    from dde.triangulate import _min_dihedral_exact

    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 45))
    t = np.sort(rng.uniform(0, 2 * np.pi, n))[::-1]
    P = np.c_[np.cos(t), np.sin(t), 0.1 * rng.standard_normal(n) + 0.3 * np.sin(3 * t)]
    Nr = _unit(rng.standard_normal((n, 3)) * 0.3 + [0, 0, 1])
    ban = np.triu(rng.random((n, n)) < 0.02, 2)
    ban[0, n - 1] = False
    q = np.radians(0.1)
    np.testing.assert_array_equal(_min_dihedral_exact(P, Nr, q, ban), _exact_reference(P, Nr, q, ban))
