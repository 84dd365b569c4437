"""Texture coordinates through the pipeline: read, follow the faces, extend, write.

A textured OBJ (``vt`` per face corner, ``mtllib`` with ``map_Kd`` images) is read with
Open3D for the per-corner UVs and material ids, and its MTL is parsed here for the
material names and image files.  The UVs live per face corner (``Texture.uv``,
``(m, 3, 2)``), so a vertex on a texture seam keeps one UV per side.

* Cleanup removes faces and merges vertices with Open3D, which does not keep
  ``triangle_uvs`` in step (it warns and truncates); :func:`track_faces` finds, for every
  face after cleanup, the input face it came from and the order of its corners.
* New vertices get texture coordinates like colours: harmonic in the DDE parameter
  space from the known ones (:func:`vertex_uv` gives the known per-vertex values, and
  flags seam vertices, whose corners disagree).  A hole whose outline and ring lie in
  one texture chart (no seam vertex) is textured seamlessly; one that touches a seam
  gets, at each rim vertex, the UVs of the old face across the rim edge (reported as
  ``"seam"``).  An extension beyond a border gets UVs continued to first order (their
  gradient in parameter space extended and integrated, so the texture mapping goes on
  as it was at the border), clamped into the image (``[0, 1]²``): past the clamp the
  border texels are stretched; a UV never points outside the image.  It may reach
  other texture charts of the atlas.
* :func:`write_textured_obj` writes the OBJ, its MTL (the input's material blocks,
  with image paths made local) and copies of the images, atomically.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path, PureWindowsPath

import numpy as np

from dde.errors import OutputError
from .io import atomic_path, copy_file, write_text
from .writers import XYZ, rows


@dataclass
class Material:
    name: str
    lines: list                  # the MTL block after ``newmtl`` (raw lines)
    images: dict = field(default_factory=dict)  # image name as written -> absolute source path
    missing: list = field(default_factory=list)  # image names as written that no file matches


@dataclass
class Texture:
    """Per-corner texture coordinates of a mesh and its materials."""

    uv: np.ndarray               # (m, 3, 2) float64
    material: np.ndarray         # (m,) int, index into ``materials`` (-1: none)
    materials: list              # list of Material
    source: Path                 # the input file (for messages)

    def take(self, faces: np.ndarray) -> "Texture":
        """The texture of a subset (or reordering) of the faces."""
        return Texture(uv=self.uv[faces], material=self.material[faces], materials=self.materials,
                       source=self.source)

    def append(self, uv: np.ndarray, material: np.ndarray) -> "Texture":
        return Texture(uv=np.concatenate([self.uv, uv]), material=np.concatenate([self.material, material]),
                       materials=self.materials, source=self.source)


_IMAGE_KEYS = ("map_Ka", "map_Kd", "map_Ks", "map_Ns", "map_d", "map_bump", "bump", "disp", "norm", "map_Pr")


# the options of an MTL map statement and how many values each takes (at most; -o, -s
# and -t take one to three numbers)
_MAP_OPTIONS = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1,
                "-imfchan": 1, "-mm": 2, "-o": 3, "-s": 3, "-t": 3, "-texres": 1, "-type": 1}


def map_file(line: str) -> tuple[str, str]:
    """``(key and options, file name)`` of an MTL map statement (``map_Kd -s 1 1 1 my
    scan.jpg``): the options skipped with their values, the rest of the line is the
    name, spaces included (photogrammetry exports name images ``Texture 1.jpg``)."""
    t = line.split()
    i = 1
    while i < len(t) and t[i].lower() in _MAP_OPTIONS:
        n = _MAP_OPTIONS[t[i].lower()]
        i += 1
        for _ in range(n):  # the option's values: numbers, or on/off
            if i < len(t) - 1 and (t[i].lower() in ("on", "off") or _is_number(t[i])):
                i += 1
    if i >= len(t):
        return line.strip(), ""
    head = " ".join(t[:i])
    rest = line.strip()
    for tok in t[:i]:  # the name as written, its inner spacing kept
        rest = rest[rest.index(tok) + len(tok):]
    return head, rest.strip()


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def find_file(base: Path, name: str) -> Path | None:
    """The file an MTL or OBJ names as ``name``, relative to the folder ``base``, or
    ``None``.  As written first; then with Windows separators (``textures\\a.jpg``, a
    file exported on Windows); then, for a path that does not exist here (``C:\\Users\\
    ...\\a.jpg``, another machine's folder), the file's own name next to ``base``; each
    also in any case of its letters, as a Windows file system reads them (``A.JPG`` for
    ``a.jpg``), one folder listing per part of the path."""
    alt = name.replace("\\", "/")
    leaf = PureWindowsPath(name).name
    tries = [name, alt] + ([leaf] if leaf and leaf != alt else [])
    for c in tries:
        q = Path(c) if Path(c).is_absolute() else base / c
        if q.is_file():
            return q.resolve()
    for c in ([] if PureWindowsPath(name).drive or alt.startswith("/") else [alt]) + ([leaf] if leaf else []):
        q = _case_insensitive(base, c)
        if q is not None:
            return q
    return None


def _case_insensitive(base: Path, rel: str) -> Path | None:
    """``base / rel`` with every part of ``rel`` matched to a directory entry in any case."""
    import os

    cur = base
    for part in [x for x in rel.split("/") if x not in ("", ".")]:
        if part == "..":
            cur = cur.parent
            continue
        try:
            with os.scandir(cur) as it:
                found = next((e.path for e in it if e.name.lower() == part.lower()), None)
        except OSError:
            return None
        if found is None:
            return None
        cur = Path(found)
    return cur.resolve() if cur.is_file() else None


def parse_mtl(obj_path: Path) -> list:
    """The materials of an OBJ's ``mtllib`` files, in file order; ``[]`` without one.
    Library and image files are looked for by :func:`find_file`; an image that no file
    matches is listed in its material's ``missing``."""
    mats: list = []
    try:
        text = obj_path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return mats
    libs = []
    for rest in (ln.split(None, 1)[1].strip() for ln in text.splitlines() if ln.startswith("mtllib ") and " " in ln):
        one = find_file(obj_path.parent, rest)  # a name with spaces, or several names
        libs += [one] if one is not None else [find_file(obj_path.parent, t) for t in rest.split()]
    for p in libs:  # one iteration per material library (usually one)
        if p is None:
            continue
        cur = None
        for ln in p.read_text(encoding="utf-8", errors="replace").splitlines():  # MTL lines
            s = ln.strip()
            if s.startswith("newmtl "):
                cur = Material(name=s.split(None, 1)[1].strip(), lines=[])
                mats.append(cur)
            elif cur is not None and s and not s.startswith("#"):
                key = s.split(None, 1)[0]
                if key in _IMAGE_KEYS:
                    img = map_file(s)[1]
                    src = find_file(p.parent, img) if img else None
                    if src is not None:
                        cur.images[img] = src
                    elif img and img not in cur.missing:
                        cur.missing.append(img)
                cur.lines.append(s)
    return mats


def read_texture(path: Path, mesh) -> Texture | None:
    """The texture of an Open3D mesh read from ``path``, or ``None`` when it has no
    per-corner UVs.  Open3D numbers materials with a default one first when the MTL
    has fewer; ids are mapped onto the MTL's materials in file order."""
    if not mesh.has_triangle_uvs():
        return None
    m = len(mesh.triangles)
    uv = np.asarray(mesh.triangle_uvs, dtype=np.float64)
    if uv.shape != (3 * m, 2) or not np.all(np.isfinite(uv)):
        return None
    mats = parse_mtl(Path(path)) if Path(path).suffix.lower() == ".obj" else []
    ids = np.asarray(mesh.triangle_material_ids, dtype=np.int64)
    if ids.shape != (m,):
        ids = np.zeros(m, dtype=np.int64)
    offset = max(len(mesh.textures) - len(mats), 0)
    ids = ids - offset
    ids[(ids < 0) | (ids >= len(mats))] = -1 if not mats else 0
    return Texture(uv=uv.reshape(m, 3, 2), material=ids, materials=mats, source=Path(path))


def ply_texture(path: Path, uv: np.ndarray, texnumber: np.ndarray | None, files: list) -> Texture:
    """The :class:`Texture` of a textured PLY (:func:`stages.io.read_ply_polygons`): one
    material per ``comment TextureFile`` image, in header order (named after the image,
    ``map_Kd`` the image, so that ``save=obj`` writes an MTL that opens textured), and the
    face's ``texnumber`` as its material (the first image without one; -1 without an
    image).  Images are looked for by :func:`find_file`; one that is not found is kept
    by name only (and listed in ``missing``)."""
    mats = []
    for i, name in enumerate(files):
        src = find_file(Path(path).parent, name)
        stem = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in Path(PureWindowsPath(name).name).stem) \
            or f"texture{i}"
        mats.append(Material(name=f"{stem}_{i}" if any(m.name == stem for m in mats) else stem,
                             lines=["Ka 1 1 1", "Kd 1 1 1", f"map_Kd {name}"],
                             images={name: src} if src is not None else {}, missing=[] if src is not None else [name]))
    m = uv.shape[0]
    if not mats:
        ids = np.full(m, -1, dtype=np.int64)
    elif texnumber is None:
        ids = np.zeros(m, dtype=np.int64)
    else:
        ids = np.where((texnumber >= 0) & (texnumber < len(mats)), texnumber, 0).astype(np.int64)
    return Texture(uv=np.asarray(uv, dtype=np.float64), material=ids, materials=mats, source=Path(path))


