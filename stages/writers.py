"""Mesh file writers that keep every coordinate exactly (``%.17g`` round-trips a float64).

Open3D's writers print OBJ, OFF and ASCII PLY coordinates with 6 to 10 significant
digits, and its STL writer refuses a mesh without triangle normals.  A georeferenced
scan (coordinates near 4e6 m, a common photogrammetry export) then comes back
quantized by up to 150 units in OBJ and 5 units in OFF or ASCII PLY: its repair would be
destroyed on save.  These writers are used for those formats instead; binary PLY,
which Open3D writes as float64, stays with Open3D (:func:`stages.io.write_mesh`).

Binary STL stores float32 by its specification (about 7 significant digits); the
ASCII STL written with ``save.ascii=true`` keeps float64.

Each function returns the file's bytes; :func:`stages.io.write_mesh` writes them
atomically.  Formatting is one ``%`` per row of a ``tolist()``: text output has no
vectorized float formatter in numpy, and this is what ``np.savetxt`` does too (about
1 s per million vertices).
"""
from __future__ import annotations

import numpy as np

XYZ = "%.17g %.17g %.17g"


def rows(fmt: str, A) -> str:
    """``fmt % row`` for each row of ``A``, joined by newlines (``""`` when empty)."""
    return "\n".join(map(fmt.__mod__, map(tuple, np.asarray(A).tolist())))


def _rgb8(colors) -> np.ndarray:
    return np.clip(np.rint(np.asarray(colors, dtype=np.float64) * 255.0), 0, 255).astype(np.int64)


def obj_bytes(V, F, colors=None, normals=None) -> bytes:
    """Wavefront OBJ: ``v x y z [r g b]`` (colours in [0, 1], the extension MeshLab and
    Open3D read), ``vn`` per vertex, and ``f a//a b//b c//c`` when there are normals."""
    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64) + 1
    parts = [f"# dde-pipeline output: {V.shape[0]} vertices, {F.shape[0]} faces"]
    if colors is not None:
        parts.append(rows("v " + XYZ + " %.9g %.9g %.9g", np.c_[V, np.asarray(colors, dtype=np.float64)]))
    else:
        parts.append(rows("v " + XYZ, V))
    if normals is not None:
        parts.append(rows("vn %.9g %.9g %.9g", normals))
        parts.append(rows("f %d//%d %d//%d %d//%d", np.repeat(F, 2, axis=1)))
    else:
        parts.append(rows("f %d %d %d", F))
    return ("\n".join(p for p in parts if p) + "\n").encode()


def off_bytes(V, F, colors=None) -> bytes:
    """OFF, or COFF with ``r g b a`` bytes per vertex when there are colours."""
    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
    head = f"{'COFF' if colors is not None else 'OFF'}\n{V.shape[0]} {F.shape[0]} 0"
    if colors is not None:
        rgba = np.c_[_rgb8(colors), np.full(V.shape[0], 255)]
        body = rows(XYZ + " %d %d %d %d", np.c_[V, rgba].astype(object))
    else:
        body = rows(XYZ, V)
    faces = rows("3 %d %d %d", F)
    return ("\n".join(p for p in (head, body, faces) if p) + "\n").encode()


def ply_ascii_bytes(V, F, colors=None, normals=None) -> bytes:
    """ASCII PLY with float64 coordinates (``property double``), optional normals and
    8-bit colours, and int vertex indices."""
    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
    head = ["ply", "format ascii 1.0", "comment dde-pipeline output", f"element vertex {V.shape[0]}",
            "property double x", "property double y", "property double z"]
    cols, fmt = [V], XYZ
    if normals is not None:
        head += ["property double nx", "property double ny", "property double nz"]
        cols.append(np.asarray(normals, dtype=np.float64))
        fmt += " %.17g %.17g %.17g"
    table = np.concatenate(cols, axis=1)
    if colors is not None:
        head += ["property uchar red", "property uchar green", "property uchar blue"]
        table = np.c_[table.astype(object), _rgb8(colors).astype(object)]
        fmt += " %d %d %d"
    head += [f"element face {F.shape[0]}", "property list uchar int vertex_indices", "end_header"]
    parts = ["\n".join(head), rows(fmt, table), rows("3 %d %d %d", F)]
    return ("\n".join(p for p in parts if p) + "\n").encode()


def stl_bytes(V, F, *, ascii: bool = False) -> bytes:
    """STL with the faces' unit normals.  Binary (the default) is float32 by the format's
    specification; ASCII keeps float64 (``%.17g``)."""
    from dde.geometry import face_normals

    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
    N = face_normals(V, F)
    ln = np.linalg.norm(N, axis=1, keepdims=True)
    N = np.divide(N, ln, out=np.zeros_like(N), where=ln > 0)  # unit (zero for a degenerate face)
    if ascii:
        table = np.concatenate([N, V[F].reshape(-1, 9)], axis=1)
        fmt = ("facet normal %.9g %.9g %.9g\n outer loop\n"
               + "  vertex %.17g %.17g %.17g\n" * 3 + " endloop\nendfacet")
        body = rows(fmt, table)
        return ("solid dde\n" + (body + "\n" if body else "") + "endsolid dde\n").encode()
    rec = np.zeros(F.shape[0], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]))
    rec["n"], rec["v"] = N, V[F]
    header = b"binary STL written by dde-pipeline".ljust(80, b" ")
    return header + np.uint32(F.shape[0]).tobytes() + rec.tobytes()
