"""The whole stage chain on real scans."""
import json

import numpy as np
import pytest

from conftest import compose, run, shared
from dde.topology import boundary_loops, is_edge_manifold
from stages.io import read_mesh


def _check_old_vertices_kept(inp, out_mesh):
    V0, F0, _, _ = read_mesh(inp)
    V1, F1, _, _ = read_mesh(out_mesh)
    used = np.unique(F0)
    return V0[used], V1


def test_demo_scan_all_five_holes_filled(demo_scan, tmp_path):
    rep = run(demo_scan, tmp_path)
    assert rep["status"] == "ok"
    assert [h["filled"] for h in rep["holes"]] == [True] * 5
    assert rep["output"]["boundary_loops"] == 0 and rep["output"]["edge_manifold"] is True
    V, F, _, _ = read_mesh(rep["output"]["path"])
    assert is_edge_manifold(F) and boundary_loops(F, len(V)) == []
    old, new = _check_old_vertices_kept(demo_scan, rep["output"]["path"])
    assert np.array_equal(new[: len(old)], old)  # old vertices keep their exact position
    on_disk = json.loads((tmp_path / "report.json").read_text())
    for key in ("input", "output", "cleanup", "holes", "metrics", "stages", "versions", "config"):
        assert key in on_disk
    h = on_disk["holes"][0]
    assert {"id", "boundary_edges", "perimeter", "filled", "chart", "new_vertices", "new_faces"} <= set(h)
    assert {"method", "iterations", "energy_initial", "energy_final", "seconds"} <= set(h["optimizer"])
    m = on_disk["metrics"]
    assert m["mes_energy"]["after"] < m["mes_energy"]["before"]
    assert 1.0 <= m["conformal_distortion"]["mean"] < 2.0
    assert [s["name"] for s in on_disk["stages"]] == ["load", "cleanup", "blend", "holes", "charts", "dde", "merge",
                                                       "extrapolate", "smooth", "metrics", "save"]


def test_two_runs_give_byte_identical_meshes(demo_scan, tmp_path):
    a = run(demo_scan, tmp_path / "a")
    b = run(demo_scan, tmp_path / "b")
    pa, pb = a["output"]["path"], b["output"]["path"]
    assert open(pa, "rb").read() == open(pb, "rb").read()
    assert a["output"]["sha256"] == b["output"]["sha256"]


def test_input_file_is_not_modified(demo_scan, tmp_path):
    before = demo_scan.read_bytes()
    run(demo_scan, tmp_path)
    assert demo_scan.read_bytes() == before
    assert not list(tmp_path.glob(".*.ply"))  # no temporary file left behind


def test_a_hole_pinched_into_an_inside_out_lobe_is_filled_watertight(tmp_path):
    """data/bunny_pinched_hole.ply, a piece of pymeshfix's StanfordBunny.ply: after cleanup
    (non-manifold faces removed) its 8-edge hole passes through one vertex twice, and in the
    chart's LSCM its 3-edge lobe turns the other way.  It used to fail the hole outright (a
    TopologyError from the inside-out lobe's faces); the lobe is now refused in that
    parameterization and the next one fills it."""
    from conftest import DATA

    inp = DATA / "bunny_pinched_hole.ply"
    rep = run(inp, tmp_path)
    (hole,) = [h for h in rep["holes"]]
    assert hole["boundary_edges"] == 8 and hole["filled"] is True, hole.get("reason")
    assert hole["parameterization"] != "lscm"
    out = rep["output"]
    assert out["boundary_loops"] == 1 and out["edge_manifold"] is True  # the crop's own border stays open
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0
    old, new = _check_old_vertices_kept(inp, out["path"])
    assert np.array_equal(new[: len(old)], old)


def test_global_chart_strategy_on_scan_with_border(tmp_path):
    rep = run(shared("scan_patch_many_holes.ply"), tmp_path, ["charts=global"])
    assert rep["status"] == "ok"
    assert any(c["strategy"] == "global" for c in rep["charts"])


