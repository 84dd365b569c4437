"""Tests of DDE smoothing, the low-pass filter that keeps the parameterization
(dde/smooth.py, stages/smooth.py).

Oracles: a plane and a sphere cap with noise along the normals are recovered (the RMS
distance to the clean surface drops at least 5x) with a conformal distortion, under the
kept parameterization, within 1.05 of the clean surface's; fixed vertices do not move at
all; a closed sphere (several patches) is smoothed without a seam; on the textured
bunny the texture coordinates are byte-identical and the texture stretch is below
Open3D's Taubin filter at equal noise reduction.
"""
from __future__ import annotations

import numpy as np
import pytest
import triangle

from dde.energy import AttachedEnergy, MESEnergy
from dde.geometry import vertex_normals
from dde.metrics import conformal_distortion
from dde.optimize import Convergence, minimize_mes
from dde.smooth import noise_region, signed_volume, texture_stretch
from conftest import compose, shared


def _disc(n=120, area=0.0008):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    P = np.c_[np.cos(t), np.sin(t)]
    T = triangle.triangulate({"vertices": P, "segments": np.c_[np.arange(n), (np.arange(n) + 1) % n]},
                             f"pqa{area}Q")
    return T["vertices"], T["triangles"].astype(np.int64)


def _mean_edge(V, F):
    return float(np.mean(np.linalg.norm(V[F] - V[F[:, [1, 2, 0]]], axis=2)))


def _noisy(Vc, F, sigma_edges=0.3, seed=0):
    h = _mean_edge(Vc, F)
    rng = np.random.default_rng(seed)
    return Vc + (sigma_edges * h) * rng.standard_normal(len(Vc))[:, None] * vertex_normals(Vc, F)


def _smooth_arrays(V, F, overrides=()):
    from stages.pipeline import repair_arrays
    cfg = compose(["input=x.ply", "smooth=region", "smooth.region=all", *overrides])
    cfg.chain = ["cleanup", "holes", "smooth", "metrics"]  # smoothing only (no fill)
    st, rep = repair_arrays(V, F, cfg)
    return st, rep


@pytest.mark.parametrize("surface", ["plane", "sphere_cap"])
def test_noise_is_removed_and_the_map_stays_conformal(surface):
    from dde.parameterize import lscm
    UV0, F = _disc()
    R = 1.5
    if surface == "plane":
        Vc = np.c_[UV0, 0.2 * UV0[:, 0]]
        dist = lambda X: np.abs(X[:, 2] - 0.2 * X[:, 0]) / np.sqrt(1.04)
    else:
        Vc = np.c_[UV0, np.sqrt(R ** 2 - (UV0 ** 2).sum(1)) - R]
        dist = lambda X: np.abs(np.linalg.norm(X - [0, 0, -R], axis=1) - R)
    Vn = _noisy(Vc, F)
    # pure noise on a smooth surface: a weak pull (strong smoothing); real scans use more
    st, rep = _smooth_arrays(Vn, F, ["smooth.attachment=0.01"])
    X = st.V
    assert X.shape == Vn.shape and np.array_equal(st.F, F)  # connectivity unchanged
    rms = lambda X: float(np.sqrt(np.mean(dist(X) ** 2)))
    assert rms(Vn) / rms(X) >= 5.0  # measured 7x
    UV = lscm(Vn, F)  # the kept parameterization: LSCM of the input
    assert conformal_distortion(X, UV, F).mean() <= 1.05 * conformal_distortion(Vc, UV, F).mean()
    s = rep["smoothing"]
    assert s["mes_energy"]["after"] < s["mes_energy"]["before"]
    assert s["collapsed_faces"] == 0  # (the volume of an open plane is not meaningful)


def test_vertices_outside_the_zone_do_not_move():
    UV0, F = _disc()
    Vc = np.c_[UV0, 0.2 * UV0[:, 0]]
    Vn = _noisy(Vc, F)
    st, rep = _smooth_arrays(Vn, F, ["smooth.region=sphere", "smooth.centre=[0.2,0.1,0.04]",
                                     "smooth.radius_rel_diag=0.15", "smooth.falloff_rings=2"])
    moved = np.any(st.V != Vn, axis=1)
    r = 0.15 * np.linalg.norm(np.ptp(Vn, axis=0))
    inside = np.linalg.norm(Vn - [0.2, 0.1, 0.04], axis=1) <= r
    assert moved[inside].mean() > 0.9
    from dde.smooth import ring_distance
    reach = ring_distance(F, len(Vn), inside, 2) >= 0  # the zone and its falloff
    assert not moved[~reach].any()
    assert np.array_equal(st.V[~reach], Vn[~reach])  # bit-identical
    assert rep["smoothing"]["moved_vertices"] == int(moved.sum())


