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


def segments_cross_triangles(P0: np.ndarray, P1: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray,
                             eps: float = 1e-9) -> np.ndarray:
    """Row-wise: does the segment ``P0 -> P1`` pass through the interior of triangle
    ``ABC``?  (Möller–Trumbore, all arrays ``(p, 3)``; a touch within ``eps`` of the
    triangle's edges or of the segment's ends, relative, does not count, nor does a
    segment in the triangle's plane.)  Returns ``(p,)`` bool."""
    d = P1 - P0
    e1, e2 = B - A, C - A
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    scale = np.linalg.norm(d, axis=1) * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = P0 - A
    u = inv * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = inv * np.einsum("ij,ij->i", d, q)
    t = inv * np.einsum("ij,ij->i", e2, q)
    return ok & (u > eps) & (v > eps) & (u + v < 1 - eps) & (t > eps) & (t < 1 - eps)


def triangle_pairs_intersect(X: np.ndarray, T1: np.ndarray, T2: np.ndarray) -> np.ndarray:
    """Row-wise: do triangles ``T1[p]`` and ``T2[p]`` (vertex indices into ``X``) cross?

    Two non-coplanar triangles cross iff an edge of one passes through the other (the
    ends of their common segment lie on edges).  A pair that shares a vertex touches
    there, so only the edges opposite the shared vertex are tested; a pair that shares
    an edge (two vertices) is never counted.  Returns ``(p,)`` bool."""
    T1 = np.asarray(T1, dtype=np.int64)
    T2 = np.asarray(T2, dtype=np.int64)
    shared1 = (T1[:, :, None] == T2[:, None, :]).any(2)          # (p, 3): vertex of T1 in T2
    shared2 = (T2[:, :, None] == T1[:, None, :]).any(2)
    ns = shared1.sum(1)
    hit = np.zeros(T1.shape[0], dtype=bool)
    for Ta, Tb, sa in ((T1, T2, shared1), (T2, T1, shared2)):  # both directions, three edges each
        for p in range(3):
            a, b = Ta[:, p], Ta[:, (p + 1) % 3]
            use = ~(sa[:, p] | sa[:, (p + 1) % 3])                 # an edge that avoids the shared vertex
            hit |= use & segments_cross_triangles(X[a], X[b], X[Tb[:, 0]], X[Tb[:, 1]], X[Tb[:, 2]])
    return hit & (ns < 2)


def new_face_intersections(X: np.ndarray, F_old: np.ndarray, F_new: np.ndarray) -> int:
    """The number of crossing pairs (:func:`triangle_pairs_intersect`) between the faces
    ``F_new`` and those of ``F_old``, and among ``F_new``; candidates by bounding-box
    overlap (vectorized over the pairs)."""
    F_old = np.asarray(F_old, dtype=np.int64).reshape(-1, 3)
    F_new = np.asarray(F_new, dtype=np.int64).reshape(-1, 3)
    if F_new.size == 0:
        return 0
    lo_n, hi_n = X[F_new].min(1), X[F_new].max(1)
    blo, bhi = lo_n.min(0), hi_n.max(0)
    qo = X[F_old] if F_old.size else np.zeros((0, 3, 3))
    near = np.nonzero(np.all(qo.max(1) >= blo, axis=1) & np.all(qo.min(1) <= bhi, axis=1))[0]
    cand = np.vstack([F_old[near], F_new])
    lo_c, hi_c = X[cand].min(1), X[cand].max(1)
    total = 0
    step = max(1, 2_000_000 // max(cand.shape[0], 1))
    for s0 in range(0, F_new.shape[0], step):  # chunks of new faces bound the pair arrays' memory
        i = np.arange(s0, min(s0 + step, F_new.shape[0]))
        over = np.all(hi_n[i, None] >= lo_c[None], axis=2) & np.all(lo_n[i, None] <= hi_c[None], axis=2)
        a, b = np.nonzero(over)
        a = i[a]
        keep = (b < near.size) | (b - near.size > a)          # each new-new pair once, never a face with itself
        a, b = a[keep], b[keep]
        total += int(np.count_nonzero(triangle_pairs_intersect(X, F_new[a], cand[b])))
    return total
