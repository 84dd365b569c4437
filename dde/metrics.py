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
