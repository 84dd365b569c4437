"""Mesh files keep every coordinate: a georeferenced scan survives reading and writing.

Open3D reads OBJ and OFF coordinates as float32 and writes OBJ, OFF and ASCII PLY with
6-10 significant digits; near 4e6 (UTM northings in metres) that moved vertices by up
to 150 units on a round trip, and its STL writer refused every mesh.  The oracle is
exact equality of the float64 coordinates (binary STL: float32 rounding, its format).
"""
import numpy as np
import pytest

from conftest import DATA, compose
from stages.io import read_mesh, read_mesh_textured, write_mesh
from stages.pipeline import repair_arrays

OFFSET = np.array([512345.0, 4123456.0, 312.0])  # a UTM easting / northing / height, metres


@pytest.fixture(scope="module")
def geo():
    V, F = read_mesh(DATA / "bunny_5k_holes.ply")[:2]
    rng = np.random.default_rng(0)
    V = V + OFFSET + rng.random(V.shape) * 1e-3  # digits below float32's resolution at 4e6
    C = np.rint(rng.random(V.shape) * 255) / 255
    N = rng.standard_normal(V.shape)
    return V, F, C, N / np.linalg.norm(N, axis=1, keepdims=True)


@pytest.fixture(scope="module")
def fine_geo(geo):
    """The scan 25 cm across at map coordinates: its vertices are 5 mm apart, below
    float32's 0.25-0.5 m steps there, so Open3D's float32 readers merge most of them."""
    V, F, C, N = geo
    return (V - OFFSET) * 1e-3 + OFFSET, F, C, N


@pytest.mark.parametrize("fmt", ["ply", "obj", "off"])
@pytest.mark.parametrize("ascii", [False, True])
@pytest.mark.parametrize("extra", ["none", "colors", "normals"])
@pytest.mark.parametrize("which", ["geo", "fine_geo"])
def test_round_trip_keeps_float64_coordinates(tmp_path, request, which, fmt, ascii, extra):
    V, F, C, N = request.getfixturevalue(which)
    p = write_mesh(tmp_path / f"m.{fmt}", V, F, colors=C if extra == "colors" else None,
                   normals=N if extra == "normals" else None, ascii=ascii)
    R, RF, RC, RN = read_mesh(p)
    assert RF.shape == F.shape and R.shape[0] >= V.shape[0]  # no vertex merged away
    assert np.array_equal(R[RF], V[F])  # Open3D may renumber the vertices of an OBJ; the corners are the oracle
    if extra == "colors":
        assert np.abs(RC[RF] - C[F]).max() < 1e-6
    if extra == "normals" and fmt != "off":
        assert np.abs(RN[RF] - N[F]).max() < 1e-6


@pytest.mark.parametrize("ascii", [False, True])
def test_stl_is_written_with_face_normals(tmp_path, geo, ascii):
    V, F = geo[:2]
    p = write_mesh(tmp_path / "m.stl", V, F, ascii=ascii)
    R, RF = read_mesh(p)[:2]
    assert RF.shape == F.shape
    want = V[F] if ascii else V[F].astype(np.float32).astype(np.float64)  # binary: float32 by the format
    assert np.array_equal(R[RF], want)
    if not ascii:
        rec = np.frombuffer(p.read_bytes()[84:], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)),
                                                                 ("a", "<u2")]))
        n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        assert np.abs(rec["n"] - n / np.linalg.norm(n, axis=1, keepdims=True)).max() < 1e-6


def test_a_third_party_textured_obj_is_read_in_float64(tmp_path):
    """Open3D copies a textured OBJ's vertices per (position, UV) pair; the float64 values
    are matched to the copies through the faces' corners."""
    lines = ["v 512345.123456 4123456.654321 312.000001", "v 512346.25 4123456.5 312.5",
             "v 512345.5 4123457.75 312.25", "v 512346.875 4123457.125 313.0625",
             "vt 0 0", "vt 1 0", "vt 0 1", "vt 1 1", "vt 0.5 0.5",
             "f 1/1 2/2 3/3", "f 3/5 2/2 4/4"]  # vertex 3 has two UVs: Open3D makes two copies
    (tmp_path / "t.obj").write_text("\n".join(lines) + "\n")
    V, F = read_mesh_textured(tmp_path / "t.obj")[:2]
    want = np.array([[512345.123456, 4123456.654321, 312.000001], [512346.25, 4123456.5, 312.5],
                     [512345.5, 4123457.75, 312.25], [512346.875, 4123457.125, 313.0625]])
    assert np.array_equal(V[F], want[[[0, 1, 2], [2, 1, 3]]])


def test_a_fine_ascii_stl_at_map_coordinates_keeps_its_vertices(tmp_path, fine_geo):
    V, F = fine_geo[:2]
    R, RF = read_mesh(write_mesh(tmp_path / "m.stl", V, F, ascii=True))[:2]
    assert np.array_equal(R[RF], V[F])


