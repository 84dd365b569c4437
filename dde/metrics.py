"""Quality metrics on arrays: conformal distortion and triangle quality."""
from __future__ import annotations

import numpy as np

from .energy import jacobians


def singular_values(V: np.ndarray, UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Singular values ``(σ_max, σ_min)`` of the Jacobian of the map from parameter
    space to 3D, per face; shape ``(m, 2)``."""
    J = jacobians(np.asarray(V, float), np.asarray(UV, float), np.asarray(F, np.int64))
    G = np.einsum("fci,fcj->fij", J, J)  # first fundamental form, 2x2
    tr = G[:, 0, 0] + G[:, 1, 1]
    det = G[:, 0, 0] * G[:, 1, 1] - G[:, 0, 1] ** 2
    disc = np.sqrt(np.maximum(0.25 * tr**2 - det, 0.0))
    lmax = 0.5 * tr + disc
    lmin = np.maximum(0.5 * tr - disc, 0.0)
    return np.sqrt(np.c_[lmax, lmin])


def conformal_distortion(V: np.ndarray, UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Per-face ratio σ_max/σ_min of the Jacobian of the map (u, v) -> x; 1 is conformal.

    Parameters
    ----------
    V : (n, 3) float, UV : (n, 2) float, F : (m, 3) int.

    Returns
    -------
    (m,) float array, ``inf`` where the 3D triangle is degenerate.
    """
    s = singular_values(V, UV, F)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = s[:, 0] / s[:, 1]
    return np.where(np.isnan(r), np.inf, r)


def triangle_min_angles(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Smallest interior angle of every face, in degrees; shape ``(m,)``."""
    q = np.asarray(V, float)[np.asarray(F, np.int64)]
    angs = []
    for p in range(3):  # three corners
        u = q[:, (p + 1) % 3] - q[:, p]
        v = q[:, (p + 2) % 3] - q[:, p]
        c = np.einsum("ij,ij->i", u, v) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-300)
        angs.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return np.min(np.stack(angs, 1), axis=1)


def summarize(values: np.ndarray) -> dict:
    """``{mean, p95, max, count}`` of the finite values (count of all)."""
    v = np.asarray(values, float)
    f = v[np.isfinite(v)]
    if f.size == 0:
        return {"mean": None, "p95": None, "max": None, "count": int(v.size)}
    return {"mean": float(np.mean(f)), "p95": float(np.percentile(f, 95)), "max": float(np.max(f)),
            "count": int(v.size), "non_finite": int(v.size - f.size)}


def willmore_energy(V: np.ndarray, F: np.ndarray, vertices: np.ndarray | None = None) -> float:
    """∫H² dA, a parameterization-independent curvature energy (mean curvature ``H``):
    ``Σ_i |L x|_i² / (4 A_i)`` with the cotangent Laplacian ``L`` and barycentric vertex
    areas ``A_i`` (``L x = 2 H n A``).  4π for a sphere, ``πℓ/(2r)`` for a cylinder of
    radius ``r`` and length ``ℓ``.  Boundary vertices (where ``L x`` is not a curvature)
    are left out; ``vertices`` restricts the sum."""
    from .laplacian import cotangent_laplacian
    from .topology import boundary_loops, unique_edges

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = V.shape[0]
    if vertices is not None:
        # a vertex's term depends only on the faces around it (its row of L, its area,
        # whether it is on a border): the star of the vertices gives the same values
        m = np.zeros(n, dtype=bool)
        m[np.asarray(vertices, dtype=np.int64)] = True
        F = F[m[F].any(axis=1)]
        if F.shape[0] == 0:
            return 0.0
        E, cnt, _ = unique_edges(F)
        border = np.zeros(n, dtype=bool)
        border[E[cnt == 1].reshape(-1)] = True
        keep_v = m & ~border
    L = cotangent_laplacian(V, F, n)
    a = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1) / 6.0
    A = np.bincount(F.reshape(-1), weights=np.repeat(a, 3), minlength=n)
    Hn = L @ V
    e = np.einsum("ij,ij->i", Hn, Hn) / (4.0 * np.maximum(A, 1e-300))
    keep = A > 0
    if vertices is not None:
        # a border vertex of the star that is not on the mesh's border is outside the set
        return float(e[keep & keep_v].sum())
    for bl in boundary_loops(F, n):  # a few loops
        keep[bl.vertices] = False
    return float(e[keep].sum())


def aspect_ratios(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Per face ``R / (2 r)`` (circumradius over twice the inradius): 1 for an
    equilateral triangle, growing without bound as it degenerates."""
    q = np.asarray(V, float)[np.asarray(F, np.int64)]
    a = np.linalg.norm(q[:, 1] - q[:, 2], axis=1)
    b = np.linalg.norm(q[:, 2] - q[:, 0], axis=1)
    c = np.linalg.norm(q[:, 0] - q[:, 1], axis=1)
    s = 0.5 * (a + b + c)
    area = np.sqrt(np.maximum(s * (s - a) * (s - b) * (s - c), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        R = a * b * c / (4.0 * area)
        r = area / s
        out = R / (2.0 * r)
    return np.where(np.isfinite(out), out, np.inf)


ASPECT_BINS = (1.0, 1.25, 1.5, 2.0, 3.0, 5.0, 10.0, np.inf)


def histogram(values: np.ndarray, bins=ASPECT_BINS) -> dict:
    """Counts of ``values`` in ``[b_k, b_k+1)``, keyed ``"b_k-b_k+1"``."""
    v = np.asarray(values, float)
    counts, _ = np.histogram(np.clip(v, bins[0], 1e300), bins=np.asarray(bins, dtype=np.float64))
    return {f"{bins[k]:g}-{bins[k + 1]:g}": int(counts[k]) for k in range(len(bins) - 1)}


def dihedral_angles(V: np.ndarray, F: np.ndarray, edges: np.ndarray | None = None) -> np.ndarray:
    """Angles (degrees) between the normals of the two faces of every interior edge, or
    of the given ``(e, 2)`` vertex pairs (NaN for a pair that is not an interior edge)."""
    from .topology import interior_edge_stencils

    F = np.asarray(F, dtype=np.int64)
    if edges is not None:  # only the faces at the edges' vertices matter
        m = np.zeros(V.shape[0], dtype=bool)
        m[np.asarray(edges, dtype=np.int64).reshape(-1)] = True
        F = F[m[F].sum(axis=1) >= 2]
    st = interior_edge_stencils(F, V.shape[0])
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", fn[st.faces[:, 0]], fn[st.faces[:, 1]]), -1, 1)))
    if edges is None:
        return ang
    key = lambda a, b: np.minimum(a, b) * (V.shape[0] + 1) + np.maximum(a, b)
    k_all = key(st.ijkl[:, 0], st.ijkl[:, 1])
    order = np.argsort(k_all)
    k = key(np.asarray(edges)[:, 0], np.asarray(edges)[:, 1])
    pos = np.minimum(np.searchsorted(k_all[order], k), max(order.size - 1, 0))
    hit = k_all[order][pos] == k
    return np.where(hit, ang[order][pos], np.nan)
