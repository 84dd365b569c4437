"""Surface blending (dde/blend.py, stages/blend.py): fragments joined across thin gaps."""
import json

import numpy as np
import pytest

from conftest import compose, cut, grid, run, shared


def wave(x, y):
    return 0.25 * np.sin(2.0 * x) * np.cos(1.5 * y)


def wave_normal_distance(X):
    """Distance of points to the surface z = wave(x, y), to first order (|dz| / |(∇f, -1)|)."""
    gx = 0.5 * np.cos(2.0 * X[:, 0]) * np.cos(1.5 * X[:, 1])
    gy = -0.375 * np.sin(2.0 * X[:, 0]) * np.sin(1.5 * X[:, 1])
    return np.abs(X[:, 2] - wave(X[:, 0], X[:, 1])) / np.sqrt(1.0 + gx**2 + gy**2)


def three_fragments(gap_rel=0.02, hole=False, n=61):
    """The analytic surface z = wave(x, y) over the unit square, cut into 3 fragments by two
    strips ``gap_rel`` of the diagonal wide (faces whose centroid is in a strip are
    removed); with ``hole``, a small disc hole inside the first fragment."""
    UV, F = grid(n, n, 1 / (n - 1), 1 / (n - 1))
    V = np.c_[UV, wave(UV[:, 0], UV[:, 1])]
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    w = gap_rel * diag
    c = V[F].mean(1)
    drop = (np.abs(c[:, 0] - 0.35) < w / 2) | ((np.abs(c[:, 1] - 0.5) < w / 2) & (c[:, 0] > 0.35))
    if hole:
        drop |= np.linalg.norm(c[:, :2] - [0.15, 0.5], axis=1) < 0.05
    Vk, Fk, _ = cut(V, F, ~drop)
    return Vk, Fk, diag


def _valid(st):
    from dde.topology import edge_face_counts, topology_summary
    ec = edge_face_counts(st.F)
    assert ec["non_manifold_edges"] == 0 and ec["misoriented_edges"] == 0
    return topology_summary(st.F, st.V.shape[0])


def test_three_fragments_of_an_analytic_surface_become_one_within_tolerance():
    from stages.pipeline import repair_arrays
    from dde.topology import face_components

    V, F, diag = three_fragments(hole=True)
    assert face_components(F, V.shape[0])[0] == 3
    st, rep = repair_arrays(V, F, compose(["input=x", "blend=auto"]))
    b = rep["blend"]
    assert b["components_before"] == 3 and b["components_after"] == 1
    rec = b["blends"][0]
    assert rec["blended"] and sorted(rec["components"]) == [0, 1, 2]
    assert rec["flipped_uv_triangles"] == 0
    assert rec["energy_final"] < rec["energy_initial"]
    topo = _valid(st)
    assert topo.components == 1 and topo.boundary_loops == 1  # the hole was filled in the same run
    assert rep["metrics"]["holes_filled"] == 1
    n_clean = st.clean_V.shape[0]
    assert np.array_equal(st.V[:n_clean], st.clean_V)  # no old vertex moved
    blended = st.V[n_clean:n_clean + b["new_vertices"]]
    assert blended.shape[0] > 50
    assert wave_normal_distance(blended).max() < 0.002 * diag
    # the gap is ~2% of the diagonal wide, as cut
    assert 0.015 * diag < rec["gap_width"]["median"] < 0.04 * diag


def test_fragments_farther_than_max_gap_stay_apart():
    from stages.pipeline import repair_arrays

    V, F, diag = three_fragments(gap_rel=0.05)
    st, rep = repair_arrays(V, F, compose(["input=x", "blend=auto", "blend.max_gap_rel_diag=0.02"]))
    assert rep["blend"]["blends"] == [] and rep["blend"]["components_after"] == 3
    assert st.V.shape[0] == st.clean_V.shape[0]


def test_fragment_groups_threshold():
    from dde.blend import fragment_groups
    from dde.topology import face_components

    UV, F = grid(11, 11, 0.1, 0.1)
    V = np.c_[UV, np.zeros(len(UV))]
    V2 = V + [1.25, 0, 0]  # a second square 0.25 to the right
    VV, FF = np.vstack([V, V2]), np.vstack([F, F + len(V)])
    _, lab = face_components(FF, len(VV))
    assert fragment_groups(VV, FF, lab, 0.24)[0] == []
    groups, close = fragment_groups(VV, FF, lab, 0.26)
    assert groups == [[0, 1]] and close[(0, 1)] == pytest.approx(0.25)