def test_save_stl_and_obj_through_the_pipeline(tmp_path):
    from conftest import ROOT
    import subprocess, sys
    for fmt in ("stl", "obj", "off"):
        out = tmp_path / fmt
        p = subprocess.run([sys.executable, "-m", "stages.cli", f"input={DATA / 'bunny_5k_holes.ply'}",
                            f"save={fmt}", f"output_dir={out}", "report_html=false"],
                           cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        R, RF = read_mesh(out / f"bunny_5k_holes_dde.{fmt}")[:2]
        assert RF.shape[0] > 4999  # the holes' new faces are there


def test_a_georeferenced_scan_is_repaired_as_the_same_scan_at_the_origin(tmp_path, geo):
    """Translation equivariance to the digits: the repair of the scan at (512345, 4123456)
    is the repair at the origin, moved there; written to OBJ and read back, unchanged."""
    V, F = geo[:2]
    base, _ = repair_arrays(V - OFFSET, F, compose(["input=geo"]))
    moved, rep = repair_arrays(V, F, compose(["input=geo"]))
    assert rep["metrics"]["holes_filled"] == 5
    W = np.asarray(moved.V)
    assert np.asarray(base.V).shape == W.shape
    diag = np.linalg.norm(np.ptp(W, axis=0))
    assert np.abs(W - OFFSET - np.asarray(base.V)).max() < 1e-7 * diag
    p = write_mesh(tmp_path / "geo.obj", W, moved.F)
    R, RF = read_mesh(p)[:2]
    assert np.array_equal(R[RF], W[np.asarray(moved.F)])


def test_a_fine_scan_at_map_coordinates_read_from_obj_is_repaired_as_at_the_origin(tmp_path, fine_geo):
    """Read by Open3D alone, this OBJ came back with 2,356 of its 2,533 vertices (the
    others merged: equal float32 positions), all moved by up to 0.25 m; its OFF with
    177 vertices on top of others, which cleanup then merges."""
    V, F = fine_geo[:2]
    p = write_mesh(tmp_path / "fine.obj", V, F)
    R, RF = read_mesh(p)[:2]
    base, _ = repair_arrays(V - OFFSET, F, compose(["input=geo"]))
    st, rep = repair_arrays(R, RF, compose(["input=geo"]))
    assert rep["metrics"]["holes_filled"] == 5
    diag = np.linalg.norm(np.ptp(R, axis=0))
    assert np.asarray(st.V).shape == np.asarray(base.V).shape
    assert np.abs(np.asarray(st.V) - OFFSET - np.asarray(base.V)).max() < 1e-6 * diag


def test_noise_estimate_and_distance_metrics_are_the_same_at_map_coordinates(fine_geo):
    """Two computations that cancelled far from the origin: the noise residuals of
    ``smooth.region=noise`` (raw second moments: the zone it chose moved the smoothed
    scan by 0.12 % of its diagonal) and the report's ``distance_to_input`` (a float32
    ray-casting scene: every distance came out 0)."""
    from dde.smooth import noise_residuals

    V, F = fine_geo[:2]
    r0, r1 = noise_residuals(V - OFFSET, F), noise_residuals(V, F)
    assert np.abs(r1 - r0).max() < 1e-6 * r0.max()
    _, rep0 = repair_arrays(V - OFFSET, F, compose(["input=geo"]))
    _, rep1 = repair_arrays(V, F, compose(["input=geo"]))
    d0, d1 = rep0["metrics"]["distance_to_input"], rep1["metrics"]["distance_to_input"]
    assert d0["hausdorff"] > 0
    for k in ("hausdorff", "rms"):
        assert d1[k] == pytest.approx(d0[k], rel=1e-4)


def _quad_grid(n: int = 7):
    """An n x n grid of quads on a bumpy sheet: ``(V, Q)``."""
    x, y = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    V = np.c_[x.ravel(), y.ravel(), 0.1 * np.sin(x.ravel()) * np.cos(y.ravel())]
    a = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None]).ravel()
    return V, np.c_[a, a + 1, a + n + 1, a + n]


def test_an_obj_of_triangles_and_quads_keeps_every_face(tmp_path):
    """Open3D reads the triangles of an OBJ that mixes triangles and polygons (a Blender
    or retopology export) and skips its quads without a word: 36 of the 72 triangles of
    this sheet, with holes where the quads were, which the pipeline would then have
    "filled".  Every polygon is now split into a fan, relative indices and ``v/vt/vn``
    corners included, and the report says so."""
    V, Q = _quad_grid()
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V] + ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    tris = []
    for i, (a, b, c, d) in enumerate(Q):  # every other quad as two triangles, a pentagon once
        if i % 2:
            lines.append(f"f {a + 1}/1 {b + 1}/2 {c + 1}/3 {d + 1}/4")
        elif i == 4:  # relative indices, counted back from the last vertex
            lines.append(" ".join(["f"] + [str(v - len(V)) for v in (a, b, c)]))
            lines.append(" ".join(["f"] + [str(v - len(V)) for v in (a, c, d)]))
        else:
            lines += [f"f {a + 1}/1 {b + 1}/2 {c + 1}/3", f"f {a + 1}/1 {c + 1}/3 {d + 1}/4"]
        tris += [[a, b, c], [a, c, d]]
    lines.append("f 1 2")  # no face: skipped
    p = tmp_path / "mixed.obj"
    p.write_text("\n".join(lines) + "\n")
    notes: dict = {}
    V2, F2 = read_mesh_textured(p, notes)[:2]
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, np.array(tris))
    assert notes == {"polygons_triangulated": 18, "dropped": ["texture coordinates"]}
    from stages.pipeline import run_pipeline

    rep = run_pipeline(compose([f"input={p}"]), tmp_path / "out")
    assert rep["input"]["faces"] == 72 and rep["input"]["read"]["polygons_triangulated"] == 18
    assert rep["input"]["boundary_loops"] == 1 and rep["output"]["faces"] == 72  # its border only: nothing to fill
    assert any("18 polygons" in w and "texture coordinates" in w for w in rep["warnings"])


def test_a_textured_obj_of_quads_keeps_its_texture_coordinates_and_materials(tmp_path):
    """The polygon reader keeps the ``vt`` of every corner and the ``usemtl`` in force:
    the texture of a quad OBJ with two materials equals Open3D's reading of the same file
    fan-split by hand, and ``save=obj`` writes it back (before, such a file lost its
    texture: positions only)."""
    import open3d as o3d

    V, Q = _quad_grid(6)
    rng = np.random.default_rng(0)
    T = rng.random((Q.size, 2))  # one texture vertex per quad corner
    img = (rng.random((16, 16, 3)) * 255).astype(np.uint8)
    o3d.io.write_image(str(tmp_path / "img.png"), o3d.geometry.Image(img))
    (tmp_path / "m.mtl").write_text("newmtl a\nKd 1 1 1\nmap_Kd img.png\nnewmtl b\nKd 1 0 0\nmap_Kd img.png\n")
    head = ["mtllib m.mtl"] + [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V] + [f"vt {u:.17g} {v:.17g}" for u, v in T]
    half = len(Q) // 2

    def faces(split):
        out = []
        for i, q in enumerate(Q):
            if i in (0, half):
                out.append("usemtl " + ("a" if i == 0 else "b"))
            c = [f"{q[j] + 1}/{4 * i + j + 1}" for j in range(4)]
            out += [f"f {c[0]} {c[1]} {c[2]}", f"f {c[0]} {c[2]} {c[3]}"] if split else [f"f {' '.join(c)}"]
        return out

    (tmp_path / "quads.obj").write_text("\n".join(head + faces(False)) + "\n")
    (tmp_path / "tris.obj").write_text("\n".join(head + faces(True)) + "\n")
    notes: dict = {}
    Vq, Fq, _, _, tq = read_mesh_textured(tmp_path / "quads.obj", notes)
    Vt, Ft, _, _, tt = read_mesh_textured(tmp_path / "tris.obj")
    assert notes == {"polygons_triangulated": len(Q), "dropped": []}
    np.testing.assert_array_equal(Vq, V)  # the file's vertices (Open3D copies one per texture vertex)
    np.testing.assert_allclose(Vq[Fq], Vt[Ft], rtol=1e-7, atol=0)  # the same triangles (Open3D: float32)
    np.testing.assert_allclose(tq.uv, tt.uv, rtol=0, atol=1e-7)  # Open3D's UVs: float32-parsed
    np.testing.assert_array_equal(tq.material, tt.material)
    assert [m.name for m in tq.materials] == ["a", "b"] and set(tq.material.tolist()) == {0, 1}
    from stages.pipeline import run_pipeline

    rep = run_pipeline(compose([f"input={tmp_path / 'quads.obj'}", "save=obj"]), tmp_path / "out")
    out = next((tmp_path / "out").glob("*_dde.obj"))
    text = out.read_text()
    assert rep["input"]["has_texture"] and text.count("\nvt ") >= 4 * len(Q) and "usemtl b" in text


