"""Small geometric quantities of triangle meshes, vectorized."""
from __future__ import annotations

import numpy as np


def face_normals(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unnormalized face normals ``(m, 3)``: their length is twice the face area."""
    q = X[F]
    return np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0])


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