def test_auto_charts_are_per_hole_unless_global_max_faces_allows_the_component(tmp_path):
    # the default: every hole in its own ring chart of ring_width_edges (3) face rings
    rep = run(shared("scan_patch_many_holes.ply"), tmp_path / "a", ["report_html=false"])
    assert rep["charts"] and {c["strategy"] for c in rep["charts"]} == {"per_hole"}
    assert rep["charts"][0]["ring_width_edges"] == 3
    # a disc-with-holes component up to global_max_faces faces gets one global chart
    rep = run(shared("scan_patch_many_holes.ply"), tmp_path / "b",
              ["report_html=false", "charts.global_max_faces=1000000"])
    assert rep["charts"][0]["strategy"] == "global" and rep["charts"][0]["ring_width_edges"] is None


def test_scan_patch_interior_holes_filled_outer_border_left_open(tmp_path):
    rep = run(shared("scan_patch_many_holes.ply"), tmp_path)
    loops = rep["loops"]
    border = [L for L in loops if L["kind"] == "border"]
    assert len(border) == 1 and border[0]["edges"] == 228
    holes = rep["holes"]
    assert len(holes) == 31
    filled = sum(h["filled"] for h in holes)
    assert filled >= 30, [(h["id"], h.get("reason")) for h in holes if not h["filled"]]
    assert rep["output"]["edge_manifold"] is True
    # the border stays: the output still has the 228-edge loop, plus the unfilled holes
    V, F, _, _ = read_mesh(rep["output"]["path"])
    out_loops = boundary_loops(F, len(V))
    assert out_loops[0].vertices.size == 228
    assert len(out_loops) == 1 + len(holes) - filled


def test_bunny_zipper_res2_is_cleaned_then_its_bunny_holes_filled(tmp_path):
    """res2 has 150 non-manifold edges and 87 duplicated faces.  Its five bunny holes
    are found by matching them with the holes of the full-resolution bunny_zipper."""
    rep = run(shared("bunny_zipper_res2.ply"), tmp_path)
    assert rep["status"] == "ok"
    c = rep["cleanup"]["counts"]
    assert c["non_manifold_edges"]["faces_removed"] > 0
    assert c["duplicated_triangles"]["faces_removed"] + c["duplicated_triangles_any_orientation"]["faces_removed"] == 87
    assert rep["output"]["edge_manifold"] is True
    Vz, Fz, _, _ = read_mesh(shared("bunny_zipper.ply"))
    centres_z = [Vz[L.vertices].mean(0) for L in boundary_loops(Fz, len(Vz))]
    assert len(centres_z) == 5
    diag = rep["input"]["bbox_diagonal"]
    holes = {h["id"]: h for h in rep["holes"]}
    # loop centres of the cleaned res2 mesh, from the output's old vertices
    from stages import cleanup, holes as holes_stage, load
    from conftest import compose
    cfg = compose(["input=x"])
    st = holes_stage.run(cleanup.run(load.run(None, None, path=rep["input"]["path"]), cfg.cleanup), cfg.holes)
    centres = np.array([st.V[L.vertices].mean(0) for L in st.loops])
    for cz in centres_z:
        i = int(np.argmin(np.linalg.norm(centres - cz, axis=1)))
        assert np.linalg.norm(centres[i] - cz) < 0.01 * diag
        assert holes[i]["filled"], holes[i]


def test_bunny_zipper_full_resolution(tmp_path):
    rep = run(shared("bunny_zipper.ply"), tmp_path)
    assert sum(h["filled"] for h in rep["holes"]) == 5
    assert rep["output"]["boundary_loops"] == 0


@pytest.mark.parametrize("name", ["drill_vrip.ply", "face_scan.off", "demosthenes_bust.obj",
                                  "kitten_genus1.off", "bunny10k_textured/bunny10k_textured.obj",
                                  "rangemap_head_000.ply", "bunny_zipper_res4.ply"])
def test_other_real_scans_end_with_a_valid_mesh(name, tmp_path):
    rep = run(shared(name), tmp_path)
    assert rep["status"] == "ok"
    assert rep["output"]["edge_manifold"] is True
    for h in rep["holes"]:
        assert h["filled"] or h["reason"]
    # no fill passes through the scan (fill.reject_crossings; the textured bunny's had 2 pairs)
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0