def test_closed_surface_is_smoothed_in_patches_without_a_seam():
    import open3d as o3d
    m = o3d.geometry.TriangleMesh.create_icosahedron(radius=1.0).subdivide_loop(4)
    Vc = np.asarray(m.vertices)
    Vc = Vc / np.linalg.norm(Vc, axis=1, keepdims=True)
    F = np.asarray(m.triangles).astype(np.int64)
    Vn = _noisy(Vc, F, 0.25)
    st, rep = _smooth_arrays(Vn, F, ["smooth.atlas_chart_faces=1500", "smooth.attachment=0.1"])
    s = rep["smoothing"]
    assert s["charts"] >= 2 and s["seam_edges"] > 0 and s["parameterization"] == ["lscm"]
    err0 = np.abs(np.linalg.norm(Vn, axis=1) - 1)
    err = np.abs(np.linalg.norm(st.V, axis=1) - 1)
    assert np.sqrt(np.mean(err0 ** 2)) / np.sqrt(np.mean(err ** 2)) >= 4.0
    # no seam: the error is as low everywhere, in particular where the patches meet (the
    # worst tenth of the sphere by latitude bands is within 2x of the mean)
    band = np.digitize(Vc[:, 2], np.linspace(-1, 1, 11))
    per_band = np.array([np.sqrt(np.mean(err[band == b] ** 2)) for b in np.unique(band)])
    assert per_band.max() <= 2.0 * np.sqrt(np.mean(err ** 2))


def _sphere_noisy():
    import open3d as o3d
    m = o3d.geometry.TriangleMesh.create_icosahedron(radius=1.0).subdivide_loop(4)
    Vc = np.asarray(m.vertices)
    Vc = Vc / np.linalg.norm(Vc, axis=1, keepdims=True)
    F = np.asarray(m.triangles).astype(np.int64)
    return Vc, F, _noisy(Vc, F, 0.25)


def test_seam_independence_two_chart_layouts_give_the_same_surface():
    """The same zone smoothed with two atlases (charts of 800 and 3000 faces): the MES
    energy is continuous across seams, so the surfaces agree to 0.05 % of the diagonal
    (issue 7's bound; measured 0.038 % at most); patches solved in turn differ by 0.3 %."""
    Vc, F, Vn = _sphere_noisy()
    kw = ["smooth.attachment=0.1", "smooth.parameterization=lscm"]
    a, ra = _smooth_arrays(Vn, F, ["smooth.atlas_chart_faces=800"] + kw)
    b, rb = _smooth_arrays(Vn, F, ["smooth.atlas_chart_faces=3000"] + kw)
    assert ra["smoothing"]["charts"] != rb["smoothing"]["charts"]
    assert ra["smoothing"]["seam_edges"] > 0 and rb["smoothing"]["seam_edges"] > 0
    diag = np.linalg.norm(np.ptp(Vc, axis=0))
    assert np.abs(a.V - b.V).max() <= 5e-4 * diag
    assert np.sqrt(np.mean(np.sum((a.V - b.V) ** 2, axis=1))) <= 1e-4 * diag


def test_unfolded_parameterization_has_no_seams_to_depend_on():
    """``parameterization=unfold``: every edge's energy is taken on the isometric
    unfolding of its own two input triangles, so no atlas is built and the chart size
    cannot change the result (equal to round-off); it smooths as much as the charts."""
    Vc, F, Vn = _sphere_noisy()
    kw = ["smooth.attachment=0.1", "smooth.parameterization=unfold"]
    a, ra = _smooth_arrays(Vn, F, ["smooth.atlas_chart_faces=800"] + kw)
    b, _ = _smooth_arrays(Vn, F, ["smooth.atlas_chart_faces=3000"] + kw)
    s = ra["smoothing"]
    assert s["charts"] == 0 and s["parameterization"] == ["unfolded"]
    diag = np.linalg.norm(np.ptp(Vc, axis=0))
    assert np.abs(a.V - b.V).max() <= 1e-12 * diag
    err = lambda X: np.sqrt(np.mean((np.linalg.norm(X, axis=1) - 1) ** 2))
    assert err(Vn) / err(a.V) >= 4.0  # measured 4.21 (LSCM charts: 4.22)
    # the distortion is measured against the input's own triangles: 1 before smoothing
    assert s["conformal_distortion_input"]["mean"] == pytest.approx(1.0, abs=1e-6)
    assert s["conformal_distortion_output"]["mean"] < 1.2


