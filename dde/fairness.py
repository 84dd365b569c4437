"""Inner fairness: Laplacian smoothing in parameter space (paper, §2.4).

§2.4: "1. choose a region of interest and lock its border; 2. optimize the shape of the
triangles in 2D parameter-space, using Laplacian smoothing; 3. optimize the MES
criterion, using the smoothed 2D triangulation as the parameter-space."  The vertices
then slide along the (virtual) surface and its shape is unchanged: outer and inner
fairness are decoupled.  This module does step 2; step 3 is
:func:`dde.optimize.minimize_mes` with the returned UV (for a hole fill, on the local
system of :func:`dde.fill._fill_one`; :func:`dde.skinny.mes_reoptimizer` builds it).

Weights are uniform (umbrella operator over the 2D triangulation): cotangent or
mean-value weights reproduce linear functions, so a planar triangulation is already
their fixed point and smoothing with them would not move anything.

Slivers: a move is also held back where it would take a face's smallest angle below the
smaller of its angle before the move and ``min_angle_floor_deg`` (20°), a "smart" Laplacian
smoothing: faces above the floor may lose degrees down to it, the others never get worse.

Flips: the locked border (a hole outline) need not be convex, so even the converged
harmonic (Tutte) map can fold.  Every step is therefore checked: a free vertex whose
move would make one of its faces flipped or degenerate (signed area below
``1e-6 ×`` the mean face area) has its step halved, up to ``max_halvings`` times, and
is left in place after that.  A face's area depends only on its own three vertices,
so leaving every free vertex of a bad face in place restores that face exactly: the
result never has more flipped faces than the input (none, for a valid input).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .energy import as_mask
from .errors import ParameterizationError
from .parameterize import signed_areas

WEIGHTS = ("uniform",)


def umbrella_adjacency(F: np.ndarray, n: int) -> sp.csr_matrix:
    """Symmetric 0/1 ``(n, n)`` vertex adjacency of the edges of ``F``."""
    a = F.reshape(-1)
    b = F[:, [1, 2, 0]].reshape(-1)
    A = sp.csr_matrix((np.ones(2 * a.size), (np.r_[a, b], np.r_[b, a])), shape=(n, n))
    A.data[:] = 1.0  # duplicates summed: back to 0/1
    return A


def _min_angle_sines(UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """The sine of the smallest angle of every face in the plane of ``UV``: the angle
    opposite the shortest edge, ``sin = 2|A| / (l_mid l_max)`` (it is at most 60°, where
    the sine is increasing, so sines compare as the angles do)."""
    q = UV[F]
    E = q[:, [1, 2, 0]] - q  # (m, 3, 2): the edges p -> p + 1
    l2 = np.einsum("fkc,fkc->fk", E, E)
    l2.sort(axis=1)
    cross = np.abs(E[:, 0, 0] * E[:, 2, 1] - E[:, 0, 1] * E[:, 2, 0])  # 2|A|
    den = np.sqrt(l2[:, 1] * l2[:, 2])
    return np.divide(cross, den, out=np.zeros_like(cross), where=den > 0)  # 0 for a collapsed face


def _face_incidence(F: np.ndarray, fidx: np.ndarray, n: int) -> sp.csr_matrix:
    """``(k, m)`` 0/1 CSR: row ``j`` marks the faces of ``F`` that use free vertex ``fidx[j]``."""
    pos = np.full(n, -1, dtype=np.int64)
    pos[fidx] = np.arange(fidx.size)
    r = pos[F].reshape(-1)
    c = np.repeat(np.arange(F.shape[0]), 3)
    at = r >= 0
    return sp.csr_matrix((np.ones(int(at.sum())), (r[at], c[at])), shape=(fidx.size, F.shape[0]))


def _safe_move(UV, fidx, d, F, faces_of, step, thr, max_halvings, angle_floor, incidence=None,
               sines=None):
    """Move ``UV[fidx]`` by ``t * d`` with per-vertex ``t`` (start ``step``), halving
    ``t`` at the free vertices of faces that would flip, or whose smallest angle would
    fall below ``min(its angle before the move, angle_floor)`` (degrees); returns the new
    UV, ``t`` and the smallest-angle sines of ``F[faces_of]`` in the new UV (``sines``: those
    in ``UV``, when the caller has them from the move before).  After the first pass over all the faces, each pass tests again only the
    faces of the vertices whose ``t`` it changed (``incidence``: :func:`_face_incidence`
    of ``F[faces_of]``): a face's test reads its own three vertices only, so the result
    is the same as testing every face every pass, and a big hole's many passes cost
    what its few held vertices do."""
    n = UV.shape[0]
    t = np.full(fidx.size, float(step))
    pos = np.full(n, -1, dtype=np.int64)
    pos[fidx] = np.arange(fidx.size)
    Ff = F[faces_of]
    inc = _face_incidence(Ff, fidx, n) if incidence is None else incidence
    ip, ix = inc.indptr, inc.indices
    keep = np.minimum(_min_angle_sines(UV, Ff) if sines is None else sines,
                      np.sin(np.radians(min(angle_floor, 60.0)))) * (1 - 1e-12)
    cand = UV.copy()
    cand[fidx] += t[:, None] * d
    sc = _min_angle_sines(cand, Ff)
    bad = (signed_areas(cand, Ff) <= thr) | (sc < keep)
    h = 0
    while bad.any():  # backtracking passes: halve, then hold (t = 0) after max_halvings
        pv = pos[Ff[bad]].reshape(-1)
        pv = np.unique(pv[pv >= 0])
        # holding a vertex changes its other faces too, so passes go on until no face
        # is bad; t only decreases and t = 0 everywhere is the valid input, so this ends
        t[pv] = 0.0 if h >= max_halvings else 0.5 * t[pv]
        cand[fidx[pv]] = UV[fidx[pv]] + t[pv, None] * d[pv]
        # the faces of the moved vertices: their rows of the incidence, gathered from its
        # CSR arrays (scipy's row slicing costs 10-20 times as much on these small sets)
        lo, cnt = ip[pv], ip[pv + 1] - ip[pv]
        at = np.repeat(lo - np.r_[0, np.cumsum(cnt)[:-1]], cnt) + np.arange(int(cnt.sum()))
        touched = np.unique(ix[at])
        Ft = Ff[touched]
        sc[touched] = _min_angle_sines(cand, Ft)
        bad[touched] = (signed_areas(cand, Ft) <= thr) | (sc[touched] < keep[touched])
        h += 1
    return cand, t, sc


def smooth_parameterization(UV: np.ndarray, F: np.ndarray, free: np.ndarray, *,
                            iterations: int | None = 50, step: float = 0.5,
                            weights: str = "uniform", max_halvings: int = 8,
                            tol: float = 1e-9, min_angle_floor_deg: float = 20.0) -> np.ndarray:
    """Laplacian smoothing of the free vertices' parameter-space positions (§2.4, step 2).

    Parameters
    ----------
    UV : (n, 2) float array, parameter-space positions (uv units), every face of ``F``
        counter-clockwise (positive signed area).
    F : (m, 3) int array, the triangulation (for a hole: old ring faces + new faces, or
        the new faces alone; the free vertices' faces must all be in it).
    free : ``(n,)`` mask or indices of the vertices to move; all others are locked.
    iterations : number of damped umbrella iterations
        ``u_i <- u_i + step * (mean of the neighbours - u_i)``; ``None`` solves the
        uniform-weight harmonic (Tutte) system ``L_ff u_f = -L_fb u_b`` directly (the
        limit of infinitely many iterations) and moves toward it with the same flip
        guard, repeated up to 50 passes while the guard holds vertices back.
    step : damping in ``(0, 1]`` of each iteration (1: plain Jacobi umbrella step).
    weights : ``"uniform"`` (see the module docstring).
    max_halvings : step halvings per vertex and iteration before a vertex is held.
    tol : stop when no free vertex moved more than ``tol ×`` the bounding-box diagonal.
    min_angle_floor_deg : the quality guard (degrees): a move is held back (as a flip is)
        where it would take a face's smallest angle below ``min(its angle before the
        move, min_angle_floor_deg)``, so smoothing never makes a face that has fewer
        degrees than the floor worse (the umbrella step can push the one new vertex of a
        small non-convex hole onto an edge: a 0.01° triangle; ``0`` turns the guard off).

    Returns
    -------
    (n, 2) float array, the new UV; locked rows are bit-identical to the input.

    Raises
    ------
    ParameterizationError when the input already has flipped or degenerate faces
    around free vertices; ValueError on bad arguments.
    """
    if weights not in WEIGHTS:
        raise ValueError(f"weights must be one of {WEIGHTS}, got {weights!r}")
    if not (0 < step <= 1):
        raise ValueError(f"step must be in (0, 1], got {step!r}")
    UV = np.array(UV, dtype=np.float64, copy=True)
    F = np.asarray(F, dtype=np.int64)
    n = UV.shape[0]
    mask = as_mask(free, n)
    fidx = np.nonzero(mask)[0]
    if fidx.size == 0:
        return UV
    faces_of = np.nonzero(mask[F].any(axis=1))[0]
    inc = _face_incidence(F[faces_of], fidx, n)
    A0 = signed_areas(UV, F[faces_of])
    thr = 1e-6 * float(np.mean(np.abs(signed_areas(UV, F))))
    if np.any(A0 <= thr):
        raise ParameterizationError(
            f"{int(np.sum(A0 <= thr))} faces around free vertices are flipped or degenerate")
    Adj = umbrella_adjacency(F, n)
    deg = np.asarray(Adj.sum(axis=1)).ravel()
    scale = float(np.linalg.norm(np.ptp(UV, axis=0))) or 1.0
    W = sp.diags(1.0 / np.maximum(deg[fidx], 1.0)) @ Adj[fidx]  # rows: umbrella averages
    if iterations is None:
        Lap = sp.diags(deg) - Adj
        fixed = np.nonzero(~mask)[0]
        rhs = Adj[fidx][:, fixed] @ UV[fixed]
        target = spla.splu(sp.csc_matrix(Lap[fidx][:, fidx])).solve(np.asarray(rhs))
        sines = None
        for _ in range(50):  # passes toward the harmonic solution
            d = target - UV[fidx]
            if np.max(np.abs(d)) <= tol * scale:
                break
            UV, t, sines = _safe_move(UV, fidx, d, F, faces_of, 1.0, thr, max_halvings, min_angle_floor_deg,
                                      inc, sines)
            if not np.any(t[:, None] * d):
                # nothing moved (the vertices short of the target are held): the next
                # pass would start from the same positions and hold them again
                break
        return UV
    sines = None
    for _ in range(int(iterations)):  # smoothing iterations
        d = np.asarray(W @ UV) - UV[fidx]
        UV, t, sines = _safe_move(UV, fidx, d, F, faces_of, step, thr, max_halvings, min_angle_floor_deg,
                                  inc, sines)
        if np.max(np.abs(t[:, None] * d)) <= tol * scale:
            break
    return UV