def test_fit_similarity_recovers_a_known_similarity():
    from dde.blend import Similarity, fit_similarity

    rng = np.random.default_rng(3)
    P = rng.normal(size=(40, 2))
    s = Similarity(1.7, 33.0, (0.4, -2.0))
    got = fit_similarity(P, s.apply(P), rng.uniform(0.1, 1.0, 40))
    assert got.scale == pytest.approx(1.7) and got.rotation_deg == pytest.approx(33.0)
    assert np.allclose(got.translation, (0.4, -2.0))


def test_lscm_matrix_vanishes_exactly_on_similarities():
    from dde.parameterize import lscm_matrix

    UV, F = grid(6, 5, 0.2, 0.3)
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    X = np.c_[UV, np.zeros(len(UV))] @ R.T  # the plane, rotated in 3D
    M = lscm_matrix(X, F, len(UV))
    sim = 2.5 * UV @ np.array([[0.6, 0.8], [-0.8, 0.6]]) + [1.0, 2.0]  # conformal, orientation kept
    assert np.linalg.norm(M @ np.r_[sim[:, 0], sim[:, 1]]) < 1e-10
    mirrored = UV * [1, -1]  # anti-conformal
    stretched = UV * [2.0, 1.0]  # not conformal
    for bad in (mirrored, stretched):
        assert np.linalg.norm(M @ np.r_[bad[:, 0], bad[:, 1]]) > 0.1


def test_a_reversed_fragment_is_flipped_to_agree():
    from dde.blend import BlendOptions, blend_group
    from dde.topology import edge_face_counts, face_components

    V, F, diag = three_fragments()
    _, lab = face_components(F, len(V))
    F = F.copy()
    F[lab == 1] = F[lab == 1][:, [0, 2, 1]]
    res = blend_group(V, F, lab, [0, 1, 2], options=BlendOptions(max_gap=0.03 * diag))
    assert np.array_equal(np.sort(res.flip_faces), np.nonzero(lab == 1)[0])
    F2 = F.copy()
    F2[res.flip_faces] = F2[res.flip_faces][:, [0, 2, 1]]
    allF = np.vstack([F2, res.faces])
    ec = edge_face_counts(allF)
    assert ec["non_manifold_edges"] == 0 and ec["misoriented_edges"] == 0
    assert face_components(allF, len(V) + len(res.points))[0] == 1


def test_manual_placement_reproduces_the_exported_one(tmp_path):
    from dde.errors import ConfigError, InputError
    from stages import blend, cleanup
    from stages.state import MeshState
    from pathlib import Path

    V, F, diag = three_fragments()

    def blended(overrides, out):
        cfg = compose(["input=x"] + overrides)
        st = cleanup.run(MeshState(path=Path("x"), V=V, F=F), cfg.cleanup)
        return blend.run(st, cfg, out_dir=out)

    a = blended(["blend=auto"], tmp_path)
    pf = tmp_path / "blend" / "placement_0.json"
    data = json.loads(pf.read_text())
    assert {f["component"] for f in data["fragments"]} == {0, 1, 2}
    kinds = {f["parameterization"] for f in data["fragments"]}
    assert kinds == {"lscm"}  # placed by similarities, so a manual run can reproduce them
    b = blended(["blend=manual", f"blend.placement_file={pf}"], tmp_path / "m")
    assert np.allclose(a.V, b.V, atol=1e-9 * diag) and np.array_equal(a.F, b.F)
    data["fragments"][0]["component"] = 7
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match="components \\[7\\]"):
        blended(["blend=manual", f"blend.placement_file={bad}"], tmp_path / "b")
    bad.write_text("{\"fragments\": [{\"component\": 0, \"scale\": -1}]}")
    with pytest.raises(InputError, match="bad.json"):
        blended(["blend=manual", f"blend.placement_file={bad}"], tmp_path / "b")