def test_attachment_gradient_and_hessian_match_finite_differences():
    UV, F = _disc(60, 0.01)
    V = np.c_[UV, 0.1 * np.sin(3 * UV[:, 0])] + 0.01 * np.random.default_rng(1).standard_normal((len(UV), 3))
    free = np.ones(len(V), dtype=bool)
    w = np.random.default_rng(2).random(len(V))
    Xr = V + 0.05
    en = AttachedEnergy.attach(MESEnergy.build(UV, F, free=free), w, Xr)
    g = en.gradient(V)
    h = 1e-6
    for v in (3, 17, 40):
        for c in range(3):
            Xp, Xm = V.copy(), V.copy()
            Xp[v, c] += h
            Xm[v, c] -= h
            assert (en.value(Xp) - en.value(Xm)) / (2 * h) == pytest.approx(g[v, c], rel=1e-5, abs=1e-7)
    S = 1e-3 * np.random.default_rng(3).standard_normal(V.shape)
    assert en.decrease(V, S) == pytest.approx(en.value(V + S) - en.value(V), rel=1e-8)
    # Newton (with the attachment's diagonal) and SQP reach the same minimum
    kw = dict(convergence=Convergence(rel_decrease=0.0, rel_gradient=1e-9, max_iterations=300),
              dof="normal", attachment=(w, Xr), weighting="consistent")
    a = minimize_mes(V, UV, F, free, method="newton", warm_start_sqp_iterations=10, **kw)
    b = minimize_mes(V, UV, F, free, method="sqp", **kw)
    assert a.converged and b.converged
    assert a.energy_final == pytest.approx(b.energy_final, rel=1e-8)
    assert np.abs(a.X - b.X).max() < 1e-6


def test_noise_region_finds_the_noisy_zone():
    UV0, F = _disc()
    V = np.c_[UV0, np.zeros(len(UV0))]
    zone = np.linalg.norm(UV0 - [0.4, 0.0], axis=1) < 0.3
    rng = np.random.default_rng(5)
    V[zone, 2] += 0.3 * _mean_edge(V, F) * rng.standard_normal(int(zone.sum()))
    V[:, 2] += 1e-4 * _mean_edge(V, F) * rng.standard_normal(len(V))  # a tiny noise floor everywhere
    mask, sigma = noise_region(V, F, k_sigma=3.0)
    from dde.smooth import ring_distance
    near = ring_distance(F, len(V), zone, 2) >= 0  # a clean vertex next to noisy ones fits a noisy plane
    assert mask.sum() > 0.3 * zone.sum()
    assert np.mean(near[mask]) > 0.95 and np.mean(zone[mask]) > 0.5


def test_bad_index_file_is_a_clear_error(tmp_path):
    from dde.errors import InputError
    UV0, F = _disc(40, 0.01)
    V = np.c_[UV0, np.zeros(len(UV0))]
    f = tmp_path / "ids.txt"
    f.write_text("1 2 x")
    with pytest.raises(InputError, match="ids.txt"):
        _smooth_arrays(V, F, ["smooth.region=indices", f"smooth.indices_file={f}"])
    f.write_text(f"1 2 {len(V) + 5}")
    with pytest.raises(InputError, match="outside"):
        _smooth_arrays(V, F, ["smooth.region=indices", f"smooth.indices_file={f}"])


def test_indices_and_rings_regions(tmp_path):
    UV0, F = _disc(60, 0.004)
    Vn = _noisy(np.c_[UV0, np.zeros(len(UV0))], F)
    f = tmp_path / "ids.json"
    f.write_text("[10, 11, 12]")
    st, rep = _smooth_arrays(Vn, F, ["smooth.region=indices", f"smooth.indices_file={f}", "smooth.falloff_rings=0"])
    moved = np.nonzero(np.any(st.V != Vn, axis=1))[0]
    assert set(moved.tolist()) <= {10, 11, 12}
    st2, rep2 = _smooth_arrays(Vn, F, ["smooth.region=rings", "smooth.vertices=[10]", "smooth.rings=2",
                                       "smooth.falloff_rings=0"])
    from dde.smooth import ring_distance
    seed = np.zeros(len(Vn), dtype=bool)
    seed[10] = True
    near = ring_distance(F, len(Vn), seed, 2) >= 0
    assert not np.any(st2.V[~near] != Vn[~near])


