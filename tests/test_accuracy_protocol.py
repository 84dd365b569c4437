"""Ground-truth protocol (issue 4): cut cases, virtual scans and the accuracy metrics."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, DATA, grid, shared

sys.path.insert(0, str(ROOT / "scripts"))

import accuracy_cases as ac  # noqa: E402
import accuracy_metrics as am  # noqa: E402
import virtual_scan as vs  # noqa: E402
from dde.topology import boundary_loops, count_pinched_vertices, edge_face_counts, face_components  # noqa: E402


def sphere(resolution: int = 20):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=resolution)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64)


def area(V, F):
    q = V[F]
    return 0.5 * np.linalg.norm(np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), axis=1).sum()


def check_cut_case(c: ac.Case):
    assert c.kind == "cut" and len(c.holes) == 1
    loop = c.holes[0]
    assert np.unique(loop).size == loop.size  # simple loop
    new = [L for L in boundary_loops(c.F_holed, c.V_holed.shape[0])
           if set(L.vertices.tolist()) == set(loop.tolist())]
    assert len(new) == 1
    assert count_pinched_vertices(c.F_holed, c.V_holed.shape[0]) == 0
    # the GT patch is a topological disc bounded by the hole
    nc, _ = face_components(c.gt_F, c.gt_V.shape[0])
    gl = boundary_loops(c.gt_F, c.gt_V.shape[0])
    assert nc == 1 and len(gl) == 1 and gl[0].vertices.size == loop.size
    # holed mesh + patch reassemble into the original
    assert c.F_holed.shape[0] + c.gt_F.shape[0] == c.full_F.shape[0]
    assert np.isclose(area(c.V_holed, c.F_holed) + area(c.gt_V, c.gt_F), area(c.full_V, c.full_F), rtol=1e-12)
    np.testing.assert_array_equal(c.V_holed, c.full_V[c.kept_vertex_ids])
    held = np.sort(c.kept_vertex_ids[c.F_holed], axis=1)
    full = {tuple(f) for f in np.sort(c.full_F, axis=1)}
    assert all(tuple(f) in full for f in held)


def test_cut_sphere_is_one_simple_loop_and_reassembles():
    V, F = sphere()
    cases, rej = ac.cut_cases("sphere", [0.05, 0.10], 3, mesh=(V, F))
    assert len(cases) == 6 and not rej
    for c in cases:
        check_cut_case(c)
    assert len({c.seed_vertex for c in cases if c.radius_rel == 0.05}) == 3  # distinct seeds
    again, _ = ac.cut_cases("sphere", [0.05], 3, mesh=(V, F))  # deterministic
    assert [c.seed_vertex for c in again] == [c.seed_vertex for c in cases if c.radius_rel == 0.05]


def test_planar_cut_is_rejected_and_recorded():
    UV, F = grid(15, 15)
    V = np.c_[UV, np.zeros(len(UV))]
    cases, rej = ac.cut_cases("plane", [0.1], 1, mesh=(V, F), max_tries=3)
    assert not cases
    assert any(r["reason"] == "planar" for r in rej)
    assert rej[-1]["seed_vertex"] is None  # "only 0 of 1 seeds found"


def test_a_cut_that_goes_round_a_limb_is_rejected():
    """A geodesic disc of radius 0.4 on a closed tube of radius 0.1 (circumference 0.63)
    is a band round it, and the tube's end beyond the band (298 faces) is cut off: as
    ground truth it would be a part of the mesh that no filler can recover from the
    hole's outline (measured on a Poisson surface of pymeshlab's chameleon.pts: cuts at
    its legs gave every method 130-138 per mille).  Small islands are still removed
    with the disc (see the sphere and the real meshes)."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_cylinder(radius=0.1, height=2.0, resolution=24, split=40)
    V, F = np.asarray(m.vertices, np.float64), np.asarray(m.triangles, np.int64)
    on_side = np.abs(np.hypot(V[:, 0], V[:, 1]) - 0.1) < 1e-9
    seed = int(np.argmin(np.where(on_side, np.abs(V[:, 2] + 0.4) + 10 * np.abs(V[:, 1]), np.inf)))
    with pytest.raises(ValueError, match="cut off: the disc separates 298 faces"):
        ac.cut_disc(V, F, seed, 0.4)


