"""DDE as a low-pass filter: smoothing that keeps the parameterization (Lévy 2003, §1.2, Fig. 2).

"Since the parameterization is kept, this computes a smoothed mesh that is discrete
conformal to the original one."  The free vertices move to minimize the §2.3 MES
energy for a *fixed* parameterization (the chart's LSCM, or the scan's own texture
coordinates), plus a data-attachment term ``Σ_v w_v ||x_v - x̄_v||²`` that pulls every
vertex toward its input position (:class:`dde.energy.AttachedEnergy`); the other
vertices do not move.  Connectivity, texture coordinates and colours are untouched.

Choices:

* **Directions.**  Noise lives along the surface normal; the vertices move along the
  normals of the input smoothed over ``normal_rings`` rings (``dof="normal"`` with those
  directions), one variable per vertex, so they do not slide tangentially: what was
  under a texel stays under it.  ``dof="xyz"`` frees them in 3D (the paper's setting;
  the energy does not resist tangential collapse there).
* **Strength.**  ``attachment`` is dimensionless: ``w_v = attachment / h²``, ``h`` the
  mean edge length, so a displacement of one edge length costs ``attachment`` per
  vertex.  0 is pure MES smoothing with the region's rim fixed; larger keeps more of
  the input (and of its features).
* **Collapse guard.**  The MES energy depends on directions only and does not resist a
  face collapsing; a face whose smallest angle falls below ``guard_min_angle_deg`` (and
  below half its input's) gets its vertices' attachment multiplied by ``guard_factor``
  and the patch is solved again (a few rounds).
* **Falloff.**  Vertices within ``falloff_rings`` rings outside the core region are
  free too, with an attachment weight growing as ``1/f`` where ``f`` falls linearly
  from 1 to 0 across the falloff, so the smoothed zone blends into the fixed one.

Arrays in, arrays out; the caller (``stages/smooth.py``) selects the region and cuts
the charts.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .geometry import face_areas, vertex_normals
from .metrics import singular_values, triangle_min_angles
from .optimize import OptimizeResult, OptimizerSettings, minimize_kwargs, minimize_mes
from .topology import checked_mesh


@dataclass(frozen=True)
class SmoothOptions(OptimizerSettings):
    attachment: float = 0.05         # dimensionless: w_v = attachment / (mean edge length)²
    falloff_rings: int = 2           # rings outside the region, blended (a count)
    normal_rings: int = 2            # rings over which the move directions are averaged (a count)
    warm_start_sqp_iterations: int = 10  # SQP first: from a noisy start Newton's Hessian is indefinite
    guard_min_angle_deg: float = 2.0   # a face whose smallest angle falls below this (and below half its input's) ...
    guard_factor: float = 10.0         # ... gets its vertices' attachment multiplied by this ...
    guard_rounds: int = 4              # ... and the patch is solved again, at most this many times (a count)
    guard_crossings: bool = True       # faces that come to cross another face are guarded the same way


@dataclass
class SmoothResult:
    X: np.ndarray                 # (n, 3) positions (fixed vertices bit-identical)
    free: np.ndarray              # (n,) bool, the vertices that were optimized
    weights: np.ndarray           # (n,) attachment weights used
    optimizer: OptimizeResult | None
    energy_before: float          # MES energy (no attachment) of the free region, before / after
    energy_after: float
    guard_rounds: int = 0         # rounds that stiffened vertices of collapsing or crossing faces
    collapsed_faces: int = 0      # faces still below the guard angle at the end
    crossing_pairs: int = 0       # pairs of faces crossing at the end that did not cross in the input


# ----------------------------------------------------------------------------- regions
def adjacency(F: np.ndarray, n: int) -> sp.csr_matrix:
    """Vertex adjacency (edges), symmetric, without the diagonal."""
    a = F.reshape(-1)
    b = F[:, [1, 2, 0]].reshape(-1)
    A = sp.csr_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    A = ((A + A.T) > 0).astype(np.float64)
    A.setdiag(0)
    A.eliminate_zeros()
    return A.tocsr()


def ring_distance(F: np.ndarray, n: int, seeds: np.ndarray, rings: int) -> np.ndarray:
    """Edge-count distance ``(n,)`` from the seed mask, up to ``rings`` (beyond: -1)."""
    A = adjacency(F, n)
    dist = np.full(n, -1, dtype=np.int64)
    cur = np.asarray(seeds, dtype=bool).copy()
    dist[cur] = 0
    for r in range(1, max(int(rings), 0) + 1):  # a few rings, each a sparse product
        nxt = (A @ cur.astype(np.float64)) > 0
        nxt &= dist < 0
        dist[nxt] = r
        cur = cur | nxt
    return dist


def sphere_region(V: np.ndarray, centre, radius: float) -> np.ndarray:
    return np.linalg.norm(V - np.asarray(centre, dtype=np.float64), axis=1) <= radius


def box_region(V: np.ndarray, lo, hi) -> np.ndarray:
    return np.all((V >= np.asarray(lo, dtype=np.float64)) & (V <= np.asarray(hi, dtype=np.float64)), axis=1)


def smoothed_normals(V: np.ndarray, F: np.ndarray, rings: int) -> np.ndarray:
    """Area-weighted vertex normals averaged ``rings`` times over the one-ring."""
    N = vertex_normals(V, F)
    if rings <= 0:
        return N
    A = adjacency(F, V.shape[0]) + sp.identity(V.shape[0], format="csr")
    for _ in range(int(rings)):  # a few averaging passes
        N = A @ N
        N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)
    return N


def noise_residuals(V: np.ndarray, F: np.ndarray, rings: int = 2) -> np.ndarray:
    """Distance ``(n,)`` of every vertex to the least-squares plane of its ``rings``-ring
    neighbourhood (the vertex excluded), a local noise estimate; vectorized with
    sparse sums of first and second moments and one batched 3x3 eigen-decomposition.
    The moments are taken about the bounding-box centre: about the origin, the
    covariance ``E[xx^T] - mu mu^T`` cancels catastrophically far from it (at map
    coordinates, 4e6, its error is 1e-3 while a 25 cm scan's is 1e-6)."""
    n = V.shape[0]
    V = np.asarray(V, dtype=np.float64)
    V = V - 0.5 * (V.min(axis=0) + V.max(axis=0)) if n else V
    A = adjacency(F, n)
    R = A.copy()
    for _ in range(max(int(rings), 1) - 1):  # the k-ring as a boolean matrix power
        R = ((R + R @ A) > 0).astype(np.float64)
    R.setdiag(0)
    R.eliminate_zeros()
    cnt = np.asarray(R.sum(axis=1)).ravel()
    mu = (R @ V) / np.maximum(cnt, 1)[:, None]
    S = np.stack([R @ (V[:, i] * V[:, j]) for i in range(3) for j in range(3)], 1).reshape(n, 3, 3)
    C = S / np.maximum(cnt, 1)[:, None, None] - mu[:, :, None] * mu[:, None, :]
    _, U = np.linalg.eigh(C)
    nrm = U[:, :, 0]  # the smallest eigenvalue's vector: the plane normal
    r = np.abs(np.einsum("vc,vc->v", V - mu, nrm))
    r[cnt < 3] = 0.0
    return r


def noise_region(V: np.ndarray, F: np.ndarray, k_sigma: float = 2.0, rings: int = 2) -> tuple[np.ndarray, float]:
    """Vertices whose :func:`noise_residuals` exceed ``k_sigma`` times the robust noise
    level ``σ = 1.4826 · median(residual)``.  Returns ``(mask, σ)``, σ in model units."""
    r = noise_residuals(V, F, rings)
    sigma = 1.4826 * float(np.median(r))
    return r > k_sigma * sigma, sigma


# ----------------------------------------------------------------------------- operator
def free_and_weights(F: np.ndarray, n: int, core: np.ndarray, fixed: np.ndarray,
                     attachment_w: float, falloff_rings: int) -> tuple[np.ndarray, np.ndarray]:
    """The free vertices (the core and its falloff rings, minus ``fixed``) and their
    attachment weights: ``attachment_w`` in the core, growing as ``1/f`` across the
    falloff (``f`` from 1 to 0)."""
    dist = ring_distance(F, n, core, falloff_rings)
    free = (dist >= 0) & ~fixed
    f = np.where(dist > 0, 1.0 - dist / (falloff_rings + 1.0), 1.0)
    base = max(attachment_w, 1e-12)
    w = np.where(free, base / np.maximum(f, 1e-3), 0.0)
    w[free & (dist == 0)] = attachment_w
    return free, w


def smooth_patch(V: np.ndarray, F: np.ndarray, UV: np.ndarray | None, free: np.ndarray, weights: np.ndarray,
                 options: SmoothOptions = SmoothOptions(), directions: np.ndarray | None = None,
                 energy=None, obstacles: np.ndarray | None = None) -> SmoothResult:
    """Minimize MES + attachment over the ``free`` vertices of one chart ``(V, F, UV)``.

    ``weights (n,)`` are the attachment weights (model units⁻²); ``directions (n, 3)``
    the unit move directions for ``dof="normal"`` (default: :func:`smoothed_normals`).
    ``energy``: a prebuilt MES energy instead of ``UV`` (:func:`dde.atlas.atlas_energy`,
    for a zone cut into several charts and solved jointly).  ``obstacles``: ``(k, 3, 3)``
    triangles of the mesh around the chart that do not move, which the crossing guard
    tests the moved faces against too.
    Returns the new positions; the other vertices are bit-identical.
    """
    from .energy import MESEnergy

    V, F = checked_mesh(V, F, "smooth_patch", values={"UV": (UV, 2), "free": (np.reshape(free, (-1, 1)), 1)})
    free = np.asarray(free, dtype=bool)
    if not free.any():
        return SmoothResult(X=V.copy(), free=free, weights=weights, optimizer=None,
                            energy_before=0.0, energy_after=0.0)
    if options.dof == "normal" and directions is None:
        directions = smoothed_normals(V, F, options.normal_rings)
    w = np.array(weights, dtype=np.float64, copy=True)
    ang0 = triangle_min_angles(V, F)
    guard = options.guard_min_angle_deg
    moved = free[F].any(axis=1)  # the faces a solve can move, and the others
    Fm, Fs = F[moved], F[~moved]
    n = V.shape[0]
    P = np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, dtype=np.float64).reshape(-1, 3)
    Fs = np.vstack([Fs, n + np.arange(P.shape[0]).reshape(-1, 3)])  # the obstacles as fixed faces
    Vp = np.vstack([V, P])
    rounds, crossed, n_crossing = 0, np.zeros(0, dtype=np.int64), 0
    for rounds in range(options.guard_rounds + 1):  # a few rounds: stiffen where faces collapse or cross
        res = minimize_mes(V, UV, F, free, **minimize_kwargs(options),
                           attachment=(w, V), directions=directions, energy=energy)
        # the MES energy does not resist a face collapsing (it depends on directions only),
        # nor one sheet of a thin part passing through another: faces that fall below the
        # guard angle, or come to cross a face they did not cross in the input, get their
        # vertices pulled harder toward the input (which had neither), and again
        ang = triangle_min_angles(res.X, F)
        bad = (ang < guard) & (ang < 0.5 * ang0) if guard > 0 else np.zeros(F.shape[0], dtype=bool)
        if options.guard_crossings:
            crossed, n_crossing = _new_crossings(Vp, np.vstack([res.X, P]), Fs, Fm)
        if (not bad.any() and crossed.size == 0) or rounds == options.guard_rounds \
                or res.stop_reason == "time_budget":
            break  # (a guard round after the time budget would restart from V and stop at once)
        idx = np.unique(np.concatenate([F[bad].reshape(-1), np.vstack([Fs, Fm])[crossed].reshape(-1)]))
        idx = idx[idx < n]  # (an obstacle's corners are not the chart's)
        w[idx] = np.maximum(w[idx], 1e-12) * options.guard_factor
    en = MESEnergy.build(UV, F, weighting=options.weighting, free=free) if energy is None else energy
    X = res.X
    X[~free] = V[~free]
    return SmoothResult(X=X, free=free, weights=w, optimizer=res,
                        energy_before=en.value(V), energy_after=en.value(X), guard_rounds=rounds,
                        collapsed_faces=int(np.sum((ang < guard) & (ang < 0.5 * ang0))),
                        crossing_pairs=n_crossing)


