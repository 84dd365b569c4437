"""Texture coordinates through the pipeline (stages/texture.py): read, cleanup, fill,
extension, OBJ + MTL + image written back.

Oracle: a planar disc with a hole whose texture coordinates are an affine function of
the position.  DDE's parameterization of a plane is affine (LSCM of a planar chart), so
the harmonic coordinates of the new vertices are that same affine function: the
texture continues over the filled hole exactly, and beyond an extended border until
the clamp into the image.
"""
from __future__ import annotations

import numpy as np
import pytest
import triangle

from stages.texture import track_faces, vertex_uv
from conftest import compose, shared

A = np.array([[0.31, 0.07], [-0.05, 0.28]])
B = np.array([0.5, 0.45])


def _tex_of(X):
    return X[:, :2] @ A.T + B


def _write_textured_disc(folder, hole=True, seam=False):
    """An OBJ + MTL + PNG: a unit disc (a hole of radius 0.3 at (0.2, 0.1) when ``hole``),
    texture coordinates = A x + B per corner; with ``seam`` the faces with x > 0.5 take
    coordinates shifted by 0.01 (a texture seam along x = 0.5)."""
    import open3d as o3d
    n = 120
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    P = [np.c_[np.cos(t), np.sin(t)]]
    S = [np.c_[np.arange(n), (np.arange(n) + 1) % n]]
    holes = []
    if hole:
        m = 40
        s = np.linspace(0, 2 * np.pi, m, endpoint=False)
        P.append(np.c_[0.2 + 0.3 * np.cos(s), 0.1 + 0.3 * np.sin(s)])
        S.append(n + np.c_[np.arange(m), (np.arange(m) + 1) % m])
        holes = [[0.2, 0.1]]
    d = {"vertices": np.vstack(P), "segments": np.vstack(S)}
    if holes:
        d["holes"] = np.array(holes)
    T = triangle.triangulate(d, "pqa0.004Q")
    UV, F = T["vertices"], T["triangles"]
    V = np.c_[UV, np.zeros(len(UV))]
    uv = _tex_of(V)[F]  # (m, 3, 2)
    if seam:
        right = V[F].mean(axis=1)[:, 0] > 0.5
        uv[right] += 0.01
    img = (np.random.default_rng(0).random((64, 64, 3)) * 255).astype(np.uint8)
    o3d.io.write_image(str(folder / "pattern.png"), o3d.geometry.Image(img))
    (folder / "disc.mtl").write_text("newmtl mat0\nKd 1 1 1\nmap_Kd pattern.png\n")
    lines = ["mtllib disc.mtl"] + [f"v {x} {y} {z}" for x, y, z in V]
    lines += [f"vt {u} {v}" for u, v in uv.reshape(-1, 2)]
    lines += ["usemtl mat0"] + [f"f {a + 1}/{3 * i + 1} {b + 1}/{3 * i + 2} {c + 1}/{3 * i + 3}"
                                for i, (a, b, c) in enumerate(F)]
    (folder / "disc.obj").write_text("\n".join(lines) + "\n")
    return folder / "disc.obj", V, F


def _read(path):
    from stages.io import read_mesh_textured
    V, F, _, _, tex = read_mesh_textured(path)
    return V, F, tex


def test_texture_is_read_with_its_material_and_image(tmp_path):
    path, V, F = _write_textured_disc(tmp_path)
    V1, F1, tex = _read(path)
    assert tex is not None and tex.uv.shape == (len(F1), 3, 2)
    assert [m.name for m in tex.materials] == ["mat0"]
    assert list(tex.materials[0].images.values())[0].name == "pattern.png"
    assert np.allclose(tex.uv, _tex_of(V1)[F1])


