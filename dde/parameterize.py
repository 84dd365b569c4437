"""Global parameterization of a chart: LSCM with natural boundaries (paper, step 1, §2.1).

LSCM [Lévy et al. 2002] minimizes the conformal energy with two pinned vertices;
every other boundary vertex is free (natural boundary).  The solve is libigl's
``igl.lscm``.  libigl can return success with NaN coordinates (libigl issue 2439),
and LSCM offers no guarantee against flipped triangles, so every result goes through
:func:`check_parameterization`.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .errors import ParameterizationError
from .topology import boundary_loops, checked_mesh


def signed_areas(UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Signed parameter-space area of every face (positive: counter-clockwise)."""
    q = UV[F]
    d1 = q[:, 1] - q[:, 0]
    d2 = q[:, 2] - q[:, 0]
    return 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def check_parameterization(UV: np.ndarray, F: np.ndarray, *, what: str = "LSCM") -> None:
    """Raise :class:`ParameterizationError` unless ``UV`` is finite and flip-free.

    A face is flipped when its signed area is not positive; zero-area faces count as
    flipped because the §2.3 energy divides by the area.
    """
    if not np.all(np.isfinite(UV)):
        raise ParameterizationError(f"{what} returned non-finite coordinates "
                                    f"({int(np.sum(~np.isfinite(UV).all(1)))} vertices)")
    A = signed_areas(UV, F)
    scale = np.max(np.abs(A)) if A.size else 0.0
    bad = A <= 1e-14 * scale
    if np.any(bad):
        raise ParameterizationError(f"{what} flipped or collapsed {int(bad.sum())} of {F.shape[0]} triangles")


def farthest_boundary_pair(V: np.ndarray, loop: np.ndarray) -> tuple[int, int]:
    """Two vertices of a boundary loop far apart in 3D (two sweeps of farthest point).

    Deterministic: ties go to the first vertex in loop order.
    """
    P = V[loop]
    a = int(np.argmax(np.linalg.norm(P - P[0], axis=1)))
    b = int(np.argmax(np.linalg.norm(P - P[a], axis=1)))
    return int(loop[a]), int(loop[b])


