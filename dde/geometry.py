"""Small geometric quantities of triangle meshes, vectorized."""
from __future__ import annotations

import numpy as np


def face_normals(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unnormalized face normals ``(m, 3)``: their length is twice the face area."""
    q = X[F]
    a = q[:, 1] - q[:, 0]
    b = q[:, 2] - q[:, 0]
    # a x b written out (np.cross costs twice as much on these small arrays)
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def face_areas(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unsigned triangle areas ``(m,)``, in squared model units."""
    return 0.5 * np.linalg.norm(face_normals(X, F), axis=1)


def vertex_normals(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals ``(n, 3)`` (zero where undefined)."""
    fn = face_normals(X, F)
    N = np.zeros_like(X, dtype=np.float64)
    for c in range(3):  # three coordinates
        N[:, c] = np.bincount(F.reshape(-1), weights=np.repeat(fn[:, c], 3), minlength=X.shape[0])
    nrm = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, nrm, out=np.zeros_like(N), where=nrm > 0)


def flatten_triangles(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Every triangle laid flat isometrically, counter-clockwise: ``(m, 3, 2)`` corner
    coordinates, corner 0 at the origin, corner 1 on the positive x axis, corner 2 above
    it (lengths and angles of the 3D triangle kept).  A per-face parameterization, for
    distortion measures against the 3D triangles themselves."""
    P = np.asarray(X, dtype=np.float64)[np.asarray(F, dtype=np.int64)]
    e1 = P[:, 1] - P[:, 0]
    e2 = P[:, 2] - P[:, 0]
    L = np.linalg.norm(e1, axis=1)
    x = np.einsum("fc,fc->f", e1, e2) / np.maximum(L, 1e-300)
    y = np.sqrt(np.maximum(np.einsum("fc,fc->f", e2, e2) - x ** 2, 0.0))
    out = np.zeros((P.shape[0], 3, 2))
    out[:, 1, 0] = L
    out[:, 2, 0] = x
    out[:, 2, 1] = y
    return out