def test_a_coff_with_rgb_colours_and_a_hole_is_read_and_filled(tmp_path):
    """Open3D reads a ``COFF`` whose vertex colours have 3 components (RGB, as in CGAL's
    own data files; Open3D wants 4) as vertices without a single face, and the run
    stopped on "no faces".  It is now read by the pipeline's OFF parser: comments
    anywhere, every polygon fanned, the colours kept, face colours dropped and said so;
    the sheet's hole (one quad left out) is filled and coloured."""
    V, Q = _quad_grid(7)
    keep = np.ones(len(Q), dtype=bool)
    keep[[17, 25]] = False  # two interior quads left out: one hole
    rgb = (np.c_[V[:, 0] * 30, V[:, 1] * 30, np.full(len(V), 128)]).astype(int)
    vlines = [f"{x:.17g} {y:.17g} {z:.17g} {r} {g} {b}  # vertex {i}" for i, ((x, y, z), (r, g, b)) in enumerate(zip(V, rgb))]
    lines, tris = [], []
    for i, q in enumerate(Q[keep]):
        if i % 3 == 0:  # a quad, with a face colour
            lines.append(f"4 {q[0]} {q[1]} {q[2]} {q[3]} 200 10 10")
        else:
            lines += [f"3 {q[0]} {q[1]} {q[2]}", f"3 {q[0]} {q[2]} {q[3]}"]
        tris += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    lines = ["# written by a CGAL-style exporter", "COFF", f"{len(V)} {len(lines)} 0", ""] + vlines + lines
    p = tmp_path / "sheet.off"
    p.write_text("\n".join(lines) + "\n")
    before = p.read_bytes()
    notes: dict = {}
    V2, F2, C2 = read_mesh_textured(p, notes)[:3]
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, np.array(tris))
    np.testing.assert_allclose(C2, rgb / 255.0)
    n_quads = (int(keep.sum()) + 2) // 3
    assert notes["polygons_triangulated"] == n_quads and notes["dropped"] == ["face colours"]
    from stages.pipeline import run_pipeline

    rep = run_pipeline(compose([f"input={p}"]), tmp_path / "out")
    assert rep["input"]["faces"] == len(tris) and rep["input"]["has_colors"]
    assert any("OFF parser" in w and "face colours" in w for w in rep["warnings"])
    assert sum(h["filled"] for h in rep["holes"]) == 1
    assert p.read_bytes() == before


