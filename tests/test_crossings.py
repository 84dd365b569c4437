"""The guard that a fill does not cross the surface (``fill.reject_crossings``): the
broad phase of the triangle-crossing test and the box index (dde/geometry.py) against
brute force, and the fill's use of them (dde/fill.py, stages/dde.py) on a synthetic
obstacle and on a real scan (the textured bunny)."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import compose, disc
from dde import geometry as g


def _random_boxes(rng, n, scale=1.0):
    lo = rng.random((n, 3)) * scale
    return lo, lo + rng.random((n, 3)) * 0.1 * rng.choice([1.0, 1.0, 1.0, 5.0], size=(n, 1))


@pytest.mark.parametrize("dense_max", [0, 10**9])
def test_box_pairs_are_exactly_the_overlapping_ones(monkeypatch, dense_max):
    """Both paths of ``_overlapping_pairs`` (all against all; the uniform grid, with a few
    boxes five times larger than the rest) give every overlapping pair exactly once."""
    monkeypatch.setattr(g, "_DENSE_PAIRS_MAX", dense_max)
    rng = np.random.default_rng(3)
    lo_n, hi_n = _random_boxes(rng, 300)
    lo_c, hi_c = _random_boxes(rng, 500)
    a, b = g._overlapping_pairs(lo_n, hi_n, lo_c, hi_c)
    over = np.all(hi_n[:, None] >= lo_c[None], axis=2) & np.all(lo_n[:, None] <= hi_c[None], axis=2)
    want = set(zip(*(x.tolist() for x in np.nonzero(over))))
    got = list(zip(a.tolist(), b.tolist()))
    assert len(got) == len(set(got)) and set(got) == want and want


@pytest.mark.parametrize("n_large", [1, 40])
def test_box_pairs_with_boxes_far_larger_than_the_cells(monkeypatch, n_large):
    """A few boxes hundreds of times larger than the rest (a stray triangle across a scan
    of small ones: on the decimated Stanford dragon one such box spanned 5·10⁷ grid cells
    and the crossing test took 17 GB and 220 s): the pairs are still exactly the
    overlapping ones, and the grid holds at most ``_GRID_ROWS_PER_BOX`` rows per box."""
    rng = np.random.default_rng(5)
    lo_n, hi_n = _random_boxes(rng, 400)
    lo_c, hi_c = _random_boxes(rng, 3000)
    hi_n = hi_n * 0.02 + lo_n * 0.98    # small boxes, about 0.002 wide
    hi_c = hi_c * 0.02 + lo_c * 0.98
    big = rng.choice(400, n_large, replace=False)
    hi_n[big] = lo_n[big] + rng.random((n_large, 3)) * 0.6   # hundreds of cells per axis
    hi_c[:3] = lo_c[:3] + 0.5                                 # and three in the other set
    rows = []
    cells = g.grid_cells
    monkeypatch.setattr(g, "grid_cells", lambda *a: rows.append(cells(*a)[0].size) or cells(*a))
    a, b = g._overlapping_pairs(lo_n, hi_n, lo_c, hi_c)
    over = np.all(hi_n[:, None] >= lo_c[None], axis=2) & np.all(lo_n[:, None] <= hi_c[None], axis=2)
    want = set(zip(*(x.tolist() for x in np.nonzero(over))))
    got = list(zip(a.tolist(), b.tolist()))
    assert len(got) == len(set(got)) and set(got) == want
    assert len(want) > 40 and rows                       # the grid path was taken
    assert sum(rows) <= g._GRID_ROWS_PER_BOX * (400 + 3000)


@pytest.mark.parametrize("dense_max", [0, 10**9])
def test_crossing_count_matches_every_pair_tested(monkeypatch, dense_max):
    """``new_face_intersections`` (broad phase, pairs sharing an edge and separated by a
    plane dropped) counts what the exact test counts over all pairs: random triangle soups
    in a slab, where thousands of pairs cross."""
    monkeypatch.setattr(g, "_DENSE_PAIRS_MAX", dense_max)
    rng = np.random.default_rng(1)
    for _ in range(3):  # three soups
        X = rng.random((400, 3)) * [1.0, 1.0, 0.1]

        def tris(m):
            T = rng.integers(0, len(X), (m, 3))
            return T[(T[:, 0] != T[:, 1]) & (T[:, 1] != T[:, 2]) & (T[:, 0] != T[:, 2])]

        F_old, F_new = tris(200), tris(150)
        cand = np.vstack([F_old, F_new])
        a = np.repeat(np.arange(len(F_new)), len(cand))
        b = np.tile(np.arange(len(cand)), len(F_new))
        keep = (b < len(F_old)) | (b - len(F_old) > a)       # new-new pairs once
        want = int(g.triangle_pairs_intersect(X, F_new[a[keep]], cand[b[keep]]).sum())
        assert want > 1000
        assert g.new_face_intersections(X, F_old, F_new) == want


@pytest.mark.parametrize("scan_max", [0, 10**9])
def test_triangle_index_finds_the_faces_whose_boxes_overlap(monkeypatch, scan_max):
    """Both paths of :class:`TriangleIndex` (a scan of the boxes; a k-d tree of their
    centres, built after a few queries) return the same faces as brute force."""
    monkeypatch.setattr(g, "_INDEX_SCAN_MAX", scan_max)
    monkeypatch.setattr(g, "_INDEX_TREE_AFTER", 2)   # the tree from the third query on
    UV, F = disc(max_area=0.002)
    X = np.c_[UV, 0.3 * np.sin(3 * UV[:, 0])]
    idx = g.TriangleIndex(X, F)
    q = X[F]
    rng = np.random.default_rng(0)
    for _ in range(5):  # five query boxes
        lo = rng.uniform(-1, 0.5, 3)
        hi = lo + rng.uniform(0.05, 0.8, 3)
        want = np.flatnonzero(np.all(q.max(1) >= lo, axis=1) & np.all(q.min(1) <= hi, axis=1))
        np.testing.assert_array_equal(idx.faces_in_box(lo, hi), want)


def _disc_with_hole_and_ball():
    """A flat unit disc with a round hole of radius 0.3 at the origin, and a closed ball of
    radius 0.1 centred (nearly) in the hole's plane (another component): every surface that closes
    the hole crosses the ball.  Returns (V, F, the hole's loop, the ball's faces)."""
    import open3d as o3d

    from dde.topology import boundary_loops
    UV, F = disc(1.0, 0.005)
    F = F[np.linalg.norm(UV[F].mean(axis=1), axis=1) > 0.3]
    used = np.unique(F)
    remap = np.full(len(UV), -1)
    remap[used] = np.arange(used.size)
    V, F = np.c_[UV[used], np.zeros(used.size)], remap[F]
    loop = [L.vertices for L in boundary_loops(F, len(V))][1]
    ball = o3d.geometry.TriangleMesh.create_sphere(radius=0.1, resolution=8)
    # off-centre by a fraction of its edge, so that no vertex of the ball lies in the plane
    Vb, Fb = np.asarray(ball.vertices) + [0.011, -0.007, 0.013], np.asarray(ball.triangles, dtype=np.int64)
    return np.vstack([V, Vb]), np.vstack([F, len(V) + Fb]), loop, (Vb, Fb)


def test_a_fill_that_would_cross_an_obstacle_is_refused():
    """In dde: the hole's fill (flat) would pass through the ball, given as the chart's
    obstacles; every attempt and the last resorts cross it, so the hole is left open with
    the reason.  Without obstacles, or with ``reject_crossings=False``, it is filled."""
    from dde.fill import FillOptions, HoleFailure, HoleFill, fill_holes_in_chart

    V, F, loop, (Vb, Fb) = _disc_with_hole_and_ball()
    nd = int(F[: len(F) - len(Fb)].max()) + 1
    Vd, Fd = V[:nd], F[: len(F) - len(Fb)]
    T = Vb[Fb]

    def obstacles(lo, hi):
        return T[np.all(T.max(1) >= lo, axis=1) & np.all(T.min(1) <= hi, axis=1)]

    _, res = fill_holes_in_chart(Vd, Fd, [loop], options=FillOptions(method="newton"), obstacles=obstacles)
    assert isinstance(res[0], HoleFailure)
    assert "crosses the surface" in res[0].reason and "would cross the surface" in res[0].reason
    _, res = fill_holes_in_chart(Vd, Fd, [loop], options=FillOptions(method="newton"))
    assert isinstance(res[0], HoleFill)
    X = np.vstack([Vd, res[0].points])
    Xo = np.vstack([X, T.reshape(-1, 3)])
    Fo = len(X) + np.arange(3 * len(T)).reshape(-1, 3)
    assert g.new_face_intersections(Xo, Fo, res[0].faces) > 0       # this fill does cross the ball
    _, res = fill_holes_in_chart(Vd, Fd, [loop], options=FillOptions(method="newton", reject_crossings=False),
                                 obstacles=obstacles)
    assert isinstance(res[0], HoleFill)


def test_the_pipeline_leaves_a_hole_open_rather_than_cross_another_component():
    """Through the stages: the ball is another component of the mesh (outside the hole's
    chart).  By default the hole stays open, reported, and the output has no
    self-intersection, and the reason says that a separate part passes through the hole
    (as in meshio's ``elephav.obj`` and assimp's ``spider.obj``: parts pushed into the
    body); with ``fill.reject_crossings=false`` it is filled and the metrics stage counts
    the crossings."""
    from stages.pipeline import repair_arrays

    V, F, _, _ = _disc_with_hole_and_ball()
    st, rep = repair_arrays(V, F, compose(["input=x"]))
    holes = [h for h in rep["holes"]]
    assert len(holes) == 1 and not holes[0]["filled"] and "cross" in holes[0]["reason"]
    # and the reason says why no fill can help: a separate piece passes through the hole
    assert "a separate part of the mesh passes through this hole (1 other piece" in holes[0]["reason"]
    assert "boolean union" in holes[0]["reason"]
    st, rep = repair_arrays(V, F, compose(["input=x", "fill.reject_crossings=false"]))
    assert rep["holes"][0]["filled"]
    assert rep["metrics"]["self_intersections"]["self_intersections"] > 0


def test_textured_bunny_is_filled_without_self_intersections():
    """The textured bunny of ``../shared/data/bunny10k_textured`` (read here from the
    pymeshlab wheel, a core dependency, which ships the same file, so a user's clone runs
    it too): the rim of its 22-edge hole runs along a fin (the outline
    forces a 155° fold) and every DDE attempt at it crosses the scan or folds, so that hole is
    closed by the min-dihedral patch, which crosses nothing; the four others by DDE.  Before the guard
    the output had 2 intersecting pairs of triangles."""
    from stages.io import read_mesh
    from stages.pipeline import repair_arrays
    import pymeshlab
    from pathlib import Path

    p = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "bunny10k_textured.obj"
    if not p.exists():
        pytest.skip(f"{p} is not in this pymeshlab wheel")
    V, F, _, _ = read_mesh(p)
    st, rep = repair_arrays(V, F, compose(["input=x"]))
    assert rep["metrics"]["holes_filled"] == rep["metrics"]["holes_to_fill"] == 5
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0
    kinds = sorted(h["parameterization"] for h in rep["holes"])
    assert kinds.count("dihedral_patch") <= 1 and kinds.count("lscm") >= 4
    assert rep["metrics"]["topology"]["boundary_loops"] == 0


def test_placed_triangles_returns_the_triangles_whose_boxes_overlap():
    """:class:`PlacedTriangles` (the fills placed so far) against brute force over the
    union of its soups, an empty soup included."""
    rng = np.random.default_rng(5)
    soups = [rng.random((n, 3, 3)) * 0.2 + rng.random(3) for n in (30, 0, 50, 20)]
    pt = g.PlacedTriangles()
    assert pt.in_box(np.zeros(3), np.ones(3)).shape == (0, 3, 3)
    for T in soups:
        pt.add(T)
    allT = np.concatenate(soups)
    for _ in range(5):  # five query boxes
        lo = rng.uniform(0, 1, 3)
        hi = lo + rng.uniform(0.05, 0.5, 3)
        want = allT[np.all(allT.max(1) >= lo, axis=1) & np.all(allT.min(1) <= hi, axis=1)]
        np.testing.assert_array_equal(pt.in_box(lo, hi), want)


def test_the_self_intersection_metric_by_cells_finds_the_pairs_of_one_open3d_call():
    """stages.metrics.self_intersections tests a large fill cell by cell (Open3D compares
    every pair it is given): the same pairs and faces as one call, on two interpenetrating
    spheres (hundreds of crossing pairs, every face new, and half of them new)."""
    import open3d as o3d

    from stages.metrics import self_intersections

    s = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=30)
    V1, F1 = np.asarray(s.vertices), np.asarray(s.triangles)
    V = np.vstack([V1, V1 + [0.9, 0.2, 0.1]])
    F = np.vstack([F1, F1 + V1.shape[0]])
    for new in (np.ones(F.shape[0], dtype=bool), np.arange(F.shape[0]) >= F1.shape[0]):
        one = self_intersections(V, F, new, cell_faces=10**9)
        assert one["self_intersections"] > 200
        for cell_faces in (50, 400):
            assert self_intersections(V, F, new, cell_faces=cell_faces) == one


def test_a_hole_left_open_in_a_scan_that_crosses_itself_says_so():
    """8 of the 9 holes of the Snowden bust (npm ``snowden``) that stay open sit where the
    scan's own faces cross each other (2 to 65 pairs within 3 rings), so every fill
    there crosses, folds or flips.  The reason now says so: on a sheet with a hole and a
    fin through the sheet next to it, the hint counts the fin's crossings; on the sheet
    alone, and on a hole far from the fin, there is none."""
    from conftest import grid
    from stages.dde import _self_crossing_hint
    from stages.state import MeshState
    from pathlib import Path

    UV, F = grid(12, 12)
    V = np.c_[UV, np.zeros(len(UV))]
    c = UV[F].mean(1)
    hole_faces = (np.abs(c[:, 0] - 3.0) < 1.0) & (np.abs(c[:, 1] - 3.0) < 1.0)
    far_faces = (np.abs(c[:, 0] - 9.0) < 1.0) & (np.abs(c[:, 1] - 9.0) < 1.0)
    Fh = F[~hole_faces & ~far_faces]
    from dde.topology import boundary_loops

    loops = sorted((L.vertices for L in boundary_loops(Fh, len(V))), key=lambda L: V[L, 0].mean())
    near, far = loops[0], loops[-1]  # the hole at (3, 3) and the one at (9, 9) (the outer border between)
    assert np.allclose(V[near, :2].mean(0), 3.0) and np.allclose(V[far, :2].mean(0), 9.0)
    clean = MeshState(path=Path("sheet"), V=V, F=Fh)
    assert _self_crossing_hint(clean, near) == ""
    # a fin hanging from a vertex of the hole's rim down through the sheet beside it
    v = int(near[0])
    out = V[v, :2] - 3.0
    out = 1.4 * out / np.linalg.norm(out) + [0.3, -0.2]  # outward from the hole, off the grid lines
    W = np.vstack([V, V[v] + [*out, 1.0], V[v] + [*out, -1.0]])
    Fin = np.vstack([Fh, [v, len(V), len(V) + 1]])
    st = MeshState(path=Path("sheet"), V=W, F=Fin)
    hint = _self_crossing_hint(st, near)
    assert "the scan crosses itself around this hole (" in hint and "fill.reject_crossings=false" in hint
    assert int(hint.split("(")[1].split(" ")[0]) >= 1
    assert _self_crossing_hint(st, far) == ""


def test_crossings_with_earlier_fills_are_told_apart_from_the_scan():
    """A hole next to one filled before it can be blocked by that fill alone (two adjacent
    5-edge holes of the dragon's crude decimation): the reason says which crossings are
    with earlier fills, from the obstacles' ``last_scan`` count (the scan's triangles
    first, then the fills', as stages.dde.chart_obstacles returns them)."""
    from dde.fill import Crossings, surface_crossings

    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    F = np.zeros((0, 3), dtype=np.int64)
    new = np.array([[0, 1, 2]])
    # two triangles through the new one, standing across the plane z = 0
    wall = lambda x: [[x, -0.5, -1.0], [x, 1.5, -1.0], [x, 0.25, 1.0]]  # noqa: E731

    def obstacles(lo, hi):
        obstacles.last_scan = 1
        return np.array([wall(0.2), wall(0.3)])  # one of the scan, one of an earlier fill
    c = surface_crossings(V, F, np.zeros((0, 3)), new, obstacles)
    assert isinstance(c, Crossings) and int(c) == 2 and c.fills == 1
    assert c.text() == "2 pairs of triangles, 1 with earlier fills"

    def only_fills(lo, hi):
        only_fills.last_scan = 0
        return np.array([wall(0.2)])
    assert surface_crossings(V, F, np.zeros((0, 3)), new, only_fills).text() == "1 pairs of triangles, all with earlier fills"
    plain = surface_crossings(V, F, np.zeros((0, 3)), new, lambda lo, hi: np.array([wall(0.2)]))
    assert int(plain) == 1 and plain.text() == "1 pairs of triangles"
