"""Reading and writing meshes and reports, with Open3D, atomically.

Input files are only ever opened for reading.  Every output is written to a
temporary file in the destination folder and then renamed over the final name, so
a reader never sees a half-written file.
"""
from __future__ import annotations

import hashlib
from contextlib import contextmanager
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from dde.errors import (EmptyMeshError, InputError, InvalidMeshError, MeshFileNotFoundError,
                        OutputError, UnsupportedFormatError)

READ_FORMATS = (".ply", ".obj", ".off", ".stl")
WRITE_FORMATS = ("ply", "obj", "off", "stl")


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _o3d():
    try:
        import open3d as o3d
    except ImportError as exc:  # libusb missing is the usual cause on Debian
        msg = str(exc)
        hint = " (install the system library: apt-get install libusb-1.0-0)" if "libusb" in msg else ""
        raise InputError(f"cannot import open3d: {msg}{hint}") from None
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


class _CaptureReaderOutput:
    """Capture what the readers print: the C++ parsers (RPly, tinyobj) on file
    descriptor 2, Open3D's own logger through Python's ``sys.stdout``, so that a parse
    failure becomes part of one typed error instead of stray lines.  Open3D's warnings
    are let through for the time of the read (the pipeline keeps it at errors only
    otherwise): one of them is the only sign that its PLY and OFF readers dropped a
    polygon they could not split."""

    def __enter__(self):
        self.text = ""
        try:
            sys.stderr.flush()
            self._saved = os.dup(2)
            self._tmp = tempfile.TemporaryFile(mode="w+b")
            os.dup2(self._tmp.fileno(), 2)
        except (OSError, ValueError):  # no real fd 2 (embedded interpreters): do nothing
            self._saved = None
        self._py_stdout, sys.stdout = sys.stdout, __import__("io").StringIO()
        self._o3d = sys.modules.get("open3d")
        if self._o3d is not None:
            self._o3d.utility.set_verbosity_level(self._o3d.utility.VerbosityLevel.Warning)
        return self

    def __exit__(self, *exc):
        if self._o3d is not None:
            self._o3d.utility.set_verbosity_level(self._o3d.utility.VerbosityLevel.Error)
        text, sys.stdout = sys.stdout.getvalue(), self._py_stdout
        if self._saved is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
            self._tmp.seek(0)
            text = self._tmp.read().decode("utf-8", "replace") + "\n" + text
            self._tmp.close()
        self.text = "\n".join(_ANSI.sub("", ln).strip() for ln in text.splitlines() if ln.strip())
        return False

    def reader_lines(self) -> str:
        """What the C++ parsers printed, without Open3D's own warnings."""
        return " ".join(ln for ln in self.text.splitlines() if not ln.startswith("[Open3D"))


_ANSI = __import__("re").compile(r"\x1b\[[0-9;]*m")
UNSPLIT_POLYGON = "could not be decomposed into triangles"  # Open3D's warning when it drops a polygon


def read_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Read a triangle mesh with Open3D: :func:`read_mesh_textured` without the texture."""
    return read_mesh_textured(path)[:4]


def read_mesh_textured(path: str | os.PathLike, notes: dict | None = None):
    """Read a triangle mesh with Open3D, with its texture (:mod:`stages.texture`).

    ``notes``: a dict that receives what the reading changed, for the report: an OBJ with
    polygons (quads, n-gons; Open3D keeps only its triangles and skips the rest without
    a word) is read by :func:`read_obj_polygons`, every polygon split into
    triangles, with its texture coordinates and materials but without vertex normals or
    colours: ``{"polygons_triangulated": n, "dropped": [...]}`` (what it had of those).

    Returns ``(V, F, colors, normals, texture)`` as float64/int64 arrays (colours,
    normals and the :class:`~stages.texture.Texture` ``None`` when absent).  Raises a subclass of :class:`~dde.errors.InputError` naming
    the file for a missing file, an unsupported extension, an unreadable or empty
    file, a mesh without faces, non-finite coordinates or out-of-range indices.
    """
    p = Path(path)
    if not p.exists():
        raise MeshFileNotFoundError("no such file", str(p))
    if not p.is_file():
        raise MeshFileNotFoundError("not a regular file", str(p))
    ext = p.suffix.lower()
    if ext not in READ_FORMATS:
        raise UnsupportedFormatError(
            f"unsupported extension {ext or '(none)'!r}; readable: {', '.join(READ_FORMATS)}", str(p))
    if p.stat().st_size == 0:
        raise EmptyMeshError("the file is empty", str(p))
    recoded = _utf16_as_utf8(p)
    if recoded is not None:  # read from a UTF-8 copy; errors and the report name the input
        data, encoding = recoded
        with tempfile.TemporaryDirectory(prefix="dde-utf8-") as tmp:
            q = Path(tmp) / p.name
            q.write_bytes(data)
            try:
                out = read_mesh_textured(q, notes)
            except InputError as exc:
                raise type(exc)(exc.message, str(p)) from None
        if notes is not None:
            notes.update(text_encoding=f"{encoding}, read from a UTF-8 copy"
                         + ("; its MTL and texture images not looked for" if ext == ".obj" else ""))
        return out[:4] + (None,)
    if ext in (".ply", ".off"):  # before Open3D, which crashes the process on these
        bad = (ply_header_error(p) if ext == ".ply" else None) or polygon_index_error(p)
        if bad:
            raise InvalidMeshError(bad, str(p))
    o3d = _o3d()
    try:
        with _CaptureReaderOutput() as cap:
            mesh = o3d.io.read_triangle_mesh(str(p), enable_post_processing=False, print_progress=False)
    except Exception as exc:
        raise InputError(f"cannot read mesh: {exc}", str(p)) from None
    reader_error = cap.reader_lines()
    unsplit = cap.text.count(UNSPLIT_POLYGON)
    if ext == ".ply" and ("parse header" in reader_error.lower() or "unexpected token" in reader_error.lower()):
        fixed = ply_header_as_comments(p)
        if fixed is not None:  # read again from a repaired copy; the input is left as it is
            data, moved = fixed
            with tempfile.TemporaryDirectory(prefix="dde-ply-") as tmp:
                q = Path(tmp) / "header_repaired.ply"
                q.write_bytes(data)
                bad = polygon_index_error(q)
                if bad:
                    raise InvalidMeshError(bad, str(p))
                with _CaptureReaderOutput() as cap:
                    mesh = o3d.io.read_triangle_mesh(str(q), enable_post_processing=False, print_progress=False)
            reader_error = cap.reader_lines()
            unsplit = cap.text.count(UNSPLIT_POLYGON)
            if notes is not None:
                notes.update(ply_header_lines_as_comments=moved)
    if ext == ".stl" and len(mesh.triangles) == 0:
        short = stl_shortfall(p)
        if short:
            raise InputError(short, str(p))
        own = read_stl_binary(p)
        if own is not None:  # a binary STL Open3D refuses (a wrong count in its header, a header it misreads)
            V, F, n_head = own
            why = (f"the header says {n_head} triangles and the file holds {len(F)}" if n_head != len(F)
                   else f"its header starts with {p.read_bytes()[:2]!r}")
            if notes is not None:
                notes.update(stl_reader=f"{why}: Open3D reads none; read by stages.io.read_stl_binary")
            return _checked(p, V, F), F, None, None, None
        own = read_stl_ascii(p)
        if own is not None:  # an ASCII STL Open3D reads nothing of (keywords in upper case)
            V, F, n_split, n_dropped = own
            if not F.shape[0]:
                raise EmptyMeshError(f"the ASCII STL has {V.shape[0]} vertex lines but no face of three or "
                                     "more vertices", str(p))
            if notes is not None:
                with open(p, "rb") as fh:
                    head = fh.read(4180)
                upper = head.lstrip()[:5] != b"solid" or b"facet" not in head
                notes.update(stl_reader=("its keywords are not in lower case" if upper else "an ASCII STL")
                             + ": Open3D reads none; read by stages.io.read_stl_ascii",
                             **({"polygons_triangulated": n_split, "dropped": []} if n_split else {}),
                             **({"stl_loops_dropped": n_dropped} if n_dropped else {}))
            return _checked(p, V, F), F, None, None, None
    if ext == ".stl" and len(mesh.triangles):
        own = _ascii_stl_recount(p, len(mesh.triangles))
        if own is not None:  # an ASCII STL with facets of more than three vertices: Open3D keeps three
            V, F, n_split, n_dropped = own
            if notes is not None:
                notes.update(stl_reader=f"it has facets of more than three vertices: Open3D reads {len(mesh.triangles)} "
                             f"triangles of them, {F.shape[0]} in all; read by stages.io.read_stl_ascii",
                             polygons_triangulated=n_split, dropped=[],
                             **({"stl_loops_dropped": n_dropped} if n_dropped else {}))
            return _checked(p, V, F), F, None, None, None
    textured_ply = ext == ".ply" and "texcoord" in ply_face_properties(p)  # Open3D drops PLY texcoords
    if (unsplit and ext in (".ply", ".off")) or textured_ply:  # or drops polygons it could not split
        try:
            own = read_ply_polygons(p) if ext == ".ply" else read_off_polygons(p)
        except PlyDamaged as exc:
            raise InvalidMeshError(f"its faces do not fit the file: {exc}: a damaged or truncated file?",
                                   str(p)) from None
        if unsplit and (own is None or not own[1].shape[0]):
            raise InputError(f"Open3D could not split {unsplit} of its polygons into triangles (concave "
                             f"polygons) and would drop them, and the pipeline's own {ext[1:].upper()} reader "
                             "does not follow this file; save it with triangles only", str(p))
        if own is not None and own[1].shape[0]:
            parts = own[5] if ext == ".ply" else None
            why = (f"Open3D could not split {unsplit} polygons into triangles and drops them" if unsplit
                   else "Open3D does not read a PLY's texture coordinates (face property texcoord)")
            if notes is not None:
                notes.update(**{f"{ext[1:]}_reader": f"{why}; read by stages.io.read_{ext[1:]}_polygons"},
                             polygons_triangulated=own[2], dropped=own[4])
            V, F, colors = own[0], own[1], own[3]
            return _checked(p, V, F), F, colors, None, _ply_texture(p, parts)
    poly, lines, face_lines = None, None, None
    if ext == ".obj":
        try:
            lines = p.read_bytes().splitlines()
        except OSError as exc:
            raise InputError(f"cannot read mesh: {exc}", str(p)) from None
        face_lines = obj_face_lines(lines)
        if not face_lines and len(mesh.triangles) == 0:  # Open3D reads no vertex of a faceless OBJ either
            nv = sum(ln[:2] in (b"v ", b"v\t") for ln in lines)
            other = sorted({ln[:1].decode() for ln in lines if ln[:2] in (b"l ", b"p ", b"l\t", b"p\t")})
            if nv:
                raise EmptyMeshError(f"the file has {nv} vertices but no faces (no 'f' lines"
                                     + (f"; only {' and '.join(repr(k) for k in other)} elements: lines or points"
                                        if other else ": a point cloud") + ")", str(p))
        if len(face_lines) != len(mesh.triangles):  # Open3D skipped the polygons
            poly = read_obj_polygons(p, lines)
    off = None  # an OFF that Open3D read no face of, read again here
    if ext == ".off" and len(mesh.triangles) == 0:
        off = read_off_polygons(p)
        if off is not None and off[1].shape[0]:
            if notes is not None:
                notes.update(off_reader="Open3D read no face; read by stages.io.read_off_polygons",
                             polygons_triangulated=off[2], dropped=off[4])
            V, F, _, colors, _ = off
            return _checked(p, V, F), F, colors, None, None
        why = off_format_error(p) if off is None and len(mesh.vertices) == 0 else None
        if why is not None:
            raise why
    if poly is None and reader_error and ("error" in reader_error.lower() or "fail" in reader_error.lower()):
        short = ply_shortfall(p) if ext == ".ply" else None
        raise InputError(f"cannot parse the file ({reader_error[:300]})" + (f"; {short}" if short else ""), str(p))
    src = None  # Open3D's vertex of each vertex, when the file's own numbering replaces Open3D's
    poly_texture = None
    if poly is not None:
        V, F, n_poly, poly_uv, poly_materials = poly
        if poly_uv is not None and np.isfinite(poly_uv).all():
            from .texture import polygon_texture
            poly_texture = polygon_texture(p, poly_uv, poly_materials)
        if notes is not None:
            had = {b"vn": "normals"} if poly_texture is not None else {b"vt": "texture coordinates", b"vn": "normals"}
            dropped = [what for key, what in had.items() if any(ln.split(b" ", 1)[0] == key for ln in lines)]
            if mesh.has_vertex_colors():
                dropped.append("vertex colours")
            notes.update(polygons_triangulated=n_poly, dropped=dropped)
    else:
        V = np.asarray(mesh.vertices, dtype=np.float64)
        F = np.asarray(mesh.triangles, dtype=np.int64)
        if ext in (".obj", ".off", ".stl") and V.shape[0] and F.shape[0] and np.isfinite(V).all():
            V, F, src = exact_positions(p, V, F, lines=lines, face_lines=face_lines)
    _checked(p, V, F)
    if poly is not None:  # positions, and the texture coordinates when every corner has them
        return V, F, None, None, poly_texture
    colors = np.asarray(mesh.vertex_colors, dtype=np.float64) if mesh.has_vertex_colors() else None
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64) if mesh.has_vertex_normals() else None
    if src is not None:
        colors = colors[src] if colors is not None and len(colors) == len(mesh.vertices) else None
        normals = normals[src] if normals is not None and len(normals) == len(mesh.vertices) else None
    from .texture import read_texture
    return V, F, colors, normals, read_texture(p, mesh)


def _utf16_as_utf8(p: Path):
    """``(utf8 bytes, encoding)`` of a text mesh file saved as UTF-16 (a byte-order mark
    ``FF FE`` or ``FE FF`` first: Windows tools and PowerShell's redirection write these),
    or of a PLY that starts with UTF-8's mark (which RPly rejects; the OBJ, OFF and STL
    readers skip it); ``None`` otherwise, or when the text does not decode.  No mesh
    reader here reads UTF-16: every line of such a file is unreadable to them."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(3)
        if head[:2] in (b"\xff\xfe", b"\xfe\xff"):
            enc = "UTF-16LE" if head[:2] == b"\xff\xfe" else "UTF-16BE"
            text = p.read_bytes()[2:].decode(enc.lower().replace("utf-16", "utf-16-"))
            if not text[:4096].isascii():
                return None  # binary data (a binary STL's free header can start so), not UTF-16 text
            return text.encode("utf-8"), enc
        if head == b"\xef\xbb\xbf" and p.suffix.lower() == ".ply":
            return p.read_bytes()[3:], "UTF-8 with a byte-order mark"
    except (OSError, UnicodeDecodeError):
        return None
    return None