@pytest.mark.parametrize("binary", [False, True])
def test_a_ply_whose_header_has_a_line_without_comment_is_read_and_filled(tmp_path, binary):
    """Blender 2.4x's PLY exporter writes ``Created by Blender3D ...`` in the header
    without the ``comment`` keyword (as in assimp's ``Wuson.ply``); RPly rejects the whole
    file ("Unexpected token") and the run stopped on "no vertices could be read".  It is
    now read from a copy whose offending header lines are comments, the body kept byte
    for byte (binary too), the input file left as it is, and the report names the line."""
    V, Q = _quad_grid(7)
    keep = np.ones(len(Q), dtype=bool)
    keep[[17, 25]] = False  # one hole
    T = np.concatenate([Q[keep][:, [0, 1, 2]], Q[keep][:, [0, 2, 3]]])
    fmt = "binary_little_endian" if binary else "ascii"
    head = (f"ply\nformat {fmt} 1.0\nCreated by Blender3D 247 - www.blender.org, source file: \n"
            f"element vertex {len(V)}\nproperty float x\nproperty float y\nproperty float z\n"
            f"element face {len(T)}\nproperty list uchar uint vertex_indices\nend_header\n").encode()
    if binary:
        body = V.astype("<f4").tobytes() + b"".join(
            np.uint8(3).tobytes() + t.astype("<u4").tobytes() for t in T)
    else:
        body = ("".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in V)
                + "".join(f"3 {a} {b} {c}\n" for a, b, c in T)).encode()
    p = tmp_path / "blender247.ply"
    p.write_bytes(head + body)
    before = p.read_bytes()
    notes: dict = {}
    V2, F2 = read_mesh_textured(p, notes)[:2]
    np.testing.assert_allclose(V2, V.astype(np.float32), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(F2, T)
    assert notes["ply_header_lines_as_comments"] == [(3, "Created by Blender3D 247 - www.blender.org, source file:")]
    from stages.pipeline import run_pipeline

    rep = run_pipeline(compose([f"input={p}"]), tmp_path / "out")
    assert any("line 3: 'Created by Blender3D" in w for w in rep["warnings"])
    assert sum(h["filled"] for h in rep["holes"]) == 1
    assert p.read_bytes() == before


def test_a_ply_header_that_is_not_ply_is_still_an_error_naming_the_file(tmp_path):
    """The header repair only turns stray lines into comments: a file that is no PLY at
    all, or whose elements are wrong, still fails with a typed error naming it."""
    from dde.errors import InputError

    p = tmp_path / "broken.ply"
    p.write_bytes(b"ply\nformat ascii 1.0\nCreated by hand\nelement vertex 3\nproperty float x\n"
                  b"end_header\n0\n1\n")  # 2 of 3 vertices, no y, z, no faces
    with pytest.raises(InputError) as e:
        read_mesh_textured(p)
    assert str(p) in str(e.value)


def _shoelace(P2):
    x, y = P2[:, 0], P2[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@pytest.mark.parametrize("fmt", ["obj", "off"])
def test_a_concave_polygon_is_split_into_triangles_inside_it(tmp_path, fmt):
    """A fan from the first corner covers what lies outside a concave polygon, with
    triangles turned over (assimp's ``concave_polygon.obj``, a 66-corner keyhole, came out
    as 29 flipped and 35 upright triangles).  A concave face is now split by ear clipping
    in its plane: every triangle faces the way the face does, and their areas add up to
    the face's (shoelace) area.  The faces are an L-shaped hexagon whose fan from corner
    0 leaves it, and a keyhole (a square ring joined by a bridge, corners visited twice),
    in a tilted plane; in the OBJ each corner's texture coordinates follow it."""
    L = np.array([[2, 0], [2, 2], [0, 2], [0, 1], [1, 1], [1, 0]], float)  # reflex corner: 4
    outer = np.array([[3, 0], [6, 0], [6, 3], [3, 3]], float)
    inner = np.array([[4, 1], [4, 2], [5, 2], [5, 1]], float)  # clockwise: the ring's hole
    key_idx = np.r_[np.arange(4), 0, 4 + np.r_[0, 1, 2, 3, 0]]  # ..inner, and back over the bridge
    P2 = np.r_[L, outer, inner]
    R = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    R *= np.sign(np.linalg.det(R))  # a rotation: the tilted plane
    V = np.c_[P2, np.zeros(len(P2))] @ R.T + [10.0, -4.0, 7.0]
    faces = [np.arange(6), 6 + key_idx]
    areas = [3.0, 9.0 - 1.0]  # the L: 4 - 1; the ring: 9 - 1
    assert _shoelace(L) == areas[0]
    p = tmp_path / f"concave.{fmt}"
    if fmt == "obj":
        lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V]
        lines += [f"vt {u / 6:.17g} {v / 3:.17g}" for u, v in P2]
        lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in f) for f in faces]
    else:
        lines = ["OFF", f"{len(V)} {len(faces)} 0"] + [f"{x:.17g} {y:.17g} {z:.17g}" for x, y, z in V]
        lines += [f"{len(f)} " + " ".join(str(i) for i in f) for f in faces]
    p.write_text("\n".join(lines) + "\n")
    if fmt == "obj":
        from stages.io import read_obj_polygons

        V2, F2, n_poly, uv = read_obj_polygons(p)[:4]
        np.testing.assert_allclose(uv, P2[F2] / [6.0, 3.0])  # each corner's (u, v) is its vertex's
    else:
        from stages.io import read_off_polygons

        V2, F2, n_poly = read_off_polygons(p)[:3]
    assert n_poly == 2
    n_face = R[:, 2]  # the faces' normal (their 2D outlines run counter-clockwise)
    cross = np.cross(V2[F2[:, 1]] - V2[F2[:, 0]], V2[F2[:, 2]] - V2[F2[:, 0]])
    assert (cross @ n_face > 1e-9).all(), "a triangle is turned over or degenerate"
    first = len(L) - 2
    np.testing.assert_allclose(0.5 * (cross[:first] @ n_face).sum(), areas[0], rtol=1e-12)
    np.testing.assert_allclose(0.5 * (cross[first:] @ n_face).sum(), areas[1], rtol=1e-12)
    assert len(F2) == (6 - 2) + (len(key_idx) - 2)


@pytest.mark.parametrize("fmt", ["ply_ascii", "ply_binary_little_endian", "ply_binary_big_endian", "off"])
def test_a_concave_polygon_open3d_cannot_split_is_not_dropped(tmp_path, fmt):
    """Open3D's PLY and OFF readers split polygons by ear clipping of their own, which
    gives up on some concave ones, such as this L-shaped hexagon: it then drops the
    polygon with a warning that the pipeline (quiet below errors) never showed, keeping
    2 of its 4 triangles, and for a PLY reports the whole read as failed while still
    returning the rest.  The dropped part is a hole that is not in the scan, which the
    pipeline would then have filled.  Such a file is now read by the pipeline's own
    parser (PLY: ASCII and both binary byte orders, other face properties skipped),
    the hexagon split by ear clipping, and the report says so."""
    L = np.array([[2, 0, 0], [2, 2, 0], [0, 2, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0]], float)
    V = np.r_[L, [[3, 0, 0], [4, 0, 0], [3, 1, 0]]]  # and a triangle beside it
    faces = [list(range(6)), [6, 7, 8]]
    if fmt == "off":
        p = tmp_path / "L.off"
        p.write_text("OFF\n9 2 0\n" + "".join(f"{x:g} {y:g} {z:g}\n" for x, y, z in V)
                     + "".join(f"{len(f)} " + " ".join(map(str, f)) + "\n" for f in faces))
    else:
        enc = fmt[4:]
        head = (f"ply\nformat {enc} 1.0\nelement vertex 9\nproperty float x\nproperty float y\n"
                "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
                "element face 2\nproperty uchar flags\nproperty list uchar int vertex_indices\nend_header\n")
        rgb = np.c_[np.arange(9) * 20, np.full(9, 100), np.full(9, 255)].astype(np.uint8)
        if enc == "ascii":
            body = ("".join(f"{x:g} {y:g} {z:g} {r} {g} {b}\n" for (x, y, z), (r, g, b) in zip(V, rgb))
                    + "".join(f"7 {len(f)} " + " ".join(map(str, f)) + "\n" for f in faces)).encode()
        else:
            e = "<" if enc == "binary_little_endian" else ">"
            vt = np.dtype([("p", e + "f4", 3), ("c", "u1", 3)])
            vert = np.zeros(9, dtype=vt)
            vert["p"], vert["c"] = V, rgb
            body = vert.tobytes() + b"".join(
                np.uint8(7).tobytes() + np.uint8(len(f)).tobytes() + np.array(f, dtype=e + "i4").tobytes()
                for f in faces)
        p = tmp_path / "L.ply"
        p.write_bytes(head.encode() + body)
    before = p.read_bytes()
    notes: dict = {}
    V2, F2, C2 = read_mesh_textured(p, notes)[:3]
    assert "could not split 1 polygons" in notes[f"{fmt[:3]}_reader"]
    np.testing.assert_allclose(V2, V)
    assert len(F2) == 5
    cross = np.cross(V2[F2[:, 1]] - V2[F2[:, 0]], V2[F2[:, 2]] - V2[F2[:, 0]])
    assert (cross[:, 2] > 1e-12).all(), "a triangle is turned over or degenerate"
    np.testing.assert_allclose(0.5 * cross[:4, 2].sum(), 3.0)  # the L's area, 4 - 1
    np.testing.assert_array_equal(F2[4], [6, 7, 8])
    if fmt != "off":
        np.testing.assert_allclose(C2, rgb / 255.0)
        assert notes["dropped"] == ["face property flags"]
    from stages.pipeline import run_pipeline

    rep = run_pipeline(compose([f"input={p}"]), tmp_path / "out")
    assert rep["input"]["faces"] == 5
    assert any("could not split 1 polygons" in w and "own" in w for w in rep["warnings"])
    assert p.read_bytes() == before