def test_cut_real_mesh_away_from_its_border():
    shared("face_scan.off")
    cases = ac.make_cases(["face_scan"], [0.05], 2)
    assert len(cases) == 2
    V, F = ac.load_mesh("face_scan")
    border = boundary_loops(F, V.shape[0])[0].vertices
    for c in cases:
        check_cut_case(c)
        assert len(boundary_loops(c.F_holed, c.V_holed.shape[0])) == 2  # the border + the hole
        d = np.linalg.norm(V[border] - V[c.seed_vertex], axis=1).min()
        assert d > 0.05 * c.diag


def test_maxplanck_cuts_avoid_the_neck_cap():
    shared("maxplanck_closed.obj")
    cases = ac.make_cases(["maxplanck"], [0.10], 3)
    assert len(cases) == 3
    for c in cases:
        check_cut_case(c)
        lo, hi = c.full_V[:, 1].min(), c.full_V[:, 1].max()
        assert c.gt_V[:, 1].min() > lo + 0.10 * (hi - lo)


def test_metrics_on_a_perfect_fill():
    V, F = sphere()
    c = ac.cut_cases("sphere", [0.10], 1, mesh=(V, F))[0][0]
    Vo, Fo, n = am.perfect_fill(c)
    r = am.measure(c, Vo, Fo, n_old=n, seconds=0.0)
    assert r["valid"] and r["closed_at_holes"] and r["edge_manifold"] and r["oriented"]
    assert r["moved_old_vertices"] == 0 and r["old_faces_missing"] == 0 and r["self_intersections"] == 0
    assert r["new_faces"] == c.gt_F.shape[0]
    for k in ("gt_to_fill_rms_permille", "gt_to_fill_max_permille", "fill_to_gt_rms_permille",
              "fill_to_gt_max_permille", "hausdorff_permille"):
        assert r[k] < 1e-3, k
    assert r["normal_deviation_mean_deg"] < 1e-3
    assert r["min_angle_deg"] > 0
    # without n_old or the mask: the old prefix is found and the new faces are the same
    r2 = am.measure(c, Vo, Fo)
    assert r2["new_faces"] == r["new_faces"] and r2["valid"]


def test_metrics_see_bad_fills():
    V, F = sphere()
    c = ac.cut_cases("sphere", [0.10], 1, mesh=(V, F))[0][0]
    Vo, Fo, n = am.perfect_fill(c)
    # no fill at all: the hole stays open
    r = am.measure(c, c.V_holed, c.F_holed)
    assert not r["valid"] and r["hole_boundary_edges_left"] == c.holes[0].size and r["new_faces"] == 0
    # a flipped fill: not oriented, normals off by ~180°
    Ff = Fo.copy()
    Ff[c.F_holed.shape[0]:] = Ff[c.F_holed.shape[0]:, ::-1]
    r = am.measure(c, Vo, Ff, n_old=n)
    assert not r["oriented"] and not r["valid"] and r["normal_deviation_mean_deg"] > 170
    # a moved old vertex and a fill pushed outwards
    Vm = Vo.copy()
    Vm[0] += 0.01
    Vm[n:] *= 1.05
    r = am.measure(c, Vm, Fo, n_old=n)
    assert r["moved_old_vertices"] == 1 and not r["valid"]
    assert r["fill_to_gt_max_permille"] > 10
    # a reordered output: old vertices matched by nearest neighbour
    perm = np.random.default_rng(0).permutation(Vo.shape[0])
    inv = np.argsort(perm)
    r = am.measure(c, Vo[perm], inv[Fo])
    assert r["old_vertex_match"] == "nearest" and r["valid"] and r["new_faces"] == c.gt_F.shape[0]


def check_scan(s: vs.VirtualScan):
    assert len(s.holes) > 0
    ec = edge_face_counts(s.F)
    assert ec["non_manifold_edges"] == 0 and ec["misoriented_edges"] == 0
    assert count_pinched_vertices(s.F, s.V.shape[0]) == 0
    # the scan is a subset of the input faces, its ground truth the rest
    np.testing.assert_array_equal(s.kept_vertex_ids[s.F], s.full_F[s.seen_faces])
    assert s.F.shape[0] + s.gt_F.shape[0] == s.full_F.shape[0]
    assert s.hit_faces.sum() > 0.5 * s.full_F.shape[0]
    for h in s.holes:
        assert np.unique(h).size == h.size


