"""Skinny-triangle removal in parameter space (paper, step 6 of §2).

Step 6 of DDE: "Remove skinny triangles, by inserting a vertex in the triangle with the
highest *area in 3D / area in parameter space* ratio (as in step 4), until the highest
ratio reaches the average ratio of the initial triangles."  After step 5 the new
vertices have moved in 3D, and where the filled surface is steeper or more curved than
the parameterization says, equal parameter-space triangles become large (and
stretched) triangles in 3D.  This module refines those triangles in parameter space.

Differences from the paper, on purpose:

* **Batch insertion.**  The paper inserts one vertex at a time.  Here every round
  inserts one point in *every* triangle whose score exceeds the target (the worst
  first when ``max_new_vertices`` limits the count), re-triangulates once, and
  re-optimizes once; rounds repeat until the target is reached.
* **Re-triangulation, not edge swaps.**  The hole polygon is re-triangulated by
  :func:`dde.triangulate.triangulate_polygon` with all current and new points as
  interior points: that restores the constrained Delaunay property and keeps the
  boundary (Triangle's ``-Y``: no Steiner point on the hole outline).  Size
  refinement is disabled (the area bound is the polygon's own area); the quality
  bound ``min_angle_deg`` may add a few Steiner points, which are treated like the
  inserted ones.  Triangle keeps the input points first and unchanged, so the
  existing points keep their index and their 3D position.
* **Two scores.**  ``reference_area=None`` uses the paper's literal score, the
  per-triangle ratio ``A_3D(T) / A_uv(T)``.  For a smooth fill that ratio converges to
  the local area factor of the map ``(u, v) -> x`` as triangles shrink, so
  refinement does not lower it: where the filled surface is steeper than the ring
  around the hole the literal loop cannot reach its target and stops with
  ``stop_reason="stalled"``.  Passing ``reference_area`` (the step-4 target area in
  parameter space, i.e. the mean parameter-space area of the initial triangles) uses
  ``A_3D(T) / reference_area`` instead.  Right after step 4 every triangle has a
  parameter-space area close to ``reference_area``, so both scores rank triangles
  alike; this one decreases under refinement, and the loop stops once no new
  triangle is larger in 3D than ``ratio_target × reference_area`` (about the mean 3D
  area of the initial triangles): step 4's rule, applied to 3D areas.

New points are placed at the parameter-space circumcenter of the triangle, or at its
centroid when the circumcenter is outside the hole or closer to the outline than half
the circumradius (the outline cannot be split).  A triangle with an edge on the
outline whose centroid is also close to it (nearer than ``sqrt(A_uv)/2``) gets no
point: any interior point would make a thinner triangle on that edge, which neither
this code nor Triangle (``-Y``) can repair; such triangles are counted in
``skipped``, and when only they are left the loop stops with ``"no_candidates"``.  Their 3D position starts from the
current piecewise-linear map (barycentric interpolation in the parameter-space
triangle that contains them), then the caller's ``reoptimize`` callback (usually a
step-5 MES minimization, see :func:`mes_reoptimizer`) moves them.

Arrays in, arrays out; no loop over faces or vertices (loops over rounds and chunks).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .geometry import face_areas
from .parameterize import signed_areas
from .triangulate import points_in_polygon, polygon_signed_area, triangulate_band, triangulate_polygon


def _polygon_area(P: np.ndarray) -> float:
    return abs(polygon_signed_area(P))

Reoptimize = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass
class SkinnyRemoval:
    """Result of :func:`remove_skinny_triangles`.

    ``faces`` index into ``[polygon vertices (0..L-1), points (L..L+k-1)]`` and are
    counter-clockwise in parameter space.  The first ``k0`` points are the input points,
    unchanged in parameter space (their 3D positions may have been re-optimized).
    """

    points_uv: np.ndarray      # (k, 2) parameter-space positions, uv units
    faces: np.ndarray          # (t, 3) int
    X_points: np.ndarray       # (k, 3) 3D positions, model units
    rounds: int                # rounds that inserted points
    inserted: list = field(default_factory=list)   # per round: points placed in bad triangles
    steiner: list = field(default_factory=list)    # per round: extra points of Triangle's quality bound
    skipped: list = field(default_factory=list)    # per round: bad triangles that got no point
    score_history: list = field(default_factory=list)  # max score before each round, then the final one
    score_initial: float = 0.0  # max score of the input faces
    score_final: float = 0.0    # max score of the output faces
    ratio_initial: float = 0.0  # max A_3D/A_uv of the input faces (the paper's ratio)
    ratio_final: float = 0.0    # max A_3D/A_uv of the output faces
    target: float = 0.0         # ratio_target (the score the loop aims for)
    stop_reason: str = ""       # target_reached | max_rounds | max_new_vertices | stalled | no_candidates

    @property
    def total_inserted(self) -> int:
        return int(sum(self.inserted) + sum(self.steiner))


uv_areas = signed_areas  # signed parameter-space areas (positive: counter-clockwise)
areas_3d = face_areas    # unsigned 3D triangle areas, in squared model units


def area_ratios(UV: np.ndarray, X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """The paper's step-6 ratio ``A_3D(T) / A_uv(T)`` per face, ``(t,)``; ``inf`` on a
    face that is degenerate in parameter space."""
    a2 = np.abs(uv_areas(UV, F))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = areas_3d(X, F) / a2
    return np.where(a2 > 0, r, np.inf)


def circumcenters(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Circumcenters ``(t, 2)`` and circumradii ``(t,)`` of triangles ``q (t, 3, 2)``."""
    a = q[:, 0]
    b = q[:, 1] - a
    c = q[:, 2] - a
    d = 2.0 * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0])
    b2 = np.sum(b * b, axis=1)
    c2 = np.sum(c * c, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (c[:, 1] * b2 - b[:, 1] * c2) / d
        uy = (b[:, 0] * c2 - c[:, 0] * b2) / d
    off = np.c_[ux, uy]
    return a + off, np.linalg.norm(off, axis=1)


def _segment_distances(q: np.ndarray, A: np.ndarray, E: np.ndarray, EE: np.ndarray) -> np.ndarray:
    """Distances ``(c, m)`` of the points ``q (c, 1, d)`` to the segments ``A + t E``
    (``(c, m, d)`` or ``(1, L, d)`` arrays, ``EE = |E|²``)."""
    t = np.clip(np.sum((q - A) * E, axis=2) / EE, 0.0, 1.0)
    d = q - (A + t[..., None] * E)
    return np.sqrt(np.sum(d * d, axis=2))


def distance_to_polygon(Q: np.ndarray, P: np.ndarray, chunk: int = 2048, near: int = 8,
                        budget: int = 4_000_000) -> np.ndarray:
    """Distance ``(k,)`` of points ``Q (k, d)`` to the edges of the closed polygon (or 3D
    polyline) ``P (L, d)``, in any dimension ``d``.

    Each point is compared with the ``near`` edges whose midpoints are nearest to it (a
    k-d tree of the midpoints); that minimum ``r`` is exact when the ``near``-th midpoint
    is farther than ``r`` plus half the longest edge (no other edge can then come closer).
    A point where it is not is compared with the edges whose midpoints lie within that
    distance of it (a ball query of the same tree): every edge nearer than ``r`` is among
    them.  So a point costs about ``log L`` instead of ``L`` (a 34k-vertex fill of a
    518-edge hole: 18 million pairs per call before; on a ragged 2,480-edge scan border
    with a few edges 5 times the others', nearly every point failed the first test and
    was compared with every edge); the same values.  ``budget``: the most point-edge
    pairs held at once."""
    Q = np.asarray(Q, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    out = np.empty(Q.shape[0])
    if Q.shape[0] == 0:
        return out
    E = np.roll(P, -1, axis=0) - P
    EE = np.maximum(np.sum(E * E, axis=1), 1e-300)
    m = min(near, P.shape[0])
    if not Q.shape[0] * P.shape[0] > 4 * chunk * m:  # small: every point against every edge
        for s in range(0, Q.shape[0], chunk):  # chunks of points
            i = np.arange(s, min(s + chunk, Q.shape[0]))
            out[i] = np.min(_segment_distances(Q[i][:, None], P[None], E[None], EE[None]), axis=1)
        return out
    from itertools import chain

    from scipy.spatial import cKDTree

    half = 0.5 * float(np.sqrt(EE.max()))
    tree = cKDTree(P + 0.5 * E)
    dm, j = tree.query(Q, k=m)
    dm, j = dm.reshape(Q.shape[0], m), j.reshape(Q.shape[0], m)
    r = np.min(_segment_distances(Q[:, None], P[j], E[j], EE[j]), axis=1)
    exact = dm[:, -1] - half > r + 1e-9 * half if m < P.shape[0] else np.ones(Q.shape[0], dtype=bool)
    out[exact] = r[exact]
    todo = np.flatnonzero(~exact)
    if todo.size == 0:
        return out
    # the rest: the edges whose midpoints are within r + half of the point (an edge nearer
    # than r has its midpoint within r + its half length); r itself is such an edge's distance
    balls = tree.query_ball_point(Q[todo], r[todo] + half * (1 + 1e-9) + 1e-300)
    lens = np.fromiter(map(len, balls), dtype=np.int64, count=todo.size)
    edges = np.fromiter(chain.from_iterable(balls), dtype=np.int64, count=int(lens.sum()))
    offs = np.concatenate([[0], np.cumsum(lens)])  # point t's edges: edges[offs[t]:offs[t + 1]]
    start = 0
    while start < todo.size:  # chunks of points, at most about `budget` pairs each
        stop = max(start + 1, int(np.searchsorted(offs[1:], offs[start] + budget, side="right")))
        e = edges[offs[start]:offs[stop]]
        owner = np.repeat(np.arange(start, stop), lens[start:stop])
        d = _segment_distances(Q[todo[owner]][:, None], P[e][:, None], E[e][:, None], EE[e][:, None])[:, 0]
        best = np.full(stop - start, np.inf)
        np.minimum.at(best, owner - start, d)
        out[todo[start:stop]] = np.minimum(best, r[todo[start:stop]])
        start = stop
    return out


def locate_points(Q: np.ndarray, UV: np.ndarray, F: np.ndarray,
                  budget: int = 4_000_000) -> tuple[np.ndarray, np.ndarray]:
    """Face containing each point and its barycentric coordinates.

    Parameters
    ----------
    Q : (k, 2) query points; UV : (n, 2) vertices; F : (t, 3) faces.

    Returns
    -------
    face : (k,) int, the face whose smallest barycentric coordinate of the point is the
        largest (the containing face; the nearest one for a point just outside).
    bary : (k, 3) float, barycentric coordinates in that face (sum to 1).
    """
    k = Q.shape[0]
    face = np.zeros(k, dtype=np.int64)
    bary = np.zeros((k, 3))
    if k == 0:
        return face, bary
    q = UV[F]
    a = q[:, 0]
    M = np.stack([q[:, 1] - a, q[:, 2] - a], axis=2)  # (t, 2, 2), columns e1, e2
    det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0]
    inv = np.stack([np.stack([M[:, 1, 1], -M[:, 0, 1]], 1),
                    np.stack([-M[:, 1, 0], M[:, 0, 0]], 1)], 1) / det[:, None, None]

    def bary_of(qi, fi):  # (c, 2) points against (c, m) candidate faces -> (c, m, 3)
        d = qi[:, None] - a[fi]
        l12 = np.einsum("cmij,cmj->cmi", inv[fi], d)
        return np.concatenate([(1.0 - l12.sum(axis=2))[..., None], l12], axis=2)

    # candidates: the faces with the nearest centroids (a k-d tree, O(k log t)); a point
    # whose candidates do not contain it is checked against every face
    from scipy.spatial import cKDTree
    m = min(16, F.shape[0])
    _, cand = cKDTree(q.mean(axis=1)).query(Q, k=m)
    cand = cand.reshape(k, m)
    lam = bary_of(Q, cand)
    score = lam.min(axis=2)
    pick = np.argmax(score, axis=1)
    face[:] = cand[np.arange(k), pick]
    bary[:] = lam[np.arange(k), pick]
    miss = np.nonzero(score[np.arange(k), pick] < -1e-9)[0]
    chunk = max(1, budget // max(F.shape[0], 1))
    allf = np.arange(F.shape[0])
    for s in range(0, miss.size, chunk):  # rare: chunks of points against all faces
        idx = miss[s:s + chunk]
        lam = bary_of(Q[idx], np.broadcast_to(allf, (idx.size, allf.size)))
        best = np.argmax(lam.min(axis=2), axis=1)
        face[idx] = best
        bary[idx] = lam[np.arange(idx.size), best]
    return face, bary


def interpolate_points(Q: np.ndarray, UV: np.ndarray, X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Values ``(k, d)`` of the piecewise-linear map ``UV -> X`` over ``F`` at ``Q``."""
    f, lam = locate_points(Q, UV, F)
    return np.einsum("kc,kcd->kd", lam, X[F[f]])


def _dedupe(cand: np.ndarray, existing: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """Mask of the candidates farther than ``tol`` from every existing point and from
    every earlier candidate."""
    from scipy.spatial import cKDTree

    keep = np.ones(cand.shape[0], dtype=bool)
    if cand.shape[0] == 0:
        return keep
    if existing.shape[0]:
        d, _ = cKDTree(existing).query(cand)
        keep &= d > tol
    pairs = cKDTree(cand).query_pairs(float(np.max(tol)), output_type="ndarray")
    if pairs.size:
        i, j = pairs[:, 0], pairs[:, 1]
        close = np.linalg.norm(cand[i] - cand[j], axis=1) <= np.minimum(tol[i], tol[j])
        keep[np.maximum(i, j)[close]] = False
    return keep


class _Region:
    """Where points may go: inside the hole polygon ``P``, or, for a band (border
    extrapolation), between ``P`` (the old border) and the new border made of the first
    ``m`` points (inside ``P`` when ``new_inside``)."""

    def __init__(self, P: np.ndarray, band: tuple | None):
        self.P, self.band = P, band

    def outline(self, Q: np.ndarray) -> np.ndarray | None:
        if self.band is None:
            return None
        L = self.P.shape[0]
        return Q[L:L + int(self.band[0])]

    def contains(self, X: np.ndarray, Q: np.ndarray) -> np.ndarray:
        inP = points_in_polygon(X, self.P)
        if self.band is None:
            return inP
        inN = points_in_polygon(X, self.outline(Q))
        return (inP & ~inN) if self.band[1] else (inN & ~inP)

    def distance(self, X: np.ndarray, Q: np.ndarray) -> np.ndarray:
        d = distance_to_polygon(X, self.P)
        if self.band is not None:
            d = np.minimum(d, distance_to_polygon(X, self.outline(Q)))
        return d

    def boundary_edge(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        L = self.P.shape[0]
        gap = np.abs(a - b)
        on = (a < L) & (b < L) & ((gap == 1) | (gap == L - 1))
        if self.band is not None:
            m = int(self.band[0])
            ia, ib = a - L, b - L
            g2 = np.abs(ia - ib)
            on |= (ia >= 0) & (ia < m) & (ib >= 0) & (ib < m) & ((g2 == 1) | (g2 == m - 1))
        return on


def _candidates(P, Q, F, bad, s, L, region: "_Region | None" = None):
    """Points to insert in the bad faces ``bad`` (worst first), the count of bad faces
    that got none, and the worst score among the faces that got one."""
    region = _Region(P, None) if region is None else region
    bad = bad[np.argsort(-s[bad], kind="stable")]  # worst first
    fb = F[bad]
    q = Q[fb]
    cc, R = circumcenters(q)
    cen = q.mean(axis=1)
    ok = np.all(np.isfinite(cc), axis=1)
    ok[ok] = region.contains(cc[ok], Q)
    ok[ok] = region.distance(cc[ok], Q) > 0.5 * R[ok]
    # a triangle with an edge on the outline takes its centroid only when that is as
    # far from the outline as the triangle is big; otherwise it is skipped
    on_outline = np.zeros(bad.size, dtype=bool)
    for c in range(3):  # the three edges of every bad face
        on_outline |= region.boundary_edge(fb[:, c], fb[:, (c + 1) % 3])
    size = np.sqrt(np.abs(uv_areas(Q, fb)))
    cen_ok = ~on_outline
    cen_ok[on_outline] = region.distance(cen[on_outline], Q) > 0.5 * size[on_outline]
    place = ok | cen_ok
    cand = np.where(ok[:, None], cc, cen)[place]
    # batch insertion: two candidates closer than half a circumradius would make a
    # sliver between them, so only the worse triangle's point is kept
    keep = _dedupe(cand, Q, 0.5 * np.minimum(R, np.sqrt(2.0) * size)[place])
    worst = float(s[bad[place][keep]].max()) if np.any(keep) else 0.0
    cand = cand[keep]
    return cand, int(bad.size - cand.shape[0]), worst


def remove_skinny_triangles(P: np.ndarray, points_uv: np.ndarray, faces: np.ndarray,
                            X_points: np.ndarray, X_boundary: np.ndarray, ratio_target: float, *,
                            reference_area: float | None = None,
                            reoptimize: Reoptimize | None = None,
                            max_rounds: int = 8, max_new_vertices: int | None = 10_000,
                            min_angle_deg: float = 20.0, rtol: float = 1e-6,
                            stall_decrease: float = 0.01, band: tuple | None = None,
                            outline_area: str = "none") -> SkinnyRemoval:
    """Refine the new triangles of a filled hole until their 3D/UV ratio meets a target
    (paper, §2 step 6).

    Parameters
    ----------
    P : (L, 2) the hole polygon in parameter space (either orientation), uv units.
    points_uv : (k, 2) the new points strictly inside ``P``.
    faces : (t, 3) int, faces into ``[P (0..L-1), points (L..)]``, counter-clockwise
        in parameter space (as :func:`dde.triangulate.triangulate_polygon` returns them).
    X_points : (k, 3) 3D positions of the points (after step 5), model units.
    X_boundary : (L, 3) 3D positions of the polygon vertices (never moved).
    ratio_target : the target ratio, dimensionless (3D area / uv area); the caller
        passes the mean ``A_3D/A_uv`` of the old triangles around the hole.
    reference_area : ``None`` for the paper's literal score ``A_3D(T)/A_uv(T)``, or the
        step-4 area in uv units² for the score ``A_3D(T)/reference_area`` (see the
        module docstring: it decreases under refinement, the literal one does not).
    reoptimize : optional callback ``(points_uv (k', 2), faces (t', 3), X_init (k', 3))
        -> X (k', 3)``, called once per round after the re-triangulation, with the new
        points' 3D positions initialized by linear interpolation of the current map.
        Typically :func:`mes_reoptimizer` (step 5 again).  Without it the positions stay
        at the interpolation, so the surface does not change at all (and the literal
        ratio does not either).
    max_rounds : most insertion rounds.
    max_new_vertices : most points added in all (inserted + Steiner); the worst
        triangles are served first.  ``None``: no limit.
    min_angle_deg : Triangle's quality bound for the re-triangulation, degrees (0: pure
        constrained Delaunay, only the inserted points are added).
    rtol : a face is bad when its score exceeds ``ratio_target * (1 + rtol)``.
    stall_decrease : stop (``"stalled"``) when a round lowers the max score by less than
        this fraction.
    outline_area : ``"all"``: the holes' re-triangulations keep every triangle at most
        ``reference_area`` (:func:`~dde.triangulate.triangulate_polygon`'s
        ``outline_area``; with the area score only), so that a round never brings back
        a triangle larger than step 4 allows; otherwise Triangle's own refinement.
    band : ``(m, new_inside)`` for a border extension: the region is the band between
        ``P`` (the old border, kept) and the new border made of the first ``m`` points
        (kept, in order; inside ``P`` when ``new_inside``), re-triangulated with
        :func:`dde.triangulate.triangulate_band`.  ``None``: a hole, ``P``'s inside.

    Returns
    -------
    SkinnyRemoval; ``stop_reason`` says why the loop ended: ``"target_reached"`` (max
    score ≤ target), ``"max_rounds"``, ``"max_new_vertices"``, ``"stalled"``, or
    ``"no_candidates"`` (every candidate point was a duplicate).

    Raises
    ------
    TriangulationError from the re-triangulation (bad polygon), and whatever
    ``reoptimize`` raises.
    """
    P = np.asarray(P, dtype=np.float64)
    pts = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    F = np.asarray(faces, dtype=np.int64)
    Xp = np.asarray(X_points, dtype=np.float64).reshape(-1, 3)
    Xb = np.asarray(X_boundary, dtype=np.float64)
    L = P.shape[0]
    if Xb.shape != (L, 3) or Xp.shape[0] != pts.shape[0]:
        raise ValueError("X_boundary must be (L, 3) and X_points (k, 3) like points_uv")
    if not (ratio_target > 0 and np.isfinite(ratio_target)):
        raise ValueError(f"invalid ratio_target {ratio_target!r}")
    poly_area = abs(polygon_signed_area(P))
    thr = ratio_target * (1.0 + rtol)

    def scores(Q, X, F):
        if reference_area is None:
            return area_ratios(Q, X, F)
        return areas_3d(X, F) / reference_area

    Q = np.vstack([P, pts])
    X = np.vstack([Xb, Xp])
    s = scores(Q, X, F)
    res = SkinnyRemoval(points_uv=pts, faces=F, X_points=Xp, rounds=0, target=float(ratio_target),
                        score_initial=float(s.max()), ratio_initial=float(area_ratios(Q, X, F).max()))
    budget = np.inf if max_new_vertices is None else int(max_new_vertices)
    added = 0
    prev_worst = None
    reason = "max_rounds"
    for _ in range(max_rounds):  # insertion rounds
        res.score_history.append(float(s.max()))
        bad = np.nonzero(s > thr)[0]
        if bad.size == 0:
            reason = "target_reached"
            break
        cand, skipped, worst = _candidates(P, Q, F, bad, s, L, _Region(P, band))
        if cand.shape[0] == 0:
            reason = "no_candidates"
            break
        # stalled: the worst triangle that can take a point did not get better
        if prev_worst is not None and worst > (1 - stall_decrease) * prev_worst:
            reason = "stalled"
            break
        prev_worst = worst
        if added >= budget:
            reason = "max_new_vertices"
            break
        if np.isfinite(budget):
            cand = cand[:max(int(budget - added), 0)]
        k0 = pts.shape[0]
        if band is None:  # outline_area "all": with the area score, no triangle above step 4's area comes back
            every = outline_area == "all" and reference_area is not None
            tri = triangulate_polygon(P, reference_area if every else poly_area, min_angle_deg=min_angle_deg,
                                      interior_points=np.vstack([pts, cand]), outline_area="all" if every else "none")
        else:
            m = int(band[0])
            tri = triangulate_band(P, pts[:m], 4.0 * (poly_area + _polygon_area(pts[:m])),
                                   new_inside=bool(band[1]), min_angle_deg=min_angle_deg,
                                   interior_points=np.vstack([pts[m:], cand]))
        newpts = tri.points[k0:]
        X_init = np.vstack([Xp, interpolate_points(newpts, Q, X, F)])  # current PL map
        Xp = X_init if reoptimize is None else np.asarray(reoptimize(tri.points, tri.faces, X_init), float)
        if Xp.shape != (tri.points.shape[0], 3):
            raise ValueError(f"reoptimize returned shape {Xp.shape}, expected {(tri.points.shape[0], 3)}")
        pts, F = tri.points, tri.faces
        Q = np.vstack([P, pts])
        X = np.vstack([Xb, Xp])
        s = scores(Q, X, F)
        res.rounds += 1
        res.inserted.append(int(cand.shape[0]))
        res.steiner.append(int(newpts.shape[0] - cand.shape[0]))
        res.skipped.append(skipped)
        added += newpts.shape[0]
    else:
        if np.all(s <= thr):
            reason = "target_reached"
    if len(res.score_history) == res.rounds:  # the loop ran out of rounds: record the final max
        res.score_history.append(float(s.max()))
    res.points_uv, res.faces, res.X_points = pts, F, Xp
    res.score_final = float(s.max())
    res.ratio_final = float(area_ratios(Q, X, F).max())
    res.stop_reason = reason
    return res


def mes_reoptimizer(old_uv: np.ndarray, old_X: np.ndarray, old_faces: np.ndarray,
                    polygon_ids: np.ndarray, **minimize_kwargs) -> Reoptimize:
    """A ``reoptimize`` callback that re-runs step 5 on the hole's local system.

    The local system is the one :func:`dde.fill._fill_one` optimizes: the old faces
    along the hole (fixed vertices) and the new faces (free new points).

    Parameters
    ----------
    old_uv : (nl, 2), old_X : (nl, 3) the old local vertices (uv units, model units).
    old_faces : (mo, 3) int, the old ring faces into ``[0, nl)``.
    polygon_ids : (L,) int, the local index in ``[0, nl)`` of each polygon vertex.
    minimize_kwargs : passed to :func:`dde.optimize.minimize_mes` (``method``,
        ``convergence``, ``weighting``, ...).

    Returns
    -------
    ``f(points_uv (k, 2), faces (t, 3) into [polygon, points], X_init (k, 3)) -> (k, 3)``.
    The callback keeps the last :class:`~dde.optimize.OptimizeResult` in ``f.last``.
    """
    from .optimize import minimize_mes

    old_uv = np.asarray(old_uv, float)
    old_X = np.asarray(old_X, float)
    old_faces = np.asarray(old_faces, np.int64)
    polygon_ids = np.asarray(polygon_ids, np.int64)
    nl = old_uv.shape[0]

    def reoptimize(points_uv, faces, X_init):
        k = points_uv.shape[0]
        ids = np.concatenate([polygon_ids, nl + np.arange(k)])
        Fl = np.vstack([old_faces, ids[faces]])
        UVl = np.vstack([old_uv, points_uv])
        Xl = np.vstack([old_X, X_init])
        free = np.zeros(nl + k, dtype=bool)
        free[nl:] = True
        r = minimize_mes(Xl, UVl, Fl, free, **minimize_kwargs)
        reoptimize.last = r
        return r.X[nl:]

    reoptimize.last = None
    return reoptimize
