"""Triangulating holes in parameter space (paper, steps 3 and 4).

A hole is a closed polygon in the chart's parameter space.  It is filled with a
constrained Delaunay triangulation (Shewchuk's Triangle, through the ``triangle``
package) and refined by Delaunay refinement until no triangle is larger than a target
area: step 4 of the paper inserts circumcenters of the largest triangles "until the
area of the largest triangle is equal to the average area of the initial triangles";
Triangle's ``a`` switch does that refinement, and its ``q`` switch also bounds the
minimum angle.  The ``Y`` switch forbids Steiner points on the polygon's edges, so
the hole's 3D boundary is kept exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ResourceError, TriangulationError


def polygon_signed_area(P: np.ndarray) -> float:
    """Shoelace area of a closed polygon ``(L, 2)``; positive when counter-clockwise."""
    x, y = P[:, 0], P[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _orient(a, b, c):
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


def polygon_self_intersections(P: np.ndarray) -> int:
    """Number of pairs of non-adjacent edges of a closed polygon that properly cross
    or touch; 0 for a simple polygon (:func:`_crossing_edge_pairs`)."""
    return int(_crossing_edge_pairs(P).shape[0])


def polygon_crossing_edges(P: np.ndarray) -> np.ndarray:
    """``(L,)`` bool: the edges ``P[i] -> P[i+1]`` of a closed polygon that cross or touch
    a non-adjacent edge (the pairs :func:`polygon_self_intersections` counts)."""
    out = np.zeros(P.shape[0], dtype=bool)
    out[_crossing_edge_pairs(P).reshape(-1)] = True
    return out


def _crossing_edge_pairs(P: np.ndarray) -> np.ndarray:
    """``(p, 2)`` edge indices ``i < j`` (sorted) of the non-adjacent edge pairs of the
    closed polygon ``P`` that properly cross or touch.  The candidates are the pairs whose
    bounding boxes overlap (:func:`dde.geometry._overlapping_pairs`: a uniform grid, so
    about ``L`` pairs for a border of ``L`` edges instead of all ``L²``: a 2,480-edge scan
    border took 0.4 s a call), then the orientation tests, vectorized."""
    from .geometry import _overlapping_pairs

    P = np.asarray(P, dtype=np.float64)
    L = P.shape[0]
    if L < 4:
        return np.zeros((0, 2), dtype=np.int64)
    A = P
    B = np.roll(P, -1, axis=0)
    z = np.zeros((L, 1))
    lo, hi = np.c_[np.minimum(A, B), z], np.c_[np.maximum(A, B), z]
    i, j = _overlapping_pairs(lo, hi, lo, hi)  # closed boxes: the old test's bounding boxes
    gap = (j - i) % L
    keep = (j > i) & (gap > 1) & (gap < L - 1)
    i, j = i[keep], j[keep]
    a, b, c, d = A[i], B[i], A[j], B[j]
    cross = (_orient(a, b, c) * _orient(a, b, d) <= 0) & (_orient(c, d, a) * _orient(c, d, b) <= 0)
    i, j = i[cross], j[cross]
    order = np.lexsort((j, i))
    return np.c_[i[order], j[order]].astype(np.int64)


def points_in_polygon(Q: np.ndarray, P: np.ndarray, max_pairs: int = 4_000_000) -> np.ndarray:
    """Boolean mask of the points ``Q (k, 2)`` strictly inside the polygon ``P (L, 2)``
    (crossing-number test; points on an edge count as outside only up to rounding).

    Only the (edge, point) pairs where the point's height is within the edge's
    (``min(y) <= q_y < max(y)``, the edges a horizontal ray from the point can cross)
    are tested: the points sorted by height, each edge's points are a contiguous range
    found by binary search.  For a hole's outline a horizontal line meets a few edges, so
    the cost is about ``k log k + L log k`` instead of ``k L`` (a 34k-vertex fill of a
    518-edge hole: 18 million pairs before); the same test, so the same answers.  The pairs
    are expanded at most ``max_pairs`` at a time."""
    Q = np.asarray(Q, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    k = Q.shape[0]
    inside = np.zeros(k, dtype=bool)
    if k == 0:
        return inside
    A = P
    B = np.roll(P, -1, axis=0)
    order = np.argsort(Q[:, 1], kind="stable")
    ys = Q[order, 1]
    lo = np.searchsorted(ys, np.minimum(A[:, 1], B[:, 1]), side="left")
    hi = np.searchsorted(ys, np.maximum(A[:, 1], B[:, 1]), side="left")
    cnt = hi - lo
    crossings = np.zeros(k, dtype=np.int64)
    edges = np.flatnonzero(cnt)
    if edges.size == 0:
        return inside
    cum = np.cumsum(cnt[edges])
    a = 0
    while a < edges.size:  # chunks of edges, about max_pairs (edge, point) pairs each
        b = max(a + 1, int(np.searchsorted(cum, (cum[a - 1] if a else 0) + max_pairs, side="right")))
        e = edges[a:b]
        a = b
        c = cnt[e]
        row = np.repeat(e, c)
        pos = np.repeat(lo[e], c) + np.arange(row.size) - np.repeat(np.cumsum(c) - c, c)
        qi = order[pos]
        ya, yb, qy = A[row, 1], B[row, 1], Q[qi, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = A[row, 0] + (qy - ya) * (B[row, 0] - A[row, 0]) / (yb - ya)
        crossings += np.bincount(qi[Q[qi, 0] < xint], minlength=k)
    return (crossings % 2) == 1


@dataclass
class PolygonTriangulation:
    """Result of :func:`triangulate_polygon`.

    ``points`` are the new interior vertices; ``faces`` index into
    ``[polygon vertices (0..L-1), new points (L..)]`` and are counter-clockwise.
    """

    points: np.ndarray  # (k, 2)
    faces: np.ndarray   # (t, 3)


def triangulate_polygon(P: np.ndarray, max_area: float, *, min_angle_deg: float = 20.0,
                        max_new_vertices: int | None = None,
                        interior_points: np.ndarray | None = None,
                        outline_area: str = "none") -> PolygonTriangulation:
    """Constrained Delaunay triangulation of a simple polygon, refined to ``max_area``.

    Parameters
    ----------
    P : (L, 2) float array, polygon vertices in order (either orientation), L >= 3.
    max_area : largest allowed triangle area, in parameter-space units (paper step 4:
        the average area of the initial triangles).
    min_angle_deg : minimum-angle bound of Triangle's quality refinement, in degrees
        (0 disables it; Triangle guarantees termination up to about 33°).
    max_new_vertices : refuse (raise) when the estimated number of new vertices
        ``area / max_area / 2`` would exceed it; a resource guard.
    interior_points : optional ``(k, 2)`` points strictly inside the polygon that the
        triangulation must use (they come first among the new points).
    outline_area : the triangles along the outline, which Triangle may leave above
        ``max_area`` (see :func:`_run_triangle`): ``"none"``, Triangle's own refinement;
        ``"empty"``, refined when no ``interior_points`` are given and Triangle adds no
        point at all to a polygon larger than a triangle of ``max_area`` (no new vertex:
        nothing for the MES energy to place);
        ``"all"``, every triangle at most ``max_area``.

    Raises
    ------
    TriangulationError
        when the polygon is degenerate or self-intersecting,
        or Triangle put a point on the boundary.
    ResourceError
        when the estimated number of new vertices is above ``max_new_vertices``
        (the resource guard: the hole is skipped, not retried).
    """

    P = np.asarray(P, dtype=np.float64)
    L = P.shape[0]
    if L < 3:
        raise TriangulationError(f"hole outline has {L} vertices")
    if not np.all(np.isfinite(P)):
        raise TriangulationError("hole outline has non-finite coordinates")
    area = abs(polygon_signed_area(P))
    if area <= 0:
        raise TriangulationError("hole outline has zero area in parameter space")
    if not (max_area > 0 and np.isfinite(max_area)):
        raise TriangulationError(f"invalid target area {max_area!r}")
    est = area / max_area / 2.0
    if max_new_vertices is not None and est > max_new_vertices:
        raise ResourceError(
            f"hole would get about {int(est)} new vertices, above max_new_vertices={max_new_vertices}")
    nx = polygon_self_intersections(P)
    if nx:
        raise TriangulationError(f"hole outline intersects itself in parameter space ({nx} crossings)")
    seg = np.stack([np.arange(L), (np.arange(L) + 1) % L], 1)
    pts = P if interior_points is None or len(interior_points) == 0 else np.vstack([P, interior_points])
    if outline_area not in OUTLINE_AREA:
        raise ValueError(f"outline_area must be one of {OUTLINE_AREA}, got {outline_area!r}")
    when = "none" if outline_area == "empty" and pts.shape[0] > L else outline_area  # given points: not empty
    Vout, T = _run_triangle(pts, seg, P, max_area, min_angle_deg, passes=_AREA_PASSES, when=when)
    new = Vout[L:]
    if new.size:
        ins = points_in_polygon(new, P)
        if not np.all(ins):
            raise TriangulationError(f"{int(np.sum(~ins))} new points are not strictly inside the hole")
    return PolygonTriangulation(points=new, faces=T)


# re-runs of Triangle with the centroids of the triangles still above the target area
# (triangulate_polygon's outline_area)
_AREA_PASSES = 8
OUTLINE_AREA = ("none", "empty", "all")


def _run_triangle(pts: np.ndarray, seg: np.ndarray, frame: np.ndarray, max_area: float, min_angle_deg: float,
                  hole: np.ndarray | None = None, passes: int = 0,
                  when: str = "all") -> tuple[np.ndarray, np.ndarray]:
    """Triangle's constrained Delaunay refinement of the PSLG ``(pts, seg)`` (``-pYzQ``,
    quality ``q``, area ``a``; ``hole`` a point inside a hole, or ``(h, 2)`` points inside
    several, or none), with the input
    points kept first and exactly as given; triangles counter-clockwise.  Messages name
    a band when there is a hole point, a hole otherwise.

    With ``-Y`` (no point on the outline, which must stay the chart's edges) Triangle
    leaves a triangle above the area bound when the circumcentre it would insert
    encroaches on an outline segment: on small holes it often adds no point at all (a
    6-edge hole of Geometry Central's ``bob_small.ply``: 4 triangles, one 1.7 times
    the target, no new vertex, so no vertex for the MES energy to place).  With
    ``passes`` > 0 (and ``when`` ``"all"``, or ``"empty"`` when Triangle added no point),
    the centroids of the triangles still too large are added to the input points and
    Triangle runs again, up to ``passes`` times (a centroid is strictly inside its
    triangle, so inside the hole or band), so that every triangle ends at most
    ``max_area`` (paper §2.2 step 4, to the letter).  The price: a triangle on an
    outline edge split so has smaller angles at that edge (measured in README, *Triangles
    on a hole's outline*).

    Triangle's switch parser reads no exponent ("a8e-05" would mean 8), so the points
    are moved to the unit frame of ``frame`` (the outer polygon), where the area is
    written in plain fixed-point digits."""
    Vout, T = _triangle_once(pts, seg, frame, max_area, min_angle_deg, hole)
    if when == "none" or (when == "empty" and Vout.shape[0] > pts.shape[0]):
        passes = 0
    for _ in range(passes):  # one pass per round of centroids (none for most holes)
        q = Vout[T]
        sa = (q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1]) - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0])
        big = 0.5 * np.abs(sa) > max_area * (1.0 + 1e-9)
        if not big.any():
            break
        Vout, T = _triangle_once(np.vstack([Vout, q[big].mean(axis=1)]), seg, frame, max_area, min_angle_deg, hole)
    return Vout, T


# Triangle's minimum-angle bound (-q) is guaranteed to end up to 20.7 degrees and in
# practice up to about 34 (Shewchuk's documentation); above, the refinement may not end:
# a hole fill at 45 degrees ran over 120 s on data/bunny_5k_holes.ply without ending
MAX_MIN_ANGLE_DEG = 34.0


def _triangle_once(pts: np.ndarray, seg: np.ndarray, frame: np.ndarray, max_area: float, min_angle_deg: float,
                   hole: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """One run of Triangle for :func:`_run_triangle`."""
    import triangle as tr

    what, on = ("band", " on the band") if hole is not None else ("hole", "")
    c = 0.5 * (frame.min(axis=0) + frame.max(axis=0))
    scale = float(np.max(frame.max(axis=0) - frame.min(axis=0)))
    pts_n = (pts - c) / scale
    area_n = max_area / scale**2
    if area_n < 1e-15:
        raise TriangulationError(f"target area {max_area!r} is too small for the {what}'s size")
    if not 0 <= min_angle_deg <= MAX_MIN_ANGLE_DEG:  # NaN included
        raise ValueError(f"min_angle_deg must be in [0, {MAX_MIN_ANGLE_DEG}] degrees (Triangle's refinement may "
                         f"not end above), got {min_angle_deg!r}")
    opts = "pYzQ" + (f"q{min_angle_deg:.6f}" if min_angle_deg > 0 else "") + f"a{area_n:.17f}"
    data = {"vertices": pts_n, "segments": seg}
    if hole is not None:
        data["holes"] = np.atleast_2d((np.asarray(hole, dtype=np.float64) - c) / scale)
    try:
        out = tr.triangulate(data, opts)
    except Exception as exc:  # Triangle aborts with a message for bad input
        raise TriangulationError(f"Triangle failed{on}: {exc}") from None
    if "triangles" not in out or len(out["triangles"]) == 0:
        raise TriangulationError("Triangle returned no triangles" + (" for the band" if hole is not None else ""))
    Vn = np.asarray(out["vertices"], dtype=np.float64)
    T = np.asarray(out["triangles"], dtype=np.int64)
    if Vn.shape[0] < pts.shape[0] or not np.array_equal(Vn[:pts.shape[0]], pts_n):
        raise TriangulationError(f"Triangle changed or dropped {'band' if hole is not None else 'boundary'} "
                                 "vertices (duplicate points?)")
    Vout = np.vstack([pts, Vn[pts.shape[0]:] * scale + c])  # input points exactly as given
    q = Vout[T]  # Triangle returns counter-clockwise triangles; make sure
    sa = (q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1]) - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0])
    return Vout, np.where((sa < 0)[:, None], T[:, [0, 2, 1]], T)


@dataclass
class BandTriangulation:
    """Result of :func:`triangulate_band`.

    ``points`` are the new vertices: the ``m`` outline points first (unchanged, in
    order), then the given interior points, then Triangle's; ``faces`` index into
    ``[inner polygon (0..L-1), points (L..)]`` and are counter-clockwise.
    """

    points: np.ndarray  # (k, 2)
    faces: np.ndarray   # (t, 3)
    n_outline: int


def point_inside(P: np.ndarray) -> np.ndarray:
    """A point strictly inside the simple polygon ``P (L, 2)`` (shapely's
    representative point), for Triangle's hole markers."""
    import shapely

    poly = shapely.Polygon(P)
    if not poly.is_valid:
        poly = shapely.make_valid(poly)
    p = poly.representative_point()
    return np.array([p.x, p.y], dtype=np.float64)


def triangulate_band(old: np.ndarray, new: np.ndarray, max_area: float, *, new_inside: bool = False,
                     min_angle_deg: float = 20.0, max_new_vertices: int | None = None,
                     interior_points: np.ndarray | None = None) -> BandTriangulation:
    """Constrained Delaunay triangulation of the band between two nested polygons,
    refined to ``max_area`` (border extrapolation, paper §1.2 and Figure 1).

    Parameters
    ----------
    old : (L, 2) the old border in parameter space (either orientation); its vertices
        are kept and no point is added on its edges (Triangle's ``-Y``).
    new : (m, 2) the new border, a simple polygon that strictly encloses ``old`` (or,
        with ``new_inside``, lies strictly inside it: a border that is the rim of a hole
        in the chart moves into the hole); its points are vertices of the result, and
        no point is added on its edges.
    max_area : largest triangle area, parameter-space units (the average area of the
        initial triangles, as in step 4).
    min_angle_deg : Triangle's quality bound, degrees.
    max_new_vertices : refuse when about ``area / max_area / 2`` new vertices would be
        needed (a count).
    interior_points : optional ``(k, 2)`` points strictly inside the band, kept (they
        follow the new border's points).

    Raises
    ------
    TriangulationError
        when a polygon is degenerate or self-intersecting, the polygons are not nested,
        or Triangle fails.
    """
    import shapely

    old = np.asarray(old, dtype=np.float64)
    new = np.asarray(new, dtype=np.float64)
    L, m = old.shape[0], new.shape[0]
    if L < 3 or m < 3:
        raise TriangulationError(f"band polygons need 3 vertices or more (old {L}, new {m})")
    if not (np.all(np.isfinite(old)) and np.all(np.isfinite(new))):
        raise TriangulationError("band polygons have non-finite coordinates")
    for name, P in (("old border", old), ("new border", new)):
        nx = polygon_self_intersections(P)
        if nx:
            raise TriangulationError(f"the {name} intersects itself in parameter space ({nx} crossings)")
    inner, outer = (new, old) if new_inside else (old, new)
    pin, pout = shapely.Polygon(inner), shapely.Polygon(outer)
    if not pout.contains(pin):
        raise TriangulationError("the new border is not nested with the old one in parameter space")
    area = float(pout.area - pin.area)
    if not (max_area > 0 and np.isfinite(max_area)):
        raise TriangulationError(f"invalid target area {max_area!r}")
    est = area / max_area / 2.0
    if max_new_vertices is not None and est > max_new_vertices:
        raise ResourceError(
            f"the band would get about {int(est)} new vertices, above max_new_vertices={max_new_vertices}")
    extra = np.zeros((0, 2)) if interior_points is None else np.asarray(interior_points, float).reshape(-1, 2)
    pts = np.vstack([old, new, extra])
    seg = np.vstack([np.stack([np.arange(L), (np.arange(L) + 1) % L], 1),
                     L + np.stack([np.arange(m), (np.arange(m) + 1) % m], 1)])
    Vout, T = _run_triangle(pts, seg, outer, max_area, min_angle_deg, hole=point_inside(inner))
    added = Vout[L + m + extra.shape[0]:]
    if added.size:
        ok = points_in_polygon(added, outer) & ~points_in_polygon(added, inner)
        if not np.all(ok):
            raise TriangulationError(f"{int(np.sum(~ok))} new points are not inside the band")
    used = np.zeros(Vout.shape[0], dtype=bool)
    used[T.reshape(-1)] = True
    if not used[:L + m].all():
        raise TriangulationError("the band's triangulation misses border vertices")
    return BandTriangulation(points=Vout[L:], faces=T, n_outline=m)


def min_dihedral_triangulation(P: np.ndarray, rim_normals: np.ndarray, *, max_loop: int = 600,
                               exact_max_loop: int = 100, angle_quantum_deg: float = 0.1,
                               forbidden: np.ndarray | None = None) -> np.ndarray:
    """A triangulation of a closed 3D polygon without new vertices, chosen by dynamic
    programming to minimize the largest angle between the normals of adjacent triangles
    (the old faces along the outline included), then the total area: the weight of
    Liepa's hole triangulation (Liepa 2003, after Barequet and Sharir).  No
    parameterization is involved, so it works where every flattening of a hole's ring
    overlaps or flips; it serves as the first patch of a hole (a disc with the ring
    around it), never as the fill itself.

    Parameters
    ----------
    P : (n, 3) the outline's vertices in loop order (the old faces on the left of each
        edge ``P[t] -> P[t+1]``, as in :func:`dde.topology.boundary_loops`).
    rim_normals : (n, 3) the normal of the old face on edge ``t -> t+1``.
    max_loop : resource guard (a count of outline edges).
    exact_max_loop : up to this many edges the largest angle is the exact minimum over
        all triangulations: the table is indexed by the chord *and* the apex of the
        triangle on it, since the angle across a chord depends on the triangles on both
        sides (quartic cost, 0.6 s at 100 edges).  Longer outlines keep only the best
        apex per chord (cubic cost, 0.14 s at 275 edges), which is Liepa's table and gives an
        upper bound of that minimum.  The area is a tie-break in both.
    angle_quantum_deg : angles within this many degrees count as equal, so that the
        area decides between them.
    forbidden : optional ``(n, n)`` bool, chords ``(i, j)`` (``i < j``) that no triangle may
        use (edges the mesh already has: the result would not be edge-manifold).

    Returns
    -------
    (n - 2, 3) int array of outline positions, oriented like the old faces (every edge
    ``t -> t+1`` appears as ``t+1 -> t``).  One pass per span length, vectorized over
    the spans and their apex; no loop over triangles.
    """
    P = np.asarray(P, dtype=np.float64)
    n = P.shape[0]
    if n < 3:
        raise TriangulationError(f"an outline of {n} vertices has no triangulation")
    if n > max_loop:
        raise ResourceError(f"min-dihedral triangulation of {n} outline edges refused (max_loop={max_loop})")
    unit = lambda x: x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)
    Nr = unit(np.asarray(rim_normals, dtype=np.float64))
    q = np.radians(angle_quantum_deg)
    ban = np.zeros((n, n), dtype=bool) if forbidden is None else np.asarray(forbidden, dtype=bool)
    if n <= exact_max_loop:
        return _min_dihedral_exact(P, Nr, q, ban)
    return _min_dihedral_liepa(P, Nr, q, ban)


def _span_triangles(Pc: np.ndarray, L: int):
    """The triangles ``(m, i, i+L)`` of the span-``L`` pass of the min-dihedral tables, for
    every start ``i`` (rows) and apex ``m = i + a``, ``a = 1..L-1`` (columns), from the
    outline's coordinates ``Pc`` (``(3, n)``): ``(2 × area, (nx, ny, nz))``, each
    ``(n - L, L - 1)``, the unit normals by coordinate."""
    from numpy.lib.stride_tricks import as_strided

    s = Pc.shape[1] - L
    pm = [as_strided(Pc[c, 1:], shape=(s, L - 1), strides=(Pc.strides[1], Pc.strides[1])) for c in range(3)]
    u = [Pc[c, :s, None] - pm[c] for c in range(3)]          # P[i] - P[m]
    v = [Pc[c, L:L + s, None] - pm[c] for c in range(3)]     # P[j] - P[m]
    cx = u[1] * v[2] - u[2] * v[1]
    cy = u[2] * v[0] - u[0] * v[2]
    cz = u[0] * v[1] - u[1] * v[0]
    a2 = np.sqrt(cx * cx + cy * cy + cz * cz)
    d = np.maximum(a2, 1e-300)
    return a2, (cx / d, cy / d, cz / d)


def _min_dihedral_liepa(P: np.ndarray, Nr: np.ndarray, q: float, ban: np.ndarray) -> np.ndarray:
    """:func:`min_dihedral_triangulation` with Liepa's table (the best apex per chord).

    The tables are stored by span and start, ``X[k, i]`` for the sub-polygon ``i..i+k``,
    and the normals by coordinate, so that in the pass of span ``L`` the children
    ``(i, m)`` are the slice ``X[1:L, :s]`` and ``(m, j)`` a strided view of ``X`` (element
    ``[L - k, i + k]``): no gather, and every operation runs over one ``(s, L - 1)`` array
    per coordinate (4x faster than an ``(i, j)`` table with fancy indexing and
    ``(..., 3)`` vectors, the same arithmetic and the same triangles)."""
    from numpy.lib.stride_tricks import as_strided

    n = P.shape[0]
    ang = np.zeros((n, n))           # best largest normal angle of the sub-polygon i..i+k
    area = np.zeros((n, n))          # its total area
    apex = np.full((n, n), -1, dtype=np.int64)
    N = np.zeros((3, n, n))          # normal of the triangle on the inner side of chord (i, i+k)
    N[:, 1, :n - 1] = Nr[:-1].T
    scale = float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1))) ** 2 + 1e-300  # bounds any area
    Pc = np.ascontiguousarray(P.T)   # (3, n)
    for L in range(2, n):  # one pass per span length
        s = n - L

        def left(X):  # X at chord (i, m), m = i + k, k = 1..L-1: (s, L-1)
            return X[1:L, :s].T

        def right(X):  # X at chord (m, j), j = i + L: X[L - k, i + k], a view
            st = X.strides
            return as_strided(X[L - 1, 1:], shape=(s, L - 1), strides=(st[1], st[1] - st[0]))

        a2, (nx, ny, nz) = _span_triangles(Pc, L)
        deg = a2 <= 1e-12 * scale
        c1 = nx * left(N[0]) + ny * left(N[1]) + nz * left(N[2])
        c2 = nx * right(N[0]) + ny * right(N[1]) + nz * right(N[2])
        worst = np.arccos(np.clip(np.minimum(c1, c2), -1.0, 1.0))
        if L == n - 1:  # the closing edge n-1 -> 0
            r = Nr[n - 1]
            worst = np.maximum(worst, np.arccos(np.clip(nx * r[0] + ny * r[1] + nz * r[2], -1.0, 1.0)))
        worst = np.where(deg, np.pi, worst)
        wa = np.maximum(np.maximum(left(ang), right(ang)), worst)
        ar = left(area) + right(area) + 0.5 * a2
        key = np.round(wa / q) + ar / (0.5 * scale + 1e-300)  # angle first, then area
        b = np.argmin(key, axis=1)
        r = np.arange(s)
        ang[L, :s], area[L, :s], apex[L, :s] = wa[r, b], ar[r, b], r + 1 + b
        N[0, L, :s], N[1, L, :s], N[2, L, :s] = nx[r, b], ny[r, b], nz[r, b]
        if L < n - 1:
            ang[L, :s] = np.where(np.diagonal(ban, L)[:s], np.inf, ang[L, :s])   # a chord the mesh has
    if not np.isfinite(ang[n - 1, 0]):
        raise TriangulationError("every triangulation of the outline uses a chord that is already an edge")
    faces, stack = [], [(0, n - 1)]
    while stack:  # n - 2 pops: reading the triangles back from the table
        a, c = stack.pop()
        if c - a < 2:
            continue
        mm = int(apex[c - a, a])
        faces.append((mm, a, c))
        stack += [(a, mm), (mm, c)]
    return np.array(faces, dtype=np.int64)