def test_step6_raises_the_minimum_angle_without_moving_the_surface(tmp_path):
    """Paper step 6 on the real holes of bunny_zipper: the new triangles' minimum angle
    goes up (measured 5.7° -> 6.6°) and the surface stays where it was.  Inner fairness
    (§2.4, which runs after step 6 and smooths the same triangles) is off in both runs,
    so that the change is step 6's; the next test is §2.4's."""
    import sys

    from conftest import ROOT
    from dde.metrics import triangle_min_angles
    sys.path.insert(0, str(ROOT / "scripts"))
    from bench_mesh_independence import hausdorff

    path = shared("bunny_zipper.ply")
    out = {}
    for r in (0, 4):
        rep = run(path, tmp_path / str(r), [f"fill.skinny_max_rounds={r}", "fill.inner_fairness=false"])
        V, F, _, _ = read_mesh(rep["output"]["path"])
        m0 = rep["cleanup"]["faces"]
        out[r] = (V, F[m0:], triangle_min_angles(V, F[m0:]), rep["input"]["bbox_diagonal"])
    (V0, F0, a0, diag), (V1, F1, a1, _) = out[0], out[4]
    assert F1.shape[0] > F0.shape[0]  # step 6 inserted vertices
    assert a1.min() > a0.min() and np.percentile(a1, 5) >= np.percentile(a0, 5)
    h = hausdorff(V0, F0, V1, F1, samples=4)
    assert h["hausdorff"] < 2e-3 * diag  # measured 0.11 %: the level of the mesh dependence


def test_inner_fairness_raises_the_angles_without_moving_the_surface(tmp_path):
    """§2.4 in the pipeline (on by default), on the real holes of bunny_zipper: the new
    triangles' angles go up and the surface stays where it was, within the level of the
    mesh dependence (the shape is re-minimized on the smoothed triangulation)."""
    import sys

    from conftest import ROOT
    from dde.metrics import triangle_min_angles
    sys.path.insert(0, str(ROOT / "scripts"))
    from bench_mesh_independence import hausdorff

    path = shared("bunny_zipper.ply")
    out = {}
    for on in (False, True):
        rep = run(path, tmp_path / str(on), [f"fill.inner_fairness={str(on).lower()}"])
        assert sum(h["filled"] for h in rep["holes"]) == 5
        V, F, _, _ = read_mesh(rep["output"]["path"])
        m0 = rep["cleanup"]["faces"]
        out[on] = (V, F[m0:], triangle_min_angles(V, F[m0:]), rep["input"]["bbox_diagonal"])
    (V0, F0, a0, diag), (V1, F1, a1, _) = out[False], out[True]
    assert F1.shape == F0.shape  # the same triangulation, smoothed
    # the distribution of the minimum angles: measured p1 19.5° -> 26.5°, p5 27.6° -> 33.5°,
    # median 43.6° -> 48.0°; the smallest, 6.6° either way, is a triangle on the outline,
    # whose old vertices are locked in parameter space
    for q, gain in ((1, 3.0), (5, 3.0), (50, 2.0)):
        assert np.percentile(a1, q) > np.percentile(a0, q) + gain, q
    assert a1.min() > a0.min() - 1.0
    h = hausdorff(V0, F0, V1, F1, samples=4)
    assert h["hausdorff"] < 2e-3 * diag


def test_virtual_scan_holes_are_filled_or_refused_as_folds(tmp_path):
    """A 3-view virtual scan of the kitten (self-occlusion holes, the paper's Figure 1
    situation): rings around its two large holes overlap in LSCM; the Tutte-patch LSCM
    fallback fills one of them without a fold, and in the other (a horseshoe around the
    kitten's handle) every flattening's minimized surface folds (adjacent normals up to
    180° apart), until the first patch is the outline's min-dihedral triangulation in 3D
    (``dihedral_lscm``).  All eight are filled, with no fold and no self-intersection; with
    the guard off (``fill.max_fold_deg=null``) and the harmonic start
    (``fill.initial_guess=harmonic``, C⁰ at the rim) the first folded fill is kept instead
    (from the default biharmonic start no attempt folds there: 0 folded edges either way)."""
    import sys

    from conftest import ROOT
    from dde.fill import folded_edges
    sys.path.insert(0, str(ROOT / "scripts"))
    shared("kitten_genus1.off")
    import accuracy_cases as ac
    from bench_accuracy import dde_fill

    (case,) = ac.make_cases([], virtual=["kitten"])
    n0, m0 = len(case.V_holed), len(case.F_holed)
    V, F, new, _, err = dde_fill(case.V_holed, case.F_holed, case.holes)
    assert err is None, err
    assert is_edge_manifold(F) and boundary_loops(F, len(V)) == []
    assert np.array_equal(V[:n0], case.V_holed) and folded_edges(V, F, m0) == 0
    from stages.metrics import self_intersections
    assert self_intersections(V, F, np.arange(len(F)) >= m0)["self_intersections"] == 0
    V, F, new, _, err = dde_fill(case.V_holed, case.F_holed, case.holes,
                                 ["fill.max_fold_deg=null", "fill.initial_guess=harmonic"])
    assert err is None, err
    assert is_edge_manifold(F) and boundary_loops(F, len(V)) == []
    assert np.array_equal(V[:n0], case.V_holed) and folded_edges(V, F, m0) > 0


