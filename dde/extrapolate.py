"""Border extrapolation and border editing in parameter space (Lévy 2003, §1.2, Figure 1).

The operator that gives DDE its name: the surface is continued *beyond* its border
by the same steps as a hole fill, with the roles of the domains swapped.  The border
is the outer boundary of its chart in parameter space; a new border is drawn around
it there (an offset of the old one, or a polygon the user gives); the band between
the two is triangulated in parameter space (constrained Delaunay, refined to the
average area of the initial triangles, no new point on the old border); its new
vertices are started from a first-order extrapolation of the old surface and moved
to minimize the discrete MES energy of §2.3, with the old vertices fixed and the new
border free (a natural boundary: no energy term lives on a boundary edge).  Paper
step 6 (skinny triangles) then refines the band as it does a hole.

* ``offset``: the new border is the old one pushed outward by a distance measured
  in 3D.  At each border vertex the distance is converted to parameter-space units
  with the local scale of the map (``sqrt(A_3D / A_uv)`` of the incident faces, LSCM
  being conformal), so the band has a uniform width in 3D.  The offset of a polygon
  by a varying radius is the union of the polygon with the convex hulls of the
  circles at consecutive vertices (a robust variable-width buffer, with shapely);
  concave parts, where a plain offset would self-intersect, come out as the union's
  boundary.  That boundary is resampled at the border's own edge length and smoothed
  (Taubin's λ|μ filter, which does not shrink), and kept only if it still encloses
  the old border with a margin.
* ``polygon`` (Figure 1-D, "editing the border in parameter space"): the new border
  is a closed polygon in the chart's parameter space.  Old faces with a vertex
  outside it (or within a margin of it) are cropped; the band between what is kept
  and the polygon is triangulated; new vertices that fall inside the old surface's
  parameter domain are placed on the old surface (barycentric interpolation) and
  stay fixed, so a crop follows the scan exactly (and so do the new border's points
  within the crop margin outside the old border, on the plane of the nearest face: a polygon
  drawn along the old border, as an edit that extends and crops back gives, would
  otherwise leave free points a hair from fixed ones, and slivers); the others are
  extrapolated and optimized.

Arrays in, arrays out; the caller (``stages/extrapolate.py``) cuts the chart around
the border and merges the result.

What this does not handle: a border that overlaps itself in parameter space (a chart
whose LSCM folds onto itself) is refused with :class:`~dde.errors.TriangulationError`;
so is a polygon that reaches past the chart's other boundary (the caller's chart is
a ring of faces around the border; make it wider).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .energy import jacobians
from .errors import ConfigError, ParameterizationError, TriangulationError
from .geometry import face_areas
from .laplacian import harmonic_interpolation
from .metrics import triangle_min_angles
from .optimize import Convergence, OptimizeResult, OptimizerSettings, minimize_kwargs, minimize_mes
from .parameterize import check_parameterization, lscm, signed_areas
from .skinny import (distance_to_polygon, interpolate_points, locate_points, mes_reoptimizer,
                     remove_skinny_triangles)
from .topology import (boundary_loops, checked_loop, checked_mesh, face_components, pinched_vertices,
                       ring_faces)
from .triangulate import (BandTriangulation, points_in_polygon, polygon_crossing_edges,
                          polygon_self_intersections,
                          polygon_signed_area, triangulate_band)

MODES = ("offset", "polygon")


@dataclass(frozen=True)
class ExtendOptions(OptimizerSettings):
    """Parameters of one border extension; units are given with each one."""

    area_scale: float = 1.0            # target area = area_scale × mean uv area of the faces along the border
    local_rings: int = 3               # face rings along the border for that mean (a count)
    min_angle_deg: float = 20.0        # Triangle's quality bound, degrees
    max_new_vertices: int = 200_000    # resource guard per border, a count of vertices
    spacing_scale: float = 1.0         # new-border spacing = spacing_scale × median uv length of the old border's edges
    smooth_iterations: int = 10        # Taubin λ|μ passes on the offset curve (a count; 0: none)
    margin_rel_spacing: float = 0.3    # the new border keeps this far from the old one, relative to the spacing
    scale_smoothing: int = 5           # passes of averaging of the local 3D/uv scale along the border (a count)
    initial_guess: str = "poisson"     # "poisson": gradient-domain extrapolation; "shepard": blend of pointwise predictions
    extrapolation_neighbours: int = 8  # border vertices in the "shepard" first-order extrapolation (a count)
    side: str = "auto"                 # where the surface continues: auto | outer | inner (see chart_parameterization)
    calibration_iterations: int = 2    # rounds that rescale the offset so the guess's 3D width is the distance (a count)
    min_new_angle_deg: float = 0.5     # guard: a result whose new 3D triangles have a smaller angle fails
    skinny_max_rounds: int = 4         # paper step 6 on the band (a count; 0: off); offset bands and crops-free polygons
    skinny_round_iterations: int = 5   # SQP iterations after each round (a count)
    bite_max_rings: int = 3            # a chart with no usable parameterization: bite out its border's defects, up to this radius (face rings; 0: off; trimmed_chart_parameterization)
    bite_max_fraction: float = 0.02    # ... removing at most this fraction of the chart's faces


@dataclass
class BorderExtension:
    """The new geometry of one extended (or edited) border, in chart-local indices.

    ``faces`` index into ``[chart vertices (0..n-1), new vertices (n..n+k-1)]``,
    counter-clockwise in parameter space.  ``removed_faces`` marks the chart faces
    cropped away (polygon mode; none for an offset).
    """

    points: np.ndarray          # (k, 3) positions of the new vertices
    uv: np.ndarray              # (k, 2) their parameter-space positions
    faces: np.ndarray           # (t, 3)
    removed_faces: np.ndarray   # (m,) bool over the chart's faces
    attributes: np.ndarray | None  # (k, d) harmonic extension of the chart's attributes
    linear_attributes: np.ndarray | None  # (k, d) first-order continuation of the linear ones
    optimizer: OptimizeResult | None  # None when no new vertex is free (a pure crop)
    free: np.ndarray            # (k,) bool, the new vertices that were optimized
    initial_points: np.ndarray  # (k, 3) the first-order extrapolation the optimizer started from
    outline_uv: np.ndarray      # (m, 2) the new border in parameter space (the first m points)
    inner_loop: np.ndarray      # (L,) chart vertices of the band's inner boundary
    chart_uv: np.ndarray        # (n, 2) the parameterization used (after an inversion)
    target_area: float          # uv units²
    parameterization: str = "lscm"  # "lscm", "lscm_border_pinned", "lscm_capped", "lscm_hole_capped" or "given"
    band_width_uv: np.ndarray | None = None  # (L,) offset radius at each border vertex, uv units
    info: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------- geometry
def border_scale(V: np.ndarray, UV: np.ndarray, F: np.ndarray, loop: np.ndarray,
                 smoothing: int = 5) -> np.ndarray:
    """Local scale from parameter space to 3D at each border vertex, ``(L,)``, model
    units per uv unit: ``sqrt(Σ A_3D / Σ A_uv)`` over the incident faces (the map is
    conformal, so isotropic), then averaged ``smoothing`` times with the two loop
    neighbours."""
    n = V.shape[0]
    a3 = face_areas(V, F)
    au = np.abs(signed_areas(UV, F))
    s3 = np.bincount(F.reshape(-1), weights=np.repeat(a3, 3), minlength=n)
    su = np.bincount(F.reshape(-1), weights=np.repeat(au, 3), minlength=n)
    s = np.sqrt(s3[loop] / np.maximum(su[loop], 1e-300))
    for _ in range(max(int(smoothing), 0)):  # a few passes along the loop
        s = 0.5 * s + 0.25 * (np.roll(s, 1) + np.roll(s, -1))
    return s


def resample_closed(P: np.ndarray, spacing: float) -> np.ndarray:
    """Points at equal arc length ``≈ spacing`` along the closed polyline ``P``."""
    Q = np.vstack([P, P[:1]])
    seg = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    cum = np.r_[0.0, np.cumsum(seg)]
    total = float(cum[-1])
    m = max(int(np.ceil(total / spacing)), 8)
    t = np.arange(m) * (total / m)
    return np.c_[np.interp(t, cum, Q[:, 0]), np.interp(t, cum, Q[:, 1])]


def taubin_closed(P: np.ndarray, iterations: int, lam: float = 0.5, mu: float = -0.53) -> np.ndarray:
    """Taubin's λ|μ smoothing of a closed polyline (no shrinkage), ``iterations`` passes."""
    X = np.array(P, dtype=np.float64, copy=True)
    for _ in range(max(int(iterations), 0)):  # passes, each vectorized over the curve
        for f in (lam, mu):
            X = X + f * (0.5 * (np.roll(X, 1, axis=0) + np.roll(X, -1, axis=0)) - X)
    return X