def _min_dihedral_exact(P: np.ndarray, Nr: np.ndarray, q: float, ban: np.ndarray) -> np.ndarray:
    """:func:`min_dihedral_triangulation` with the table indexed by chord and apex:
    ``W`` is the best largest normal angle of a sub-polygon whose triangle on its chord
    is given, so the angle across every chord is known exactly when the parent triangle
    is chosen.  One pass per span length, vectorized over spans, apexes and the
    children's apexes.

    As in :func:`_min_dihedral_liepa` the tables are stored by span, start and apex
    offset, ``X[k, i, p]`` for chord ``(i, i+k)`` under triangle ``(i+p, i, i+k)``, and the
    normals by coordinate: in the pass of span ``L`` the left children ``(i, i+a)`` are the
    slice ``X[1:L, :s, 1:L-1]`` and the right ones ``(i+a, i+L)`` a strided view, with the
    entries of apex offsets past a child's span at ``W = inf`` (never chosen).  3.5x
    faster than gathering an ``(i, j, m)`` table by fancy indexing; the same triangles."""
    from numpy.lib.stride_tricks import as_strided

    n = P.shape[0]
    scale = float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1))) ** 2 + 1e-300
    W = np.full((n, n, n), np.inf)
    AR = np.zeros((n, n, n))
    NT = np.zeros((3, n, n, n))
    CL = np.full((n, n, n), -1, dtype=np.int64)   # chosen apex on the left chord (i, m)
    CR = np.full((n, n, n), -1, dtype=np.int64)   # on the right chord (m, j)
    Pc = np.ascontiguousarray(P.T)                # (3, n)
    for L in range(2, n):  # one pass per span length
        s, K = n - L, L - 2   # spans i..i+L; child apex offsets p = 1..K
        a2, nt = _span_triangles(Pc, L)                          # (s, L-1) each, column a - 1
        a_off = np.arange(1, L)
        ii = np.arange(s)[:, None]

        def facing(start):  # the angle between nt and the old face on outline edge start -> start+1
            r = Nr[start]
            return np.arccos(np.clip(nt[0] * r[..., 0] + nt[1] * r[..., 1] + nt[2] * r[..., 2], -1.0, 1.0))

        def left(X):  # X at the left child chords (i, i+a): X[a, i, p]
            return X[1:L, :s, 1:K + 1].transpose(1, 0, 2)

        def right(X):  # at the right ones (i+a, i+L): X[L - a, i + a, p], a view
            st = X.strides
            return as_strided(X[L - 1, 1, 1:], shape=(s, L - 1, K), strides=(st[1], st[1] - st[0], st[2]))

        best = []
        for side in (left, right) if K >= 1 else ():
            c = nt[0][..., None] * side(NT[0]) + nt[1][..., None] * side(NT[1]) + nt[2][..., None] * side(NT[2])
            val = np.maximum(side(W), np.arccos(np.clip(c, -1.0, 1.0)))
            ar = side(AR)
            k = np.argmin(np.round(val / q) + ar / (0.5 * scale), axis=-1)
            pick = lambda X: np.take_along_axis(X, k[..., None], -1)[..., 0]
            best.append((pick(val), pick(ar), k + 1))
        if not best:  # L == 2: both children are outline edges
            z, zi = np.zeros((s, L - 1)), np.zeros((s, L - 1), dtype=np.int64)
            best = [(z, z, zi), (z, z, zi)]
        (la, lar, lp), (ra, rar, rp) = best
        ledge = np.broadcast_to(a_off == 1, (s, L - 1))          # left child (i, i+1): an outline edge
        redge = np.broadcast_to(a_off == L - 1, (s, L - 1))      # right child (j-1, j)
        la = np.where(ledge, facing(np.broadcast_to(ii, (s, L - 1))), la)
        ra = np.where(redge, facing(ii + a_off), ra)
        Wn = np.where(a2 <= 1e-12 * scale, np.pi, np.maximum(la, ra))
        if L < n - 1:
            Wn = np.where(np.diagonal(ban, L)[:s, None], np.inf, Wn)   # a chord the mesh has
        W[L, :s, 1:L] = Wn
        AR[L, :s, 1:L] = 0.5 * a2 + np.where(ledge, 0.0, lar) + np.where(redge, 0.0, rar)
        NT[0, L, :s, 1:L], NT[1, L, :s, 1:L], NT[2, L, :s, 1:L] = nt
        CL[L, :s, 1:L] = np.where(ledge, -1, ii + lp)            # the left child's apex i + p
        CR[L, :s, 1:L] = np.where(redge, -1, ii + a_off + rp)    # the right child's (i + a) + p
    m = np.arange(1, n - 1)
    top_nt = np.stack([NT[c, n - 1, 0, 1:n - 1] for c in range(3)], axis=1)
    close = np.arccos(np.clip(top_nt @ Nr[n - 1], -1.0, 1.0))
    key = np.round(np.maximum(W[n - 1, 0, 1:n - 1], close) / q) + AR[n - 1, 0, 1:n - 1] / (0.5 * scale)
    if not np.isfinite(key).any():
        raise TriangulationError("every triangulation of the outline uses a chord that is already an edge")
    top = int(m[np.argmin(key)])
    faces, stack = [], [(0, n - 1, top)]
    while stack:  # n - 2 pops: reading the triangles back from the table
        a, c, mm = stack.pop()
        faces.append((mm, a, c))
        if mm - a >= 2:
            stack.append((a, mm, int(CL[c - a, a, mm - a])))
        if c - mm >= 2:
            stack.append((mm, c, int(CR[c - a, a, mm - a])))
    return np.array(faces, dtype=np.int64)