def polygon_texture(path: Path, uv: np.ndarray, names: list) -> Texture:
    """The :class:`Texture` of an OBJ read by :func:`stages.io.read_obj_polygons`: its
    per-corner ``uv`` and, per face, the index of its ``usemtl`` material among the MTL's
    (by name; a face before any ``usemtl``, or with a name the MTL lacks, gets the first
    material, or -1 without an MTL, as :func:`read_texture` does)."""
    mats = parse_mtl(Path(path))
    index = {m.name: i for i, m in enumerate(mats)}
    ids = np.array([index.get(nm, 0 if mats else -1) for nm in names], dtype=np.int64)
    return Texture(uv=np.asarray(uv, dtype=np.float64), material=ids, materials=mats, source=Path(path))


def track_faces(V0: np.ndarray, F0: np.ndarray, V1: np.ndarray, F1: np.ndarray,
                tol: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """For every face of ``(V1, F1)`` (a cleaned ``(V0, F0)``: faces removed, vertices
    merged, faces flipped), the input face it comes from and, per corner, the corner
    of that face with the same vertex.

    Vertices are matched by position (nearest within ``tol``, the cleanup's merge
    distance).  Returns ``(src (m1,), corner (m1, 3))``; ``src`` is -1 for a face that
    matches no input face.
    """
    from scipy.spatial import cKDTree

    d, vmap = cKDTree(V1).query(V0)
    vmap = np.where(d <= max(tol, 0.0) + 1e-12 * max(float(np.ptp(V0)), 1.0), vmap, -1)
    G0 = vmap[F0]
    ok0 = np.all(G0 >= 0, axis=1)
    S0 = np.sort(G0, axis=1)
    S1 = np.sort(F1, axis=1)
    allk = np.vstack([S1, S0])
    _, inv = np.unique(allk, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    k1, k0 = inv[:F1.shape[0]], inv[F1.shape[0]:]
    first = np.full(inv.max() + 1, -1, dtype=np.int64)
    idx0 = np.nonzero(ok0)[0][::-1]
    first[k0[idx0]] = idx0  # reversed, so the first input face wins
    src = first[k1]
    corner = np.zeros(F1.shape, dtype=np.int64)
    has = src >= 0
    g = G0[np.maximum(src, 0)]
    for c in range(3):  # the three corners
        corner[:, c] = np.argmax(g == F1[:, c:c + 1], axis=1)
    corner[~has] = np.arange(3)
    return src, corner


def vertex_uv(F: np.ndarray, uv: np.ndarray, n: int, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex texture coordinates ``(n, 2)`` (the mean of the vertex's corners) and a
    seam mask ``(n,)``: the corners of the vertex disagree by more than ``tol``."""
    idx = F.reshape(-1)
    w = np.bincount(idx, minlength=n).astype(np.float64)
    U = np.stack([np.bincount(idx, weights=uv.reshape(-1, 2)[:, c], minlength=n) for c in range(2)], 1)
    U = U / np.maximum(w, 1.0)[:, None]
    dev = np.linalg.norm(uv.reshape(-1, 2) - U[idx], axis=1)
    seam = np.zeros(n, dtype=bool)
    np.logical_or.at(seam, idx, dev > tol)
    return U, seam


def _copy_images(dest: Path, tex: Texture) -> tuple[dict, list]:
    """Copy the images of ``tex``'s materials next to ``dest``, under their own names
    (sub-folders flattened), never over the input or its images: ``(image name as
    written -> local name, [copied paths])``."""
    if dest.resolve() == tex.source.resolve():
        raise OutputError("refusing to overwrite the input file", str(dest))
    img_map: dict = {}
    images: list = []
    copied: dict = {}  # local name -> its source
    for m in tex.materials:
        for name, src in m.images.items():
            local = PureWindowsPath(name).name  # either separator: textures\a.jpg -> a.jpg
            if local in ("", ".", "..") or local.startswith("."):  # data, not a path: a plain name
                local = f"image_{len(img_map)}{Path(src).suffix}"
            k = 1
            while local in copied and copied[local] != Path(src).resolve():  # a/tex.jpg and b/tex.jpg
                local = f"{Path(PureWindowsPath(name).name).stem}_{k}{Path(src).suffix}"
                k += 1
            target = dest.parent / local
            if target.resolve() == Path(src).resolve():
                raise OutputError("refusing to overwrite the input texture", str(target))
            if local not in copied:
                copy_file(src, target)
                images.append(str(target))
                copied[local] = Path(src).resolve()
            img_map[name] = local
    return img_map, images


def _diffuse_image(m: Material) -> str | None:
    """The ``map_Kd`` image name of a material, as written in its MTL block."""
    for ln in m.lines:
        t = ln.split()
        if t and t[0] == "map_Kd" and len(t) > 1:
            return map_file(ln)[1] or None
    return None


def write_textured_ply(dest: Path, V: np.ndarray, F: np.ndarray, tex: Texture, colors=None,
                       normals=None, *, ascii: bool = False) -> dict:
    """Write ``dest`` as a textured PLY in MeshLab's layout (as Agisoft Metashape writes
    it too): one ``comment TextureFile`` per material (its ``map_Kd`` image, copied next
    to ``dest``), the face properties ``texcoord`` (``u v`` per corner, float32) and,
    with more than one material, ``texnumber``; float64 coordinates, binary little-endian
    unless ``ascii``.  :func:`stages.io.read_ply_polygons` reads it back.  Returns the
    paths written."""
    dest = Path(dest)
    img_map, images = _copy_images(dest, tex)
    files = []
    for m in tex.materials:
        name = _diffuse_image(m)
        files.append(img_map.get(name, PureWindowsPath(name).name) if name else m.name)
    n, m_ = V.shape[0], F.shape[0]
    with_tn = len(files) > 1
    head = ["ply", f"format {'ascii' if ascii else 'binary_little_endian'} 1.0",
            f"comment dde-pipeline output, from {tex.source.name}"]
    head += [f"comment TextureFile {f}" for f in files]
    head += [f"element vertex {n}", "property double x", "property double y", "property double z"]
    vfields = [("p", "<f8", 3)]
    if normals is not None:
        head += ["property float nx", "property float ny", "property float nz"]
        vfields.append(("n", "<f4", 3))
    if colors is not None:
        head += ["property uchar red", "property uchar green", "property uchar blue"]
        vfields.append(("c", "u1", 3))
    head += [f"element face {m_}", "property list uchar int vertex_indices", "property list uchar float texcoord"]
    ffields = [("n", "u1"), ("v", "<i4", 3), ("m", "u1"), ("t", "<f4", 6)]
    if with_tn:
        head.append("property int texnumber")
        ffields.append(("k", "<i4"))
    head.append("end_header")
    vert = np.zeros(n, dtype=vfields)
    vert["p"] = V
    if normals is not None:
        vert["n"] = normals
    if colors is not None:
        vert["c"] = np.clip(np.rint(np.asarray(colors) * 255.0), 0, 255)
    face = np.zeros(m_, dtype=ffields)
    face["n"], face["v"], face["m"], face["t"] = 3, F, 6, tex.uv.reshape(m_, 6)
    if with_tn:
        face["k"] = np.maximum(tex.material, 0)
    if ascii:
        vcols = [V] + ([normals] if normals is not None else []) + ([vert["c"]] if colors is not None else [])
        vfmt = " ".join(["%.17g"] * 3 + ["%.9g"] * (3 if normals is not None else 0)
                        + ["%d"] * (3 if colors is not None else 0))
        fcols = [np.full((m_, 1), 3), F, np.full((m_, 1), 6), face["t"].astype(np.float64)]
        ffmt = "%d %d %d %d %d" + " %.9g" * 6
        if with_tn:
            fcols.append(face["k"][:, None])
            ffmt += " %d"
        body = (rows(vfmt, np.hstack([np.asarray(c, dtype=np.float64) for c in vcols])) + "\n"
                + rows(ffmt, np.hstack([np.asarray(c, dtype=np.float64) for c in fcols])) + "\n").encode()
    else:
        body = vert.tobytes() + face.tobytes()
    with atomic_path(dest) as tmp:
        Path(tmp).write_bytes(("\n".join(head) + "\n").encode() + body)
    return {"mesh": str(dest), "images": images}


def write_textured_obj(dest: Path, V: np.ndarray, F: np.ndarray, tex: Texture,
                       normals: np.ndarray | None = None) -> dict:
    """Write ``dest`` (OBJ with ``vt`` per corner and ``usemtl`` groups), ``<stem>.mtl`` and
    the images the materials use, next to it, each atomically.  Returns the paths."""
    dest = Path(dest)
    img_map, images = _copy_images(dest, tex)
    mtl_name = dest.with_suffix(".mtl").name
    written = {"mesh": str(dest), "mtl": str(dest.with_suffix(".mtl")), "images": images}
    lines = [f"# written by dde-pipeline from {tex.source.name}"]
    for m in tex.materials:
        lines.append(f"newmtl {m.name}")
        for ln in m.lines:
            key = ln.split(None, 1)[0]
            if key in _IMAGE_KEYS:
                head, name = map_file(ln)
                if name in img_map:
                    ln = f"{head} {img_map[name]}"
            lines.append(ln)
    write_text(dest.with_suffix(".mtl"), "\n".join(lines) + "\n")
    # one vt per distinct corner UV
    uv = tex.uv.reshape(-1, 2)
    uq, uinv = np.unique(uv, axis=0, return_inverse=True)
    uinv = uinv.reshape(-1, 3) + 1
    Fv = F + 1
    parts = [f"# dde-pipeline output: {V.shape[0]} vertices, {F.shape[0]} faces", f"mtllib {mtl_name}"]
    parts.append(rows("v " + XYZ, V))
    if normals is not None:
        parts.append(rows("vn %.9g %.9g %.9g", normals))
    parts.append(rows("vt %.17g %.17g", uq))
    if normals is not None:  # f v/vt/vn, the normal numbered as its vertex
        fmt, corners = "f %d/%d/%d %d/%d/%d %d/%d/%d", np.stack([Fv, uinv, Fv], axis=2).reshape(-1, 9)
    else:
        fmt, corners = "f %d/%d %d/%d %d/%d", np.stack([Fv, uinv], axis=2).reshape(-1, 6)
    for mid in np.unique(tex.material):  # one group per material (a few)
        if 0 <= mid < len(tex.materials):
            parts.append(f"usemtl {tex.materials[int(mid)].name}")
        parts.append(rows(fmt, corners[tex.material == mid]))
    write_text(dest, "\n".join(parts) + "\n")
    return written