def face_scan_in_two(V, F, gap_rel=0.02):
    """The face scan cut into two fragments along a wavy curve across it (the benchmark's
    :func:`accuracy_cases.cut_strips`)."""
    import sys
    from conftest import ROOT
    sys.path.insert(0, str(ROOT / "scripts"))
    import accuracy_cases as ac
    _, V2, F2, kept = ac.cut_strips(V, F, gap_rel, pieces=2)
    return V2, F2, kept


def test_face_scan_cut_in_two_is_one_component_with_one_border_again():
    from stages.io import read_mesh
    from stages.pipeline import repair_arrays
    from dde.topology import face_components

    V, F, _, _ = read_mesh(shared("face_scan.off"))
    Vk, Fk, _ = face_scan_in_two(V, F)
    assert face_components(Fk, len(Vk))[0] == 2
    st, rep = repair_arrays(Vk, Fk, compose(["input=x", "blend=auto"]))
    assert rep["blend"]["blends"][0]["blended"]
    topo = _valid(st)
    assert topo.components == 1 and topo.boundary_loops == 1
    n_clean = st.clean_V.shape[0]
    assert np.array_equal(st.V[:n_clean], st.clean_V)


def test_rangemap_with_blend_auto_has_fewer_components(tmp_path):
    from stages.io import read_mesh
    from dde.topology import edge_face_counts, face_components

    rep = run(shared("rangemap_head_000.ply"), tmp_path, ["blend=auto"])
    assert rep["status"] == "ok"
    b = rep["blend"]
    assert b["components_after"] < b["components_before"]
    assert any(x["blended"] for x in b["blends"])
    assert rep["metrics"]["topology"]["edge_manifold"]
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0
    V, F, _, _ = read_mesh(rep["output"]["path"])
    ec = edge_face_counts(F)
    assert ec["non_manifold_edges"] == 0 and ec["misoriented_edges"] == 0
    assert face_components(F, len(V))[0] == b["components_after"]
    html = (tmp_path / "report.html").read_text()
    assert "Blend 0" in html
    assert (tmp_path / "blend" / "placement_0.json").exists()


def test_an_island_in_a_hole_is_joined_across_the_ring():
    """A fragment inside another's hole (an annular gap): the gap region is a ring with
    a hole marker, and the result is one disc with the outer border only."""
    from stages.pipeline import repair_arrays

    UV, F = grid(61, 61, 1 / 60, 1 / 60)
    z = lambda P: 0.3 * (P[:, 0] - 0.5) ** 2 - 0.2 * (P[:, 1] - 0.5) ** 2
    V = np.c_[UV, z(UV)]
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    c = V[F].mean(1)
    Vk, Fk, _ = cut(V, F, np.abs(np.linalg.norm(c[:, :2] - 0.5, axis=1) - 0.25) > 0.01 * diag)
    st, rep = repair_arrays(Vk, Fk, compose(["input=x", "blend=auto"]))
    rec = rep["blend"]["blends"][0]
    assert rec["blended"] and rec["gap_holes"] == 1
    topo = _valid(st)
    assert topo.components == 1 and topo.boundary_loops == 1
    n = st.clean_V.shape[0]
    X = st.V[n:n + rep["blend"]["new_vertices"]]
    assert np.abs(X[:, 2] - z(X)).max() < 0.002 * diag


def test_a_bust_whose_head_was_cut_off_is_joined_again():
    """A closed-off surface cut in two (the bust's head, and its body with the open base):
    the border tangents decide the fragments agree (their normals' sums are opposite);
    the body is mapped with the base outside, so the head goes into the cut's hole."""
    from stages.io import read_mesh
    from stages.pipeline import repair_arrays

    V, F, _, _ = read_mesh(shared("demosthenes_bust.obj"))
    c = V[F].mean(1)
    lo, ext = V.min(0), V.max(0) - V.min(0)
    diag = float(np.linalg.norm(ext))
    Vk, Fk, _ = cut(V, F, np.abs((c[:, 1] - lo[1]) / ext[1] - 0.6) > 0.01 * diag / ext[1])
    st, rep = repair_arrays(Vk, Fk, compose(["input=x", "blend=auto"]))
    rec = rep["blend"]["blends"][0]
    assert rec["blended"] and rec["flipped_fragments"] == [] and rec["flipped_uv_triangles"] == 0
    topo = _valid(st)
    assert topo.components == 1
    n = st.clean_V.shape[0]
    assert np.array_equal(st.V[:n], st.clean_V)