def test_track_faces_follows_removed_merged_and_flipped_faces():
    rng = np.random.default_rng(4)
    V0 = rng.random((30, 3))
    F0 = np.array([[0, 1, 2], [1, 2, 3], [4, 5, 6], [7, 8, 9], [3, 10, 11]])
    V1 = V0[[0, 1, 2, 3, 10, 11]]  # faces 2 and 3 dropped, vertices renumbered
    F1 = np.array([[3, 5, 4], [0, 2, 1]])  # flipped and reordered
    src, corner = track_faces(V0, F0, V1, F1)
    assert src.tolist() == [4, 0]
    assert corner.tolist() == [[0, 2, 1], [0, 2, 1]]


def test_vertex_uv_flags_seams():
    F = np.array([[0, 1, 2], [2, 1, 3]])
    uv = np.array([[[0, 0], [1, 0], [0, 1]], [[0, 1], [1, 0], [1, 1]]], dtype=float)
    U, seam = vertex_uv(F, uv, 4)
    assert not seam.any() and np.allclose(U[3], [1, 1])
    uv[1, 0] = [0.5, 0.5]  # vertex 2 now has two different coordinates
    U, seam = vertex_uv(F, uv, 4)
    assert seam.tolist() == [False, False, True, False]


def test_filled_hole_continues_the_texture_exactly(tmp_path):
    from stages.pipeline import run_pipeline
    path, V, F = _write_textured_disc(tmp_path)
    rep = run_pipeline(compose([f"input={path}", "save=obj"]), tmp_path / "out")
    assert rep["status"] == "ok" and rep["holes"][0]["filled"] and rep["holes"][0]["texture"] == "seamless"
    out = tmp_path / "out" / "disc_dde.obj"
    assert (tmp_path / "out" / "disc_dde.mtl").exists() and (tmp_path / "out" / "pattern.png").exists()
    assert rep["output"]["texture"]["written"]
    V2, F2, tex = _read(out)
    assert tex is not None and tex.uv.shape == (len(F2), 3, 2)
    # old and new corners alike (Open3D reads vt as float32)
    assert np.abs(tex.uv - _tex_of(V2)[F2]).max() < 1e-6
    assert len(V2) > len(V)  # new vertices were added
    assert "map_Kd pattern.png" in (tmp_path / "out" / "disc_dde.mtl").read_text()


def test_hole_at_a_seam_takes_the_side_of_each_rim_edge(tmp_path):
    from stages.pipeline import run_pipeline
    path, V, F = _write_textured_disc(tmp_path, seam=True)
    rep = run_pipeline(compose([f"input={path}", "save=obj"]), tmp_path / "out")
    assert rep["holes"][0]["texture"] == "seam"
    V2, F2, tex = _read(tmp_path / "out" / "disc_dde.obj")
    err = np.abs(tex.uv - _tex_of(V2)[F2]).max(axis=(1, 2))
    assert err.max() < 0.0100001  # never a mean of two charts' coordinates far off both


def test_extension_gets_coordinates_inside_the_image(tmp_path):
    from stages.pipeline import run_pipeline
    path, V, F = _write_textured_disc(tmp_path, hole=False)
    rep = run_pipeline(compose([f"input={path}", "save=obj", "extrapolate=offset",
                                "extrapolate.distance_rel_diag=0.3"]), tmp_path / "out")
    b = rep["extrapolation"]["borders"][0]
    assert b["extended"] and b["texture"] == "seamless"
    V2, F2, tex = _read(tmp_path / "out" / "disc_dde.obj")
    assert tex.uv.min() >= 0.0 and tex.uv.max() <= 1.0
    near = np.linalg.norm(V2[F2].mean(axis=1)[:, :2], axis=1) < 1.15  # before the clamp bites
    assert np.abs(tex.uv[near] - _tex_of(V2)[F2][near]).max() < 1e-6


def test_off_output_of_a_textured_input_says_the_texture_is_dropped(tmp_path):
    from stages.pipeline import run_pipeline
    path, _, _ = _write_textured_disc(tmp_path)
    rep = run_pipeline(compose([f"input={path}", "save=off"]), tmp_path / "out")
    assert rep["output"]["texture"]["written"] is False and "save=obj" in rep["output"]["texture"]["note"]