def variable_offset(P: np.ndarray, radius: np.ndarray, side: str = "outer") -> np.ndarray:
    """The offset of the polygon ``P (L, 2)`` by ``radius (L,)`` (uv units) away from the
    chart: outward when the border is the chart's outer boundary (``side="outer"``), into
    the polygon when it is an inner one (the border of a hole in the chart).

    The variable-width offset is the union of the convex hulls of the circles at every
    two consecutive vertices (shapely, vectorized over the edges), added to the polygon
    (outer) or cut from it (inner); concave parts, where a plain offset curve would
    intersect itself, come out as the boundary of that union.  Returns the new ring,
    counter-clockwise, without the closing point.

    Raises
    ------
    TriangulationError
        when the border overlaps itself, or (inner) the offset closes or splits the
        polygon: the distance is larger than half its width somewhere.
    """
    import shapely

    if not np.all(radius > 0):
        raise TriangulationError("the offset distance must be positive at every border vertex")
    base = shapely.Polygon(P)
    if not base.is_valid:
        raise TriangulationError("the border overlaps itself in parameter space")
    disks = shapely.buffer(shapely.points(P), radius, quad_segs=8)
    hulls = shapely.union_all(shapely.convex_hull(shapely.union(disks, np.roll(disks, -1))))
    if side == "outer":
        region = shapely.union(base, hulls)
        if region.geom_type == "MultiPolygon":  # cannot happen for a connected union
            region = max(region.geoms, key=lambda g: g.area)
        ring = shapely.Polygon(region.exterior)  # drop enclosed gaps
    else:
        region = shapely.difference(base, hulls)
        if region.is_empty:
            raise TriangulationError("the extension closes the border entirely: the distance is larger "
                                     "than half its width (fill it as a hole instead)")
        if region.geom_type != "Polygon":
            raise TriangulationError(f"the extension splits the border into {len(region.geoms)} loops: the "
                                     "distance is larger than half its width somewhere")
        ring = shapely.Polygon(region.exterior)
    X = np.asarray(ring.exterior.coords, dtype=np.float64)[:-1]
    if polygon_signed_area(X) < 0:
        X = X[::-1]
    return X


def offset_outline(P: np.ndarray, radius: np.ndarray, spacing: float, *, side: str = "outer",
                   smooth_iterations: int = 10, margin: float = 0.0) -> tuple[np.ndarray, dict]:
    """The new border of an ``offset`` extension: :func:`variable_offset`, resampled at
    ``spacing`` and smoothed; the smoothing is dropped when the smoothed curve is not
    simple or comes closer than ``margin`` to ``P`` (uv units)."""
    import shapely

    raw = resample_closed(variable_offset(P, radius, side), spacing)
    info = {"smoothed": False}
    base = shapely.Polygon(P)

    def clear(poly) -> bool:
        if not poly.is_valid:
            return False
        if side == "outer":
            return poly.contains(base.buffer(margin) if margin > 0 else base)
        inner = base.buffer(-margin) if margin > 0 else base
        return (not inner.is_empty) and inner.contains(poly)
    if smooth_iterations > 0:
        sm = taubin_closed(raw, smooth_iterations)
        if clear(shapely.Polygon(sm)):
            raw = resample_closed(sm, spacing)
            info["smoothed"] = True
    if polygon_signed_area(raw) < 0:
        raw = raw[::-1]
    d = distance_to_polygon(raw, P)
    info["clearance_min_uv"] = float(d.min())
    if not d.min() > margin * 0.5:
        raise TriangulationError(f"the new border comes within {d.min():.3g} (uv) of the old one, "
                                 f"below the margin {margin:.3g}: the extension distance is too small "
                                 "for the border's edge length")
    return raw, info