def _new_crossings(V: np.ndarray, X: np.ndarray, F_fixed: np.ndarray, F_moved: np.ndarray) -> tuple[np.ndarray, int]:
    """The pairs of faces that cross at ``X`` (:func:`dde.geometry.crossing_pairs` of the
    moved faces with all faces) and did not at ``V``: the rows of ``[F_fixed; F_moved]``
    in them, and their number.  The input is tested on those pairs only."""
    from .geometry import crossing_pairs, triangle_pairs_intersect

    a, b = crossing_pairs(X, F_fixed, F_moved)
    if a.size == 0:
        return a, 0
    i = F_fixed.shape[0] + a
    Fa = np.vstack([F_fixed, F_moved])
    new = ~triangle_pairs_intersect(V, Fa[i], Fa[b])
    return np.unique(np.r_[i[new], b[new]]), int(np.count_nonzero(new))


# ----------------------------------------------------------------------------- metrics
def texture_stretch(V0: np.ndarray, V1: np.ndarray, UV: np.ndarray | None, F: np.ndarray,
                    corner_uv: np.ndarray | None = None) -> np.ndarray:
    """Per-face change of the map from parameter space to 3D,
    ``max(|log σ1'/σ1|, |log σ2'/σ2|)`` over its two singular values before (``V0``) and
    after (``V1``); 0 when the texture is not stretched at all, NaN for a face that is
    degenerate in parameter space (some texture atlases have them).  The parameterization is
    per vertex (``UV (n, 2)``) or per face corner (``corner_uv (m, 3, 2)``, a texture)."""
    if corner_uv is not None:  # one vertex per corner, so seams are allowed
        Fc = np.arange(3 * F.shape[0]).reshape(-1, 3)
        s0 = singular_values(V0[F].reshape(-1, 3), corner_uv.reshape(-1, 2), Fc)
        s1 = singular_values(V1[F].reshape(-1, 3), corner_uv.reshape(-1, 2), Fc)
    else:
        s0 = singular_values(V0, UV, F)
        s1 = singular_values(V1, UV, F)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.abs(np.log(s1 / s0)).max(axis=1)
    # a face that is degenerate in parameter space (or in 3D before) has no stretch to speak of
    ok = s0[:, 1] > 1e-6 * max(float(np.median(s0[:, 1])), 1e-300)
    return np.where(ok & np.isfinite(r), r, np.nan)


def signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    """``Σ det(v0, v1, v2) / 6`` (the enclosed volume of a closed mesh; for an open one,
    the volume of the cone to the origin: compare changes only)."""
    q = V[F]
    return float(np.einsum("fi,fi->f", q[:, 0], np.cross(q[:, 1], q[:, 2])).sum() / 6.0)


def moved_faces(F: np.ndarray, moved: np.ndarray) -> np.ndarray:
    return np.asarray(moved, dtype=bool)[F].any(axis=1)


def area_change(V0: np.ndarray, V1: np.ndarray, F: np.ndarray) -> float:
    a0, a1 = face_areas(V0, F).sum(), face_areas(V1, F).sum()
    return float(a1 / a0 - 1.0) if a0 > 0 else 0.0