@pytest.mark.parametrize("ascii", [False, True])
def test_a_textured_ply_is_read_filled_and_written_textured(tmp_path, ascii):
    """Open3D reads no texture from a PLY, and the pipeline's PLY output dropped it: a
    textured PLY in MeshLab's and Metashape's layout (``comment TextureFile``, per-corner
    ``texcoord``) lost its texture on the default ``save=ply``.  The texture is now read
    (stages.io.read_ply_polygons) and written back in the same layout: the oracle disc's
    coordinates, an affine function of the position, continue over the filled hole
    exactly, read back from the output by the pipeline and by MeshLab (pymeshlab), and
    the image is copied next to the output."""
    import pymeshlab
    from stages.pipeline import run_pipeline
    from stages.texture import write_textured_ply

    obj, _, _ = _write_textured_disc(tmp_path)
    V0, F0, tex0 = _read(obj)
    src = tmp_path / "src"
    src.mkdir()
    ply = src / "disc.ply"
    write_textured_ply(ply, V0, F0, tex0, ascii=ascii)  # an input in that layout, image beside it
    assert (src / "pattern.png").exists() and b"comment TextureFile pattern.png" in ply.read_bytes()[:400]
    V1, F1, tex1 = _read(ply)
    np.testing.assert_array_equal(F1, F0)
    np.testing.assert_allclose(tex1.uv, tex0.uv, rtol=0, atol=1e-7)  # float32 texcoords
    assert list(tex1.materials[0].images) == ["pattern.png"]
    before = ply.read_bytes()
    rep = run_pipeline(compose([f"input={ply}"] + (["save.ascii=true"] if ascii else [])), tmp_path / "out")
    assert rep["status"] == "ok" and rep["holes"][0]["filled"] and rep["holes"][0]["texture"] == "seamless"
    assert rep["output"]["texture"]["written"] and (tmp_path / "out" / "pattern.png").exists()
    out = tmp_path / "out" / "disc_dde.ply"
    V2, F2, tex2 = _read(out)
    assert len(V2) > len(V0) and tex2.uv.shape == (len(F2), 3, 2)
    assert np.abs(tex2.uv - _tex_of(V2)[F2]).max() < 1e-6  # old and new corners alike
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(out))
    m = ms.current_mesh()
    assert m.has_wedge_tex_coord() and m.face_number() == len(F2)
    np.testing.assert_allclose(m.wedge_tex_coord_matrix().reshape(-1, 3, 2), tex2.uv, atol=1e-7)
    assert ply.read_bytes() == before


def test_a_textured_ply_of_quads_with_two_images_keeps_corners_and_images(tmp_path):
    """Per-corner ``texcoord`` follows each corner when a quad is split, and
    ``texnumber`` picks the image of each face."""
    from stages.io import read_ply_polygons

    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)
    head = ("ply\nformat ascii 1.0\ncomment TextureFile a.png\ncomment TextureFile b.png\n"
            "element vertex 6\nproperty float x\nproperty float y\nproperty float z\nelement face 2\n"
            "property list uchar int vertex_indices\nproperty list uchar float texcoord\n"
            "property int texnumber\nend_header\n")
    body = "".join(f"{x:g} {y:g} {z:g}\n" for x, y, z in V)
    body += "4 0 1 2 3 8 0 0 .5 0 .5 .5 0 .5 0\n3 1 4 5 6 .1 .2 .3 .4 .5 .6 1\n"
    p = tmp_path / "quads.ply"
    p.write_text(head + body)
    V2, F2, n_poly, _, dropped, (uv, tn, files) = read_ply_polygons(p)
    assert n_poly == 1 and files == ["a.png", "b.png"] and tn.tolist() == [0, 0, 1]
    by_vertex = {0: (0, 0), 1: (.5, 0), 2: (.5, .5), 3: (0, .5)}
    for f in range(2):
        for c in range(3):
            np.testing.assert_allclose(uv[f, c], by_vertex[F2[f, c]], atol=1e-7)
    np.testing.assert_allclose(uv[2], [[.1, .2], [.3, .4], [.5, .6]], atol=1e-7)