def polygon_outline(Q: np.ndarray, spacing: float) -> np.ndarray:
    """A user polygon as a new border: its vertices kept, every edge subdivided into
    pieces of at most ``spacing``; counter-clockwise."""
    Q = np.asarray(Q, dtype=np.float64)
    if Q.ndim != 2 or Q.shape[1] != 2 or Q.shape[0] < 3 or not np.all(np.isfinite(Q)):
        raise ConfigError(f"the border polygon must be 3 or more finite (u, v) points, got shape {Q.shape}")
    if np.allclose(Q[0], Q[-1]):
        Q = Q[:-1]
    if polygon_self_intersections(Q):
        raise ConfigError("the border polygon intersects itself")
    if polygon_signed_area(Q) < 0:
        Q = Q[::-1]
    E = np.roll(Q, -1, axis=0) - Q
    k = np.maximum(np.ceil(np.linalg.norm(E, axis=1) / spacing).astype(np.int64), 1)
    t = np.concatenate([np.arange(c) / c for c in k])  # one short range per polygon edge
    e = np.repeat(np.arange(Q.shape[0]), k)
    return Q[e] + t[:, None] * E[e]


def vertex_jacobians(V: np.ndarray, UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted mean Jacobian ``(n, 3, 2)`` of the map ``uv -> x`` around every vertex."""
    J = jacobians(V, UV, F)
    a = np.abs(signed_areas(UV, F))
    n = V.shape[0]
    out = np.zeros((n, 3, 2))
    w = np.bincount(F.reshape(-1), weights=np.repeat(a, 3), minlength=n)
    Jw = (J * a[:, None, None]).reshape(-1, 6)
    for c in range(6):  # six Jacobian entries
        out.reshape(n, 6)[:, c] = np.bincount(F.reshape(-1), weights=np.repeat(Jw[:, c], 3), minlength=n)
    return out / np.maximum(w, 1e-300)[:, None, None]


def first_order_extrapolation(Q: np.ndarray, UVb: np.ndarray, Xb: np.ndarray, Jb: np.ndarray,
                              k: int = 8) -> np.ndarray:
    """Positions ``(q, 3)`` at the uv points ``Q``: the Shepard (inverse squared
    distance) blend of the first-order predictions ``X_b + J_b (q - u_b)`` of the ``k``
    nearest border vertices ``b`` in parameter space."""
    from scipy.spatial import cKDTree

    if Q.shape[0] == 0:
        return np.zeros((0, 3))
    k = min(int(k), UVb.shape[0])
    d, idx = cKDTree(UVb).query(Q, k=k)
    d, idx = d.reshape(Q.shape[0], k), idx.reshape(Q.shape[0], k)
    w = 1.0 / np.maximum(d, 1e-300) ** 2
    w /= w.sum(axis=1, keepdims=True)
    du = Q[:, None, :] - UVb[idx]                       # (q, k, 2)
    pred = Xb[idx] + np.einsum("qkcd,qkd->qkc", Jb[idx], du)
    return np.einsum("qk,qkc->qc", w, pred)


def poisson_extrapolation(UVb: np.ndarray, Fb: np.ndarray, X: np.ndarray, J: np.ndarray,
                          fixed: np.ndarray, backend: str = "cholespy") -> np.ndarray:
    """Positions of the free vertices of a band whose gradient follows an extended
    Jacobian field (gradient-domain extrapolation), ``(n, 3)``.

    ``J``: the ``(n, d, 2)`` Jacobians of the map ``uv -> x`` (``d`` = 3 for positions), known
    on the ``fixed`` vertices; they are extended harmonically in parameter space over
    the free ones (the outer boundary free: a natural boundary), averaged per face into
    ``J*_T``, and the positions minimize ``Σ_T A_T ||∇X|_T - J*_T||²`` with the fixed
    vertices at ``X``: one cotangent-Laplacian system, three right-hand sides.  With a
    constant ``J`` this is the affine continuation; around a curved border the field
    turns with the border, so the band continues the surface's first-order shape
    without the seams of a blend of pointwise predictions.
    """
    import scipy.sparse as sp
    from .energy import face_gradients
    from .linalg import factorize

    n = UVb.shape[0]
    fixed = np.asarray(fixed, dtype=bool)
    free = ~fixed
    d = J.shape[1]
    Jv = harmonic_interpolation(UVb, Fb, J.reshape(n, 2 * d), free).reshape(n, d, 2)
    Jt = Jv[Fb].mean(axis=1)                      # (m, d, 2)
    G, area = face_gradients(UVb, Fb)             # (m, 3, 2), signed areas > 0
    a = np.abs(area)
    m = Fb.shape[0]
    rows = np.repeat(np.arange(m), 3)
    Du = sp.csr_matrix((G[:, :, 0].reshape(-1), (rows, Fb.reshape(-1))), shape=(m, n))
    Dv = sp.csr_matrix((G[:, :, 1].reshape(-1), (rows, Fb.reshape(-1))), shape=(m, n))
    Aw = sp.diags(a)
    K = (Du.T @ Aw @ Du + Dv.T @ Aw @ Dv).tocsr()
    rhs = Du.T @ (a[:, None] * Jt[:, :, 0]) + Dv.T @ (a[:, None] * Jt[:, :, 1])  # (n, d)
    out = np.array(X, dtype=np.float64, copy=True)
    fi, xi = np.nonzero(free)[0], np.nonzero(fixed)[0]
    if fi.size == 0:
        return out
    b = rhs[fi] - K[fi][:, xi] @ out[xi]
    out[fi] = factorize(K[fi][:, fi].tocsc(), backend=backend)(b)
    return out


# ----------------------------------------------------------------------------- operator
def extend_border(V: np.ndarray, F: np.ndarray, loop: np.ndarray, *, UV: np.ndarray | None = None,
                  distance: float | None = None, polygon_uv: np.ndarray | None = None,
                  attributes: np.ndarray | None = None, linear_attributes: np.ndarray | None = None,
                  uv_kind: str = "given", options: ExtendOptions = ExtendOptions()) -> BorderExtension:
    """Extend one border of a chart (``distance``) or move it to a polygon (``polygon_uv``).

    Parameters
    ----------
    V : (n, 3) float array, chart vertices; F : (m, 3) int array, chart faces (a
        topological disc, possibly with holes, every vertex used).
    loop : (L,) int, the border: a boundary loop of ``(V, F)`` with the faces on its left.
    UV : optional (n, 2) parameterization; :func:`chart_parameterization` when omitted.
        A polygon is given in this parameterization (the pipeline exports it).
    distance : the 3D width of the extension, model units (``offset`` mode).
    polygon_uv : (p, 2) the new border in parameter space (``polygon`` mode).  When the
        border is the chart's outer boundary in parameter space the surface is the
        polygon's inside; when it is an inner one (the rim of a hole of the chart) the
        surface is its outside.
    attributes : optional (n, d) per-vertex values (colours) to extend harmonically
        (the new border free: they level off away from the old border).
    linear_attributes : optional (n, d) per-vertex values to continue to first order
        (texture coordinates): their gradient in parameter space is extended and
        integrated as the positions are (:func:`poisson_extrapolation`), so an affine
        function continues as itself.
    uv_kind : how a given ``UV`` was made, for the report.
    options : the band's settings and its optimizer's; ``options.warm_start_sqp_iterations``
        applies to the first minimization (from the initial guess, an extrapolation far
        from the minimum), not to the one after step 6, which starts next to it.

    Returns
    -------
    BorderExtension.  Old vertices are never moved.

    Raises
    ------
    TriangulationError, ParameterizationError, OptimizationError, ConfigError.
    """
    V, F = checked_mesh(V, F, "extend_border", values={"UV": (UV, 2)})
    n = V.shape[0]
    loop = checked_loop(loop, n, "extend_border", "the border")
    if (distance is None) == (polygon_uv is None):
        raise ConfigError("give exactly one of distance (offset) and polygon_uv (polygon)")
    UV, kind, side = chart_parameterization(V, F, loop, UV, rings=options.local_rings, side=options.side)
    if kind == "given":
        kind = uv_kind
    P = UV[loop]
    h = options.spacing_scale * float(np.median(np.linalg.norm(P - np.roll(P, -1, axis=0), axis=1)))
    if not h > 0:
        raise TriangulationError("the border has zero length in parameter space")
    margin = options.margin_rel_spacing * h
    A = np.abs(signed_areas(UV, F))
    near = ring_faces(F, n, loop, options.local_rings)
    target = options.area_scale * float(np.mean(A[near]))
    info: dict = {"spacing_uv": h, "side": side}
    removed = np.zeros(F.shape[0], dtype=bool)
    Jv_all = vertex_jacobians(V, UV, F)
    radius = None
    if distance is not None:
        if not (distance > 0 and np.isfinite(distance)):
            raise ConfigError(f"the extension distance must be positive, got {distance!r}")
        s = border_scale(V, UV, F, loop, options.scale_smoothing)
        radius = distance / s
        calib = []
        for it in range(options.calibration_iterations + 1):  # a few rounds: widths measured on the guess
            outline, oi = offset_outline(P, radius, h, side=side, smooth_iterations=options.smooth_iterations,
                                         margin=margin)
            band = triangulate_band(P, outline, target, new_inside=side == "inner",
                                    min_angle_deg=options.min_angle_deg,
                                    max_new_vertices=options.max_new_vertices)
            X0 = _initial_guess(V, UV, loop, band, np.zeros(band.points.shape[0], dtype=bool),
                                np.zeros((band.points.shape[0], 3)), Jv_all, options)
            width = _border_widths(X0[:outline.shape[0]], outline, V[loop], P)
            ratio = distance / np.maximum(width, 1e-300)
            calib.append({"median_width_ratio": float(np.median(width) / distance)})
            if it == options.calibration_iterations or np.all(np.abs(ratio - 1.0) < 0.02):
                break
            radius = radius * np.clip(_smooth_loop(ratio, options.scale_smoothing), 0.5, 2.0)
        info.update(oi)
        info["calibration"] = calib
        inner = loop
        on_old = np.zeros(band.points.shape[0], dtype=bool)
    else:
        outline = polygon_outline(polygon_uv, h)
        inner, removed = _crop(UV, F, loop, outline, margin, side)
        band = triangulate_band(UV[inner], outline, target, new_inside=side == "inner",
                                min_angle_deg=options.min_angle_deg,
                                max_new_vertices=options.max_new_vertices)
        # new points inside the old surface's parameter domain lie on it (a crop) and stay fixed
        # (in any chart face, cropped ones included: the crop follows the old surface); so do
        # the new border's points within the margin outside the old border, on the continuation
        # of the nearest face (left free where a polygon runs along the old border, they end in
        # slivers)
        on_old = _inside_domain(band.points, UV, F)
        m = band.n_outline
        on_old[:m] |= distance_to_polygon(band.points[:m], P) < margin
        X0 = np.zeros((band.points.shape[0], 3))
        if on_old.any():
            X0[on_old] = interpolate_points(band.points[on_old], UV, V, F)
        X0 = _initial_guess(V, UV, inner, band, on_old, X0, vertex_jacobians(V, UV, F[~removed]), options)
    Fk = F[~removed]
    free = ~on_old
    # the local system: the kept faces along the band's old boundary (fixed) + the band
    ring = ring_faces(Fk, n, inner, 1)
    oldF = Fk[ring]
    vids = np.unique(np.concatenate([oldF.reshape(-1), inner]))
    nl = vids.size
    lmap = np.full(n, -1, dtype=np.int64)
    lmap[vids] = np.arange(nl)
    min_kw = minimize_kwargs(options)

    def system(bd, Xn, free_n):
        k = bd.points.shape[0]
        ids = np.concatenate([lmap[inner], nl + np.arange(k)])
        Fl = np.vstack([lmap[oldF], ids[bd.faces]])
        return (np.vstack([V[vids], Xn]), np.vstack([UV[vids], bd.points]), Fl,
                np.r_[np.zeros(nl, dtype=bool), free_n])

    res = None
    X = X0.copy()
    if free.any():
        res = minimize_mes(*system(band, X0, free), **min_kw)
        X = res.X[nl:]
    skinny = None
    if options.skinny_max_rounds > 0 and free.all() and X.size:
        # paper step 6 on the band: refine where the new triangles came out large in 3D
        a3 = face_areas(V, F[near])
        ratio_target = float(np.mean(a3 / np.maximum(A[near], 1e-300)))
        quick = dict(min_kw, method="sqp", convergence=Convergence(
            rel_decrease=options.convergence.rel_decrease, rel_gradient=options.convergence.rel_gradient,
            max_iterations=options.skinny_round_iterations))
        reopt = mes_reoptimizer(UV[vids], V[vids], lmap[oldF], lmap[inner], **quick)
        m = band.n_outline
        sk = remove_skinny_triangles(UV[inner], band.points, band.faces, X, V[inner], ratio_target,
                                     reference_area=target, reoptimize=reopt,
                                     max_rounds=options.skinny_max_rounds,
                                     max_new_vertices=options.max_new_vertices,
                                     min_angle_deg=options.min_angle_deg, band=(m, side == "inner"))
        skinny = {"rounds": sk.rounds, "inserted": sk.total_inserted, "score_initial": sk.score_initial,
                  "score_final": sk.score_final, "target": sk.target, "stop_reason": sk.stop_reason}
        if sk.total_inserted:
            band = BandTriangulation(points=sk.points_uv, faces=sk.faces, n_outline=m)
            free = np.ones(band.points.shape[0], dtype=bool)
            on_old = ~free
            X0 = _initial_guess(V, UV, inner, band, on_old, np.zeros((free.size, 3)), Jv_all, options)
            # from step 6's points, next to the minimum: no SQP warm start (measured on
            # face000's long border, one started there went 5 -> 19 iterations, 10 -> 97 s)
            r1 = minimize_mes(*system(band, sk.X_points, free), **dict(min_kw, warm_start_sqp_iterations=0))
            X = r1.X[nl:]
            skinny["final"] = r1.summary()
    info["skinny_removal"] = skinny
    k = band.points.shape[0]
    newF = np.concatenate([inner, n + np.arange(k)])[band.faces]
    local = np.full(n + k, -1, dtype=np.int64)
    local[vids] = np.arange(nl)
    local[n:] = nl + np.arange(k)
    ang = triangle_min_angles(np.vstack([V[vids], X]), local[newF])
    if ang.size and not np.min(ang) >= options.min_new_angle_deg:
        raise TriangulationError(f"the extended surface has degenerate triangles (min angle "
                                 f"{np.min(ang):.2g}° < min_new_angle_deg={options.min_new_angle_deg})")
    att = None
    if attributes is not None:
        att = _extend_attributes(np.asarray(attributes, float), UV, F, inner, band, on_old)
    lin = None
    if linear_attributes is not None:
        lin = _extend_linear(np.asarray(linear_attributes, float), UV, F, inner, band, on_old, removed, options)
    info.update({"new_vertices": int(k), "free_vertices": int(free.sum()),
                 "on_old_surface": int(on_old.sum()), "removed_faces": int(removed.sum()),
                 "min_new_angle_deg": float(np.min(ang)) if ang.size else None})
    return BorderExtension(points=X, uv=band.points, faces=newF, removed_faces=removed, attributes=att,
                           linear_attributes=lin,
                           optimizer=res, free=free, initial_points=X0, outline_uv=outline,
                           inner_loop=inner, chart_uv=UV, target_area=target, parameterization=kind,
                           band_width_uv=radius, info=info)


def _smooth_loop(x: np.ndarray, passes: int) -> np.ndarray:
    for _ in range(max(int(passes), 0)):  # a few passes along the loop
        x = 0.5 * x + 0.25 * (np.roll(x, 1) + np.roll(x, -1))
    return x


def _border_widths(X_outline: np.ndarray, outline_uv: np.ndarray, X_border: np.ndarray,
                   P: np.ndarray) -> np.ndarray:
    """The 3D width reached at every border vertex ``(L,)``: the mean 3D distance from the
    old border of the new-border points nearest to it in parameter space (vertices
    that are nobody's nearest take their loop neighbours' value)."""
    from scipy.spatial import cKDTree

    d = distance_to_polygon(X_outline, X_border)
    _, owner = cKDTree(P).query(outline_uv)
    L = P.shape[0]
    tot = np.bincount(owner, weights=d, minlength=L)
    cnt = np.bincount(owner, minlength=L).astype(np.float64)
    has = cnt > 0
    w = np.where(has, tot / np.maximum(cnt, 1), 0.0)
    if not has.all():  # periodic interpolation along the loop from the vertices that have one
        idx = np.nonzero(has)[0]
        w = np.interp(np.arange(L), np.r_[idx - L, idx, idx + L], np.r_[w[idx], w[idx], w[idx]])
    return w


def _initial_guess(V, UV, inner, band, on_old, X0, Jv, options) -> np.ndarray:
    """Positions of the band's new points before the minimization: ``X0`` where
    ``on_old``, the first-order extrapolation of the old surface elsewhere."""
    free = ~on_old
    X0 = X0.copy()
    if not free.any():
        return X0
    if options.initial_guess == "poisson":
        L = inner.size
        k = band.points.shape[0]
        Xb = np.vstack([V[inner], X0])
        Jb = np.zeros((L + k, 3, 2))
        Jb[:L] = Jv[inner]
        fixed_b = np.r_[np.ones(L, dtype=bool), on_old]
        Xb = poisson_extrapolation(np.vstack([UV[inner], band.points]), band.faces, Xb, Jb, fixed_b,
                                   backend=options.backend)
        X0[free] = Xb[L:][free]
    else:
        X0[free] = first_order_extrapolation(band.points[free], UV[inner], V[inner], Jv[inner],
                                             options.extrapolation_neighbours)
    return X0


def border_turning(V: np.ndarray, F: np.ndarray, loop: np.ndarray) -> float:
    """Total geodesic turning of a border, in turns: ``Σ_v (π - θ_v) / 2π`` over its
    vertices, ``θ_v`` the sum of the corner angles of the faces at ``v``.  About +1 for the
    outer edge of a disc-like scan (the surface ends: it continues outward), about -1
    for the rim of a hole in a surface (it continues into the hole), about 0 for the
    open end of a tube (Gauss-Bonnet, for nearly flat surroundings)."""
    q = V[F]
    ang = np.zeros(F.shape)
    for c in range(3):  # the three corners of every face
        a = q[:, (c + 1) % 3] - q[:, c]
        b = q[:, (c + 2) % 3] - q[:, c]
        ang[:, c] = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
    S = np.bincount(F.reshape(-1), weights=ang.reshape(-1), minlength=V.shape[0])
    return float(np.sum(np.pi - S[loop]) / (2.0 * np.pi))


def capped_lscm(V: np.ndarray, F: np.ndarray, loop: np.ndarray, *, cap_border: bool = False) -> np.ndarray:
    """LSCM of a chart with boundary loops capped by fans (a new vertex at the loop's
    centroid); the caps are dropped afterwards.  Returns ``(n, 2)``, not checked.

    ``cap_border=False`` caps every loop but the border: the chart becomes a disc whose
    only boundary is the border, which LSCM maps to the outer boundary (LSCM with
    natural boundaries can otherwise squash one loop of an annulus into a slit).  Two
    far-apart border vertices are pinned.  A cap over a large, non-planar loop can fold
    a few faces next to it, far from the border; :func:`chart_parameterization` checks
    the faces along the border.

    ``cap_border=True`` caps the border only: for the rim of a hole, the cap stands for
    the surface that continues into the hole, so the border's shape in parameter space
    is the hole's (a thin ring around a hole alone maps, with natural boundaries, to a
    squashed ring).
    """
    from .parameterize import farthest_boundary_pair

    n = V.shape[0]
    key = set(np.asarray(loop).tolist())
    caps, centres = [], []
    others = []
    for L in boundary_loops(F, n):  # one iteration per loop (a few)
        is_border = set(L.vertices.tolist()) == key
        if is_border != cap_border:
            others.append(L.vertices)
            continue
        v = L.vertices
        caps.append(np.stack([np.roll(v, -1), v, np.full(v.size, n + len(centres))], 1))
        centres.append(V[v].mean(axis=0))
    if cap_border and not others:  # capping the chart's only loop would close it
        raise ParameterizationError("the loop is the chart's only boundary: capped, the chart is closed "
                                    "and has no LSCM")
    Vc = np.vstack([V] + ([np.asarray(centres)] if centres else []))
    Fc = np.vstack([F] + caps) if caps else F
    pin_loop = np.asarray(loop) if not cap_border else max(others, key=len)
    UV = lscm(Vc, Fc, pinned=farthest_boundary_pair(V, pin_loop), checked_faces=0)
    return UV[:n]


def _check_chart_uv(V, F, loop, UV, rings) -> str:
    """Validate a chart parameterization for extending ``loop``; returns the border's
    side (``"outer"`` or ``"inner"``) or raises."""
    if np.sum(signed_areas(UV, F)) < 0:
        raise ParameterizationError("the parameterization is clockwise")
    near = ring_faces(F, V.shape[0], loop, rings)
    check_parameterization(UV, F[near], what=f"the parameterization within {rings} rings of the border")
    P = UV[loop]
    per = float(np.sum(np.linalg.norm(P - np.roll(P, -1, axis=0), axis=1)))
    a = polygon_signed_area(P)
    if abs(a) < 1e-3 * per**2 / (4 * np.pi):
        raise TriangulationError("the border is collapsed in parameter space (its area is "
                                 f"{abs(a) / max(per**2 / (4 * np.pi), 1e-300):.2g} of a circle of the same length)")
    nx = polygon_self_intersections(P)
    if nx:
        raise TriangulationError(f"the border intersects itself in parameter space ({nx} crossings)")
    side = "outer" if a > 0 else "inner"
    # the band lies beyond the border: no other chart vertex may be there
    other = np.setdiff1d(np.unique(F), loop)
    ins = points_in_polygon(UV[other], P)
    bad = ~ins if side == "outer" else ins
    if bad.any():
        raise TriangulationError(f"{int(bad.sum())} chart vertices lie beyond the border in parameter "
                                 "space (the chart would overlap the extension)")
    return side


def chart_parameterization(V: np.ndarray, F: np.ndarray, loop: np.ndarray,
                           UV: np.ndarray | None = None, rings: int = 3,
                           side: str = "auto") -> tuple[np.ndarray, str, str]:
    """The parameterization in which a border is extended, and the border's side.

    The side says where the surface continues: ``"outer"``, the border is the outer
    boundary of its chart in parameter space (the edge of a scan, the open end of a
    tube: the band goes outward); ``"inner"``, an inner one (the rim of a hole in the
    surface: the band goes into it).  ``side="auto"`` takes inner when the border's
    geodesic turning (:func:`border_turning`) is below -1/2 turn, outer above +1/2, and
    tries outer then inner in between (the open end of a tube).  Candidates, in
    turn, until one is valid (flip-free along the border, the border simple and not
    collapsed, no chart vertex beyond it, the border on the wanted side): for an outer
    border plain LSCM (natural boundaries, the pipeline's pinning), LSCM with two
    far-apart border vertices pinned, and LSCM with the other loops capped
    (:func:`capped_lscm`); for an inner one LSCM with the border capped, then plain
    LSCM.  All are conformal to the surface, so the band's layout in parameter space
    follows the shape its continuation must take.  A given ``UV`` is checked the same
    way.  Returns ``(UV, kind, side)``.
    """
    from .parameterize import farthest_boundary_pair

    loop = np.asarray(loop, dtype=np.int64)
    if side not in ("auto", "outer", "inner"):
        raise ConfigError(f"border side must be auto, outer or inner, got {side!r}")
    sides = [side]
    if side == "auto":
        turn = border_turning(V, F, loop)
        # a hole rim continues inward, a scan's edge outward; a tube's end (turning near 0)
        # either way: outward first (a tube maps to an annulus of either orientation)
        sides = ["inner"] if turn < -0.5 else ["outer"] if turn > 0.5 else ["outer", "inner"]
    if UV is not None:
        UV = np.asarray(UV, dtype=np.float64)
        got = _check_chart_uv(V, F, loop, UV, rings)
        if got not in sides:
            raise TriangulationError(f"the given parameterization has the border as its {got} boundary, "
                                     f"the surface continues on the {sides[0]} side")
        return UV, "given", got
    makers = {
        "lscm": lambda: lscm(V, F, checked_faces=0),
        "lscm_border_pinned": lambda: lscm(V, F, pinned=farthest_boundary_pair(V, loop), checked_faces=0),
        "lscm_capped": lambda: capped_lscm(V, F, loop),
        "lscm_hole_capped": lambda: capped_lscm(V, F, loop, cap_border=True),
    }
    order = {"outer": ("lscm", "lscm_border_pinned", "lscm_capped"), "inner": ("lscm_hole_capped", "lscm")}
    errors = []
    for want in sides:
        for kind in order[want]:  # in turn, until one is usable
            try:
                UV = makers[kind]()
                got = _check_chart_uv(V, F, loop, UV, rings)
                if got != want:
                    raise TriangulationError(f"the border came out as the {got} boundary")
                return UV, kind, want
            except (ParameterizationError, TriangulationError) as exc:
                errors.append(f"{kind} ({want}): {exc.message}")
    raise TriangulationError(f"no usable parameterization of the border's chart ({' or '.join(sides)} side; "
                             + "; ".join(errors) + ")")


@dataclass
class TrimmedChart:
    """A border's chart with a few faces bitten out where its parameterization failed
    (:func:`trimmed_chart_parameterization`).  ``kept``: ``(m,)`` bool over the original
    chart's faces; ``vertices``: the original chart vertex of each vertex of the trimmed
    chart ``(V, F)``; ``loop``: the border after the bites, in the trimmed chart's ids;
    ``UV``, ``kind``, ``side``: its parameterization, as :func:`chart_parameterization`
    returns them; ``rings``: the rounds of bites, the last one's radius (a count of face
    rings); ``seeds``: the defect vertices the bites are centred on (original chart ids)."""

    kept: np.ndarray
    vertices: np.ndarray
    V: np.ndarray
    F: np.ndarray
    loop: np.ndarray
    UV: np.ndarray
    kind: str
    side: str
    rings: int
    seeds: np.ndarray

    @property
    def trimmed_faces(self) -> int:
        return int((~self.kept).sum())


def border_defects(V: np.ndarray, F: np.ndarray, loop: np.ndarray, UV: np.ndarray, rings: int) -> np.ndarray:
    """The chart vertices where ``UV`` fails :func:`chart_parameterization`'s local tests
    along a border: the corners of the flipped or collapsed faces within ``rings`` face
    rings of it, and the ends of the border edges that cross another border edge in
    parameter space (a spike of a ragged scan border, folded over by LSCM's natural
    boundary).  Sorted unique ids; empty when the failure is not local (the border on
    the wrong side, a collapsed or clockwise map)."""
    n = V.shape[0]
    loop = np.asarray(loop, dtype=np.int64)
    near = ring_faces(F, n, loop, rings)
    A = signed_areas(UV, F)
    scale = float(np.max(np.abs(A))) if A.size else 0.0
    if not (np.all(np.isfinite(UV)) and scale > 0):
        return np.zeros(0, dtype=np.int64)
    bad = near & (A <= 1e-14 * scale)
    crossing = np.nonzero(polygon_crossing_edges(UV[loop]))[0]
    return np.unique(np.concatenate([F[bad].reshape(-1), loop[crossing], loop[(crossing + 1) % loop.size]]))


def bite_border(F: np.ndarray, n: int, loop: np.ndarray, seeds: np.ndarray, rings: int,
                ids: np.ndarray | None = None, kept: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Remove the faces within ``rings`` face rings (a count) of the ``seeds``, and every
    piece of the chart the bites cut off from its largest edge-connected part; ``kept``
    (optional, ``(m,)`` bool): the faces left by earlier bites, which these add to (their
    rings grow through those faces only).  Returns ``(kept, new_loop)``: the ``(m,)``
    face mask and the border that replaces ``loop``.
    Raises :class:`TriangulationError` when a bite reaches another boundary of the chart,
    leaves a pinched vertex on the border (also through ``ids``, the mesh vertex of each
    chart vertex: two chart vertices of one mesh vertex) or splits the border into
    several loops."""
    loop = np.asarray(loop, dtype=np.int64)
    kept = np.ones(F.shape[0], dtype=bool) if kept is None else np.array(kept, dtype=bool)
    idx = np.flatnonzero(kept)
    kept[idx[ring_faces(F[idx], n, seeds, rings)]] = False
    if not kept.any():
        raise TriangulationError("the bites remove the whole chart")
    ncomp, lab = face_components(F[kept], n)
    if ncomp > 1:  # the tips of spikes cut off by the bites go with them
        big = int(np.argmax(np.bincount(lab)))
        kept[np.flatnonzero(kept)[lab != big]] = False
    Fk = F[kept]
    others, intact = _loops_replacing(F, Fk, n, loop)
    if not intact:
        raise TriangulationError("a bite reaches another boundary of the chart")
    if len(others) != 1:
        raise TriangulationError(f"the bites leave {len(others)} border loops instead of one")
    new_loop = others[0].vertices
    if (np.isin(new_loop, pinched_vertices(Fk, n)).any()
            or (ids is not None and _repeated(np.asarray(ids)[new_loop]).any())):
        raise TriangulationError("a bite leaves a pinched vertex on the border")
    return kept, new_loop