def test_virtual_scan_of_a_sphere():
    V, F = sphere(30)
    s = vs.virtual_scan(V, F, 3, width=256)
    check_scan(s)
    assert s.gt_F.shape[0] > 0
    assert s.gt_V[:, 1].mean() < 0  # the bottom is never seen (cameras 20° above)
    np.testing.assert_array_equal(s.V, V[s.kept_vertex_ids])


def test_virtual_scan_of_the_demo_bunny_and_its_case():
    from stages.io import read_mesh

    V, F, _, _ = read_mesh(DATA / "bunny_5k_holes.ply")
    s = vs.virtual_scan(V, F, 3, noise_rel=1e-3)
    check_scan(s)
    assert len(s.holes) > 5  # more than the 5 natural holes
    disp = np.linalg.norm(s.V - V[s.kept_vertex_ids], axis=1)
    assert 0 < np.median(disp) < 0.01 * np.linalg.norm(V.max(0) - V.min(0))


def test_virtual_scan_case_and_perfect_fill():
    V, F = sphere(30)
    ac._MESH_CACHE["sphere30"] = (V, F)
    try:
        c = ac.virtual_cases(["sphere30"], 3, width=256)[0]
    finally:
        ac._MESH_CACHE.pop("sphere30")
    assert c.kind == "virtual_scan" and c.radius_rel is None and c.holes
    Vo, Fo, n = am.perfect_fill(c)
    r = am.measure(c, Vo, Fo, n_old=n)
    assert r["valid"] and r["hausdorff_permille"] < 1e-3


def test_a_complete_mesh_read_as_a_soup_is_welded_for_the_scans_and_the_cuts(tmp_path):
    """A binary STL read face by face is a soup of one-face pieces: the virtual scan of
    CGAL's ``pig.stl`` kept 12 of its 16,848 faces, and its cut cases were cut from the
    soup.  The scan and the cut protocol now weld its coincident border vertices first,
    and the report says so; a fully seen mesh gives no ground-truth file (it was an
    "Open3D could not write the mesh" error)."""
    V, F = sphere(12)
    soup = np.arange(F.size).reshape(-1, 3)
    p = tmp_path / "soup_sphere.ply"
    from stages.io import write_mesh
    write_mesh(p, V[F.reshape(-1)], soup)
    Vw, Fw = vs.load_complete(p)
    assert Vw.shape[0] == V.shape[0] and edge_face_counts(Fw)["boundary_edges"] == 0
    np.testing.assert_array_equal(np.sort(Vw[Fw].reshape(-1, 9), axis=0), np.sort(V[F].reshape(-1, 9), axis=0))
    ac._MESH_CACHE.pop(str(p), None)
    ac.CLEANED.pop("soup_sphere", None)
    Vc, Fc = ac.load_mesh(str(p))
    assert Vc.shape[0] == V.shape[0] and ac.CLEANED["soup_sphere"]["welded_vertices"] == F.size - V.shape[0]
    # a tetrahedron: every view sees every face, the scan has no hole
    T = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    write_mesh(tmp_path / "tet.ply", T, np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
    assert vs.main([str(tmp_path / "tet.ply"), "--views", "6", "--out", str(tmp_path / "scan.ply")]) == 0
    assert (tmp_path / "scan.ply").exists() and not (tmp_path / "scan_gt.ply").exists()


def test_a_fragment_cut_that_leaves_one_piece_is_no_fragment_case():
    """The strips of a fragment case can miss every face centroid (a coarse mesh, a thin
    gap) or leave the mesh in one piece: such a "case" was blended as if joined ("DDE
    valid True", distances nan).  It is now recorded as no fragment case, and the table
    says so."""
    import bench_accuracy as ba

    V, F = sphere(20)
    ac._MESH_CACHE["sphere20"] = (V, F)
    ac.FRAGMENT_REJECTIONS.clear()
    try:
        cases = ac.fragment_cases(["sphere20"], gaps=(1e-6, 0.1), pieces=(2,))
    finally:
        ac._MESH_CACHE.pop("sphere20")
    assert [c.name for c in cases] == ["sphere20_frag2_g0.1"] and cases[0].info["fragments"] == 2
    assert ac.FRAGMENT_REJECTIONS == ["sphere20_frag2_g1e-06: the strips leave the mesh in one piece, "
                                      "so there is nothing to blend"]
    md = "\n".join(ba.fragments_markdown([], ac.FRAGMENT_REJECTIONS))
    assert "Not fragment cases" in md and "sphere20_frag2_g1e-06" in md
    ac.FRAGMENT_REJECTIONS.clear()


def test_a_mesh_too_coarse_for_the_radius_gives_no_case_and_says_so():
    """On a coarse mesh (CGAL's 12-face cube) the faces touching a "2 %" disc are a whole
    side of it, 16-800x the disc's area: such cases were measured as 2 % holes (DDE and
    CGAL at 147 per mille, "valid").  They are now rejected, and a mesh that gives no case
    is listed with its reason (it was left out of the tables without a word)."""
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_box()
    V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64)
    ac._MESH_CACHE["box12"] = (V, F)
    try:
        cases, rej = ac.cut_cases("box12", (0.02, 0.05, 0.10), 1)
        assert cases == [] and rej and all("too coarse for this radius" in r["reason"]
                                           for r in rej if r["seed_vertex"] is not None)
        assert ac.make_cases(["box12"], k=1) == []
        assert "every cut was rejected (too coarse" in ac.SKIPPED_MESHES["box12"]
    finally:
        ac._MESH_CACHE.pop("box12")
    Vs, Fs = sphere(30)  # a fine mesh: every cut is a disc of about its area
    ac._MESH_CACHE["sphere30"] = (Vs, Fs)
    try:
        cases, _ = ac.cut_cases("sphere30", (0.05,), 2)
    finally:
        ac._MESH_CACHE.pop("sphere30")
    for c in cases:
        assert 0.5 < area(c.gt_V, c.gt_F) / (np.pi * (0.05 * c.diag) ** 2) < 2.0


