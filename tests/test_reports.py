"""Tests of the reproducible reports (stages/metrics.py, stages/provenance.py,
stages/report_html.py, scripts/reproduce.py, scripts/aggregate.py) and of the Python
API for Open3D pipelines (stages/api.py)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from dde.metrics import aspect_ratios, conformal_distortion, dihedral_angles, willmore_energy
from conftest import DATA, ROOT, compose

DEMO = DATA / "bunny_5k_holes.ply"


def test_curvature_energy_of_a_sphere_and_a_cylinder():
    import open3d as o3d
    m = o3d.geometry.TriangleMesh.create_icosahedron(radius=1.0).subdivide_loop(4)
    V = np.asarray(m.vertices)
    V = 3.0 * V / np.linalg.norm(V, axis=1, keepdims=True)
    assert willmore_energy(V, np.asarray(m.triangles)) == pytest.approx(4 * np.pi, rel=2e-3)  # any radius
    n, h, r, length = 128, 81, 0.5, 3.0
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    T, Z = np.meshgrid(th, np.linspace(0, length, h))
    Vc = np.c_[r * np.cos(T.ravel()), r * np.sin(T.ravel()), Z.ravel()]
    j, i = np.meshgrid(np.arange(h - 1), np.arange(n), indexing="ij")
    a, b = (j * n + i).ravel(), (j * n + (i + 1) % n).ravel()
    F = np.vstack([np.c_[a, b, b + n], np.c_[a, b + n, a + n]])
    interior = length * (h - 2) / (h - 1)  # the boundary rows are left out
    assert willmore_energy(Vc, F) == pytest.approx(np.pi * interior / (2 * r), rel=2e-3)


def test_local_metrics_equal_the_whole_mesh_ones():
    """∫H² over some vertices, dihedral angles of some edges and the distances to the
    input are computed on the faces around them only (and shared vertices are not
    cast): the values equal those taken on the whole mesh."""
    import open3d as o3d
    from stages.metrics import distances_to_input
    m = o3d.geometry.TriangleMesh.create_icosahedron(radius=1.0).subdivide_loop(3)
    V = np.asarray(m.vertices)
    V = V * (1 + 0.1 * np.sin(3 * V[:, :1]))
    F = np.asarray(m.triangles).astype(np.int64)
    F = F[V[F].mean(axis=1)[:, 2] < 0.8]  # an open cap, so some vertices are on a border
    rng = np.random.default_rng(0)
    sel = rng.choice(V.shape[0], 60, replace=False)
    from dde.laplacian import cotangent_laplacian
    from dde.topology import boundary_loops
    L = cotangent_laplacian(V, F, V.shape[0])
    a = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1) / 6.0
    A = np.bincount(F.reshape(-1), weights=np.repeat(a, 3), minlength=V.shape[0])
    Hn = L @ V
    e = np.einsum("ij,ij->i", Hn, Hn) / (4.0 * np.maximum(A, 1e-300))
    keep = A > 0
    for bl in boundary_loops(F, V.shape[0]):
        keep[bl.vertices] = False
    m_sel = np.zeros(V.shape[0], dtype=bool)
    m_sel[sel] = True
    assert willmore_energy(V, F, sel) == pytest.approx(float(e[keep & m_sel].sum()), rel=1e-12)
    E = np.r_[F[:40, :2], [[0, 10 ** 6 % V.shape[0]]]]  # face edges, and a pair that is not an edge
    whole = dihedral_angles(V, F)
    from dde.topology import interior_edge_stencils
    st = interior_edge_stencils(F, V.shape[0])
    lut = {tuple(sorted(p)): x for p, x in zip(st.ijkl[:, :2].tolist(), whole)}
    want = [lut.get(tuple(sorted(p)), np.nan) for p in E.tolist()]
    np.testing.assert_allclose(dihedral_angles(V, F, E), want, rtol=1e-12, equal_nan=True)
    # a fill-like output: old vertices unchanged, some moved, new ones appended
    V1 = np.vstack([V, V[:5] + 0.01])
    V1[7] += 0.02
    F1 = np.vstack([F, [[V.shape[0], V.shape[0] + 1, V.shape[0] + 2]]])
    got = distances_to_input(V, F, V1, F1)
    import open3d.core as o3c
    def cast(P, Vs, Fs):
        sc = o3d.t.geometry.RaycastingScene()
        sc.add_triangles(o3c.Tensor(Vs.astype(np.float32)), o3c.Tensor(Fs.astype(np.uint32)))
        return sc.compute_distance(o3c.Tensor(P.astype(np.float32))).numpy().astype(np.float64)
    a1, b1 = cast(V1, V, F), cast(V, V1, F1)
    assert got["hausdorff"] == pytest.approx(max(a1.max(), b1.max()), rel=1e-6)
    assert got["rms"] == pytest.approx(float(np.sqrt(np.mean(np.r_[a1, b1] ** 2))), rel=1e-4)


def test_distortion_and_triangle_quality_oracles():
    UV = np.array([[0.0, 0], [1, 0], [0, 1]])
    F = np.array([[0, 1, 2]])
    R = np.array([[0.6, -0.8], [0.8, 0.6]])
    assert conformal_distortion(np.c_[2.5 * UV @ R.T, np.zeros(3)], UV, F)[0] == pytest.approx(1.0)  # similarity
    assert conformal_distortion(np.c_[UV * [2.0, 1.0], np.zeros(3)], UV, F)[0] == pytest.approx(2.0)  # known stretch
    eq = np.array([[0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0]])
    assert aspect_ratios(eq, F)[0] == pytest.approx(1.0)
    right = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert aspect_ratios(right, F)[0] == pytest.approx((np.sqrt(2) / 2) / (2 - np.sqrt(2)))
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1.0]])
    d = dihedral_angles(V, np.array([[0, 1, 2], [2, 1, 3]]))
    assert d[0] == pytest.approx(np.degrees(np.arccos(1 / np.sqrt(3))))


def _run(tmp, name, overrides=()):
    from stages.pipeline import run_pipeline
    return run_pipeline(compose([f"input={DEMO}", *overrides]), tmp / name)


def test_run_directory_has_manifest_csv_and_a_self_contained_html(tmp_path):
    rep = _run(tmp_path, "a")
    d = tmp_path / "a"
    man = json.loads((d / "manifest.json").read_text())
    assert man["input"]["sha256"] == rep["input"]["sha256"] and man["config"]["input"] == str(DEMO)
    assert man["outputs"]["bunny_5k_holes_dde.ply"] == rep["output"]["sha256"]
    assert "numpy" in man["versions"] and "commit" in man["git"]
    rows = (d / "metrics.csv").read_text().splitlines()
    assert len(rows) == 2 and "metrics.curvature_energy.after" in rows[0].split(",")
    html = (d / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 10  # 5 holes x (plots, renders, trace)
    assert "http://" not in html and "https://" not in html and "<script" not in html and "<link" not in html
    m = rep["metrics"]
    assert m["curvature_energy"]["before"] > 0 and m["distance_to_input"]["input_to_output_max"] == 0.0
    assert sum(m["new_triangle_aspect_ratio"]["histogram"].values()) == m["new_triangle_aspect_ratio"]["count"]
    assert m["g1_at_fill_rims"]["ratio"] > 0 and len(m["charts"]) >= 1
    assert all(s["peak_rss_mb"] > 0 for s in rep["stages"])


def test_two_runs_are_identical_and_reproduce_reports_no_difference(tmp_path):
    from stages.provenance import VOLATILE
    a = _run(tmp_path, "a")
    b = _run(tmp_path, "b")
    assert a["output"]["sha256"] == b["output"]["sha256"]

    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if not any(t in k for t in VOLATILE + ("config",))}
        return [strip(x) for x in d] if isinstance(d, list) else d
    assert strip(a) == strip(b)
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce.py"), str(tmp_path / "a"),
                        "--keep", str(tmp_path / "c")], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "reproduced" in p.stdout


def test_aggregate_writes_one_row_per_run(tmp_path):
    _run(tmp_path, "sweep/0_a")
    _run(tmp_path, "sweep/1_b", ["optimize=sqp"])
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "aggregate.py"), str(tmp_path / "sweep")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    csv_rows = (tmp_path / "sweep" / "summary.csv").read_text().splitlines()
    assert len(csv_rows) == 3
    md = (tmp_path / "sweep" / "summary.md").read_text()
    assert "2 ok, 0 failed" in md and md.count("bunny_5k_holes.ply") == 2


def test_python_api_returns_the_cli_mesh(tmp_path):
    import open3d as o3d
    from stages.api import repair
    from stages.io import read_mesh
    rep = _run(tmp_path, "cli")
    Vc, Fc, _, _ = read_mesh(rep["output"]["path"])
    mesh = o3d.io.read_triangle_mesh(str(DEMO))
    out, rep2 = repair(mesh)
    V = np.asarray(out.vertices)
    F = np.asarray(out.triangles)
    assert np.array_equal(F, Fc) and np.allclose(V, Vc, rtol=0, atol=1e-12 * np.ptp(Vc))
    assert rep2["metrics"]["holes_filled"] == 5 and not (tmp_path / "api").exists()
    out3, rep3 = repair(o3d.t.geometry.TriangleMesh.from_legacy(mesh), output_dir=tmp_path / "api")
    assert (tmp_path / "api" / "report.json").exists() and np.array_equal(np.asarray(out3.triangles), Fc)


def test_python_api_refuses_what_is_not_a_mesh():
    from dde.errors import InputError
    from stages.api import repair
    with pytest.raises(InputError, match="TriangleMesh"):
        repair(np.zeros((3, 3)))


@pytest.mark.parametrize("shift", [-3, 10])
def test_python_api_refuses_a_mesh_whose_faces_name_missing_vertices(shift):
    """Open3D keeps whatever indices it is given: a TriangleMesh with a negative face index
    crashed the process inside Open3D's cleanup ('double free or corruption'); it is now
    a typed error naming the mesh."""
    import open3d as o3d
    from dde.errors import InvalidMeshError
    from stages.api import repair

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V),
                                  o3d.utility.Vector3iVector(np.array([[0, 1, 2], [1, 3, 2]]) + shift))
    with pytest.raises(InvalidMeshError, match="scan7: .* face indices name no vertex"):
        repair(m, name="scan7")


BAD_ARRAYS = {
    "nan": (lambda V, F: (np.where(V == 1, np.nan, V), F), "have NaN or Inf coordinates"),
    "points_2d": (lambda V, F: (V[:, :2], F), r"V must be an \(n, 3\) array, got shape \(4, 2\)"),
    "negative_index": (lambda V, F: (V, F - 3), "5 face indices name no vertex"),
    "index_too_large": (lambda V, F: (V, F + 5), "6 face indices name no vertex"),
    "fractional_index": (lambda V, F: (V, F + 0.5), "F must hold integer vertex indices"),
    "quads": (lambda V, F: (V, np.array([[0, 1, 3, 2]])), "split the polygons into triangles first"),
    "no_vertices": (lambda V, F: (np.zeros((0, 3)), F), "V has no vertices"),
    "no_faces": (lambda V, F: (V, []), "the mesh has 4 vertices but no faces"),
    "strings": (lambda V, F: ([["a", "b", "c"]], F), "V and F must be arrays of numbers"),
    "ragged": (lambda V, F: ([[0, 0, 0], [1, 0]], F), "V and F must be arrays of numbers"),
    "none": (lambda V, F: (None, None), r"V must be an \(n, 3\) array, got shape \(\)"),
    "colors_short": (lambda V, F: (V, F), r"colors must be an \(4, 3\) array, one row per vertex"),
}


@pytest.mark.parametrize("case", sorted(BAD_ARRAYS))
def test_repair_arrays_refuses_what_is_not_a_triangle_mesh_with_a_typed_error(case):
    """``repair_arrays`` took its arrays as given: NaN coordinates and a 2D point set ended
    in errors from inside numpy and Open3D, an index out of range in an IndexError, a
    negative one crashed the process.  Each is an InvalidMeshError (or EmptyMeshError)
    that names the mesh and says what is wrong, as a file gets from read_mesh."""
    from dde.errors import InputError
    from stages.pipeline import repair_arrays

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    F = np.array([[0, 1, 2], [1, 3, 2]])
    make, message = BAD_ARRAYS[case]
    Vb, Fb = make(V, F)
    colors = np.zeros((2, 3)) if case == "colors_short" else None
    with pytest.raises(InputError, match=f"scan7: .*{message}"):
        repair_arrays(Vb, Fb, compose(["input=x.ply"]), colors=colors, name="scan7")


def test_report_html_renders_in_headless_chromium(tmp_path):
    import shutil as sh
    chromium = sh.which("chromium") or sh.which("chromium-browser")
    if chromium is None:
        pytest.skip("no Chromium here (Debian: apt-get install chromium) to render report.html in a real browser")
    _run(tmp_path, "a")
    shot = tmp_path / "report.png"
    p = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", f"--screenshot={shot}",
                        "--window-size=1100,1800", (tmp_path / "a" / "report.html").as_uri()],
                       capture_output=True, text=True, timeout=120)
    assert shot.exists() and shot.stat().st_size > 50_000, p.stderr[-1000:]
    from stages.io import _o3d
    img = np.asarray(_o3d().io.read_image(str(shot)))
    assert img.shape[0] >= 1000 and img.std() > 10  # a page with pictures, not a blank one
    print(f"screenshot: {shot}")


def test_curvature_energy_after_a_fill_is_that_of_the_whole_output():
    """stages.metrics.willmore_after: the output's ∫H² from the input's and the terms
    of the appended faces' vertices equals the whole output's, on the demo scan's fills;
    and with an old vertex moved (as smoothing does) it is the whole computation."""
    from conftest import ROOT, compose
    from stages.io import read_mesh
    from stages.metrics import willmore_after
    from stages.pipeline import repair_arrays

    V, F, _, _ = read_mesh(ROOT / "data" / "bunny_5k_holes.ply")
    st, rep = repair_arrays(V, F, compose(["input=unused"]))
    assert rep["metrics"]["holes_filled"] == 5
    whole = willmore_energy(st.V, st.F)
    before = willmore_energy(st.clean_V, st.clean_F)
    assert rep["metrics"]["curvature_energy"]["after"] == pytest.approx(whole, rel=1e-12)
    assert willmore_after(st, before) == pytest.approx(whole, rel=1e-12)
    assert abs(whole - before) > 1e-6 * whole  # the fills changed it
    st.V = st.V.copy()
    st.V[0] += 0.01 * st.diag
    assert willmore_after(st, before) == willmore_energy(st.V, st.F)