def _bunny_zone(tmp_path, noise_edges=0.3):
    """The textured bunny with noise along the normals in a zone (its back), written as
    an OBJ with the original MTL and image; returns (path, clean V, noisy V, F, uv, zone)."""
    import shutil
    from stages.io import read_mesh_textured
    src = shared("bunny10k_textured/bunny10k_textured.obj")
    V, F, _, _, tex = read_mesh_textured(src)
    # weld the duplicated seam vertices so the noise is continuous, then write it back
    from stages.texture import Texture, write_textured_obj
    _, first, inv = np.unique(V, axis=0, return_index=True, return_inverse=True)
    Vw, Fw = V[first], inv.reshape(-1)[F]
    centre = Vw[np.argmax(Vw[:, 2])]  # the bunny's front
    zone = np.linalg.norm(Vw - centre, axis=1) < 0.15 * np.linalg.norm(np.ptp(Vw, axis=0))
    Vn = Vw.copy()
    h = _mean_edge(Vw, Fw)
    rng = np.random.default_rng(7)
    Vn[zone] += noise_edges * h * rng.standard_normal(int(zone.sum()))[:, None] * vertex_normals(Vw, Fw)[zone]
    out = tmp_path / "noisy.obj"
    write_textured_obj(out, Vn, Fw, Texture(uv=tex.uv, material=tex.material, materials=tex.materials, source=src))
    return out, Vw, Vn, Fw, tex.uv, zone