def test_range_grid_mode():
    V, F = sphere(30)
    per, (Vg, Fg) = vs.range_scan(V, F, 2, width=64)
    assert len(per) == 2 and Fg.shape[0] == sum(p[1].shape[0] for p in per) > 0
    d, _ = am._closest_on(V, F)(Vg)
    assert d.max() < 1e-5  # every range point lies on the scanned surface
    assert edge_face_counts(per[0][1])["non_manifold_edges"] == 0


@pytest.mark.parametrize("script", ["accuracy_cases.py", "virtual_scan.py", "accuracy_metrics.py"])
def test_cli_help(script):
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--help"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and "usage" in out.stdout


def test_a_fill_that_splits_a_hole_edge_is_valid_and_deleting_old_faces_is_not():
    """MeshLib's subdivision splits the hole's edges, which replaces the old face along
    each split edge: closed and valid.  Deleting an old face away from the hole, or
    leaving a split edge open, is not valid (the first still counts as closed at the hole)."""
    V, F = sphere()
    c = ac.cut_cases("sphere", [0.10], 1, mesh=(V, F))[0][0]
    Vo, Fo, n = am.perfect_fill(c)
    a, b = int(c.holes[0][0]), int(c.holes[0][1])
    m = Vo.shape[0]
    Vs = np.vstack([Vo, 0.5 * (Vo[a] + Vo[b])])

    def split(Fx):
        out = []
        for f in Fx.tolist():  # the two faces on edge (a, b), each into two
            k = [i for i in range(3) if {f[i], f[(i + 1) % 3]} == {a, b}]
            if not k:
                out.append(f)
                continue
            i = k[0]
            p, q, r = f[i], f[(i + 1) % 3], f[(i + 2) % 3]
            out += [[p, m, r], [m, q, r]]
        return np.asarray(out, dtype=np.int64)
    Fs = split(Fo)
    r = am.measure(c, Vs, Fs, n_old=n)
    assert r["old_faces_missing"] == 1 and r["old_faces_missing_off_holes"] == 0
    assert r["closed_at_holes"] and r["open_edges"] == 0 and r["valid"]
    # the split old face kept, the new side left open at the split edge
    old_side = split(Fo[:c.F_holed.shape[0]])
    r = am.measure(c, Vs, np.vstack([old_side, Fo[c.F_holed.shape[0]:]]), n_old=n)
    assert not r["closed_at_holes"] and r["open_edges"] > 0 and not r["valid"]
    # an old face far from the hole deleted
    far = int(np.argmax(np.linalg.norm(Vo[Fo[:c.F_holed.shape[0]]].mean(1) - Vo[a], axis=1)))
    r = am.measure(c, Vo, np.delete(Fo, far, axis=0), n_old=n)
    assert r["old_faces_missing_off_holes"] == 1 and not r["valid"]
    assert r["closed_at_holes"] and r["open_edges"] == 0  # the gap it leaves is not at the hole