@pytest.mark.parametrize("name, encoding, bom", [("sheet.obj", "utf-16-le", b"\xff\xfe"),
                                                 ("sheet.off", "utf-16-be", b"\xfe\xff"),
                                                 ("sheet.ply", "utf-8", b"\xef\xbb\xbf")])
def test_a_mesh_saved_as_utf16_text_is_read_and_filled(tmp_path, name, encoding, bom):
    """Windows tools and PowerShell's ``>`` save text as UTF-16 (assimp's
    ``box_UTF16BE.obj``): no reader here reads it, and the run stopped on "no vertices
    could be read".  RPly also rejects a PLY that starts with UTF-8's byte-order mark.
    Such a file is read from a UTF-8 copy; the input stays as it is, the report says
    which encoding it had, and the sheet's hole is filled as from the plain file."""
    V, Q = _quad_grid(7)
    keep = np.ones(len(Q), dtype=bool)
    keep[[17, 25]] = False
    T = np.concatenate([Q[keep][:, [0, 1, 2]], Q[keep][:, [0, 2, 3]]])
    if name.endswith(".obj"):
        text = "".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V) + "".join(
            f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in T)
    elif name.endswith(".off"):
        text = f"OFF\n{len(V)} {len(T)} 0\n" + "".join(f"{x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V) + "".join(
            f"3 {a} {b} {c}\n" for a, b, c in T)
    else:
        text = (f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty double x\nproperty double y\n"
                f"property double z\nelement face {len(T)}\nproperty list uchar int vertex_indices\nend_header\n"
                + "".join(f"{x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V)
                + "".join(f"3 {a} {b} {c}\n" for a, b, c in T))
    plain = tmp_path / f"plain_{name}"
    plain.write_text(text)
    V1, F1 = read_mesh_textured(plain)[:2]
    p = tmp_path / name
    p.write_bytes(bom + text.encode(encoding))
    before = p.read_bytes()
    notes: dict = {}
    V2, F2 = read_mesh_textured(p, notes)[:2]
    np.testing.assert_array_equal(V2, V1)  # what the plain file gives, bit for bit
    np.testing.assert_array_equal(F2, F1)
    np.testing.assert_allclose(np.sort(V2, axis=0), np.sort(V, axis=0), rtol=0, atol=1e-6)  # float32 where enough
    assert notes["text_encoding"].startswith(encoding.upper().replace("-LE", "LE").replace("-BE", "BE")[:8])
    from stages.pipeline import run_pipeline

    rep = run_pipeline(compose([f"input={p}"]), tmp_path / "out")
    assert any("text in UTF-" in w for w in rep["warnings"])
    assert sum(h["filled"] for h in rep["holes"]) == 1
    assert p.read_bytes() == before


def test_a_utf16_file_that_is_no_mesh_is_an_error_naming_the_input(tmp_path):
    """The error of a UTF-16 file that holds no mesh names the input, not the copy."""
    from dde.errors import InputError

    p = tmp_path / "notes.obj"
    p.write_bytes(b"\xff\xfe" + "# no vertices here\n".encode("utf-16-le"))
    with pytest.raises(InputError) as e:
        read_mesh_textured(p)
    assert str(e.value).startswith(str(p) + ":")


@pytest.mark.parametrize("cut", ["vertices", "faces", "stl"])
def test_a_truncated_binary_file_is_an_error_that_says_where_it_ends(tmp_path, cut):
    """An interrupted copy or download of a large scan leaves a binary PLY or STL shorter
    than its header says.  RPly's own message names a property of some element, and a
    short binary STL read as "no vertices could be read"; the error now says that the
    file is truncated and where it ends.  The input stays as it is."""
    from dde.errors import InputError
    import open3d as o3d

    V, F = read_mesh(DATA / "bunny_5k_holes.ply")[:2]
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F))
    if cut == "stl":
        m.compute_triangle_normals()
        full = tmp_path / "full.stl"
    else:
        full = tmp_path / "full.ply"
    o3d.io.write_triangle_mesh(str(full), m, write_ascii=False)
    data = full.read_bytes()
    end = data.find(b"end_header\n") + 11
    keep = {"vertices": end + 24 * 1000 + 7, "faces": len(data) - 5000, "stl": 84 + 50 * 3000 + 20}[cut]
    p = tmp_path / f"short{full.suffix}"
    p.write_bytes(data[:keep])
    with pytest.raises(InputError) as e:
        read_mesh_textured(p)
    msg = str(e.value)
    assert msg.startswith(str(p)) and "truncated" in msg
    want = {"vertices": f"ends inside vertex 1001 of {len(V)}", "faces": "ends inside face",
            "stl": f"announces {len(F)} triangles"}[cut]
    assert want in msg
    if cut == "stl":
        assert "3000 whole triangles" in msg
    assert read_mesh_textured(full)[1].shape == F.shape  # the whole file reads


@pytest.mark.parametrize("extra, says", [("", "a point cloud"), ("l 1 2 3\n", "'l' elements"),
                                         ("p 1 2\n", "'p' elements")])