def test_self_intersections_of_new_faces_are_counted():
    from stages.metrics import self_intersections

    # an old square (two triangles) and a new triangle that pierces it
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0.5, 0.5, -0.5], [0.6, 0.5, 0.5], [0.4, 0.6, 0.5]], float)
    F = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    new = np.array([False, False, True])
    r = self_intersections(V, F, new)
    assert r["self_intersections"] >= 1 and r["self_intersecting_new_faces"] == 1
    assert self_intersections(V, F[:2], np.zeros(2, bool))["self_intersections"] == 0


def test_vertex_faces_is_built_once_per_face_array():
    """MeshState.vertex_faces: the vertex-face incidence of the current faces, the same
    object while F is the same array, rebuilt when the faces are replaced."""
    from pathlib import Path
    from dde.topology import vertex_face_incidence
    from stages.state import MeshState
    from conftest import grid
    UV, F = grid(5, 4)
    st = MeshState(path=Path("x"), V=np.c_[UV, np.zeros(len(UV))], F=F)
    VF = st.vertex_faces()
    assert (VF != vertex_face_incidence(F, len(UV))).nnz == 0
    assert st.vertex_faces() is VF
    st.F = F[:-2].copy()
    VF2 = st.vertex_faces()
    assert VF2 is not VF and VF2.shape == (len(UV), len(F) - 2)
    assert (VF2 != vertex_face_incidence(st.F, len(UV))).nnz == 0


def test_merge_drops_a_fill_that_would_break_the_manifold_and_keeps_the_others(demo_scan):
    """The last line of defence: a fill whose faces would make a non-manifold edge (here one
    of the demo's five fills with every face doubled) is dropped at merge, its hole left
    open with the reason; the other holes stay filled and the mesh edge-manifold."""
    import dataclasses

    from conftest import compose
    from stages import merge
    from stages.io import read_mesh as rm
    from stages.pipeline import STAGES
    from stages.state import MeshState

    V, F, _, _ = rm(demo_scan)
    cfg = compose([f"input={demo_scan}"])
    state = MeshState(path=demo_scan, V=V, F=F)
    for s in ["cleanup", "blend", "holes", "charts", "dde"]:
        state = STAGES[s](state, cfg, {"input": str(demo_scan), "out_dir": None})
    assert len(state.fills) == 5
    chart, hid, fill = state.fills[2]
    state.fills[2] = (chart, hid, dataclasses.replace(fill, faces=np.vstack([fill.faces, fill.faces])))
    state = merge.run(state, None)
    assert is_edge_manifold(state.F)
    assert [L.filled for L in state.loops if L.kind == "hole"].count(True) == 4
    assert not state.loops[hid].filled and "dropped at merge" in state.loops[hid].reason
    assert len(boundary_loops(state.F, len(state.V))) == 1  # that hole alone


def _loops_after_cleanup(path):
    from stages import cleanup, holes as holes_stage, load

    cfg = compose(["input=x"])
    return holes_stage.run(cleanup.run(load.run(None, None, path=path), cfg.cleanup), cfg.holes).loops