def _repeated(a: np.ndarray) -> np.ndarray:
    """Mask of the entries of ``a`` that occur more than once in it."""
    _, inv, cnt = np.unique(a, return_inverse=True, return_counts=True)
    return cnt[inv] > 1


def trimmed_chart_parameterization(V: np.ndarray, F: np.ndarray, loop: np.ndarray, *, rings: int = 3,
                                   side: str = "auto", max_bite_rings: int = 3,
                                   max_trim_fraction: float = 0.02, ids: np.ndarray | None = None) -> TrimmedChart:
    """A usable parameterization of a border's chart after biting out the border's
    defects, when :func:`chart_parameterization` finds none for the whole chart.

    A ragged scan border can have a spike (a finger of long triangles, the border
    turning back on itself) that LSCM's natural boundary folds over in parameter space:
    one face flips, or the border crosses itself, and no band can be laid beyond it.
    The defects (:func:`border_defects` of plain LSCM) are bitten out (1 face ring around
    them, :func:`bite_border`) and the trimmed chart is parameterized again; when that
    fails too, the defects it still has are bitten out, 2 rings around them, and so on up
    to ``max_bite_rings`` rounds, each round adding to the bites before it (so the bites
    grow only where the defects remain).  ``ids`` (optional, the mesh vertex of each chart
    vertex): a mesh vertex the border passes twice (a pinched vertex, split in the chart)
    is a defect too, since a band attached to both of its copies can make non-manifold
    edges.  At most ``max_trim_fraction`` of the chart's faces may go (a fraction).  The
    faces removed are scan faces: the caller drops them from the mesh and the band
    rebuilds the surface there.  Raises :class:`TriangulationError` (the reasons of every
    round) when no bite gives a usable parameterization."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    loop = np.asarray(loop, dtype=np.int64)
    n, m = V.shape[0], F.shape[0]
    try:
        seeds = border_defects(V, F, loop, lscm(V, F, checked_faces=0), rings)
    except ParameterizationError as exc:
        raise TriangulationError(f"no bite: LSCM failed ({exc.message})") from None
    if ids is not None:
        seeds = np.union1d(seeds, loop[_repeated(np.asarray(ids)[loop])])
    if seeds.size == 0:
        raise TriangulationError("no bite: the parameterization has no local defect along the border")
    errors = []
    kept, todo = None, seeds
    for r in range(1, int(max_bite_rings) + 1):  # a few rounds, the bites wider each round
        try:
            kept, new_loop = bite_border(F, n, loop, todo, r, ids, kept)
        except TriangulationError as exc:
            errors.append(f"{r} ring(s): {exc.message}")
            break  # a wider bite reaches further
        if (m - int(kept.sum())) > max_trim_fraction * m:
            errors.append(f"{r} ring(s): the bites would remove {m - int(kept.sum())} of {m} faces "
                          f"(max_trim_fraction={max_trim_fraction})")
            break
        used = np.unique(F[kept])
        local = np.full(n, -1, dtype=np.int64)
        local[used] = np.arange(used.size)
        Vk, Fk, Lk = V[used], local[F[kept]], local[new_loop]
        try:
            UV, kind, got_side = chart_parameterization(Vk, Fk, Lk, rings=rings, side=side)
        except (ParameterizationError, TriangulationError) as exc:
            errors.append(f"{r} ring(s): {exc.message}")
            try:  # the next round bites where the defects are left
                todo = used[border_defects(Vk, Fk, Lk, lscm(Vk, Fk, checked_faces=0), rings)]
            except ParameterizationError:
                todo = np.zeros(0, dtype=np.int64)
            if todo.size == 0:
                errors.append("no local defect left to bite")
                break
            seeds = np.union1d(seeds, todo)
            continue
        return TrimmedChart(kept=kept, vertices=used, V=Vk, F=Fk, loop=Lk, UV=UV, kind=kind, side=got_side,
                            rings=r, seeds=seeds)
    raise TriangulationError(f"no bite at the border's {seeds.size} defect vertices gives a usable "
                             "parameterization (" + "; ".join(errors) + ")")


def _inside_domain(Q: np.ndarray, UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Mask of the points inside one of the faces ``F`` in parameter space.

    A point inside a face lies within the face's largest centroid-to-vertex distance
    of its centroid, so only the points within the largest such radius ``R`` (uv units)
    of some centroid are located; the others (the band's points beyond the old
    border, most of an extension) are outside without the search of every face that
    :func:`~dde.skinny.locate_points` does for a point no nearby face contains.
    """
    from scipy.spatial import cKDTree

    inside = np.zeros(Q.shape[0], dtype=bool)
    if Q.shape[0] and F.shape[0]:
        q = UV[F]
        c = q.mean(axis=1)
        R = float(np.sqrt(np.max(np.sum((q - c[:, None]) ** 2, axis=2)))) * (1.0 + 1e-6)
        d, _ = cKDTree(c).query(Q)
        near = np.nonzero(d <= R)[0]
        if near.size:
            _, lam = locate_points(Q[near], UV, F)
            inside[near] = lam.min(axis=1) > -1e-9
    return inside