def test_blend_carries_colours_and_texture_and_is_deterministic():
    """Colours and texture coordinates reach the new vertices (harmonic from the rim);
    two runs give the same arrays bit for bit; the report has every figure of a blend."""
    from pathlib import Path
    from stages import blend, cleanup
    from stages.state import MeshState
    from stages.texture import Texture

    V, F, diag = three_fragments()
    col = np.c_[V[:, 0], V[:, 1], np.full(len(V), 0.5)]  # linear colours: harmonic reproduces them

    def once():
        cfg = compose(["input=x", "blend=auto"])
        st = MeshState(path=Path("x"), V=V, F=F, colors=col.copy())
        st = cleanup.run(st, cfg.cleanup)
        st.texture = Texture(uv=st.V[st.F][:, :, :2].copy(), material=np.zeros(len(st.F), np.int64),
                             materials=[], source=Path("x"))
        return blend.run(st, cfg, out_dir=None)
    a, b = once(), once()
    assert np.array_equal(a.V, b.V) and np.array_equal(a.F, b.F) and np.array_equal(a.colors, b.colors)
    n = a.clean_V.shape[0]
    assert a.colors.shape == (a.V.shape[0], 3) and a.texture.uv.shape == (a.F.shape[0], 3, 2)
    # the new vertices' colours follow their (x, y) to within the gap's curvature of the map
    assert np.abs(a.colors[n:, :2] - a.V[n:, :2]).max() < 0.02
    new = a.new_faces
    assert new.sum() == len(a.F) - len(a.clean_F)
    assert np.abs(a.texture.uv[new] - a.V[a.F[new]][:, :, :2]).max() < 0.02
    rec = a.report["blend"]["blends"][0]
    for k in ("components", "gap_width", "new_vertices", "new_faces", "energy_initial", "energy_final",
              "conformal_distortion_new_faces", "conformal_distortion_fragments", "flipped_uv_triangles",
              "placements", "optimizer"):
        assert k in rec
    assert 1.0 <= rec["conformal_distortion_new_faces"]["mean"] < 1.5


def test_a_single_view_range_scan_in_fragments_loses_some(tmp_path):
    """A one-view virtual range scan of the bunny (depth jumps split it into 4 parts):
    blend=auto joins what it can, the rest is reported with its reason, the output valid."""
    import sys
    from conftest import ROOT
    sys.path.insert(0, str(ROOT / "scripts"))
    import virtual_scan as vs
    from stages.io import write_mesh

    V, F = vs.load_complete(shared("bunny_zipper.ply"))
    _, (Vs, Fs) = vs.range_scan(V, F, 1, width=200)
    p = write_mesh(tmp_path / "scan.ply", Vs, Fs)
    rep = run(p, tmp_path / "out", ["blend=auto"])
    b = rep["blend"]
    assert rep["status"] == "ok" and b["components_after"] < b["components_before"]
    assert all(x["blended"] or x.get("reason") for x in b["blends"])
    t = rep["metrics"]["topology"]
    assert t["edge_manifold"] and t["components"] == b["components_after"]
    assert rep["metrics"]["self_intersections"]["self_intersections"] == 0


def test_blend_time_budget_stops_before_the_next_group():
    """``blend.time_budget_s``: no group is started after the stage's budget (0 s: none),
    and the report says which groups were left and why; the mesh is left as it was."""
    from stages.pipeline import repair_arrays
    from dde.topology import face_components

    V, F, _ = three_fragments()
    st, rep = repair_arrays(V, F, compose(["input=x", "blend=auto", "blend.time_budget_s=0"]))
    b = rep["blend"]
    assert b["time_budget_used_up"] and b["blends"] == []
    assert b["not_attempted"] and "time budget" in b["not_attempted_reason"]
    assert b["components_after"] == b["components_before"] == 3
    assert face_components(st.F, st.V.shape[0])[0] == 3
    assert rep["resources"]["time_budget_s"]["blend"] == 0