PLY_HEADER_KEYWORDS = (b"format", b"comment", b"obj_info", b"element", b"property", b"end_header")


def ply_header_as_comments(p: Path):
    """``(data, moved)``: the bytes of the PLY file ``p`` with every header line that is
    not a PLY keyword, before the first ``element`` line, turned into a comment, and
    those lines (``[(line number, text)]``,
    1-based), or ``None`` when the file has no such line, has one after the first
    ``element`` line (a damaged element or property line, not a stray one), or is not a
    PLY.  For the files
    RPly (Open3D's reader) rejects as a whole ("Unexpected token", "unable to parse header"): Blender
    2.4x's exporter writes its ``Created by Blender3D ...`` line without ``comment``.
    Only the header is rewritten; the body (ASCII or binary) is kept byte for byte."""
    try:
        data = p.read_bytes()
    except OSError:
        return None
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        return None
    stop = data.find(b"\n", end)
    stop = len(data) if stop < 0 else stop + 1
    lines = data[:stop].splitlines(keepends=True)
    moved, out, elements = [], [lines[0]], False
    for i, ln in enumerate(lines[1:], start=2):
        word = ln.split(None, 1)[0] if ln.strip() else b""
        elements = elements or word == b"element"
        if word and word not in PLY_HEADER_KEYWORDS and elements:
            return None  # a damaged element or property line: no guess at what it was
        if word and word not in PLY_HEADER_KEYWORDS:
            moved.append((i, ln.strip().decode("utf-8", "replace")[:120]))
            ln = b"comment " + ln.lstrip()
        out.append(ln)
    if not moved:
        return None
    return b"".join(out) + data[stop:], moved