def test_an_obj_without_faces_says_so(tmp_path, extra, says):
    """Open3D reads no vertex at all from an OBJ without faces (a point cloud, a line
    drawing: assimp's ``testline.obj``), so the error said "no vertices could be read";
    it now counts the file's vertices and says that it has no faces."""
    from dde.errors import EmptyMeshError

    p = tmp_path / "points.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n" + extra)
    with pytest.raises(EmptyMeshError) as e:
        read_mesh_textured(p)
    assert str(e.value).startswith(f"{p}: the file has 3 vertices but no faces") and says in str(e.value)


_TWO_FACES = "0 0 0\n1 0 0\n0 1 0\n1 1 0\n"
_CRASHERS = {  # files on which Open3D's reader crashes the process (a segmentation fault)
    "polygon_index.ply": ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                          "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
                          + _TWO_FACES + "3 0 1 2\n5 1 3 2 900000 7\n", "vertices that do not exist"),
    "polygon_index.off": ("OFF\n4 2 0\n" + _TWO_FACES + "3 0 1 2\n5 1 3 2 900000 7\n", "vertices that do not exist"),
    "face_count.off": ("OFF\n4 2 0\n" + _TWO_FACES + "3 0 1 2\nK 1 3 2\n", "does not start with its corner count"),
    "face_numbers.off": ("OFF\n4 2 0\n" + _TWO_FACES + "3 0 1 2\n4 0 1 2-3\n", "as many vertex numbers"),
    "element_count.ply": ("ply\nformat ascii 1.0\nelement vertex 4x\nproperty float x\nproperty float y\n"
                          "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                          + _TWO_FACES + "3 0 1 2\n", "line 3: 'element vertex 4x'"),
}


@pytest.mark.parametrize("name", sorted(_CRASHERS))
def test_files_that_crash_open3d_are_typed_errors_and_a_batch_goes_on(tmp_path, name):
    """Open3D's PLY and OFF readers crash the whole process (a segmentation fault: no
    error, no report) on some damaged files: a polygon naming a vertex that does not
    exist, an OFF face line that does not start with a number, a PLY header count such
    as ``4x``.  In a batch the sweep died with the file, and the meshes after it never
    ran.  These are now found before Open3D reads the file: a typed error that names the
    file and the problem, and the batch goes on.  (The reads run in child processes, so
    that a regression fails this test instead of crashing the test run.)"""
    import subprocess
    import sys

    text, says = _CRASHERS[name]
    d = tmp_path / "scans"
    d.mkdir()
    bad = d / f"a_{name}"
    bad.write_text(text)
    code = ("from stages.io import read_mesh_textured\nfrom dde.errors import InputError\n"
            f"try:\n    read_mesh_textured({str(bad)!r})\nexcept InputError as e:\n    print('ERR', e)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"the read crashed (return code {r.returncode})"
    assert f"ERR {bad}:" in r.stdout and says in r.stdout, r.stdout
    if name != "polygon_index.ply":
        return
    write_mesh(d / "b_good.ply", *read_mesh(DATA / "bunny_5k_holes.ply")[:2])
    sweep = tmp_path / "sweep"
    p = subprocess.run([sys.executable, "-c", "from stages.cli import entry; entry()", "-m", "dataset=folder",
                        f"dataset.path={d}", f"hydra.sweep.dir={sweep}", "report_html=false"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert "sweep: 1 ok, 1 failed, 0 skipped" in p.stdout, p.stdout + p.stderr


def test_a_binary_ply_with_bytes_inserted_in_its_faces_is_a_typed_error(tmp_path):
    """Bytes inserted into a binary PLY's face block (a damaged transfer) shift every list
    after them; the face lists then run past the end of the file, which is said."""
    import open3d as o3d
    from dde.errors import InputError

    V, F = read_mesh(DATA / "bunny_5k_holes.ply")[:2]
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F))
    full = tmp_path / "full.ply"
    o3d.io.write_triangle_mesh(str(full), m, write_ascii=False)
    data = full.read_bytes()
    at = data.find(b"end_header\n") + 11 + 24 * len(V) + 13 * 10 + 1  # inside face 11's indices
    p = tmp_path / "damaged.ply"
    p.write_bytes(data[:at] + b"\xff" * 7 + data[at:])
    from stages.io import polygon_index_error
    msg = polygon_index_error(p)
    assert msg and ("do not fit the file" in msg or "do not exist" in msg), msg
    with pytest.raises(InputError):
        read_mesh_textured(p)


def test_an_ascii_ply_with_fewer_lines_than_its_header_says_is_a_typed_error(tmp_path):
    """RPly reads an ASCII PLY as a stream of numbers, not line by line: with fewer
    vertex lines than the header announces, the faces are read from the values after
    them, and Open3D crashed the process on what came out.  The body's lines are counted
    against the header first."""
    import subprocess
    import sys

    p = tmp_path / "short.ply"
    p.write_text("ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\nproperty float z\n"
                 "element face 2\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\n"
                 "end_header\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2 6 0 0 1 0 0 1\n3 1 3 2 6 1 0 1 1 0 1\n")
    code = ("from stages.io import read_mesh_textured\nfrom dde.errors import InputError\n"
            f"try:\n    read_mesh_textured({str(p)!r})\nexcept InputError as e:\n    print('ERR', e)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"the read crashed (return code {r.returncode})"
    assert "its body has 6 lines for the 8 elements" in r.stdout, r.stdout


def _bunny_binary_stl(tmp_path):
    """The demo scan written as a binary STL by Open3D: ``(path, F)``."""
    import open3d as o3d

    V, F = read_mesh(DATA / "bunny_5k_holes.ply")[:2]
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F))
    m.compute_triangle_normals()
    good = tmp_path / "good.stl"
    o3d.io.write_triangle_mesh(str(good), m)
    return good, F