# ------------------------------------------------------------ scans outside ../shared/data
def test_cut_cases_on_a_scan_with_its_own_pinch_and_several_pieces():
    """Real meshes from the pymeshlab wheel: the cow has a pinched vertex of its own
    (every cut was refused before), so only pinches the cut adds count; a mesh of two
    pieces keeps the piece the cut does not touch."""
    cs, _ = ac.cut_cases("pymeshlab:cow.obj", (0.05,), 2)
    assert [c.name for c in cs] == ["cow_r05_s0", "cow_r05_s1"] and all(c.mesh == "cow" for c in cs)
    V, F = ac.load_mesh("pymeshlab:cow.obj")
    for c in cs:
        assert c.kind == "cut" and len(c.holes) == 1
        loop = c.holes[0]
        assert np.unique(loop).size == loop.size
        assert count_pinched_vertices(c.F_holed, c.V_holed.shape[0]) <= count_pinched_vertices(F, V.shape[0])
        # the removed faces and the kept ones are the whole mesh
        assert c.gt_F.shape[0] + c.F_holed.shape[0] == F.shape[0]
    # two pieces: the cow and a shifted copy; the cut takes faces from one only
    V2, F2 = np.vstack([V, V + [10.0 * (V[:, 0].max() - V[:, 0].min()), 0, 0]]), np.vstack([F, F + V.shape[0]])
    (c,), _ = ac.cut_cases("two_cows", (0.05,), 1, mesh=(V2, F2))
    assert c.F_holed.shape[0] + c.gt_F.shape[0] == F2.shape[0]
    assert face_components(c.F_holed, c.V_holed.shape[0])[0] == 2


def test_bench_optimizers_scan_column_from_a_closed_mesh():
    """``bench_optimizers.py --scan``: a mesh without holes gets a cut disc."""
    import bench_optimizers as bo

    case = bo.scan_case("pymeshlab:bone.ply")
    assert case.name == "bone" and case.removed and np.unique(case.loop).size == case.loop.size >= 3
    assert case.diag == pytest.approx(bo.NORMALIZED_DIAG)


def test_a_raw_scan_given_by_path_is_cleaned_by_the_pipeline_before_it_is_cut(tmp_path):
    """A mesh outside ``../shared/data`` need not be an oriented edge-manifold (pymeshfix's
    StanfordBunny has 132 non-manifold edges): the protocol cuts its cases from what the
    pipeline's cleanup stage makes of it, with every pinched vertex split for the peers,
    records that, and leaves the file as it was."""
    from stages.io import write_mesh

    UV, F = grid(12, 12)
    V = np.c_[UV, 0.05 * np.sin(UV[:, 0]) * np.cos(UV[:, 1])]
    # a third face on an interior edge (non-manifold), a face duplicated with the other
    # orientation, and a second sheet that touches the grid at its last corner only
    # (a pinched vertex)
    e, n = F[40], UV.shape[0]
    UV2, F2 = grid(8, 8)
    V = np.vstack([V, [[5.5, 5.5, 2.0]], np.c_[UV2 + 11.0, np.zeros(len(UV2))][1:]])
    F2 = np.where(F2 == 0, n - 1, F2 + n)  # its corner 0 is the grid's corner n - 1
    F = np.vstack([F, [[e[0], e[1], n]], F[7][::-1][None], F2])
    p = tmp_path / "raw_scan.ply"
    write_mesh(p, V, F)
    before = p.read_bytes()
    assert edge_face_counts(F)["non_manifold_edges"] > 0
    ac._MESH_CACHE.pop(str(p), None)
    V2, F2 = ac.load_mesh(str(p))
    ec = edge_face_counts(F2)
    assert ec["non_manifold_edges"] == 0 and ec["misoriented_edges"] == 0
    assert count_pinched_vertices(F2, V2.shape[0]) == 0
    rec = ac.CLEANED["raw_scan"]
    assert rec["before"]["non_manifold_edges"] > 0 and rec["cleanup"]["faces_removed"] > 0
    assert rec["pinched_split"] == 1
    assert p.read_bytes() == before