def _checked(p: Path, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``V``, once the mesh read from ``p`` has vertices and faces, finite coordinates
    and face indices in range; a subclass of :class:`~dde.errors.InputError` naming the
    file otherwise."""
    if V.shape[0] == 0:
        raise EmptyMeshError("no vertices could be read (empty or unreadable file)", str(p))
    if F.shape[0] == 0:
        raise EmptyMeshError(f"the mesh has {V.shape[0]} vertices but no faces", str(p))
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise InvalidMeshError(f"{int(bad.sum())} vertices have NaN or Inf coordinates "
                               f"(first: vertex {int(np.argmax(bad))})", str(p))
    if F.min() < 0 or F.max() >= V.shape[0]:
        nb = int(np.sum((F < 0) | (F >= V.shape[0])))
        raise InvalidMeshError(f"{nb} face indices are out of range [0, {V.shape[0] - 1}]", str(p))
    return V


def checked_arrays(V, F, name: str, colors=None, normals=None):
    """``(V, F, colors, normals)`` as float64 ``(n, 3)`` and int64 ``(m, 3)`` arrays (and
    float64 ``(n, 3)`` or ``None``) for the in-memory entry points
    (:func:`stages.pipeline.repair_arrays`, :func:`stages.api.repair`), or
    :class:`~dde.errors.InvalidMeshError` / :class:`~dde.errors.EmptyMeshError` naming
    ``name`` and the problem, as a file gets from :func:`read_mesh`: the checks of
    :func:`dde.topology.checked_mesh` (shapes, integer face indices that name vertices,
    finite positions, one colour and normal per vertex; Open3D's cleanup crashed the
    process on a negative index), and no vertex or no face."""
    from dde.topology import checked_mesh

    try:
        if np.size(V) == 0:
            raise EmptyMeshError("V has no vertices", name)
        if F is not None and np.size(F) == 0:
            raise EmptyMeshError(f"the mesh has {len(V)} vertices but no faces", name)
        Va, Fa = checked_mesh(V, F, "", values={"colors": (colors, 3), "normals": (normals, 3)})
    except InvalidMeshError as exc:
        raise InvalidMeshError(exc.message, name) from None
    except (TypeError, ValueError):  # not an array at all (np.size of a ragged list)
        raise InvalidMeshError("V and F must be arrays of numbers", name) from None
    as64 = lambda x: None if x is None else np.asarray(x, dtype=np.float64)  # noqa: E731
    return Va, Fa, as64(colors), as64(normals)


FLOAT32_KEEP_REL = 1e-6  # Open3D's float32 positions are kept when within this fraction of the bbox diagonal


def _float32_enough(W: np.ndarray, V: np.ndarray) -> bool:
    """Open3D's float32 ``V`` is within :data:`FLOAT32_KEEP_REL` of the diagonal of the
    file's float64 ``W``: a mesh less than about 17 diagonals from the origin (float32
    rounds to 6e-8 of a coordinate; ``face_scan.off``, 3.5 diagonals out, to 1.2e-7 of its
    diagonal), read as before, so that its fills and the committed benchmarks do not move.  They are
    that sensitive: with the float64 values of ``demosthenes_bust.obj`` (3.5e-8 of the
    diagonal away) the mesh-independence measure of the pipeline's fill of a disc cut in it
    (``tests/test_mesh_independence.py``) moves from 0.088 % to 0.17 % of the diagonal.
    Far from the origin (map coordinates) float32 is not enough."""
    diag = float(np.linalg.norm(np.ptp(W, axis=0))) if W.size else 0.0
    return W.shape == V.shape and float(np.abs(W - V).max(initial=0.0)) <= FLOAT32_KEEP_REL * diag


def _float32_surely_enough(V: np.ndarray) -> bool:
    """:func:`_float32_enough` holds for every file whose float64 values are
    :func:`_float32_consistent` with Open3D's ``V``, whatever they are: those values lie
    within ``a = 2 eps32 max|V|`` (to first order) of ``V``, which moves the diagonal by
    at most ``2 sqrt(3) a``.  Then the file need not be read again."""
    if not V.size:
        return False
    eps = float(np.finfo(np.float32).eps)
    a = 2.0 * eps * float(np.abs(V).max()) * (1.0 + 4.0 * eps)
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    return a <= FLOAT32_KEEP_REL * (diag - 2.0 * np.sqrt(3.0) * a) * (1.0 - 1e-9)


def _float32_consistent(A: np.ndarray, B: np.ndarray) -> bool:
    """``A`` (float64 parsed from the text) rounds to ``B`` (what Open3D read, float32)."""
    tol = 2.0 * np.finfo(np.float32).eps * np.maximum(np.abs(A), np.finfo(np.float32).tiny)
    return A.shape == B.shape and bool(np.all(np.abs(A - B) <= tol))


def _by_corners(V: np.ndarray, F: np.ndarray, Wc: np.ndarray, file_F: np.ndarray, n_file: int):
    """``(V, F, src)`` from the float64 corner positions ``Wc (m, 3, 3)`` of Open3D's faces
    ``F``, whose vertices in the file are ``file_F``.

    When every Open3D vertex has one position among its corners, Open3D's numbering is
    kept with the float64 values (``src`` ``None``).  When Open3D merged file vertices
    that are distinct in float64 (it merges equal float32 positions: a fine scan at map
    coordinates collapses), the file's own vertices and faces are returned, with ``src``
    the Open3D vertex of each (for its colour and normal).  ``V`` unchanged, and
    ``src`` ``None``, unless every corner rounds to Open3D's float32 value."""
    if not _float32_consistent(Wc, V[F]):
        return V, F, None
    out = V.copy()
    out[F] = Wc
    if np.array_equal(out[F], Wc):
        return (V if _float32_enough(out, V) else out), F, None
    W = np.zeros((n_file, 3))
    W[file_F] = Wc
    src = np.zeros(n_file, dtype=np.int64)
    src[file_F] = F
    return W, file_F.copy(), src


def exact_positions(p: Path, V: np.ndarray, F: np.ndarray, lines: list | None = None,
                    face_lines: list | None = None):
    """``(V, F, src)``: the vertex positions of an OBJ, OFF or ASCII STL file in float64.

    Open3D parses OBJ and OFF coordinates as float32 (7 significant digits), which
    quantizes a georeferenced scan (coordinates near 4e6, a common photogrammetry export)
    by up to 0.25 units, and its OBJ and STL readers merge vertices whose float32
    positions are equal.  The ``v`` lines (OBJ), the vertex block (OFF) or the ``vertex``
    lines (ASCII STL) are read again here in float64 and matched to Open3D's vertices:
    OFF keeps the file's vertex order; OBJ and STL through the faces' corners
    (:func:`_by_corners`, which returns the file's own numbering, and ``src``, where
    Open3D merged distinct vertices).  Binary STL is float32 by its format.  Every
    position must round to Open3D's value; otherwise, for a file this parser does not
    follow (polygons, relative indices), and for a mesh whose float32 values are within
    1e-6 of its diagonal (:func:`_float32_enough`: one near the origin), Open3D's
    ``(V, F)`` is returned unchanged.  ``lines``, ``face_lines``: the file's lines (bytes)
    and its OBJ face lines (:func:`obj_face_lines`), when the caller has them.
    """
    keep = (V, F, None)
    try:
        if p.suffix.lower() == ".off" and _float32_surely_enough(V):  # OFF keeps the file's vertices: no merge
            return keep
        lines = p.read_bytes().splitlines() if lines is None else lines
        if p.suffix.lower() == ".stl":  # ASCII STL: one `vertex` line per corner, face by face
            if not lines or lines[0].lstrip()[:5].lower() != b"solid":
                return keep
            vl = [ln for ln in (t.strip() for t in lines) if ln[:6].lower() == b"vertex"]
            if len(vl) != 3 * F.shape[0]:
                return keep
            W = np.loadtxt(vl, usecols=(1, 2, 3), dtype=np.float64, ndmin=2)
            return _by_corners(V, F, W.reshape(-1, 3, 3), np.arange(W.shape[0]).reshape(-1, 3), W.shape[0])
        if p.suffix.lower() == ".off":
            sec = _off_sections(lines)
            if sec is None or sec.nv != V.shape[0]:
                return keep
            W = np.loadtxt(sec.vertices, usecols=(0, 1, 2), dtype=np.float64, ndmin=2)
            return (W, F, None) if _float32_consistent(W, V) and not _float32_enough(W, V) else keep
        vl = [ln for ln in lines if ln[:2] in (b"v ", b"v\t")]
        W = np.loadtxt(vl, usecols=(1, 2, 3), dtype=np.float64, ndmin=2)
        fl = obj_face_lines(lines) if face_lines is None else face_lines
        if len(fl) != F.shape[0]:  # faces Open3D did not read as they are: left to its values
            return keep
        k = 1  # tokens per corner once the slashes are spaces: 1, 1/2 -> 2, 1//3 and 1/2/3 -> 3
        if b"/" in fl[0]:
            fl = b"\n".join(fl).replace(b"//", b" 0 ").replace(b"/", b" ").splitlines()
            k = len(fl[0].split()[1:]) // 3
        corner = np.loadtxt(fl, usecols=(1, 1 + k, 1 + 2 * k), dtype=np.int64, ndmin=2)
        if corner.min() < 1 or corner.max() > W.shape[0]:  # relative (negative) indices
            return keep
        return _by_corners(V, F, W[corner - 1], corner - 1, W.shape[0])
    except (OSError, ValueError, IndexError):
        return keep


def obj_face_lines(lines: list) -> list:
    """The face (``f``) lines of an OBJ's lines (bytes)."""
    return [ln for ln in lines if ln[:2] in (b"f ", b"f\t")]


def _fan(idx: np.ndarray) -> np.ndarray:
    """The fan triangles ``(0, j, j+1)`` of polygons ``idx`` (``(r, c)``, one row per
    polygon of ``c`` corners), as ``(r, c - 2, 3)``."""
    c = idx.shape[1]
    j = np.arange(1, c - 1)
    return np.stack([np.repeat(idx[:, :1], c - 2, axis=1), idx[:, j], idx[:, j + 1]], axis=2)


def _ear_clip(P: np.ndarray) -> np.ndarray | None:
    """Local corner triples ``(c - 2, 3)`` of one simple polygon ``P`` (``(c, 2)``,
    counter-clockwise), by ear clipping; ``None`` when it finds no ear (a self-crossing
    or degenerate outline).  O(c^2) on one polygon: only the concave ones come here."""
    left = list(range(len(P)))
    out = []
    while len(left) > 3:
        m = len(left)
        for k in range(m):
            a, b, c = left[k - 1], left[k], left[(k + 1) % m]
            ab, ac = P[b] - P[a], P[c] - P[a]
            if ab[0] * ac[1] - ab[1] * ac[0] <= 0:
                continue  # a reflex (or flat) corner is no ear
            Q = P[left]
            Q = Q[~((Q == P[a]).all(1) | (Q == P[b]).all(1) | (Q == P[c]).all(1))]
            # no other corner inside the triangle (a, b, c), its edges included; the
            # corners at a, b or c themselves (a keyhole's bridge visits a vertex twice) aside
            d1 = (P[b, 0] - P[a, 0]) * (Q[:, 1] - P[a, 1]) - (P[b, 1] - P[a, 1]) * (Q[:, 0] - P[a, 0])
            d2 = (P[c, 0] - P[b, 0]) * (Q[:, 1] - P[b, 1]) - (P[c, 1] - P[b, 1]) * (Q[:, 0] - P[b, 0])
            d3 = (P[a, 0] - P[c, 0]) * (Q[:, 1] - P[c, 1]) - (P[a, 1] - P[c, 1]) * (Q[:, 0] - P[c, 0])
            if np.any((d1 >= 0) & (d2 >= 0) & (d3 >= 0)):
                continue
            out.append((a, b, c))
            del left[k]
            break
        else:
            return None
    out.append(tuple(left))
    return np.array(out, dtype=np.int64)