@pytest.mark.parametrize("count", [0, 1234])
def test_a_binary_stl_whose_header_count_is_wrong_is_read_whole(tmp_path, count):
    """Streaming STL writers leave the header's triangle count at 0; Open3D then reads
    no triangle at all ("no vertices could be read").  When the size is a whole number of
    50-byte triangles, they are read by the pipeline, and the report says so; the holes
    are filled as from the correct file."""
    import struct
    from stages.pipeline import run_pipeline

    good, F = _bunny_binary_stl(tmp_path)
    data = good.read_bytes()
    p = tmp_path / "streamed.stl"
    p.write_bytes(data[:80] + struct.pack("<I", count) + data[84:])
    notes: dict = {}
    V2, F2 = read_mesh_textured(p, notes)[:2]
    assert len(F2) == len(F) and f"says {count} triangles" in notes["stl_reader"]
    Vg, Fg = read_mesh_textured(good)[:2]
    np.testing.assert_array_equal(np.sort(V2[F2].reshape(-1, 9), axis=0), np.sort(Vg[Fg].reshape(-1, 9), axis=0))
    rep = run_pipeline(compose([f"input={p}"]), tmp_path / "out")
    ref = run_pipeline(compose([f"input={good}"]), tmp_path / "ref")
    assert sum(h["filled"] for h in rep["holes"]) == sum(h["filled"] for h in ref["holes"]) == len(ref["holes"])
    assert any("own STL parser" in w for w in rep["warnings"])


def test_a_binary_stl_whose_free_header_starts_like_utf16_is_read_as_binary(tmp_path):
    """A binary STL's 80-byte header is free: it may start with the bytes of UTF-16's
    byte-order mark.  That is no reason to read the file as UTF-16 text."""
    good, F = _bunny_binary_stl(tmp_path)
    for bom in (b"\xff\xfe", b"\xfe\xff"):
        p = tmp_path / "bom_header.stl"
        p.write_bytes(bom + good.read_bytes()[2:])
        notes: dict = {}
        assert read_mesh_textured(p, notes)[1].shape == F.shape and "text_encoding" not in notes