def test_bench_optimizers_scan_column_goes_on_to_the_next_hole_when_a_fill_fails(tmp_path, monkeypatch):
    """A ``--scan`` column whose largest hole DDE leaves open (a range image's occlusion
    shadow, say) is measured on its next hole; it used to end the run with a traceback."""
    import json
    import bench_optimizers as bo

    real = bo.bench_case

    def failing_largest(case, *a, **k):
        if case.how.startswith("largest natural hole"):
            raise bo.FillFailed(f"{case.name}: the fill failed: (simulated)")
        return real(case, *a, **k)

    monkeypatch.setattr(bo, "bench_case", failing_largest)
    assert bo.main(["--scan", str(DATA / "bunny_5k_holes.ply"), "--repeat", "1", "--out", str(tmp_path)]) == 0
    (col,) = json.loads((tmp_path / "optimizers.json").read_text())["cases"]
    assert col["how"].startswith("natural hole #2 by size")


def test_bench_optimizers_scan_column_skips_a_hole_closed_without_new_vertices(tmp_path, monkeypatch):
    """The two largest holes of CGAL's ``elephant-with-holes.off`` are closed by the
    min-dihedral patch after every DDE attempt fails: no new vertex, an empty system, and
    the column ended with "Cholesky factorization (cholespy) failed".  Such a hole is now
    passed over for the next one."""
    import json
    import bench_optimizers as bo

    real = bo.local_system

    def no_new_vertex_for_the_largest(case, *a, **k):
        sysm = real(case, *a, **k)
        if case.how.startswith("largest natural hole"):  # as the dihedral patch leaves it
            sysm.free[:] = False
        return sysm

    monkeypatch.setattr(bo, "local_system", no_new_vertex_for_the_largest)
    assert bo.main(["--scan", str(DATA / "bunny_5k_holes.ply"), "--repeat", "1", "--out", str(tmp_path)]) == 0
    (col,) = json.loads((tmp_path / "optimizers.json").read_text())["cases"]
    assert col["how"].startswith("natural hole #2 by size") and col["free_vertices"] > 0


def test_bench_optimizers_cut_keeps_the_scans_other_pieces():
    """``cut_geodesic_disc`` drops the kept islands the cut encloses, not the scan's other
    pieces: a range image in several pieces had every cut rejected ("the cut made 1 new
    loops (3 in all)") because all pieces but the largest were dropped with the islands."""
    import bench_optimizers as bo
    from dde.topology import boundary_loops

    UV, F = grid(21, 21)
    V = np.c_[UV, 0.02 * (UV ** 2).sum(1)]
    UV2, F2 = grid(5, 5)
    V2 = np.c_[UV2 + 40.0, np.zeros(len(UV2))]  # a second sheet, far away
    VV, FF = np.vstack([V, V2]), np.vstack([F, F2 + len(V)])
    seed = 10 * 21 + 10  # the centre of the big grid
    Vc, Fc, loop, info = bo.cut_geodesic_disc(VV, FF, 0.05, seed=seed)
    assert len(boundary_loops(Fc, Vc.shape[0])) == 3  # two outer borders and the hole
    assert np.isin(np.arange(len(V), len(VV)), info["kept_vertex_ids"]).all()  # the sheet is kept