def _polygon_triangles(V: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The triangles of polygons ``idx`` (``(r, c)``, one row per polygon of ``c``
    corners, in their order around the face) as local corner triples ``(r, c - 2, 3)``
    (indices 0..c-1 into each row).  A convex polygon is fanned from its first corner;
    a concave one (a corner turning against the face's Newell normal, in the face's
    plane) is split by ear clipping in that plane, so that no triangle covers what is
    outside the face, as a fan would; a polygon ear clipping cannot split (a
    self-crossing outline) stays a fan.  The orientation is the face's in every case."""
    r, c = idx.shape
    local = np.broadcast_to(_fan(np.arange(c)[None, :]), (r, c - 2, 3)).copy()
    if c == 3 or r == 0 or idx.min() < 0 or idx.max() >= V.shape[0]:
        return local  # triangles; or indices out of range, which the caller reports
    nxt, prv = np.r_[1:c, 0], np.r_[c - 1, 0:c - 1]
    X, Y, Z = (V[:, k][idx] for k in range(3))  # (r, c) each: coordinate-major, contiguous
    Xn, Yn, Zn = X[:, nxt], Y[:, nxt], Z[:, nxt]
    N = np.stack([(Y * Zn - Z * Yn).sum(1), (Z * Xn - X * Zn).sum(1), (X * Yn - Y * Xn).sum(1)], axis=1)
    ex, ey, ez = Xn - X, Yn - Y, Zn - Z  # twice the Newell normal above; the edges here
    px, py, pz = ex[:, prv], ey[:, prv], ez[:, prv]  # the edge before each corner
    turn = ((py * ez - pz * ey) * N[:, :1] + (pz * ex - px * ez) * N[:, 1:2] + (px * ey - py * ex) * N[:, 2:])
    scale = (ex * ex + ey * ey + ez * ez).max(axis=1) * np.linalg.norm(N, axis=1)
    concave = np.flatnonzero((turn < -1e-12 * scale[:, None]).any(axis=1) & (scale > 0))
    for i in concave:  # only the concave polygons: none in a scan's quads
        n = N[i] / np.linalg.norm(N[i])
        e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)  # (e1, e2, n) right-handed: the face runs counter-clockwise
        Pi = V[idx[i]]
        tri = _ear_clip(np.c_[Pi @ e1, Pi @ e2])
        if tri is not None:
            local[i] = tri
    return local