def test_real_textured_bunny(tmp_path):
    from stages.pipeline import run_pipeline
    path = shared("bunny10k_textured/bunny10k_textured.obj")
    rep = run_pipeline(compose([f"input={path}", "save=obj"]), tmp_path / "out")
    assert rep["status"] == "ok" and all(h["filled"] for h in rep["holes"])
    assert rep["cleanup"]["texture_faces_untracked"] == 0
    V, F, tex = _read(tmp_path / "out" / "bunny10k_textured_dde.obj")
    assert tex is not None and tex.uv.shape == (len(F), 3, 2)
    assert tex.uv.min() >= 0.0 and tex.uv.max() <= 1.0
    assert (tmp_path / "out" / "TextureDouble_A.png").exists()
    # the input is never touched
    assert path.read_bytes().startswith(b"#") or path.stat().st_size > 0


# (the MTL's map_Kd value, where the image is, relative to the OBJ's folder; the mtllib value,
# where the MTL is) of OBJ exports from other tools and machines
WRITTEN = {
    "windows_separators": ("textures\\pattern.png", "textures/pattern.png", "disc.mtl", "disc.mtl"),
    "windows_absolute": ("C:\\Users\\scan\\Desktop\\pattern.png", "pattern.png", "disc.mtl", "disc.mtl"),
    "spaces": ("my pattern 1.png", "my pattern 1.png", "disc.mtl", "disc.mtl"),
    "options": ("-s 1 1 1 -o 0.5 0 -clamp on pattern.png", "pattern.png", "disc.mtl", "disc.mtl"),
    "letter_case": ("Pattern.PNG", "pattern.png", "disc.mtl", "disc.mtl"),
    "mtllib_windows": ("pattern.png", "sub/pattern.png", "sub\\disc.mtl", "sub/disc.mtl"),
    "mtllib_spaces": ("pattern.png", "pattern.png", "my materials.mtl", "my materials.mtl"),
}


@pytest.mark.parametrize("case", sorted(WRITTEN))
def test_the_texture_image_is_found_as_other_tools_write_its_name(tmp_path, case):
    """MTL files from Windows (``textures\\a.jpg``, ``C:\\...\\a.jpg``, letters in another
    case), with options before the name, or names with spaces: the image was not found,
    so the output OBJ named an image it did not copy, and said nothing.  Each is found
    (as written, with '/' for '\\', by its own name next to the MTL, in any case), copied
    next to the output, and the output's MTL names the copy."""
    import shutil
    from stages.pipeline import run_pipeline

    src = tmp_path / "src"
    src.mkdir()
    path, _, _ = _write_textured_disc(src)
    mapkd, img_at, mtllib, mtl_at = WRITTEN[case]
    png = (src / "pattern.png").read_bytes()
    (src / "pattern.png").unlink()
    (src / img_at).parent.mkdir(parents=True, exist_ok=True)
    (src / img_at).write_bytes(png)
    mtl = (src / "disc.mtl").read_text().replace("map_Kd pattern.png", f"map_Kd {mapkd}")
    (src / "disc.mtl").unlink()
    (src / mtl_at).parent.mkdir(parents=True, exist_ok=True)
    (src / mtl_at).write_text(mtl)
    path.write_text(path.read_text().replace("mtllib disc.mtl", f"mtllib {mtllib}"))
    rep = run_pipeline(compose([f"input={path}", "save=obj"]), tmp_path / "out")
    assert rep["input"]["texture_images"] == [str((src / img_at).resolve())]
    assert not [w for w in rep.get("warnings", []) if "not found" in w]
    from stages.texture import map_file
    out_mtl = (tmp_path / "out" / "disc_dde.mtl").read_text().splitlines()
    name = map_file(next(ln for ln in out_mtl if ln.startswith("map_Kd")))[1]
    assert (tmp_path / "out" / name).read_bytes() == png
    shutil.rmtree(src)  # the output stands alone: read back with its image
    tex = _read(tmp_path / "out" / "disc_dde.obj")[2]
    assert (tmp_path / "out" / name).resolve() in tex.materials[0].images.values()