def lscm_matrix(X: np.ndarray, T: np.ndarray, n: int, weights: np.ndarray | None = None):
    """The LSCM energy's least-squares matrix ``M (2t, 2n)`` of Lévy et al. 2002:
    ``|M [u; v]|²`` is the conformal energy ``Σ_T |Σ_j W_{T,j} U_j|² / A_T`` of the
    triangles ``T`` (any set: they need not form a manifold), ``W_{T,j}`` the complex
    opposite-edge vector of corner ``j`` in the triangle's own orthonormal frame (each
    term times ``weights``, default 1; degenerate triangles are left out)."""
    q = X[T]
    e1 = q[:, 1] - q[:, 0]
    nrm = np.cross(e1, q[:, 2] - q[:, 0])
    A = 0.5 * np.linalg.norm(nrm, axis=1)
    ok = A > 1e-14 * max(float(A.max()) if A.size else 0.0, 1e-300)
    w = np.ones(T.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    T, q, e1, nrm, A, w = T[ok], q[ok], e1[ok], nrm[ok], A[ok], w[ok]
    e1 = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(nrm / (2 * A)[:, None], e1)
    rel = q - q[:, :1]
    x, y = np.einsum("tjk,tk->tj", rel, e1), np.einsum("tjk,tk->tj", rel, e2)
    s = np.sqrt(w / A)[:, None]
    Wr = (np.roll(x, -2, axis=1) - np.roll(x, -1, axis=1)) * s
    Wi = (np.roll(y, -2, axis=1) - np.roll(y, -1, axis=1)) * s
    t = T.shape[0]
    r = np.repeat(np.arange(t), 3)
    c = T.reshape(-1)
    # (Wr + i Wi)(u + i v): real part Wr u - Wi v, imaginary part Wi u + Wr v
    rows = np.r_[r, r, t + r, t + r]
    cols = np.r_[c, n + c, c, n + c]
    vals = np.r_[Wr.reshape(-1), -Wi.reshape(-1), Wi.reshape(-1), Wr.reshape(-1)]
    return sp.csr_matrix((vals, (rows, cols)), shape=(2 * t, 2 * n))


def lscm_pinned_solve(M, pins: np.ndarray, pin_uv: np.ndarray, *, backend: str = "superlu") -> np.ndarray:
    """The minimizer of ``|M [u; v]|²`` (``M`` from :func:`lscm_matrix`, ``(2t, 2n)``)
    with the vertices ``pins`` held at ``pin_uv`` (``(k, 2)``): the normal equations of
    the free coordinates, ``Mf' Mf x_f = -Mf' Mp x_p``, factorized by
    :func:`dde.linalg.factorize` (``backend``).  ``Mf' Mf`` is symmetric positive definite
    when the triangles connect every vertex and two distinct vertices are pinned, so a
    Cholesky backend may be used.  Returns ``(n, 2)``; raises
    :class:`~dde.errors.OptimizationError` when the factorization fails.

    :func:`lscm` does not use it: ``igl.lscm`` solves the same system faster here
    (``scripts/bench_solvers.py --lscm``, ``benchmarks/solvers_lscm.md``)."""
    from .linalg import factorize

    n = M.shape[1] // 2
    pins = np.asarray(pins, dtype=np.int64)
    pin_uv = np.asarray(pin_uv, dtype=np.float64)
    pdof = np.r_[pins, n + pins]
    pval = np.r_[pin_uv[:, 0], pin_uv[:, 1]]
    free = np.ones(2 * n, dtype=bool)
    free[pdof] = False
    Mf, Mp = M[:, free], M[:, ~free]
    order = np.argsort(pdof)
    rhs = -(Mf.T @ (Mp @ pval[order]))
    x = np.zeros(2 * n)
    x[~free] = pval[order]
    x[free] = factorize((Mf.T @ Mf).tocsc(), backend=backend)(rhs)
    return np.c_[x[:n], x[n:]]


def lscm(V: np.ndarray, F: np.ndarray, *, pinned: tuple[int, int] | None = None,
         checked_faces: int | None = None, loops: list | None = None) -> np.ndarray:
    """LSCM parameterization with natural boundaries, scaled to 3D units.

    Parameters
    ----------
    V : (n, 3) float array; every vertex must be used by ``F`` (a single connected
        chart that is a topological disc, possibly with holes).
    F : (m, 3) int array.
    pinned : two vertex indices to pin; default: two far-apart vertices of the longest
        boundary loop.  They are pinned at their 3D distance, so parameter-space lengths
        are comparable with 3D lengths.
    checked_faces : check only the first this many faces for flips (the others are
        helpers, such as caps, that the caller drops); default all.
    loops : the :func:`~dde.topology.boundary_loops` of ``F`` when the caller already has
        them (read only for the default pins); traced here otherwise.

    Returns
    -------
    UV : (n, 2) float array with every face counter-clockwise (the map is mirrored
        if LSCM returned it clockwise).

    Raises
    ------
    ParameterizationError
        if the chart has no boundary, or the result is non-finite or has flipped triangles.
    """
    import igl  # soft import: keeps `import dde` light

    V, F = checked_mesh(V, F, "lscm")
    V, F = np.ascontiguousarray(V), np.ascontiguousarray(F)
    if pinned is None:
        loops = boundary_loops(F, V.shape[0]) if loops is None else loops
        if not loops:
            raise ParameterizationError("chart has no boundary: LSCM needs a disc")
        pinned = farthest_boundary_pair(V, loops[0].vertices)
    i, j = pinned
    if i == j:
        raise ParameterizationError("LSCM needs two distinct pinned vertices")
    dist = float(np.linalg.norm(V[i] - V[j]))
    b = np.array([i, j], dtype=np.int64)
    bc = np.array([[0.0, 0.0], [dist, 0.0]])
    try:
        out = igl.lscm(V, F, b, bc)
    except Exception as exc:  # libigl raises RuntimeError/ValueError with C++ messages
        raise ParameterizationError(f"LSCM solve failed: {exc}") from None
    UV = np.asarray(out[0] if isinstance(out, tuple) else out, dtype=np.float64)
    if UV.shape != (V.shape[0], 2):
        raise ParameterizationError(f"LSCM returned shape {UV.shape}")
    Fc = F if checked_faces is None else F[:checked_faces]
    if np.all(np.isfinite(UV)) and np.sum(signed_areas(UV, Fc)) < 0:
        UV[:, 1] = -UV[:, 1]  # mirror into counter-clockwise
    check_parameterization(UV, Fc)
    return UV


def slim_map(V: np.ndarray, F: np.ndarray, *, iterations: int = 30, hole: np.ndarray | None = None) -> np.ndarray:
    """A flip-free parameterization of a disc: Tutte's embedding (uniform weights, the
    boundary on a circle by arc length) refined by libigl's SLIM on the symmetric
    Dirichlet energy, which keeps every triangle positive while lowering the
    distortion.  The fallback for charts whose LSCM flips (and, with ``hole``, the last
    one of a hole fill: the hole's loop is never the outer boundary of the Tutte map).
    Returns ``(n, 2)``, checked with :func:`check_parameterization`."""
    import igl
    from .fill import tutte_disc_map

    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    UV0 = tutte_disc_map(V, F, hole)
    check_parameterization(UV0, F, what="Tutte embedding")
    try:
        data = igl.slim_precompute(np.asfortranarray(V), np.asfortranarray(F.astype(np.int32)),
                                   np.asfortranarray(UV0), igl.MappingEnergyType.SYMMETRIC_DIRICHLET,
                                   np.zeros(0, dtype=np.int32), np.zeros((0, 2), order="F"), 0.0)
        UV = np.asarray(igl.slim_solve(data, int(iterations)), dtype=np.float64)[:, :2]
    except Exception as exc:  # libigl's C++ errors
        raise ParameterizationError(f"SLIM failed: {exc}") from None
    if np.sum(signed_areas(UV, F)) < 0:
        UV[:, 1] = -UV[:, 1]
    check_parameterization(UV, F, what="SLIM")
    return UV