def _split(a: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Per-corner indices ``a`` (``(r, c)``) gathered by local corner triples ``local``
    (``(r, c - 2, 3)``, :func:`_polygon_triangles`): ``(r * (c - 2), 3)``."""
    return np.take_along_axis(a, local.reshape(a.shape[0], -1), axis=1).reshape(-1, 3)


def read_obj_polygons(p: Path, lines: list | None = None):
    """``(V, F, n_polygons, uv, material_names)`` of an OBJ that has polygons (quads,
    n-gons), each split into triangles (a fan; ear clipping when concave;
    ``n_polygons``: how many had more than 3 corners); ``None`` when the file has no polygon or cannot be parsed here.  What
    Open3D's reader drops: it keeps the triangles of such a file and silently skips every
    other face.  ``uv``: the ``(m, 3, 2)`` texture coordinates of the triangles' corners
    when every face corner has a ``vt`` index (else ``None``), and ``material_names`` the
    ``usemtl`` name in force at each triangle (``None`` before the first).  Vertex
    normals and colours are not read.  Relative (negative) indices count back from the
    vertices (texture vertices) defined before the face.  ``lines``: the file's lines
    (bytes) when the caller has them.  The faces are split into index arrays by corner
    count, one array per count (3, 4, 5, ...), and split together (:func:`_polygon_triangles`:
    a fan, or ear clipping for a concave polygon)."""
    try:
        lines = p.read_bytes().splitlines() if lines is None else lines
        head = [ln[:3] for ln in lines]
        is_v = np.array([h[:2] in (b"v ", b"v\t") for h in head], dtype=bool)
        is_vt = np.array([h in (b"vt ", b"vt\t") for h in head], dtype=bool)
        vl = [ln for ln, v in zip(lines, is_v) if v]
        if not vl:
            return None
        V = np.loadtxt(vl, usecols=(1, 2, 3), dtype=np.float64, ndmin=2)
        at = [i for i, h in enumerate(head) if h[:2] in (b"f ", b"f\t")]
        if not at:
            return None
        before = np.cumsum(is_v)[at]  # vertices defined before each face (relative indices)
        corners = [lines[i].split(b"#", 1)[0].split()[1:] for i in at]
        n = np.fromiter((len(t) for t in corners), dtype=np.int64, count=len(corners))
        if n.max() <= 3:
            return None  # no polygon: Open3D's own reading stands
        # v, v/vt, v//vn, v/vt/vn: the vertex index before the first slash, the texture's after it
        parts = [[t.split(b"/") for t in c] for c in corners]
        with_uv = bool(is_vt.any()) and all(len(q) > 1 and q[1] for c in parts for q in c)
        VT = np.loadtxt([ln for ln, v in zip(lines, is_vt) if v], usecols=(1, 2), dtype=np.float64,
                        ndmin=2) if with_uv else None
        before_vt = np.cumsum(is_vt)[at]
        # the material in force at each face line: the last usemtl before it
        mat_at = [i for i, ln in enumerate(lines) if ln.startswith(b"usemtl")]
        mat_names = [lines[i].split(None, 1)[1].strip().decode("utf-8", "replace") if len(lines[i].split()) > 1
                     else "" for i in mat_at]
        which = np.searchsorted(np.asarray(mat_at, dtype=np.int64), np.asarray(at), side="right") - 1
        tri, tuv, order = [], [], []
        for c in np.unique(n[n >= 3]):  # one pass per corner count (3, 4, 5, ...), not per face
            rows = np.flatnonzero(n == c)
            idx = np.array([[q[0] for q in parts[r]] for r in rows], dtype=np.int64)
            idx = np.where(idx > 0, idx - 1, before[rows, None] + idx)
            local = _polygon_triangles(V, idx)
            tri.append(_split(idx, local))
            if with_uv:
                try:
                    ti = np.array([[q[1] for q in parts[r]] for r in rows], dtype=np.int64)
                    ti = np.where(ti > 0, ti - 1, before_vt[rows, None] + ti)
                    if ti.min() < 0:
                        raise IndexError("texture vertex index out of range")
                    tuv.append(VT[_split(ti, local)])
                except (ValueError, IndexError):  # bad vt indices: the positions still stand
                    with_uv = False
            order.append(np.repeat(rows, c - 2))
        sort = np.argsort(np.concatenate(order), kind="stable")  # the file's face order
        F = np.concatenate(tri)[sort]
        uv = np.concatenate(tuv)[sort] if with_uv else None
        face_line = np.concatenate(order)[sort]
        names = [mat_names[w] if w >= 0 else None for w in which[face_line]]
        return V, F, int(np.count_nonzero(n > 3)), uv, names
    except (OSError, ValueError, IndexError):
        return None


class OffSections(NamedTuple):
    """An ASCII OFF file's parts as :func:`_off_sections` splits them."""

    prefix: bytes       # the letters before OFF (ST, C, N, 4; n for nOFF), b"" without a keyword
    nv: int
    nf: int
    vertices: list      # the vertex lines
    faces: list         # the face lines
    homogeneous: bool   # 4OFF: x y z w, the point (x, y, z) / w


def _off_body(lines: list) -> list:
    """An OFF file's lines without comments (``#`` to the end of a line) and blank lines."""
    return [t for t in (ln.split(b"#", 1)[0].strip() for ln in lines) if t]


def _off_sections(lines: list) -> OffSections | None:
    """The parts of an ASCII OFF file's lines (comments and blank lines dropped), or
    ``None`` for one this parser does not follow (binary, ``nOFF`` of another dimension
    than 3, not an OFF at all: :func:`off_format_error` says which).  The header follows
    Geomview's OFF, ``[ST][C][N][4][n]OFF``: texture coordinates, colours and normals per
    vertex, homogeneous coordinates (``4``), a dimension line (``n``, read when it is 3);
    the keyword itself may be left out (Geomview's own samples do), when the first line
    holds only the counts."""
    body = _off_body(lines)
    if not body:
        return None
    head = body[0].split()
    key = head[0]
    if key.upper().endswith(b"OFF"):
        if b"BINARY" in (h.upper() for h in head):
            return None
        prefix, tokens = key[:-3], head[1:]
    elif 2 <= len(head) <= 3 and all(t.isdigit() for t in head):  # no keyword: the counts first
        prefix, tokens = b"", head
    else:
        return None
    start = 1
    need = 3 if prefix.endswith(b"n") else 2  # [Ndim] NVertices NFaces (NEdges unused)
    while len(tokens) < need and start < len(body):  # the counts may follow on the next lines
        tokens = tokens + body[start].split()
        start += 1
    if prefix.endswith(b"n"):
        if int(tokens[0]) != 3:
            return None  # n-dimensional vertices
        tokens = tokens[1:]
    nv, nf = int(tokens[0]), int(tokens[1])
    return OffSections(prefix, nv, nf, body[start:start + nv], body[start + nv:start + nv + nf], b"4" in prefix)


def off_format_error(p: Path) -> InputError | None:
    """Why an OFF file is not one :func:`_off_sections` follows, as the error to raise
    (:class:`~dde.errors.UnsupportedFormatError` for a variant the pipeline does not read,
    :class:`~dde.errors.InvalidMeshError` for a damaged header), or ``None`` when it is
    (or cannot be read: the caller's error stands)."""
    try:
        lines = p.read_bytes().splitlines()
    except OSError:
        return None
    body = _off_body(lines)
    if not body:
        return None
    head = body[0].split()
    word = head[0].decode("utf-8", "replace")[:40]
    if head[0].upper().endswith(b"OFF") and b"BINARY" in (h.upper() for h in head):
        return UnsupportedFormatError(f"a binary OFF ({' '.join(h.decode('utf-8', 'replace') for h in head[:2])}), "
                                      "which the pipeline does not read: save it as ASCII OFF, PLY or OBJ", str(p))
    if head[0].upper().endswith(b"OFF") and head[0][:-3].endswith(b"n"):
        dim = (head[1:] or (body[1].split() if len(body) > 1 else [b"?"]))[0].decode("utf-8", "replace")[:20]
        if dim != "3":
            return UnsupportedFormatError(f"an {word} file of {dim}-dimensional vertices, not a 3D mesh", str(p))
    if not head[0].upper().endswith(b"OFF") and not all(t.isdigit() for t in head):
        return UnsupportedFormatError(f"it does not start with an OFF header (its first word is {word!r}"
                                      + ("; a Geomview OOGL file with an appearance block or a list of objects?"
                                         if head[0] in (b"appearance", b"{", b"LIST", b"INST", b"<") else "") + ")",
                                      str(p))
    try:
        sec = _off_sections(lines)
    except (ValueError, IndexError):
        shown = b" | ".join(body[:3])[:80].decode("utf-8", "replace")
        return InvalidMeshError(f"its header has no vertex and face counts that are numbers ({shown!r}): a damaged "
                                "file?", str(p))
    if sec is not None and sec.homogeneous and sec.vertices:
        try:
            w = np.loadtxt(sec.vertices, usecols=(3,), dtype=np.float64, ndmin=1)
        except (ValueError, IndexError):
            return None
        if not w.all():
            return UnsupportedFormatError(f"a {word} file (homogeneous coordinates x y z w) with {int(np.sum(w == 0))} "
                                          f"of its {w.size} vertices at w = 0, points at infinity: a 4-dimensional "
                                          "object, not a 3D mesh", str(p))
    return None


def read_off_polygons(p: Path, lines: list | None = None):
    """``(V, F, n_polygons, colors, dropped)`` of an ASCII OFF file, every polygon split
    into triangles (a fan; ear clipping when concave; ``n_polygons``: how many had more
    than 3 corners), or ``None`` when the file is not an ASCII OFF this parser follows (binary, ``nOFF`` not in 3D, or
    counts that do not match).  For the files Open3D's reader gives up on: it reads a
    ``COFF`` whose vertex colours have 3 components (RGB, as CGAL's own data has them)
    and not its 4 (RGBA) as no faces at all.  ``colors``: the ``(n, 3)`` vertex colours
    in ``[0, 1]`` (integers above 1 read as 0-255) of a ``COFF``/``CNOFF`` whose every
    vertex has 3 or 4 colour values, else ``None``; face colours and vertex normals are
    not read, and ``dropped`` names those the file had.  Comments (``#``) and blank
    lines are skipped anywhere.  The faces are split into index arrays by corner count,
    one array per count, and split together (:func:`_polygon_triangles`: a fan, or ear
    clipping for a concave polygon)."""
    try:
        lines = p.read_bytes().splitlines() if lines is None else lines
        sections = _off_sections(lines)
        if sections is None:
            return None
        prefix, nv, nf, vl, fl, homogeneous = sections
        if nv <= 0 or len(vl) != nv or len(fl) != nf:
            return None
        V = np.loadtxt(vl, usecols=(0, 1, 2, 3) if homogeneous else (0, 1, 2), dtype=np.float64, ndmin=2)
        if homogeneous:  # 4OFF: (x, y, z) / w
            if not V[:, 3].all():
                return None  # points at infinity (w = 0): off_format_error says so
            V = V[:, :3] / V[:, 3:]
        colors = None
        if b"C" in prefix:
            ntok = np.fromiter((len(ln.split()) for ln in vl), dtype=np.int64, count=nv)
            first = (4 if homogeneous else 3) + (3 if b"N" in prefix else 0)  # x y z [w] [nx ny nz] r g b [a] [s t]
            rest = ntok - first - (2 if b"ST" in prefix else 0)
            if rest.min() >= 3 and rest.max() <= 4:
                C = np.loadtxt(vl, usecols=(first, first + 1, first + 2), dtype=np.float64, ndmin=2)
                colors = np.clip(C / 255.0 if C.max() > 1.0 else C, 0.0, 1.0)
        corners = [ln.split() for ln in fl]
        n = np.fromiter((int(t[0]) for t in corners), dtype=np.int64, count=nf)
        dropped = (["vertex normals"] if b"N" in prefix else []) + \
            (["face colours"] if any(len(t) > k + 1 for t, k in zip(corners, n)) else [])
        tri, order = [], []
        for c in np.unique(n[n >= 3]):  # one pass per corner count (3, 4, 5, ...), not per face
            rows = np.flatnonzero(n == c)
            idx = np.array([corners[r][1:c + 1] for r in rows], dtype=np.int64)
            tri.append(_split(idx, _polygon_triangles(V, idx)))
            order.append(np.repeat(rows, c - 2))
        if not tri:
            return V, np.zeros((0, 3), dtype=np.int64), 0, colors, dropped
        sort = np.argsort(np.concatenate(order), kind="stable")  # the file's face order
        return V, np.concatenate(tri)[sort], int(np.count_nonzero(n > 3)), colors, dropped
    except (OSError, ValueError, IndexError):
        return None


_PLY_TYPES = {b"char": "i1", b"int8": "i1", b"uchar": "u1", b"uint8": "u1", b"short": "i2",
              b"int16": "i2", b"ushort": "u2", b"uint16": "u2", b"int": "i4", b"int32": "i4",
              b"uint": "u4", b"uint32": "u4", b"float": "f4", b"float32": "f4",
              b"double": "f8", b"float64": "f8"}


def _ply_texture(p: Path, parts):
    """The :class:`~stages.texture.Texture` of :func:`read_ply_polygons`'s ``texture``
    part (``None`` for none)."""
    if parts is None or not np.isfinite(parts[0]).all():
        return None
    from .texture import ply_texture
    return ply_texture(p, *parts)


class PlyHeader(NamedTuple):
    """A PLY header as :func:`ply_header` reads it."""

    fmt: bytes          # b"ascii", b"binary_little_endian" or b"binary_big_endian"
    elements: list      # [(name, count, [property tokens after "property"])], in file order
    files: list         # the images of its ``comment TextureFile`` lines
    body_start: int     # the byte after ``end_header``'s line


def ply_header(data: bytes) -> PlyHeader | None:
    """The header of a PLY file's bytes (its start is enough), or ``None`` when they are
    not a PLY with an ``end_header`` line or an element count is no number.  A property
    is its tokens: ``[type, name]``, or ``[b"list", count type, item type, name]``."""
    end = data.find(b"end_header")
    stop = data.find(b"\n", end) + 1
    if not data.startswith(b"ply") or end < 0 or stop <= 0:
        return None
    fmt, elements, files = b"", [], []
    try:
        for t in (ln.split() for ln in data[:end].splitlines()[1:]):
            if not t:
                continue
            if t[0] == b"format" and len(t) > 1:
                fmt = t[1]
            elif t[0] == b"element" and len(t) > 2:
                elements.append((t[1], int(t[2]), []))
            elif t[0] == b"property" and elements:
                elements[-1][2].append(t[1:])
            elif t[0] == b"comment" and len(t) > 2 and t[1].lower() == b"texturefile":
                files.append(b" ".join(t[2:]).decode("utf-8", "replace"))
    except ValueError:
        return None
    return PlyHeader(fmt, elements, files, stop)


_PLY_FORMATS = (b"ascii", b"binary_little_endian", b"binary_big_endian")
_PLY_COUNT_TYPES = (b"char", b"int8", b"uchar", b"uint8", b"short", b"int16", b"ushort", b"uint16",
                    b"int", b"int32", b"uint", b"uint32")


def ply_header_error(p: Path) -> str | None:
    """What is wrong with a PLY file's header (``"line 4: 'element vertex 505x': the
    count is not a whole number"``), or ``None`` when every line is well formed: ``format``
    with a known encoding, ``element <name> <count>``, ``property <type> <name>`` and
    ``property list <count type> <type> <name>`` with PLY's types, ``comment``,
    ``obj_info``, ``end_header``.  A line that is none of these before the first
    ``element`` is let through (:func:`ply_header_as_comments` reads it as a comment).
    RPly accepts some damaged headers (a count such as ``505x``, an unknown type) and
    Open3D then crashes the whole process on the file."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return None
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return None  # RPly's own message
    elements = False
    for k, ln in enumerate(head[:end].splitlines()[1:], start=2):
        t = ln.split()
        if not t or t[0] in (b"comment", b"obj_info"):
            continue
        why = None
        if t[0] == b"format":
            if len(t) != 3 or t[1] not in _PLY_FORMATS:
                why = "not a PLY format (ascii, binary_little_endian, binary_big_endian)"
        elif t[0] == b"element":
            elements = True
            if len(t) != 3 or not t[2].isdigit():
                why = "the element count is not a whole number"
        elif t[0] == b"property":
            if not elements:
                why = "a property before any element"
            elif len(t) >= 2 and t[1] == b"list":
                if len(t) != 5 or t[2] not in _PLY_COUNT_TYPES or t[3] not in _PLY_TYPES:
                    why = "a list property is 'property list <integer type> <type> <name>'"
            elif len(t) != 3 or t[1] not in _PLY_TYPES:
                why = "a property is 'property <type> <name>' with a PLY type (float, uchar, int, ...)"
        elif elements:
            why = "not a PLY header keyword"
        if why:
            return (f"its PLY header is damaged: line {k}: {ln.strip()[:60].decode('utf-8', 'replace')!r}: "
                    f"{why}")
    return None


def _triangle_lines(buf: bytes, skip: int, count: int) -> bool:
    """Whether the ``count`` lines of ``buf`` after its first ``skip`` lines all start
    with ``3`` and a blank (the face lines of an ASCII PLY or OFF of triangles), looked
    at in one vectorized pass over the bytes."""
    arr = np.frombuffer(buf, dtype=np.uint8)
    starts = np.r_[0, np.flatnonzero(arr == 10) + 1]  # where each line begins
    if count <= 0 or skip + count > starts.size:
        return False
    s = starts[skip:skip + count]
    if s[-1] + 1 >= arr.size:
        return False
    return bool(((arr[s] == 51) & ((arr[s + 1] == 32) | (arr[s + 1] == 9))).all())


def polygon_index_error(p: Path) -> str | None:
    """A message when a polygon (a face of more than 3 corners) of a PLY or OFF file
    names a vertex that does not exist, else ``None``.  Open3D's PLY and OFF readers split
    such a polygon without checking its indices and crash the whole process (a
    segmentation fault: no error, no report, and a batch's other meshes never run); a
    triangle with such an index is read, and reported by :func:`_checked`.  Files of
    triangles only are recognized without parsing them (one vectorized look at a binary
    PLY's face block, or at the first token of each face line); only files with polygons
    are parsed, by :func:`read_ply_polygons` or :func:`read_off_polygons`."""
    try:
        return _polygon_index_error(p)
    except PlyDamaged as exc:  # shorter than its header says, or bytes lost or added inside
        return ply_shortfall(p) or f"its faces do not fit the file: {exc}: a damaged or truncated file?"
    except (OSError, ValueError, IndexError, KeyError, TypeError, StopIteration):
        return None  # a header this look does not follow: left to the readers' own errors


def _polygon_index_error(p: Path) -> str | None:
    ext = p.suffix.lower()
    data = p.read_bytes()
    if ext == ".ply":
        h = ply_header(data)
        if h is None or b"face" not in [e[0] for e in h.elements]:
            return None
        elements, stop = h.elements, h.body_start
        nv = next((c for name, c, _ in elements if name == b"vertex"), 0)
        if h.fmt == b"ascii":
            before = sum(c for name, c, _ in elements[:[e[0] for e in elements].index(b"face")])
            face = next(e for e in elements if e[0] == b"face")
            if _triangle_lines(data[stop:], before, face[1]):
                return None  # triangles only
            lines = [ln for ln in data[stop:].splitlines() if ln.strip()]
            total = sum(c for _, c, _ in elements)
            if len(lines) < total:  # RPly reads tokens, not lines: the faces would be read from vertex values
                return (f"its body has {len(lines)} lines for the {total} elements its header announces (one "
                        "a line): a damaged or truncated file?")
        else:
            order = "<" if h.fmt == b"binary_little_endian" else ">"
            at, face = stop, None
            for name, count, props in elements:  # the face block, when everything before it has fixed size
                if name == b"face":
                    face = (count, props)
                    break
                if any(q[0] == b"list" for q in props):
                    at = None
                    break
                at += count * sum(np.dtype(_PLY_TYPES.get(q[0], "u1")).itemsize for q in props)
            if face is not None and at is not None and len(face[1]) == 1 and face[1][0][0] == b"list":
                q = face[1][0]
                ct, it = np.dtype(order + _PLY_TYPES[q[1]]), np.dtype(order + _PLY_TYPES[q[2]])
                tri = np.dtype([("n", ct), ("i", it, (3,))])
                if at + face[0] * tri.itemsize <= len(data):
                    rec = np.frombuffer(data, dtype=tri, count=face[0], offset=at)
                    if (rec["n"] == 3).all():
                        return None  # triangles only
        own = read_ply_polygons(p)
        if own is None:
            return None  # left to Open3D's own error
        F = own[1]
    elif ext == ".off":
        if b"#" not in data and b"\n\n" not in data.replace(b"\r", b""):  # no comment, no blank line
            head = data[:256].split(b"\n", 2)
            first = head[0].split()
            counts = first[1:] if len(first) > 1 else head[1].split()
            start = 1 if len(first) > 1 else 2
            if first and first[0].upper() == b"OFF" and len(counts) >= 2 and \
                    _triangle_lines(data, start + int(counts[0]), int(counts[1])):
                return None  # triangles only
        lines = data.splitlines()
        sections = _off_sections(lines)
        if sections is None:
            return None
        nv, nf, fl = sections.nv, sections.nf, sections.faces
        firsts = [ln.split(None, 1)[0] for ln in fl]  # Open3D crashes on a count that is no number
        bad = next((k for k, t in enumerate(firsts) if not t.isdigit()), None)
        if bad is not None:
            return (f"face {bad + 1} of {nf} does not start with its corner count: "
                    f"{fl[bad][:60].decode('utf-8', 'replace')!r}: a damaged file?")
        if all(t == b"3" for t in firsts):
            return None  # triangles only
        for k, ln in enumerate(fl):  # a file with polygons: each face line, as Open3D would read it
            t = ln.split()
            c = int(t[0])
            if len(t) < 1 + c or not all(x.lstrip(b"-").isdigit() for x in t[1:1 + c]):
                return (f"face {k + 1} of {nf} is not its corner count and as many vertex numbers: "
                        f"{ln[:60].decode('utf-8', 'replace')!r}: a damaged file?")
        own = read_off_polygons(p, lines)
        if own is None:
            return None
        F = own[1]
    else:
        return None
    out = (F < 0) | (F >= nv)
    if not out.any():
        return None
    return (f"its faces name vertices that do not exist ({int(out.sum())} indices out of range, the first "
            f"{int(F[out][0])}; the file has {nv} vertices, 0 to {nv - 1}): a damaged or truncated file?")


def _ascii_stl_start(head: bytes, more: bytes = b"") -> bool:
    """Whether a file that starts with ``head`` (then ``more``) is an ASCII STL: ``solid``
    first, then ``facet`` (keywords in any case, as old CAD exports write them upper
    case).  A binary STL's free 80-byte header may start with ``solid`` too, but holds
    no ``facet`` keyword after it."""
    return head.lstrip()[:5].lower() == b"solid" and b"facet" in (head + more).lower()


def _binary_stl(p: Path) -> tuple[int, int] | None:
    """``(size in bytes, the header's triangle count)`` of a binary STL, or ``None`` for an
    ASCII STL (:func:`_ascii_stl_start`) or a file shorter than the 84-byte header."""
    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            head = fh.read(84)
            ascii_stl = _ascii_stl_start(head, fh.read(4096))
    except OSError:
        return None
    if len(head) < 84 or ascii_stl:
        return None
    return size, int(np.frombuffer(head[80:84], dtype="<u4")[0])


def stl_shortfall(p: Path) -> str | None:
    """For a binary STL shorter than its triangle count says (84 + 50 bytes a triangle),
    where it ends; ``None`` otherwise (an ASCII STL, or a size that matches)."""
    layout = _binary_stl(p)
    if layout is None:
        return None
    size, n = layout
    if 84 + 50 * n <= size:
        return None
    return (f"a binary STL whose header announces {n} triangles ({84 + 50 * n} bytes) holds {size} bytes, "
            f"{max(size - 84, 0) // 50} whole triangles: truncated, by an interrupted copy or download?")


def read_stl_binary(p: Path):
    """``(V, F, header count)`` of a binary STL whose size is a whole number of 50-byte
    triangles after the 84-byte header, or ``None`` (an ASCII STL, a size that does not
    divide).  For the files Open3D's reader (assimp) refuses: a triangle count in the
    header that disagrees with the size (streaming writers leave it 0), or a free 80-byte
    header it takes for something else (one starting with the bytes ``FE FF``).  Each
    triangle keeps its own three corners (a soup, as a binary STL is; cleanup welds it)."""
    layout = _binary_stl(p)
    if layout is None:
        return None
    size, n_head = layout
    k, rest = divmod(size - 84, 50)
    if rest or k == 0:
        return None
    try:
        rec = np.fromfile(p, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                          count=k, offset=84)
        return rec["v"].reshape(-1, 3).astype(np.float64), np.arange(3 * k, dtype=np.int64).reshape(k, 3), n_head
    except (OSError, ValueError):
        return None


def read_stl_ascii(p: Path, data: bytes | None = None):
    """``(V, F, polygons split, loops dropped)`` of an ASCII STL, or ``None`` for a file
    that is not one (:func:`_ascii_stl_start`).  For the ASCII files Open3D's reader
    (assimp) reads nothing of: it matches the keywords in lower case only, and CAD
    exports (ADMesh's own example among them) write ``SOLID``, ``FACET NORMAL``,
    ``VERTEX`` in upper case.  Keywords are matched in any case; several ``solid``
    blocks in one file are read one after the other.  Every ``outer loop`` ... ``endloop``
    is one face: a loop of more than three vertices (some writers emit planar polygons)
    is split as a fan and counted, one of fewer than three is dropped and counted.
    Each face keeps its own corners (a soup, as an STL is; cleanup welds it).  Raises
    :class:`~dde.errors.InvalidMeshError` naming the line when a ``vertex`` line does not
    hold three numbers.  ``data``: the file's bytes, when the caller has read them."""
    if data is None:
        try:
            data = p.read_bytes()
        except OSError:
            return None
    if not _ascii_stl_start(data[:84], data[84:4180]):
        return None
    lines = [ln.strip() for ln in data.splitlines()]
    heads = [ln[:7].lower() for ln in lines]
    at = [i for i, h in enumerate(heads) if h.startswith(b"vertex")]
    vl = [lines[i] for i in at]
    if not vl:
        return None
    try:
        W = np.loadtxt(vl, usecols=(1, 2, 3), dtype=np.float64, ndmin=2)
    except (ValueError, IndexError):
        for j, ln in enumerate(vl):  # the first line that is not "vertex x y z"
            try:
                np.loadtxt([ln], usecols=(1, 2, 3), dtype=np.float64, ndmin=2)
            except (ValueError, IndexError):
                raise InvalidMeshError(f"line {at[j] + 1} is {ln[:60].decode('ascii', 'replace')!r}: an ASCII "
                                       "STL 'vertex' line holds three numbers", str(p)) from None
        raise
    # the vertices of each loop: those before each `endloop` (or before each `endfacet`
    # in a file without loops), counted by a running sum over the lines
    ends = [i for i, h in enumerate(heads) if h.startswith(b"endloop")]
    if not ends:
        ends = [i for i, h in enumerate(heads) if h.startswith(b"endfacet")]
    is_v = np.zeros(len(lines) + 1, dtype=np.int64)
    is_v[np.asarray(at) + 1] = 1
    before = np.cumsum(is_v)[np.asarray(ends, dtype=np.int64)] if ends else np.array([len(vl)])
    counts = np.diff(np.concatenate([[0], before]))
    if counts.sum() < len(vl):  # vertices after the last loop's end: one more loop
        counts = np.append(counts, len(vl) - counts.sum())
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    keep = counts >= 3
    faces = []
    for c in np.unique(counts[keep]):  # one fan per polygon size, not a loop over faces
        starts = first[counts == c]
        idx = starts[:, None] + np.arange(c)[None]
        faces.append(_fan(idx).reshape(-1, 3))
    if not faces:
        return W, np.zeros((0, 3), dtype=np.int64), 0, int((~keep).sum())
    F = np.concatenate(faces)
    F = F[np.argsort(F[:, 0], kind="stable")]  # the file's face order
    return W, F.astype(np.int64), int((counts > 3).sum()), int((~keep).sum())


def _ascii_stl_recount(p: Path, n_open3d: int):
    """:func:`read_stl_ascii` of an ASCII STL that Open3D read ``n_open3d`` triangles of,
    when the file holds another number (facets of four or more vertices: Open3D keeps
    the first three of each and drops the rest without a word); ``None`` otherwise (a
    binary STL, or one ``vertex`` keyword per corner of Open3D's triangles, the count
    taken over the bytes first, so that a consistent file is not parsed twice)."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(4180)
        if not _ascii_stl_start(head[:84], head[84:]):
            return None
        data = p.read_bytes()  # read once, for the count and the parse
        if data.lower().count(b"vertex") == 3 * n_open3d:
            return None
    except OSError:
        return None
    own = read_stl_ascii(p, data)
    return own if own is not None and own[1].shape[0] != n_open3d else None


def ply_shortfall(p: Path) -> str | None:
    """For a binary PLY shorter than its header says (an interrupted copy or download
    of a large scan), where it ends: "the file ends inside vertex 70049 of 70051 ...";
    ``None`` when it is not such a file.  An element with a list property (the faces) is
    sized by its first item's list lengths (every face a triangle, as scanners write
    them), so the place is approximate there ("or so")."""
    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return None
    h = ply_header(head)
    if h is None or not h.fmt.startswith(b"binary"):
        return None
    order = "<" if h.fmt == b"binary_little_endian" else ">"
    try:
        with open(p, "rb") as fh:
            at = h.body_start
            for name, count, props in h.elements:
                name = name.decode("ascii", "replace")
                item, listed = 0, False  # bytes per item; lists sized by the first item's lengths
                for q in props:
                    if q[0] != b"list":
                        item += np.dtype(_PLY_TYPES[q[0]]).itemsize
                        continue
                    a, b = q[1], q[2]
                    fh.seek(at + item)
                    raw = fh.read(np.dtype(_PLY_TYPES[a]).itemsize)
                    if len(raw) < np.dtype(_PLY_TYPES[a]).itemsize:
                        item = None
                        break
                    n = int(np.frombuffer(raw, dtype=order + _PLY_TYPES[a])[0])
                    item += np.dtype(_PLY_TYPES[a]).itemsize + n * np.dtype(_PLY_TYPES[b]).itemsize
                    listed = True
                if item is None or at + count * item > size:
                    got = 0 if item is None else (size - at) // max(item, 1)
                    return (f"the file ends inside {name} {got + 1}{' or so' if listed else ''} of {count} "
                            f"({size} bytes; the header announces {count} {name} elements): truncated, by an "
                            "interrupted copy or download?")
                at += count * item
    except (OSError, KeyError, ValueError, IndexError):
        return None
    return None


def ply_face_properties(p: Path) -> list:
    """The names of the face element's properties in a PLY file's header (``[]`` when it
    has none or is no PLY); read from the header alone."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return []
    h = ply_header(head)
    face = [] if h is None else [props for name, _, props in h.elements if name == b"face"]
    return [q[-1].decode("ascii", "replace") for q in face[0] if q] if face else []


def read_ply_polygons(p: Path):
    """``(V, F, n_polygons, colors, dropped, texture)`` of a PLY file (ASCII or binary,
    either byte order), every face split into triangles (:func:`_polygon_triangles`: a
    fan, or ear clipping when concave; ``n_polygons``: how many had more than 3 corners),
    or ``None`` when this parser does not follow the file.  For the files whose concave
    polygons Open3D's reader cannot split: it drops each one with a warning, which opens
    a hole that is not in the scan (and fails the whole read of a PLY); and for textured
    PLY files, whose texture Open3D does not read.  ``colors``: the vertex colours
    (``red``/``green``/``blue``, or ``diffuse_*``) in ``[0, 1]``, else ``None``;
    ``dropped`` names the vertex and face properties not read.  ``texture``: ``(uv,
    texnumber, files)`` for a face property ``texcoord`` (MeshLab's and Agisoft
    Metashape's layout: ``u v`` per corner, the images in ``comment TextureFile`` lines,
    ``texnumber`` the image of each face): ``uv`` ``(m, 3, 2)`` per triangle corner,
    ``texnumber`` ``(m,)`` or ``None``; else ``None``.  Binary faces with one layout
    throughout (the same corner count in every face) are read in one block; mixed counts
    are read face by face."""
    try:
        data = p.read_bytes()
        h = ply_header(data)
        if h is None:
            return None
        fmt, elements, files = h.fmt, h.elements, h.files
        body = data[h.body_start:]
        endian = {b"binary_little_endian": "<", b"binary_big_endian": ">"}.get(fmt)
        if fmt != b"ascii" and endian is None:
            return None
        lines = body.splitlines() if fmt == b"ascii" else None
        at, V, colors, dropped, faces = 0, None, None, [], None
        for name, count, props in elements:
            is_list = [q[0] == b"list" for q in props]
            if name == b"vertex":
                if any(is_list):
                    return None
                names = [q[-1] for q in props]
                if fmt == b"ascii":
                    if count <= 0 or at + count > len(lines):
                        return None
                    rows = np.loadtxt(lines[at:at + count], dtype=np.float64, ndmin=2)
                    at += count
                    cols = {n: rows[:, i] for i, n in enumerate(names)}
                else:
                    dt = np.dtype([(n.decode(), endian + _PLY_TYPES[q[0]]) for n, q in zip(names, props)])
                    rec = np.frombuffer(body, dtype=dt, count=count, offset=at)
                    at += count * dt.itemsize
                    cols = {n: rec[n.decode()].astype(np.float64) for n in names}
                V = np.c_[cols[b"x"], cols[b"y"], cols[b"z"]]
                rgb = next(([cols[k + c] for c in (b"red", b"green", b"blue")] for k in (b"", b"diffuse_")
                            if all(k + c in cols for c in (b"red", b"green", b"blue"))), None)
                if rgb is not None:
                    C = np.c_[tuple(rgb)]
                    colors = np.clip(C / 255.0 if C.max() > 1.0 else C, 0.0, 1.0)
                used = {b"x", b"y", b"z"} | ({b"red", b"green", b"blue", b"diffuse_red", b"diffuse_green",
                                              b"diffuse_blue", b"alpha"} if rgb is not None else set())
                dropped += [f"vertex property {n.decode()}" for n in names if n not in used]
            elif name == b"face":
                pn = [q[-1] for q in props]
                vi = next((i for i, q in enumerate(props) if q[0] == b"list" and q[-1] in
                           (b"vertex_indices", b"vertex_index")), None)
                if vi is None:
                    return None
                want = {vi: "v"}
                if b"texcoord" in pn and props[pn.index(b"texcoord")][0] == b"list":
                    want[pn.index(b"texcoord")] = "uv"
                if b"texnumber" in pn and props[pn.index(b"texnumber")][0] != b"list":
                    want[pn.index(b"texnumber")] = "tn"
                dropped += [f"face property {q[-1].decode()}" for i, q in enumerate(props) if i not in want]
                if fmt == b"ascii":
                    faces = _ascii_ply_faces(lines[at:at + count], props, want)
                    at += count
                else:
                    faces, at = _binary_ply_faces(body, at, count, props, want, endian)
            else:  # another element: skipped, when its size can be known
                if fmt == b"ascii":
                    at += count
                elif any(is_list):
                    return None
                else:
                    at += count * sum(np.dtype(_PLY_TYPES[q[0]]).itemsize for q in props)
        if V is None or faces is None:
            return None
        corners, uvs, tns = faces["v"], faces.get("uv"), faces.get("tn")
        block = isinstance(corners, np.ndarray)  # one layout throughout: no per-face lengths to check
        n = (np.full(len(corners), corners.shape[1], dtype=np.int64) if block else
             np.fromiter((len(t) for t in corners), dtype=np.int64, count=len(corners)))
        if uvs is not None and (uvs.shape[1] != 2 * corners.shape[1] if block else
                                not all(len(u) == 2 * len(c) for u, c in zip(uvs, corners))):
            dropped.append("face property texcoord (not two values per corner)")
            uvs = None
        if block and corners.shape[1] == 3:  # triangles throughout (a scan): as they are
            tex = None if uvs is None else (uvs.reshape(-1, 3, 2), None if tns is None else
                                            np.asarray(tns, dtype=np.int64).reshape(-1), files)
            return V, corners, 0, colors, dropped, tex
        tri, tuv, order, n_poly = [], [], [], 0
        for c in np.unique(n[n >= 3]):  # one pass per corner count (3, 4, 5, ...), not per face
            rows = np.flatnonzero(n == c)
            idx = np.asarray(corners[rows] if block else [corners[r] for r in rows], dtype=np.int64)
            local = _polygon_triangles(V, idx)
            tri.append(_split(idx, local))
            if uvs is not None:
                U = np.asarray(uvs[rows] if block else [uvs[r] for r in rows],
                               dtype=np.float64).reshape(len(rows), c, 2)
                tuv.append(U[np.arange(len(rows))[:, None, None], local].reshape(-1, 3, 2))
            order.append(np.repeat(rows, c - 2))
            n_poly += len(rows) if c > 3 else 0
        if not tri:
            return V, np.zeros((0, 3), dtype=np.int64), 0, colors, dropped, None
        sort = np.argsort(np.concatenate(order), kind="stable")  # the file's face order
        face_of = np.concatenate(order)[sort]
        texture = None
        if uvs is not None:
            tn = None if tns is None else np.asarray(tns, dtype=np.int64).reshape(-1)[face_of]
            texture = (np.concatenate(tuv)[sort], tn, files)
        return V, np.concatenate(tri)[sort], n_poly, colors, dropped, texture
    except (OSError, ValueError, IndexError, KeyError, TypeError):
        return None


def _ascii_ply_faces(lines: list, props: list, want: dict) -> dict:
    """The wanted face properties (``want``: property index -> key) of an ASCII PLY's
    face lines: lists as lists of tokens, scalars as tokens, one entry per face."""
    out = {key: [] for key in want.values()}
    for ln in lines:  # the tokens of each face, property by property
        t, k = ln.split(), 0
        for i, q in enumerate(props):
            n = int(float(t[k])) if q[0] == b"list" else None
            val = t[k + 1:k + 1 + n] if n is not None else t[k]
            k += 1 + n if n is not None else 1
            if i in want:
                out[want[i]].append([float(x) for x in val] if want[i] == "uv" else
                                    [int(x) for x in val] if want[i] == "v" else int(float(val)))
    return out


def _binary_ply_faces(body: bytes, at: int, count: int, props: list, want: dict, endian: str):
    """The wanted face properties of a binary PLY's ``count`` faces from byte ``at``
    (as :func:`_ascii_ply_faces`, arrays), and the byte after them, as ``(dict, end)``:
    one structured block when every face has the first face's list lengths (the usual
    layout: one corner count throughout), else face by face."""
    def dt(name):
        return np.dtype(endian + _PLY_TYPES[name])

    first, k = [], at  # the first face's list lengths
    for q in props:
        if q[0] == b"list":
            n0 = int(np.frombuffer(body, dtype=dt(q[1]), count=1, offset=k)[0])
            first.append(n0)
            k += dt(q[1]).itemsize + n0 * dt(q[2]).itemsize
        else:
            first.append(None)
            k += dt(q[0]).itemsize
    fields = []
    for i, (q, n0) in enumerate(zip(props, first)):
        if q[0] == b"list":
            fields += [(f"n{i}", dt(q[1])), (f"p{i}", dt(q[2]), (n0,))]
        else:
            fields.append((f"p{i}", dt(q[0])))
    block = np.dtype(fields)
    if count and at + count * block.itemsize <= len(body):
        rec = np.frombuffer(body, dtype=block, count=count, offset=at)
        if all((rec[f"n{i}"] == n0).all() for i, n0 in enumerate(first) if n0 is not None):
            out = {key: rec[f"p{i}"].astype(np.float64 if key == "uv" else np.int64) for i, key in want.items()}
            return out, at + count * block.itemsize
    out = {key: [] for key in want.values()}
    size = len(body)
    for f in range(count):  # mixed corner counts: face by face
        for i, q in enumerate(props):
            if q[0] == b"list":
                if at + dt(q[1]).itemsize > size:
                    raise PlyDamaged(f"face {f + 1} of {count} starts past the end of the file")
                n = int(np.frombuffer(body, dtype=dt(q[1]), count=1, offset=at)[0])
                at += dt(q[1]).itemsize
                if at + n * dt(q[2]).itemsize > size:
                    raise PlyDamaged(f"face {f + 1} of {count} says it has {n} values, which run past the "
                                     "end of the file")
                if i in want:
                    out[want[i]].append(np.frombuffer(body, dtype=dt(q[2]), count=n, offset=at))
                at += n * dt(q[2]).itemsize
            else:
                if at + dt(q[0]).itemsize > size:
                    raise PlyDamaged(f"face {f + 1} of {count} starts past the end of the file")
                if i in want:
                    out[want[i]].append(np.frombuffer(body, dtype=dt(q[0]), count=1, offset=at)[0])
                at += dt(q[0]).itemsize
    return out, at


class PlyDamaged(Exception):
    """The face block of a binary PLY does not fit the file: its list lengths run past its
    end (bytes inserted or lost: a damaged or truncated file)."""


def to_o3d(V, F, colors=None, normals=None):
    o3d = _o3d()
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.ascontiguousarray(V, dtype=np.float64)),
                                  o3d.utility.Vector3iVector(np.ascontiguousarray(F, dtype=np.int32)))
    if colors is not None:
        m.vertex_colors = o3d.utility.Vector3dVector(np.ascontiguousarray(colors, dtype=np.float64))
    if normals is not None:
        m.vertex_normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals, dtype=np.float64))
    return m