def test_open_ends_of_a_tube_are_borders_and_the_holes_in_its_wall_are_not():
    """An open cylinder (48 x 24 quads, radius 1, height 4) with a 4-face hole in its wall:
    at both ends the faces are parallel to the loop's normal (alignment 0) and their
    normals point all around it (coherence 0); around the wall's hole the faces face one
    way."""
    from stages.pipeline import repair_arrays

    n, m = 48, 25
    th, zz = np.meshgrid(2 * np.pi * np.arange(n) / n, np.linspace(0.0, 4.0, m), indexing="ij")
    V = np.c_[np.cos(th.ravel()), np.sin(th.ravel()), zz.ravel()]
    i, j = np.meshgrid(np.arange(n), np.arange(m - 1), indexing="ij")
    a, b = (i * m + j).ravel(), (((i + 1) % n) * m + j).ravel()
    F = np.r_[np.c_[a, b, b + 1], np.c_[a, b + 1, a + 1]]
    hole = np.isin(np.arange(F.shape[0]) % (n * (m - 1)), [12 * (m - 1) + 11, 12 * (m - 1) + 12])
    st, rep = repair_arrays(V, F[~hole], compose(["input=x"]))
    ends = [L for L in rep["loops"] if L["edges"] == n]
    assert len(ends) == 2 and all(L["kind"] == "border" and "open end of a tube" in L["reason"] for L in ends)
    (h,) = rep["holes"]
    assert h["boundary_edges"] == 6 and h["filled"]


def test_a_steep_hole_that_faces_one_way_is_filled_not_taken_for_a_tube_end():
    """Real scans.  drill_vrip's two open ends stay borders (alignment 0.26 and 0.07,
    coherence 0.15 and 0.03).  A 227-edge occlusion hole in the face of pymeshlab's
    rangemaps/face000.ply (alignment 0.28: the cheek and nose are steep to its loop's
    plane, coherence 0.72) and a 3-edge hole of bunny_zipper_res2 (0.39, 0.65) were
    taken for tube ends by the alignment alone and left open."""
    import pymeshlab
    from pathlib import Path

    drill = _loops_after_cleanup(shared("drill_vrip.ply"))
    ends = [L for L in drill if L.edges in (28, 22)]
    assert len(ends) == 2 and all(L.kind == "border" and "coherence" in L.reason for L in ends)
    assert not any("tube" in L.reason for L in _loops_after_cleanup(shared("bunny_zipper_res2.ply")))
    p = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "rangemaps" / "face000.ply"
    if not p.exists():
        pytest.skip(f"{p} is not in this pymeshlab wheel")
    face = [L for L in _loops_after_cleanup(p) if L.edges == 227]
    assert len(face) == 1 and face[0].kind == "hole"


def test_a_ball_pivoting_reconstruction_of_a_real_point_scan_is_repaired():
    """pymeshlab's chameleon.pts (4,594 scanned points with normals) meshed by Open3D's ball
    pivoting at 1.5, 3 and 6 mean point spacings, as Open3D's tutorial does: 41 loops and
    20 pinched vertices, a raw mesh as users make them.  Measured 37
    of its 38 holes filled (33 of 34 when tube ends were told by alignment alone), an
    edge-manifold output without self-intersections."""
    import sys

    from conftest import ROOT
    from stages.pipeline import repair_arrays
    sys.path.insert(0, str(ROOT / "scripts"))
    import stress_reconstructions as sr  # the meshes of scripts/stress_reconstructions.py

    if not (sr._samples() / "chameleon.pts").exists():
        pytest.skip("chameleon.pts is not in this pymeshlab wheel")
    mesh = sr.ball_pivoting(sr.point_scan(), (1.5, 3, 6))
    st, rep = repair_arrays(np.asarray(mesh.vertices), np.asarray(mesh.triangles), compose(["input=x"]))
    met = rep["metrics"]
    assert met["holes_to_fill"] >= 36 and met["holes_filled"] >= met["holes_to_fill"] - 1, met
    assert met["topology"]["edge_manifold"] is True
    assert met["self_intersections"]["self_intersections"] == 0


def test_a_first_patch_that_does_not_join_its_ring_goes_on_to_the_next_fallback():
    """Open3D's ball pivoting of pymeshlab's chameleon.pts at 3 point spacings, every loop a
    hole: for a 7-edge hole the first patch of the Tutte fallback made an edge twice with
    its ring (through a pinched vertex's copies); the TopologyError of that ring's LSCM
    ended the hole's whole fallback chain and left it open.  It is now a refusal of that
    parameterization like the others, and all 32 holes are filled."""
    import sys

    from conftest import ROOT
    from stages.pipeline import repair_arrays
    sys.path.insert(0, str(ROOT / "scripts"))
    import stress_reconstructions as sr

    if not (sr._samples() / "chameleon.pts").exists():
        pytest.skip("chameleon.pts is not in this pymeshlab wheel")
    mesh = sr.ball_pivoting(sr.point_scan(), (3,))
    st, rep = repair_arrays(np.asarray(mesh.vertices), np.asarray(mesh.triangles),
                            compose(["input=x", "holes.fill_all=true"]))
    assert not any("TopologyError" in (h.get("reason") or "") for h in rep["holes"])
    met = rep["metrics"]
    assert met["holes_filled"] == met["holes_to_fill"] == 32, met
    assert met["topology"]["edge_manifold"] is True
    assert met["self_intersections"]["self_intersections"] == 0