def test_textured_bunny_keeps_its_uvs_and_stretches_less_than_taubin(tmp_path):
    import open3d as o3d
    from stages.io import read_mesh_textured
    from stages.pipeline import run_pipeline
    path, Vc, Vn, F, uv, zone = _bunny_zone(tmp_path)
    sc = o3d.t.geometry.RaycastingScene()
    sc.add_triangles(o3d.core.Tensor(Vc.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    rms = lambda X: float(np.sqrt(np.mean(sc.compute_distance(
        o3d.core.Tensor(X[zone].astype(np.float32))).numpy() ** 2)))
    rep = run_pipeline(compose([f"input={path}", "save=obj", "holes.max_hole_edges=0", "smooth=region",
                                "smooth.region=sphere", f"smooth.centre={Vc[np.argmax(Vc[:, 2])].tolist()}",
                                "smooth.radius_rel_diag=0.15"]), tmp_path / "out")
    assert rep["status"] == "ok" and rep["output"]["texture"]["written"]
    V1, F1, _, _, tex1 = read_mesh_textured(tmp_path / "out" / "noisy_dde.obj")
    V0, F0, _, _, tex0 = read_mesh_textured(path)
    assert np.array_equal(F1, F0) and np.array_equal(tex1.uv, tex0.uv)  # the UVs are byte-identical
    # Open3D splits vertices at texture seams on reading: back to the welded numbering
    from scipy.spatial import cKDTree
    d, idx = cKDTree(Vn).query(V0)
    assert d.max() < 1e-6 * np.linalg.norm(np.ptp(Vn, axis=0))  # (Open3D reads OBJ as float32)
    X = np.zeros_like(Vn)
    X[idx] = V1
    r_dde = rms(X)
    assert r_dde < 0.6 * rms(Vn)
    s_dde = np.nanmean(texture_stretch(Vn, X, None, F[zone[F].any(1)], corner_uv=uv[zone[F].any(1)]))
    # Taubin on the same zone (the other vertices reset), iterated until it removes as much noise
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(Vn), o3d.utility.Vector3iVector(F.astype(np.int32)))
    for it in (1, 2, 3, 5, 8, 12, 20, 30, 50):
        T = np.asarray(m.filter_smooth_taubin(number_of_iterations=it).vertices)
        T = np.where(zone[:, None], T, Vn)
        if rms(T) <= r_dde:
            break
    assert rms(T) <= 1.05 * r_dde, "Taubin did not reach DDE's noise reduction in 50 iterations"
    s_taubin = np.nanmean(texture_stretch(Vn, T, None, F[zone[F].any(1)], corner_uv=uv[zone[F].any(1)]))
    assert s_dde < s_taubin
    assert abs(signed_volume(X, F) / signed_volume(Vn, F) - 1) < 0.01


def test_smoothing_does_not_push_a_sheet_through_another():
    """Oracle: the input has no crossing pair of faces, so neither may the output.  A plane
    with a spike (its centre vertex 0.8 below) and a small fixed vertical sheet standing in
    the spike's hollow, clear of the surface: smoothing lifts the centre to the plane,
    through the sheet (3 crossing pairs without the guard).  With ``guard_crossings`` the
    vertices of the faces that come to cross are pulled back toward the input, round
    after round, until none does.  (On ball-pivoting meshes of pymeshlab's chameleon.pts
    with noise, ``smooth=region`` made 21-22 crossing pairs; with the guard, none.)"""
    from conftest import grid
    from dde.geometry import crossing_pairs
    from dde.smooth import SmoothOptions, smooth_patch

    UV, F = grid(21, 21, 0.1, 0.1)
    UV = UV - 1.0
    centre = int(np.argmin((UV ** 2).sum(1)))
    V = np.c_[UV, np.zeros(len(UV))]
    V[centre, 2] = -0.8
    S, Fs = grid(2, 2, 1.0, 1.0)  # the sheet: x in [-0.01, 0.01], z in [-0.3, 0.05], fixed
    Vs = np.c_[-0.01 + 0.02 * S[:, 0], np.zeros(4), -0.3 + 0.35 * S[:, 1]]
    X0, F0 = np.vstack([V, Vs]), np.vstack([F, Fs + len(V)])
    UV0 = np.vstack([UV, S + 5.0])
    free = np.r_[~(np.abs(UV) > 0.95).any(1), np.zeros(4, dtype=bool)]
    w = np.where(free, 0.1, 0.0)
    assert crossing_pairs(X0, F0[:0], F0)[0].size == 0
    off = smooth_patch(X0, F0, UV0, free, w, SmoothOptions(attachment=0.0, guard_crossings=False))
    assert crossing_pairs(off.X, F0[:0], F0)[0].size == 3 and off.X[centre, 2] > -0.01
    on = smooth_patch(X0, F0, UV0, free, w, SmoothOptions(attachment=0.0))
    assert crossing_pairs(on.X, F0[:0], F0)[0].size == 0 and on.crossing_pairs == 0
    assert on.guard_rounds >= 1
    assert np.array_equal(on.X[~free], X0[~free])


def test_the_stage_guards_and_reports_crossings_with_faces_outside_the_zone(tmp_path):
    """The same spike, in the pipeline: the zone is the plane's inside vertices
    (``region=indices``), so the sheet (a separate piece of 18 faces) is no face of the
    zone; the guard tests the moved faces against the mesh's faces around the zone too.
    The report's ``self_intersections`` counts the pairs that involve a face smoothing
    moved (before, only the new faces of fills and extensions): 9 without the guard, 0
    with it."""
    import json

    from conftest import grid
    from stages.pipeline import repair_arrays

    UV, F = grid(21, 21, 0.1, 0.1)
    UV = UV - 1.0
    centre = int(np.argmin((UV ** 2).sum(1)))
    V = np.c_[UV, np.zeros(len(UV))]
    V[centre, 2] = -0.8
    S, Fs = grid(4, 4, 1 / 3, 1 / 3)
    Vs = np.c_[-0.01 + 0.02 * S[:, 0], np.zeros(16), -0.3 + 0.35 * S[:, 1]]
    ids = tmp_path / "zone.json"
    ids.write_text(json.dumps(np.flatnonzero(~(np.abs(UV) > 0.95).any(1)).tolist()))
    got = {}
    for guard in ("false", "true"):
        st, rep = repair_arrays(np.vstack([V, Vs]), np.vstack([F, Fs + len(V)]),
                                compose(["input=x", "smooth=region", "smooth.region=indices",
                                         f"smooth.indices_file={ids}", "smooth.attachment=0.001",
                                         f"smooth.guard_crossings={guard}"]))
        got[guard] = (rep["metrics"]["self_intersections"]["self_intersections"], rep["smoothing"], st.V[centre, 2])
    assert got["false"][0] == 9 and got["false"][2] > -0.05  # the centre came up through the sheet
    assert got["true"][0] == 0 and got["true"][1]["crossing_pairs"] == 0 and got["true"][1]["guard_rounds"] >= 1