@pytest.mark.parametrize("case", ["upper", "solid_only", "two_solids"])
def test_an_ascii_stl_in_upper_case_is_read_and_filled_as_the_lower_case_file(tmp_path, case):
    """Open3D's STL reader (assimp) matches the keywords in lower case only: the ASCII STL
    of older CAD exports (``SOLID``, ``FACET NORMAL``, ``VERTEX``; ADMesh's example file)
    read as no triangle, and the pipeline then called it a truncated binary STL.  It is
    read by the pipeline's own parser: the same corners, to the bit, as the lower-case
    file (ASCII STL keeps float64), and the same holes filled."""
    from stages.pipeline import run_pipeline
    from stages.writers import stl_bytes

    V, F = read_mesh(DATA / "bunny_5k_holes.ply")[:2]
    low = stl_bytes(V, F, ascii=True)
    good = tmp_path / "lower.stl"
    good.write_bytes(low)
    if case == "upper":
        data = low.upper()  # exponents too: 1E-05 reads as 1e-05
    elif case == "solid_only":
        data = b"SOLID" + low[5:]
    else:  # two solid blocks, as some exporters write one per part
        body = low.split(b"\n", 1)[1].rsplit(b"endsolid", 1)[0].splitlines(keepends=True)
        half = (len(body) // 14) * 7  # 7 lines per facet
        data = (b"SOLID part1\n" + b"".join(body[:half]).upper() + b"ENDSOLID part1\n"
                b"solid part2\n" + b"".join(body[half:]) + b"endsolid part2\n")
    p = tmp_path / "upper.stl"
    p.write_bytes(data)
    notes: dict = {}
    V2, F2 = read_mesh_textured(p, notes)[:2]
    Vg, Fg = read_mesh_textured(good)[:2]
    assert "read by stages.io.read_stl_ascii" in notes["stl_reader"]
    assert notes["stl_reader"].startswith("its keywords are not in lower case:")
    np.testing.assert_array_equal(V2[F2], V[F])  # the file's corners, face by face
    np.testing.assert_array_equal(np.sort(Vg[Fg].reshape(-1, 9), axis=0), np.sort(V2[F2].reshape(-1, 9), axis=0))
    rep = run_pipeline(compose([f"input={p}"]), tmp_path / "out")
    ref = run_pipeline(compose([f"input={good}"]), tmp_path / "ref")
    assert rep["status"] == "ok"
    assert sum(h["filled"] for h in rep["holes"]) == sum(h["filled"] for h in ref["holes"]) == len(ref["holes"]) > 0


@pytest.mark.parametrize("case", ["upper", "lower"])
def test_an_ascii_stl_with_polygon_facets_and_short_loops(tmp_path, case):
    """A facet loop of four vertices (a planar quad, as some writers emit) is split into
    two triangles, one of two vertices is dropped, and the read notes say both.  In
    lower case Open3D reads the file, but keeps three vertices of the quad and drops
    its other half without a word: the pipeline counts the ``vertex`` keywords and
    reads such a file itself."""
    quad = ("FACET NORMAL 0 0 1\nOUTER LOOP\nVERTEX 0 0 0\nVERTEX 1 0 0\nVERTEX 1 1 0\nVERTEX 0 1 0\n"
            "ENDLOOP\nENDFACET\n")
    tri = "FACET NORMAL 0 0 1\nOUTER LOOP\nVERTEX 1 0 0\nVERTEX 2 0 0\nVERTEX 1 1 0\nENDLOOP\nENDFACET\n"
    short = "FACET NORMAL 0 0 1\nOUTER LOOP\nVERTEX 5 5 5\nVERTEX 6 6 6\nENDLOOP\nENDFACET\n"
    p = tmp_path / "poly.stl"
    text = "SOLID x\n" + quad + short + tri + "ENDSOLID x\n"
    p.write_text(text if case == "upper" else text.lower())
    notes: dict = {}
    V, F = read_mesh_textured(p, notes)[:2]
    np.testing.assert_array_equal(V[F], [[[0, 0, 0], [1, 0, 0], [1, 1, 0]], [[0, 0, 0], [1, 1, 0], [0, 1, 0]],
                                         [[1, 0, 0], [2, 0, 0], [1, 1, 0]]])
    assert notes["polygons_triangulated"] == 1 and notes["stl_loops_dropped"] == 1
    from stages.load import run as load
    warnings = load(None, None, path=str(p)).report["warnings"]
    assert any("1 polygons" in w for w in warnings) and any("1 facet loops" in w for w in warnings), warnings


def test_an_ascii_stl_with_a_damaged_vertex_line_is_a_typed_error_naming_the_line(tmp_path):
    from dde.errors import InvalidMeshError

    p = tmp_path / "bad.stl"
    p.write_text("SOLID x\nFACET NORMAL 0 0 1\nOUTER LOOP\nVERTEX 0 0 0\nVERTEX 1 0\nVERTEX 0 1 0\n"
                 "ENDLOOP\nENDFACET\nENDSOLID x\n")
    with pytest.raises(InvalidMeshError, match=r"line 5 is 'VERTEX 1 0'") as e:
        read_mesh_textured(p)
    assert e.value.path == str(p)


def test_a_binary_stl_whose_header_starts_with_solid_in_upper_case_is_read_as_binary(tmp_path):
    """A binary STL's free header may start with ``SOLID`` (or ``solid``): without a
    ``facet`` keyword after it, the file is binary."""
    good, F = _bunny_binary_stl(tmp_path)
    for head in (b"SOLID exported", b"solid exported"):
        p = tmp_path / "solid_header.stl"
        p.write_bytes(head + good.read_bytes()[len(head):])
        assert read_mesh_textured(p)[1].shape == F.shape


def _off_sheet(tmp_path, header: list, scale_w=None, quads=True):
    """The sheet of :func:`_quad_grid` with one quad left out (a hole), as an OFF with
    the ``header`` lines; ``scale_w``: homogeneous coordinates (x w, y w, z w, w) with
    that ``w`` per vertex (4OFF)."""
    V, Q = _quad_grid(6)
    keep = np.ones(len(Q), dtype=bool)
    keep[12] = False
    if scale_w is None:
        vlines = [f"{x:.17g} {y:.17g} {z:.17g}" for x, y, z in V]
    else:
        vlines = [f"{x * w:.17g} {y * w:.17g} {z * w:.17g} {w:.17g}" for (x, y, z), w in zip(V, scale_w)]
    flines = [f"4 {a} {b} {c} {d}" for a, b, c, d in Q[keep]] if quads else \
        [ln for a, b, c, d in Q[keep] for ln in (f"3 {a} {b} {c}", f"3 {a} {c} {d}")]
    nf = len(flines)
    lines = [ln.replace("{nv}", str(len(V))).replace("{nf}", str(nf)) for ln in header] + vlines + flines
    tmp_path.mkdir(exist_ok=True)
    p = tmp_path / "sheet.off"
    p.write_text("\n".join(lines) + "\n")
    return p, V


@pytest.mark.parametrize("variant", ["4OFF", "no keyword", "nOFF 3", "4OFF triangles"])
def test_geomview_off_variants_are_read_as_the_plain_off(tmp_path, variant):
    """Geomview's OFF (``[ST][C][N][4][n]OFF``), which CGAL also reads: ``4OFF`` gives
    homogeneous coordinates ``x y z w`` (the point is ``(x, y, z) / w``), ``nOFF`` a
    dimension line, and the keyword may be left out (Geomview's own sample files do).
    Open3D reads none of these (the run stopped on "no vertices could be read"); they
    are now read as the same mesh as the plain OFF, and its hole is filled."""
    w = np.linspace(0.5, 3.0, 36)
    header, scale = {"4OFF": (["4OFF", "{nv} {nf} 0"], w), "no keyword": (["# a Geomview sample", "{nv} {nf} 0"], None),
                     "nOFF 3": (["nOFF", "3", "{nv} {nf} 0"], None),
                     "4OFF triangles": (["4OFF {nv} {nf} 0"], w)}[variant]
    quads = variant != "4OFF triangles"
    V0, F0 = read_mesh(_off_sheet(tmp_path / "plain", ["OFF", "{nv} {nf} 0"], quads=quads)[0])[:2]
    p, V = _off_sheet(tmp_path, header, scale, quads=quads)
    before = p.read_bytes()
    V1, F1 = read_mesh(p)[:2]
    np.testing.assert_allclose(V1, V, rtol=0, atol=1e-14)  # float64 (Open3D's plain OFF reader: float32)
    np.testing.assert_allclose(V1, V0, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(F1, F0)
    from stages.pipeline import run_pipeline

    rep = run_pipeline(compose([f"input={p}"]), tmp_path / "out")
    assert sum(h["filled"] for h in rep["holes"]) == 1
    assert p.read_bytes() == before


@pytest.mark.parametrize("header,says", [
    (["OFF BINARY", "{nv} {nf} 0"], "a binary OFF (OFF BINARY), which the pipeline does not read"),
    (["nOFF", "4", "{nv} {nf} 0"], "an nOFF file of 4-dimensional vertices, not a 3D mesh"),
    (["appearance {", "  +texturing", "}", "{nv} {nf} 0"], "it does not start with an OFF header (its first word is "
                                                           "'appearance'; a Geomview OOGL file"),
    (["4OFF", "{nv} {nf} 0"], "a 4OFF file (homogeneous coordinates x y z w) with 1 of its 36 vertices at w = 0, "
                              "points at infinity"),
    (["4OFF", "{nv}S {nf} 0"], "its header has no vertex and face counts that are numbers ('4OFF | 36S 24 0"),
])
def test_off_files_the_pipeline_does_not_read_say_why(tmp_path, header, says):
    """An OFF that is binary, of another dimension than 3, wrapped in Geomview's OOGL
    ``appearance`` block, or with homogeneous points at infinity: a typed error that
    names the file and says which, instead of "no vertices could be read"; a header
    whose counts are damaged (found by fuzzing the OFF variants) is an invalid mesh."""
    from dde.errors import InvalidMeshError, UnsupportedFormatError

    w = np.ones(36)
    w[7] = 0.0
    p, _ = _off_sheet(tmp_path, header, w if header[0] == "4OFF" else None)
    with pytest.raises(InvalidMeshError if "S" in header[1] else UnsupportedFormatError) as e:
        read_mesh(p)
    assert str(p) in str(e.value) and says in str(e.value)


def test_a_4off_whose_vertex_lines_are_missing_is_an_empty_mesh_without_a_warning(tmp_path):
    """A ``4OFF`` header announcing vertices with none after it (a truncated file, found by
    running the pipeline on fuzzed Geomview files): "no vertices", and no numpy warning
    from the homogeneous-coordinate check on the empty vertex block."""
    import warnings

    from dde.errors import EmptyMeshError

    p = tmp_path / "cut.off"
    p.write_text("4OFF\n3 1 0\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(EmptyMeshError, match="no vertices could be read"):
            read_mesh(p)