def _uv_sphere(centre, r=1.0, n=12):
    """A closed UV sphere ``(V, F)``, outward, its south pole at ``centre - (0, 0, r)``."""
    th, ph = np.meshgrid(np.linspace(0, np.pi, n + 1)[1:-1], np.linspace(0, 2 * np.pi, 2 * n, endpoint=False),
                         indexing="ij")
    ring = np.c_[np.sin(th).ravel() * np.cos(ph).ravel(), np.sin(th).ravel() * np.sin(ph).ravel(), np.cos(th).ravel()]
    V = np.vstack([[0, 0, 1], ring, [0, 0, -1]]) * r + centre
    m, k = 2 * n, n - 1
    F = []
    for j in range(m):  # caps and bands, a few hundred faces (a test fixture, not a hot path)
        j1 = (j + 1) % m
        F.append([0, 1 + j, 1 + j1])
        F.append([1 + (k - 1) * m + j, 1 + k * m, 1 + (k - 1) * m + j1])
        for i in range(k - 1):
            a, b = 1 + i * m + j, 1 + i * m + j1
            F += [[a, a + m, b], [b, a + m, b + m]]
    return V, np.array(F)


def test_cleanup_keeps_two_closed_surfaces_that_touch_at_a_point_closed(tmp_path):
    """Two closed spheres touching at one point, each with its own vertex there (a thin
    part of a closed model: CGAL's diplodocus.off has four such vertices).  Open3D's
    duplicate merge joined them, the pinch made non-manifold edges, the next step dropped
    their faces, and a watertight input came out with holes no closure could fill.  They
    are now kept apart, while the duplicated seam of a sheet exported in two halves is
    still stitched."""
    from dde.topology import edge_face_counts
    from stages import cleanup
    from stages.state import MeshState

    V1, F1 = _uv_sphere(np.zeros(3))
    V2, F2 = _uv_sphere(np.array([0.0, 0.0, -2.0]))  # its north pole on the first's south pole
    V, F = np.vstack([V1, V2]), np.vstack([F1, F2 + len(V1)])
    assert np.array_equal(V1[-1], V2[0]) and edge_face_counts(F)["boundary_edges"] == 0
    cfg = compose(["input=x"]).cleanup
    st = cleanup.run(MeshState(path=tmp_path / "two.ply", V=V, F=F), cfg)
    np.testing.assert_array_equal(st.V, V)
    np.testing.assert_array_equal(st.F, F)
    assert st.report["cleanup"]["counts"]["duplicated_vertices"]["interior_kept_apart"] == 2
    assert boundary_loops(st.F, len(st.V)) == []
    # a sheet in two halves, the seam's vertices written twice: merged
    x, y = np.meshgrid(np.arange(5.0), np.arange(4.0))
    G = np.c_[x.ravel(), y.ravel(), np.zeros(20)]
    a = (np.arange(3)[:, None] * 5 + np.arange(4)[None]).ravel()
    Q = np.c_[a, a + 1, a + 6, a, a + 6, a + 5].reshape(-1, 3)
    left = Q[np.all(G[Q][:, :, 0] <= 2, axis=1)]
    right = Q[~np.all(G[Q][:, :, 0] <= 2, axis=1)]
    Vs = np.vstack([G, G])
    Fs = np.vstack([left, right + 20])
    st = cleanup.run(MeshState(path=tmp_path / "sheet.ply", V=Vs, F=Fs), cfg)
    assert len(st.V) == 20 and len(boundary_loops(st.F, len(st.V))) == 1
    assert st.report["cleanup"]["counts"]["duplicated_vertices"]["interior_kept_apart"] == 0