def _crop(UV: np.ndarray, F: np.ndarray, loop: np.ndarray, outline: np.ndarray,
          margin: float, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Faces to crop for a polygon border: every face with a vertex on the wrong side of
    the polygon (outside it for an outer border, inside it for an inner one) or within
    ``margin`` of it.  Returns the band's old boundary (the kept region's loop that
    replaces the border) and the removed-face mask."""
    n = UV.shape[0]
    ins = points_in_polygon(UV, outline)
    good = (ins if side == "outer" else ~ins) & (distance_to_polygon(UV, outline) > margin)
    removed = ~good[F].all(axis=1)
    if not removed.any():
        return loop, removed
    Fk = F[~removed]
    if Fk.shape[0] == 0:
        raise TriangulationError("the border polygon crops the whole chart")
    others, intact = _loops_replacing(F, Fk, n, loop)
    if not intact:
        raise TriangulationError("the border polygon reaches the chart's other boundary: "
                                 "widen the chart (extrapolate.chart_rings)")
    if len(others) != 1:
        raise TriangulationError(f"cropping to the polygon leaves {len(others)} border loops "
                                 "instead of one (the polygon cuts the surface apart)")
    return others[0].vertices, removed


def _loops_replacing(F: np.ndarray, Fk: np.ndarray, n: int, loop: np.ndarray) -> tuple[list, bool]:
    """For the faces ``Fk`` kept of a chart ``F`` whose border ``loop`` was cut into (a
    polygon's crop, the bites): the boundary loops of ``Fk`` that are not loops of ``F``
    (what replaces the border; one, when the cut keeps the surface in one piece), and
    whether every other boundary of ``F`` is still there untouched."""
    key = lambda v: tuple(np.sort(v).tolist())  # noqa: E731
    before = {key(L.vertices) for L in boundary_loops(F, n)} - {key(loop)}
    loops = boundary_loops(Fk, n)
    keys = [key(L.vertices) for L in loops]
    kept = [k in before for k in keys]
    intact = sum(kept) == len(before) and before <= set(keys)
    return [L for L, k in zip(loops, kept) if not k], intact


def _extend_linear(att: np.ndarray, UV: np.ndarray, F: np.ndarray, inner: np.ndarray, band,
                   on_old: np.ndarray, removed: np.ndarray, options) -> np.ndarray:
    """First-order continuation of per-vertex values (texture coordinates) over the band:
    interpolated where the new points lie on the old surface, elsewhere the values whose
    gradient follows the old gradient extended harmonically (gradient-domain, as the
    positions' initial guess), which keeps an affine function affine."""
    d = att.shape[1]
    L = inner.size
    k = band.points.shape[0]
    vals = np.zeros((L + k, d))
    vals[:L] = att[inner]
    if on_old.any():
        vals[L:][on_old] = interpolate_points(band.points[on_old], UV, att, F)
    from .energy import face_gradients
    Fk = F[~removed]
    G, area = face_gradients(UV, Fk)
    Jt = np.einsum("fpc,fpe->fce", att[Fk], G)  # (m, d, 2) per-face gradient of the values
    a = np.abs(area)
    n = UV.shape[0]
    w = np.bincount(Fk.reshape(-1), weights=np.repeat(a, 3), minlength=n)
    Jv = np.stack([np.bincount(Fk.reshape(-1), weights=np.repeat(Jt.reshape(-1, 2 * d)[:, c] * a, 3),
                               minlength=n) for c in range(2 * d)], 1).reshape(n, d, 2)
    Jv /= np.maximum(w, 1e-300)[:, None, None]
    Jb = np.zeros((L + k, d, 2))
    Jb[:L] = Jv[inner]
    fixed = np.r_[np.ones(L, dtype=bool), on_old]
    out = poisson_extrapolation(np.vstack([UV[inner], band.points]), band.faces, vals, Jb, fixed,
                                backend=options.backend)
    return out[L:]


def _extend_attributes(att: np.ndarray, UV: np.ndarray, Fk: np.ndarray, inner: np.ndarray,
                       band, on_old: np.ndarray) -> np.ndarray:
    """Attributes of the new vertices: interpolated on the old surface where they lie on
    it, harmonic in parameter space elsewhere (the band's inner boundary and the
    on-surface points fixed; the new border free, i.e. a natural boundary)."""
    L = inner.size
    k = band.points.shape[0]
    vals = np.zeros((L + k, att.shape[1]))
    vals[:L] = att[inner]
    if on_old.any():
        vals[L:][on_old] = interpolate_points(band.points[on_old], UV, att, Fk)
    free = np.r_[np.zeros(L, dtype=bool), ~on_old]
    Pu = np.vstack([UV[inner], band.points])
    return harmonic_interpolation(Pu, band.faces, vals, free)[L:]