def from_o3d(mesh):
    V = np.asarray(mesh.vertices, dtype=np.float64).copy()
    F = np.asarray(mesh.triangles, dtype=np.int64).copy()
    colors = np.asarray(mesh.vertex_colors, dtype=np.float64).copy() if mesh.has_vertex_colors() else None
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64).copy() if mesh.has_vertex_normals() else None
    return V, F, colors, normals


def _atomic_target(dest: Path) -> Path:
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.stem}.", suffix=dest.suffix,
                               dir=dest.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs are ordinary files
    return Path(tmp)


@contextmanager
def atomic_path(dest: Path):
    """A temporary path next to ``dest`` to write into; renamed over ``dest`` when the
    block ends without error, removed in any case (no half-written output)."""
    tmp = _atomic_target(Path(dest))
    try:
        yield tmp
        os.replace(tmp, dest)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(dest: str | os.PathLike, text: str) -> Path:
    """Write a UTF-8 text file atomically."""
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return dest


def copy_file(src: str | os.PathLike, dest: str | os.PathLike) -> Path:
    """Copy a file atomically."""
    import shutil
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        shutil.copyfile(src, tmp)
    return dest


def write_mesh(dest: str | os.PathLike, V, F, colors=None, normals=None, *, ascii: bool = False) -> Path:
    """Write a mesh atomically; the format follows the extension.

    Binary PLY is written by Open3D (float64 coordinates).  OBJ, OFF, STL and ASCII PLY
    are written by :mod:`stages.writers`, which keeps every float64 coordinate (binary
    STL: float32, by the format); Open3D prints those with 6-10 significant digits.
    """
    dest = Path(dest)
    fmt = dest.suffix.lower().lstrip(".")
    if fmt not in WRITE_FORMATS:
        raise OutputError(f"unsupported output format {fmt!r}; one of {WRITE_FORMATS}", str(dest))
    if fmt != "ply" or ascii:
        from . import writers
        if fmt == "obj":
            data = writers.obj_bytes(V, F, colors, normals)
        elif fmt == "off":
            data = writers.off_bytes(V, F, colors)
        elif fmt == "stl":
            data = writers.stl_bytes(V, F, ascii=ascii)
        else:
            data = writers.ply_ascii_bytes(V, F, colors, normals)
        with atomic_path(dest) as tmp:
            tmp.write_bytes(data)
        return dest
    o3d = _o3d()
    mesh = to_o3d(V, F, colors, normals)
    with atomic_path(dest) as tmp:
        ok = o3d.io.write_triangle_mesh(str(tmp), mesh, write_ascii=False, compressed=False,
                                        write_vertex_normals=normals is not None,
                                        write_vertex_colors=colors is not None,
                                        write_triangle_uvs=False, print_progress=False)
        if not ok:
            raise OutputError("Open3D could not write the mesh", str(dest))
    return dest


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if np.isfinite(f) else None
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    return o


def json_default(x):
    """``json.dumps``'s ``default=`` for numpy values (NaN kept, unlike :func:`write_json`)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return str(x)


def write_json(dest: str | os.PathLike, data: dict) -> Path:
    """Write JSON atomically (non-finite floats become null)."""
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(_jsonable(data), f, indent=2, sort_keys=False, allow_nan=False)
            f.write("\n")
    return dest


def write_png(dest: str | os.PathLike, image: np.ndarray) -> Path:
    """Write an ``(h, w, 3)`` uint8 image as PNG atomically, with Open3D."""
    dest = Path(dest)
    o3d = _o3d()
    with atomic_path(dest) as tmp:
        if not o3d.io.write_image(str(tmp), o3d.geometry.Image(np.ascontiguousarray(image, dtype=np.uint8))):
            raise OutputError("Open3D could not write the image", str(dest))
    return dest