def test_bench_accuracy_on_a_users_own_mesh_needs_no_shared_data(tmp_path, monkeypatch):
    """``bench_accuracy.py --meshes <file>`` in a clone without ``../shared/data``: it used
    to stop at once ("… is not available"), and with the data present it added blend
    cases of ``face_scan`` to the user's report.  Now it measures the file's own cases
    only, and refuses only when a mesh of ``../shared/data`` is asked for."""
    import json
    import bench_accuracy as ba

    monkeypatch.setattr(ac.bo, "SHARED", tmp_path / "no_shared_data")
    out = tmp_path / "out"
    assert ba.main(["--meshes", "pymeshlab:bone.ply", "-k", "1", "--radii", "0.05", "--methods", "dde",
                    "--out", str(out)]) == 0
    d = json.loads((out / "accuracy.json").read_text())
    assert {r["mesh"] for r in d["rows"]} == {"bone"} and d["fragment_rows"] == []
    assert all(r["method"] == "dde" for r in d["rows"]) and d["rows"][0]["valid"]
    text = (out / "accuracy.md").read_text()
    assert "## Fragments" not in text and "`cgal_c1`" not in text  # settings of the methods run only
    assert ba.main(["--meshes", "kitten", "--out", str(out)]) == 2  # a shared mesh: a clear refusal


def test_bench_optimizers_cut_of_a_scan_that_has_its_own_pinched_vertex():
    """pymeshlab's cow has one pinched vertex of its own (two parts touching at a
    vertex): ``cut_geodesic_disc`` rejected every disc of it ("the cut made a pinched
    vertex"), so ``--scan pymeshlab:cow.obj`` measured nothing.  Only a pinch the cut
    makes is refused."""
    import bench_optimizers as bo
    from dde.topology import pinched_vertices

    UV, F = grid(21, 21)
    V = np.c_[UV, 0.02 * (UV ** 2).sum(1)]
    UV2, F2 = grid(5, 5)
    n = len(V)
    V2 = np.c_[UV2 + V[n - 1, :2] + 1e-3, np.zeros(len(UV2))][1:]  # shares the grid's last corner
    F2 = np.where(F2 == 0, n - 1 - n, F2 - 1) + n
    VV, FF = np.vstack([V, V2]), np.vstack([F, F2])
    assert pinched_vertices(FF, len(VV)).tolist() == [n - 1]
    Vc, Fc, loop, info = bo.cut_geodesic_disc(VV, FF, 0.05, seed=10 * 21 + 10)
    assert info["kept_vertex_ids"][pinched_vertices(Fc, len(Vc))].tolist() == [n - 1]  # still there
    assert np.unique(loop).size == loop.size


def test_bench_optimizers_column_whose_chart_lscm_flips_uses_the_fills_fallback():
    """The per-hole chart of a disc cut near a tip of pymeshlab's cow wraps round it, and
    its LSCM flips 7 of its 93 triangles: the column ended with a traceback.  It is now
    measured as the pipeline fills that hole, from the fill's fallback parameterization,
    and its description says so."""
    import bench_optimizers as bo

    case = bo.scan_case("pymeshlab:cow.obj")
    rec = bo.bench_case(case, 1, "consistent")
    assert "so the hole's parameterization is the fill's fallback" in rec["how"]
    assert rec["methods"]["newton"]["converged"] and rec["free_vertices"] >= 1


def test_bench_accuracy_skips_an_unreadable_mesh_and_measures_the_others(tmp_path):
    """One bad file among the meshes ended the run with a traceback; it is now recorded
    as skipped, with its reason, and the others are measured."""
    import json
    import bench_accuracy as ba

    bad = tmp_path / "bad.ply"
    bad.write_text("garbage\n")
    out = tmp_path / "out"
    assert ba.main(["--meshes", str(bad), "pymeshlab:bone.ply", "-k", "1", "--radii", "0.05", "--methods", "dde",
                    "--out", str(out)]) == 0
    d = json.loads((out / "accuracy.json").read_text())
    assert {r["mesh"] for r in d["rows"]} == {"bone"}
    assert "no vertices could be read" in d["meta"]["skipped_meshes"]["bad"]
    assert "`bad` gave no case" in (out / "accuracy.md").read_text()
    assert ba.main(["--meshes", str(bad), "--methods", "dde", "--out", str(out)]) == 2  # nothing left to measure