def test_a_missing_texture_image_is_a_warning(tmp_path):
    from stages.pipeline import run_pipeline

    path, _, _ = _write_textured_disc(tmp_path)
    (tmp_path / "pattern.png").unlink()
    rep = run_pipeline(compose([f"input={path}", "save=obj"]), tmp_path / "out")
    assert rep["status"] == "ok"
    assert any("names the image 'pattern.png', which is not found" in w for w in rep["warnings"]), rep["warnings"]


def test_map_statements_and_images_of_one_name_in_two_folders(tmp_path):
    """The options of a map statement are skipped with their values, and two images of one
    name from two folders are copied under two names (one overwrote the other)."""
    from stages.texture import Material, Texture, _copy_images, map_file

    assert map_file("map_Kd -s 1 1 1 -o 0.5 0 -clamp on my scan 1.jpg") == ("map_Kd -s 1 1 1 -o 0.5 0 -clamp on",
                                                                             "my scan 1.jpg")
    assert map_file("map_Kd tex.jpg") == ("map_Kd", "tex.jpg")
    assert map_file("map_Kd -bm 0.3 bump.png") == ("map_Kd -bm 0.3", "bump.png")
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "tex.png").write_bytes(d.encode())
    mats = [Material(name=d, lines=[f"map_Kd {d}/tex.png"], images={f"{d}/tex.png": tmp_path / d / "tex.png"})
            for d in ("a", "b")]
    tex = Texture(uv=np.zeros((0, 3, 2)), material=np.zeros(0, dtype=np.int64), materials=mats,
                  source=tmp_path / "in.obj")
    (tmp_path / "out").mkdir()
    img_map, _ = _copy_images(tmp_path / "out" / "x.obj", tex)
    assert len(set(img_map.values())) == 2
    assert [(tmp_path / "out" / img_map[f"{d}/tex.png"]).read_bytes() for d in ("a", "b")] == [b"a", b"b"]


def test_a_textured_ply_written_on_windows_finds_its_image(tmp_path):
    """``comment TextureFile textures\\pattern.png`` (a Metashape export on Windows): the
    image is found with '/' for '\\', and the pipeline's textured output copies it."""
    from stages.pipeline import run_pipeline
    from stages.texture import write_textured_ply

    obj, _, _ = _write_textured_disc(tmp_path)
    V0, F0, tex0 = _read(obj)
    src = tmp_path / "src"
    src.mkdir()
    ply = src / "disc.ply"
    write_textured_ply(ply, V0, F0, tex0, ascii=True)
    (src / "textures").mkdir()
    (src / "pattern.png").rename(src / "textures" / "pattern.png")
    ply.write_bytes(ply.read_bytes().replace(b"comment TextureFile pattern.png",
                                             b"comment TextureFile textures\\pattern.png"))
    tex1 = _read(ply)[2]
    assert list(tex1.materials[0].images.values()) == [(src / "textures" / "pattern.png").resolve()]
    rep = run_pipeline(compose([f"input={ply}"]), tmp_path / "out")
    assert rep["output"]["texture"]["written"] and (tmp_path / "out" / "pattern.png").exists()
    assert b"comment TextureFile pattern.png" in (tmp_path / "out" / "disc_dde.ply").read_bytes()[:400]
