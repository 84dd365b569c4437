"""Hole filling in one chart: DDE steps 1, 3, 4 and 5 (Lévy 2003, §2).

1. the chart is parameterized with LSCM and natural boundaries (or a given UV);
3. each hole's outline is triangulated in parameter space (constrained Delaunay);
4. the triangulation is refined to the average parameter-space area of the
   initial triangles around the hole;
5. the new vertices, started from a thin-plate (biharmonic) interpolation in parameter
   space (``initial_guess``; or harmonic), are moved to minimize the discrete MES
   energy of §2.3.

Arrays in, arrays out: no mesh library, no files.  The caller (``stages/dde.py``)
cuts the chart and merges the result.

What this does not handle: a hole whose outline overlaps the rest of the chart in
parameter space (a global overlap, §2.1) is refused with
:class:`~dde.errors.TriangulationError`, so the caller can retry with another chart.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .errors import DDEError, OptimizationError, ParameterizationError, ResourceError, TopologyError, TriangulationError
from .laplacian import biharmonic_interpolation, harmonic_interpolation
from .fairness import smooth_parameterization
from .geometry import PlacedTriangles, crossing_pairs, face_areas, face_normals
from .metrics import triangle_min_angles
from .skinny import interpolate_points, mes_reoptimizer, remove_skinny_triangles
from .optimize import Convergence, OptimizeResult, OptimizerSettings, minimize_kwargs, minimize_mes
from .parameterize import check_parameterization, lscm, signed_areas
from .topology import checked_loop, checked_mesh, halfedges, interior_edge_stencils, ring_faces, vertex_face_incidence
from .triangulate import (PolygonTriangulation, min_dihedral_triangulation, points_in_polygon, polygon_signed_area,
                          triangulate_polygon)


LAST_RESORTS = ("dihedral_patch", "none")
# obstacles(lo, hi) -> (t, 3, 3): triangles near a fill that it must not cross
Obstacles = Callable[[np.ndarray, np.ndarray], np.ndarray]
INITIAL_GUESSES = ("harmonic", "biharmonic")


@dataclass(frozen=True)
class FillOptions(OptimizerSettings):
    """Parameters of the fill; units are given with each one."""

    area_reference: str = "local"      # "local": faces within local_rings of the hole; "chart": all chart faces
    local_rings: int = 3               # count of face rings around the hole, for area_reference="local"
    area_scale: float = 1.0            # target area = area_scale × the reference mean area (step 4 uses 1)
    min_angle_deg: float = 20.0        # Triangle's quality bound, degrees
    outline_area: str = "empty"        # new triangles on the outline above the target area: "none" (Triangle's), "empty" (refined when Triangle adds no vertex), "all"
    max_new_vertices: int = 200_000    # resource guard per hole, a count of vertices
    max_chord_splits: int = 8          # rounds of splitting chords that duplicate existing edges
    projection_fallback: bool = True   # retry a hole that fails with the chart's LSCM on a planar projection
    min_new_angle_deg: float = 0.5     # guard: a fill whose new 3D triangles have a smaller angle (degrees) fails
    max_dihedral_loop: int = 300       # the min-dihedral first patch (last fallbacks): largest outline (a count of edges)
    accept_forced_folds: bool = True   # accept a folded fill that crosses nothing when the outline forces the fold
    last_resort: str = "dihedral_patch"  # when every DDE attempt fails: "dihedral_patch" (close it: the min-dihedral patch, else a centroid fan) or "none"
    last_resort_min_angle_deg: float = 0.05  # guard of the last resorts: a smaller angle (degrees) refuses the patch or fan
    max_fold_deg: float | None = 120.0  # guard: normals of adjacent faces at a new face further apart (degrees) are a fold
    reject_crossings: bool = True      # guard: a fill whose new triangles cross the surface (the chart, the obstacles, each other) fails its attempt
    skinny_max_rounds: int = 4         # paper step 6: rounds of refinement (a count; 0 disables)
    skinny_score: str = "area"         # "area": A_3D / target area; "ratio": the paper's A_3D / A_uv
    skinny_round_iterations: int = 0   # SQP iterations after each round (a count; 0: the paper's "re-optimize afterwards" only)
    initial_guess: str = "biharmonic"  # start of step 5's minimization: "biharmonic" (thin plate in UV, leaves the rim tangentially) or "harmonic"
    inner_fairness: bool = False       # §2.4: smooth the hole's triangulation in UV, re-minimize (the pipeline's default is on: configs/fill/default.yaml)
    inner_fairness_iterations: int = 50  # damped umbrella iterations (a count)
    method: str = "sqp"                # the dataclass default; the pipeline passes optimize.method
    backend: str = "superlu"           # the dataclass default; the pipeline passes optimize.backend


@dataclass
class HoleFill:
    """The new geometry of one filled hole, in chart-local indices.

    ``faces`` index into ``[chart vertices (0..n-1), new vertices (n..n+k-1)]``,
    counter-clockwise in parameter space, so their orientation agrees with the chart.
    """

    hole: int
    points: np.ndarray       # (k, 3) optimized positions of the new vertices
    uv: np.ndarray           # (k, 2) their parameter-space positions
    faces: np.ndarray        # (t, 3)
    attributes: np.ndarray | None  # (k, d) harmonic interpolation of the chart's attributes (as initial_points)
    optimizer: OptimizeResult   # step 5 on the first triangulation (steps 6 / §2.4 in ``refinements``)
    initial_points: np.ndarray  # (k, 3) the initial guess (FillOptions.initial_guess) of the first triangulation, at the final points
    target_area: float
    # the local system that was optimized: old faces along the hole plus the new faces
    local_vertices: np.ndarray  # (nl,) chart ids of its old vertices; new ones follow
    local_faces: np.ndarray     # (ml, 3) into [old local vertices, new vertices]
    local_uv: np.ndarray        # (nl + k, 2) the parameterization used
    # "lscm", "lscm_local" (flips elsewhere in the chart), "lscm_inverted" (invert_uv), "lscm_capped",
    # "projection", "tutte_lscm" (patch_lscm), "tutte", "slim", "dihedral_lscm" (patch_lscm of rim_patch),
    # "dihedral_patch" (the last resort: no new vertex, not DDE) or "centroid_fan" (after it: one new vertex)
    parameterization: str = "lscm"
    skinny: dict | None = None      # what step 6 did, when it ran
    refinements: list = field(default_factory=list)  # re-minimizations after steps 6 and §2.4
    fallback: str = ""              # set when the configured optimizer failed and SQP filled it
    fold_note: str = ""             # set when folds were accepted because the outline forces them
    fairness_note: str = ""         # set when a guard refused §2.4's smoothed fill and step 6's was kept (why)

    @property
    def energy_final(self) -> float:
        """The MES energy of the final fill (after the last re-minimization)."""
        return self.refinements[-1]["energy_final"] if self.refinements else self.optimizer.energy_final


@dataclass
class HoleFailure:
    hole: int
    reason: str
    resource: bool = False  # a resource guard refused it (max_new_vertices, max_memory_gb): not to be retried


def edge_keys(F: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
    """Sorted unique int64 keys ``min*2^31 + max`` of the undirected edges of ``F``,
    in the numbering ``ids[F]`` when ``ids`` is given."""
    G = F if ids is None else ids[F]
    a = G.reshape(-1)
    b = G[:, [1, 2, 0]].reshape(-1)
    return np.unique(np.minimum(a, b) * (1 << 31) + np.maximum(a, b))


def fill_holes_in_chart(V: np.ndarray, F: np.ndarray, holes: list[np.ndarray], *,
                        UV: np.ndarray | None = None, attributes: np.ndarray | None = None,
                        options: FillOptions = FillOptions(), vertex_ids: np.ndarray | None = None,
                        existing_edges: np.ndarray | None = None,
                        loops: list | None = None, obstacles: Obstacles | None = None) -> tuple[np.ndarray, list]:
    """Fill the given holes of one chart.

    Parameters
    ----------
    V : (n, 3) float array, chart vertices (all used by ``F``).
    F : (m, 3) int array, chart faces, a topological disc with holes.
    holes : list of ``(L,)`` int arrays, each a boundary loop of the chart in the
        orientation of the faces (faces on the left).
    UV : optional ``(n, 2)`` parameterization; LSCM (§2.1) when omitted.
    attributes : optional ``(n, d)`` per-vertex values (colours, ...) to extend
        harmonically over the new vertices.
    vertex_ids, existing_edges : the id of every chart vertex in the caller's mesh, and
        the sorted :func:`edge_keys` of that mesh's edges.  A new edge between two hole
        vertices that already exists there would make a non-manifold edge; such chords
        are split by an interior point and the hole re-triangulated.  Default: the
        chart's own edges.
    loops : the chart's :func:`~dde.topology.boundary_loops` when the caller has them
        (the charts stage does); the LSCM's pins are chosen on the longest.
    obstacles : ``obstacles(lo, hi) -> (t, 3, 3)``, the triangles of the caller's mesh
        outside the chart (and of its fills so far) whose bounding boxes overlap the box
        ``[lo, hi]``, in the coordinates of ``V``.  With ``reject_crossings`` a fill whose
        new triangles cross one of them, a face of the chart, an earlier fill of the
        chart or each other fails its attempt (:func:`surface_crossings`); default: the
        chart and its fills alone.

    Returns
    -------
    UV : (n, 2) the chart's parameterization.
    results : one :class:`HoleFill` or :class:`HoleFailure` per hole, in order.
        A failure carries the reason; other holes are still filled.
    """
    V, F = checked_mesh(V, F, "fill_holes_in_chart", values={"UV": (UV, 2)})
    n = V.shape[0]
    holes = [checked_loop(h, n, "fill_holes_in_chart") for h in holes]
    lscm_error = None
    UV_flipped = None  # a finite LSCM with flips somewhere in the chart
    if UV is None:
        try:
            UV = lscm(V, F, checked_faces=0, loops=loops)
            check_parameterization(UV, F)
        except ParameterizationError as exc:  # every hole then starts from the fallbacks
            lscm_error = exc
            UV_flipped = UV if UV is not None and np.all(np.isfinite(UV)) else None
            UV = None
    A = np.abs(signed_areas(UV, F)) if UV is not None else None
    ids = np.arange(n) if vertex_ids is None else np.asarray(vertex_ids, dtype=np.int64)
    keys = edge_keys(F, ids) if existing_edges is None else np.asarray(existing_edges, dtype=np.int64)
    results: list = []
    placed = PlacedTriangles()  # this chart's fills so far

    def around(lo, hi):  # the caller's obstacles and the earlier fills of the chart
        mine = placed.in_box(lo, hi)
        if obstacles is None:
            around.last_scan = 0
            return mine
        theirs = np.asarray(obstacles(lo, hi), dtype=np.float64).reshape(-1, 3, 3)
        # the scan's triangles first (all of the caller's when it does not say), then fills
        around.last_scan = int(getattr(obstacles, "last_scan", theirs.shape[0]))
        return np.concatenate([theirs, mine])

    for h, loop in enumerate(holes):  # one iteration per hole
        loop = np.asarray(loop, dtype=np.int64)
        try:
            r = _fill_one(V, F, UV, A, h, loop, attributes, options, ids, keys, lscm_error, UV_flipped,
                          obstacles=around)
            results.append(r)
            placed.add(np.vstack([V, r.points])[r.faces])
            keys = merge_edge_keys(keys, new_chord_keys(r.faces, n, ids))  # later holes must not reuse them
        except DDEError as exc:
            results.append(HoleFailure(hole=h, reason=f"{type(exc).__name__}: {exc.message}",
                                       resource=isinstance(exc, ResourceError)))
    return UV, results


def close_without_chart(V: np.ndarray, F: np.ndarray, loop: np.ndarray, why: str, *,
                        attributes: np.ndarray | None = None, options: FillOptions = FillOptions(),
                        vertex_ids: np.ndarray | None = None, existing_edges: np.ndarray | None = None,
                        obstacles: Obstacles | None = None) -> HoleFill | HoleFailure:
    """The last resorts alone, for a hole that no chart holds (``why``): every ring of
    faces around it fails the disc test (a ring that closes a handle, a neighbourhood of
    non-manifold edges in a decimated scan), so there is no parameterization and no DDE
    fill.  The hole is closed by :func:`last_resorts` (the min-dihedral triangulation of
    its outline, else a fan around its centroid), with the guards of the last resorts inside a chart: no
    degenerate triangle, no chord that is an edge already, no crossing of ``F`` or of the
    ``obstacles``.  With ``last_resort="none"`` the hole is left open.

    ``V``, ``F``: the faces around the hole's vertices, as they are (no disc test, no
    pinched vertex split); ``loop``: the hole, a simple loop of local ids in the faces'
    orientation (a loop through a vertex twice is refused).  ``vertex_ids``,
    ``existing_edges``, ``obstacles``: as for :func:`fill_holes_in_chart`.  Returns a
    :class:`HoleFill` (``fallback`` says how it was closed) or a :class:`HoleFailure`.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    loop = np.asarray(loop, dtype=np.int64)
    ids = np.arange(V.shape[0]) if vertex_ids is None else np.asarray(vertex_ids, dtype=np.int64)
    keys = edge_keys(F, ids) if existing_edges is None else np.asarray(existing_edges, dtype=np.int64)
    if options.last_resort == "none":
        return HoleFailure(hole=0, reason=f"{why}; fill.last_resort=none")
    if np.unique(ids[loop]).size != loop.size:
        return HoleFailure(hole=0, reason=f"{why}; the outline passes through a vertex twice, "
                                          "so it is not closed without a chart")
    try:
        return last_resorts(V, F, 0, loop, attributes, options, ids, keys, why, obstacles=obstacles,
                            leads=("no DDE fill", "no DDE fill, and the min-dihedral patch failed"))
    except TriangulationError as exc:
        return HoleFailure(hole=0, reason=exc.message)


def invert_uv(UV: np.ndarray, F: np.ndarray, loop: np.ndarray) -> np.ndarray:
    """Möbius inversion ``z -> 1/(z - c)`` of a chart's parameterization.

    Used when a hole came out as the *outer* boundary of its chart (a ring around
    the open end of a tube maps to an annulus either way round).  ``c`` is the centroid
    of the largest other boundary loop, which then lies outside the chart; the
    inversion is conformal and orientation-preserving, so the hole becomes an inner
    boundary.  The caller checks the result for flipped triangles.
    """
    from .topology import boundary_loops

    others = [L.vertices for L in boundary_loops(F, UV.shape[0])
              if not np.array_equal(np.sort(L.vertices), np.sort(loop))]
    if not others:
        raise TriangulationError("the hole is the only boundary of its chart")
    inner = max(others, key=lambda v: abs(polygon_signed_area(UV[v])))
    c = UV[inner].mean(axis=0)
    z = (UV[:, 0] - c[0]) + 1j * (UV[:, 1] - c[1])
    w = 1.0 / z
    return np.c_[w.real, w.imag]


def merge_edge_keys(keys: np.ndarray, new: np.ndarray) -> np.ndarray:
    """``np.union1d(keys, new)``, in ``O(len(keys))`` instead of a sort of both.

    ``keys`` is the sorted :func:`edge_keys` of a whole mesh (millions of entries) and
    ``new`` the few chords of one fill, so the few missing keys are inserted at their
    ``searchsorted`` positions (one copy) instead of re-sorting everything, which made
    the dde stage quadratic in the mesh size over many holes.  The result is the same
    array as ``np.union1d``; an unsorted ``keys`` takes ``np.union1d`` itself.
    """
    keys = np.asarray(keys)
    new = np.asarray(new)
    if keys.ndim != 1 or new.ndim != 1 or keys.dtype != new.dtype or keys.size == 0 \
            or not bool(np.all(keys[1:] > keys[:-1])):
        return np.union1d(keys, new)
    new = np.unique(new)
    pos = np.searchsorted(keys, new)
    present = keys[np.minimum(pos, keys.size - 1)] == new
    return np.insert(keys, pos[~present], new[~present])



def new_chord_keys(faces: np.ndarray, n: int, ids: np.ndarray) -> np.ndarray:
    """:func:`edge_keys` of the edges of new ``faces`` that join two old vertices
    (ids below ``n``), in the numbering ``ids``."""
    a = faces.reshape(-1)
    b = faces[:, [1, 2, 0]].reshape(-1)
    old = (a < n) & (b < n)
    ga, gb = ids[a[old]], ids[b[old]]
    return np.unique(np.minimum(ga, gb) * (1 << 31) + np.maximum(ga, gb))


def _bad_edges(tri, loop, ids, keys) -> np.ndarray:
    """Edges of a hole's triangulation that would not be manifold once merged.

    In the mesh's numbering (``ids``; pinched-vertex copies share one id) every edge
    of the new faces may have at most two faces in all: a hole edge has one old face,
    an edge already in the mesh (``keys``) has two.  A chord that duplicates an existing
    edge, or two chart copies of one pinched vertex both joined to the same new vertex,
    break that.  Returns ``(c, 2)`` pairs of triangulation vertex indices (hole
    positions first, then the new points).
    """
    T = tri.faces
    big = int(ids.max()) + 1 if ids.size else 0
    gid = np.concatenate([ids[loop], big + np.arange(tri.points.shape[0])])
    a = T.reshape(-1)
    b = T[:, [1, 2, 0]].reshape(-1)
    ga, gb = gid[a], gid[b]
    key = lambda x, y: np.minimum(x, y) * (1 << 31) + np.maximum(x, y)
    k = key(ga, gb)
    hole_edges = np.unique(key(ids[loop], ids[np.roll(loop, -1)]))
    segment = np.isin(k, hole_edges)
    uk, inv, cnt = np.unique(k, return_inverse=True, return_counts=True)
    pos = np.minimum(np.searchsorted(keys, uk), max(keys.size - 1, 0))
    exists = (keys[pos] == uk) if keys.size else np.zeros(uk.size, dtype=bool)
    useg = np.isin(uk, hole_edges)
    existing = np.where(useg, 1, np.where(exists, 2, 0))
    bad = (cnt + existing > 2)[inv] | (ga == gb)
    bad &= ~segment | (cnt[inv] > 1)
    pairs = np.unique(np.sort(np.stack([a[bad], b[bad]], 1), axis=1), axis=0)
    return pairs


def split_at_repeated_vertices(g: np.ndarray) -> list[np.ndarray]:
    """Split a boundary loop that passes through one mesh vertex several times (a
    figure-eight at a pinched vertex) into simple loops.

    ``g`` holds the mesh vertex of each loop position; returns lists of positions,
    each visiting every vertex once.  A loop that never repeats comes back whole.
    """
    out, stack = [], [list(range(g.size))]
    while stack:  # one iteration per sub-loop; only for the rare self-touching holes
        pos = stack.pop()
        seen: dict = {}
        for t, p in enumerate(pos):
            if g[p] in seen:
                i = seen[g[p]]
                stack += [pos[i:t], pos[:i] + pos[t:]]
                break
            seen[g[p]] = t
        else:
            out.append(np.array(pos, dtype=np.int64))
    return out


def _simple_lobes(g: np.ndarray) -> list[np.ndarray]:
    """:func:`split_at_repeated_vertices` of a hole's loop (``g``: the mesh vertex of each
    position), refused with :class:`TriangulationError` when a lobe has fewer than three
    positions: a slit, which no triangle closes."""
    parts = split_at_repeated_vertices(g)
    if any(p.size < 3 for p in parts):
        raise TriangulationError("the hole's loop contains a slit (two boundary edges between the "
                                 "same two vertices)")
    return parts


def _triangulate_hole(P, loop, ids, keys, target, opt: FillOptions, interior=None):
    """Triangulate a hole outline (splitting it first at repeated vertices), splitting
    chords that would duplicate existing edges.  Faces index hole positions, then the
    new points; ``interior`` points (single-part holes only) come first among them."""
    parts = _simple_lobes(ids[loop])
    if len(parts) > 1:
        # every lobe of a loop pinched at a vertex must turn the way the whole outline does
        # (clockwise); Triangle's faces are counter-clockwise, so a lobe turning the other way
        # would be filled inside out, its faces on the side of the old faces along it
        # (measured: an 8-edge hole of pymeshfix's StanfordBunny.ply, a 3-edge lobe)
        turned = [p for p in parts if polygon_signed_area(P[p]) > 0]
        if turned:
            raise TriangulationError(f"the hole's loop passes through a vertex twice and {len(turned)} of its "
                                     f"{len(parts)} lobes turn the other way in parameter space (inside out)")
    extra = [np.zeros((0, 2)) for _ in parts]
    if interior is not None:
        extra[0] = np.asarray(interior, dtype=np.float64)
    for _ in range(opt.max_chord_splits + 1):  # a few rounds, usually one
        pts, faces, base = [], [], loop.size
        for p, ex in zip(parts, extra):  # one iteration per simple sub-loop
            t = triangulate_polygon(P[p], target, min_angle_deg=opt.min_angle_deg,
                                    max_new_vertices=opt.max_new_vertices, interior_points=ex,
                                    outline_area=opt.outline_area)
            idx = np.concatenate([p, base + np.arange(t.points.shape[0])])
            faces.append(idx[t.faces])
            pts.append(t.points)
            base += t.points.shape[0]
        tri = PolygonTriangulation(points=np.vstack(pts), faces=np.vstack(faces))
        bad = _bad_edges(tri, loop, ids, keys)
        if bad.shape[0] == 0:
            return tri
        Q = np.vstack([P, tri.points])
        mids = 0.5 * (Q[bad[:, 0]] + Q[bad[:, 1]])
        off = loop.size
        for s, p in enumerate(parts):  # give each sub-loop its points and the midpoints inside it
            k = pts[s].shape[0]
            inside = points_in_polygon(mids, P[p])
            extra[s] = np.vstack([Q[off:off + k], mids[inside]])
            off += k
    raise TriangulationError("could not avoid new edges that would be non-manifold "
                             "(chords duplicating existing edges)")


def planar_projection(V: np.ndarray, F: np.ndarray, loop: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Parameterization by orthogonal projection onto the least-squares plane of a hole's
    boundary, oriented so that ``faces`` (a mask of the faces around the hole) are
    counter-clockwise.  A fallback for small holes whose chart LSCM cannot be used; it
    is conformal only where the surface is nearly parallel to the plane, so the caller
    checks it for flips on the faces it uses (:func:`check_parameterization`)."""
    P = V[loop]
    c = P.mean(axis=0)
    _, _, Wt = np.linalg.svd(P - c, full_matrices=False)
    UV = (V - c) @ Wt[:2].T
    if np.sum(signed_areas(UV, F[faces])) < 0:
        UV[:, 1] = -UV[:, 1]
    return UV


def tutte_disc_map(V: np.ndarray, F: np.ndarray, hole: np.ndarray | None = None) -> np.ndarray:
    """A flip-free parameterization of a chart by Tutte's embedding of the chart with
    every inner boundary loop capped by a fan.

    The longest boundary loop (3D length) other than ``hole`` goes onto the unit circle
    by arc length; every
    other loop is closed with a fan around a virtual centre vertex, which makes the chart
    a disc; uniform (umbrella) weights then give an embedding without flips (Tutte's
    theorem), so every hole's outline is a simple polygon.  It is not conformal: a
    fallback for holes whose LSCM outline overlaps itself (rings around strongly curved,
    non-planar holes, as in virtual scans).  Returns ``(n, 2)`` for the chart's vertices.
    """
    from .topology import boundary_loops

    n = V.shape[0]
    loops = boundary_loops(F, n)
    if not loops:
        raise ParameterizationError("chart has no boundary")
    hk = None if hole is None else set(np.asarray(hole).tolist())
    lengths = [(-1.0 if hk is not None and set(L.vertices.tolist()) == hk else
                float(np.linalg.norm(V[L.vertices] - V[np.roll(L.vertices, -1)], axis=1).sum())) for L in loops]
    if max(lengths) < 0:
        raise ParameterizationError("the hole is the chart's only boundary")
    outer = loops[int(np.argmax(lengths))].vertices
    caps, nc = [], n
    for L in loops:  # one iteration per inner loop: a fan around a new centre vertex
        if L.vertices is outer:
            continue
        v = L.vertices
        caps.append(np.stack([np.roll(v, -1), v, np.full(v.size, nc)], 1))
        nc += 1
    Fc = np.vstack([F] + caps) if caps else F
    seg = np.linalg.norm(V[outer] - V[np.roll(outer, -1)], axis=1)
    t = 2 * np.pi * np.r_[0.0, np.cumsum(seg)[:-1]] / max(seg.sum(), 1e-300)
    import scipy.sparse as sp
    a = Fc.reshape(-1)
    b = Fc[:, [1, 2, 0]].reshape(-1)
    W = sp.csr_matrix((np.ones(a.size), (a, b)), shape=(nc, nc))
    W = ((W + W.T) > 0).astype(np.float64)
    L = sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W
    fixed = np.zeros(nc, dtype=bool)
    fixed[outer] = True
    free = np.nonzero(~fixed)[0]
    UV = np.zeros((nc, 2))
    UV[outer] = np.c_[np.cos(t), np.sin(t)]
    from .linalg import factorize
    rhs = -(L[free][:, outer] @ UV[outer])
    UV[free] = factorize(L[free][:, free])(rhs)
    UV = UV[:n]
    if np.sum(signed_areas(UV, F)) < 0:
        UV[:, 1] = -UV[:, 1]
    return UV


_RETRY = (TriangulationError, ParameterizationError, OptimizationError)


class Crossings(int):
    """The number of crossing pairs of :func:`surface_crossings`, and ``fills``: how many of
    them are with the triangles of earlier fills among the obstacles (not the scan), for
    the reports: a hole next to an earlier-filled one may be blocked by that fill alone."""

    fills: int = 0

    def __new__(cls, n: int, fills: int = 0):
        out = super().__new__(cls, int(n))
        out.fills = int(fills)
        return out

    def text(self) -> str:
        """``"3 pairs of triangles"``, with ``"all with earlier fills"`` or ``"1 with earlier
        fills"`` when some are."""
        tail = ("" if not self.fills else ", all with earlier fills" if self.fills == int(self)
                else f", {self.fills} with earlier fills")
        return f"{int(self)} pairs of triangles{tail}"


def surface_crossings(V, F, points, new_faces, obstacles: Obstacles | None = None) -> Crossings:
    """Crossing pairs of triangles (:func:`~dde.geometry.crossing_pairs`) of the new faces
    ``new_faces`` (over ``[V; points]``) with the chart's faces ``F``, among themselves,
    and with the triangles ``obstacles(lo, hi)`` returns for their bounding box ``[lo, hi]``
    (see :func:`fill_holes_in_chart`).  An ``obstacles`` whose attribute ``last_scan`` says
    how many of the triangles it last returned are the scan's (the rest: earlier fills, as
    :func:`stages.dde.chart_obstacles` returns them) gets the pairs with those fills
    counted in :attr:`Crossings.fills`."""
    X = np.vstack([V, points])
    new_faces = np.asarray(new_faces, dtype=np.int64).reshape(-1, 3)
    if new_faces.size == 0:
        return Crossings(0)
    Fo = F
    first_fill = None  # the row of [F; obstacles] where the earlier fills' triangles start
    if obstacles is not None:
        q = X[new_faces]
        T = np.asarray(obstacles(q.min(axis=(0, 1)), q.max(axis=(0, 1))), dtype=np.float64).reshape(-1, 3, 3)
        if T.size:  # obstacle triangles as faces over vertices of their own
            Fo = np.vstack([F, X.shape[0] + np.arange(3 * T.shape[0]).reshape(-1, 3)])
            X = np.vstack([X, T.reshape(-1, 3)])
            scan = getattr(obstacles, "last_scan", None)
            if scan is not None:
                first_fill = F.shape[0] + int(scan)
    _, b = crossing_pairs(X, Fo, new_faces)
    fills = 0 if first_fill is None else int(np.sum((b >= first_fill) & (b < Fo.shape[0])))
    return Crossings(b.size, fills)


def _solve_in(V, F, UV, A, h, loop, attributes, opt: FillOptions, ids, keys, *, kind: str,
              region: np.ndarray | None = None, cache: dict | None = None) -> HoleFill:
    """:func:`_fill_in_uv` with the configured optimizer; when its solve fails (a singular
    system, non-finite positions, a folded result: :class:`OptimizationError`), once more
    with SQP's SPD model instead of Newton / BFGS."""
    try:
        return _fill_in_uv(V, F, UV, A, h, loop, attributes, opt, ids, keys, kind=kind, region=region, cache=cache)
    except TopologyError as exc:  # the new faces and the old ones around them are no surface
        raise TriangulationError(f"the fill in this parameterization does not join the surface "
                                 f"consistently: {exc.message}") from None
    except OptimizationError as exc:
        if opt.method == "sqp":
            raise
        import dataclasses
        r = _fill_in_uv(V, F, UV, A, h, loop, attributes, dataclasses.replace(opt, method="sqp"), ids, keys,
                        kind=kind, region=region, cache=cache)
        r.fallback = f"sqp after {opt.method} failed: {exc.message}"
        return r


def _fill_one(V, F, UV, A, h, loop, attributes, opt: FillOptions, ids, keys,
              lscm_error: DDEError | None = None, UV_flipped: np.ndarray | None = None,
              obstacles: Obstacles | None = None) -> HoleFill:
    """Fill one hole with the chart's LSCM; on failure (or when LSCM failed for the
    whole chart) with a planar projection of the hole's ring, then with Tutte's
    embedding of the capped chart, then with that embedding refined by SLIM.  In each
    parameterization a failed solve is retried with SQP (:func:`_solve_in`) before the
    next one is tried; the last failure raises the first one's type with every reason.

    When the chart's LSCM flipped triangles somewhere (``UV_flipped``) and the fallbacks
    are allowed (``projection_fallback``: the caller has already retried the hole in
    smaller, flip-free charts), that LSCM is the first fallback for a hole whose own
    neighbourhood is flip-free: the fill reads the parameterization only on the faces
    within ``local_rings`` of the hole (the §2.3 stencils of the new vertices, the area
    reference, the overlap test), so a fold elsewhere in the chart does not change it
    (``kind="lscm_local"``)."""
    if lscm_error is not None and not opt.projection_fallback:
        raise lscm_error
    # per hole: the fold its outline forces (outline_fold_deg, computed once) and the
    # triangles around the chart that a fill must not cross
    cache: dict = {"obstacles": obstacles}
    if lscm_error is not None and UV_flipped is not None:
        # the first fallback (after the caller's retries in flip-free charts)
        n = V.shape[0]
        near = ring_faces(F, n, loop, max(1, opt.local_rings))
        try:
            check_parameterization(UV_flipped, F[near], what="LSCM around the hole")
            return _solve_in(V, F, UV_flipped, np.abs(signed_areas(UV_flipped, F)), h, loop, attributes, opt,
                             ids, keys, kind="lscm_local", region=near, cache=cache)
        except _RETRY as exc:
            lscm_error = ParameterizationError(f"{lscm_error.message}; around the hole: {exc.message}")
    first = lscm_error
    if first is None:
        try:
            return _solve_in(V, F, UV, A, h, loop, attributes, opt, ids, keys, kind="lscm", cache=cache)
        except _RETRY as exc:
            if not opt.projection_fallback:
                raise
            first = exc
    n = V.shape[0]
    near = ring_faces(F, n, loop, 1)
    try:  # LSCM of the chart with the hole capped by a fan: a flip-free ring keeps its outline simple
        from .extrapolate import capped_lscm
        local = ring_faces(F, n, loop, max(1, opt.local_rings))
        UVc = capped_lscm(V, F, loop, cap_border=True)
        check_parameterization(UVc, F[local], what="capped LSCM around the hole")
        return _solve_in(V, F, UVc, np.abs(signed_areas(UVc, F)), h, loop, attributes, opt, ids, keys,
                         kind="lscm_capped", region=local, cache=cache)
    except _RETRY as exc:  # a fold here too goes on to the next parameterization
        first = type(first)(f"{first.message}; capped: {exc.message}")
    UVp = planar_projection(V, F, loop, near)
    try:
        check_parameterization(UVp, F[near], what="planar projection")
        return _solve_in(V, F, UVp, np.abs(signed_areas(UVp, F)), h, loop, attributes, opt, ids, keys,
                         kind="projection", region=near, cache=cache)
    except _RETRY as exc:
        second = exc
    try:
        UVt = tutte_disc_map(V, F, loop)
        check_parameterization(UVt, F, what="Tutte embedding")
    except _RETRY as exc:
        UVt, third = None, exc
    if UVt is not None:
        patched = None
        # Tutte's map only outlines a first patch; the fill itself runs in a conformal map.
        # The map of the whole chart first, then of the hole's 2 and 1 rings of faces alone
        # (less distortion near the hole from the chart's far side).
        for rings in (None, 2, 1):
            try:
                UVx = UVt if rings is None else _ring_tutte(V, F, loop, rings)
                UVr, ring = patch_lscm(V, F, UVx, loop, ids, keys, opt)
                return _solve_in(V, F, UVr, np.abs(signed_areas(UVr, F)), h, loop, attributes, opt, ids,
                                 keys, kind="tutte_lscm", region=ring, cache=cache)
            except _RETRY as exc:
                patched = patched or exc
        try:
            return _solve_in(V, F, UVt, np.abs(signed_areas(UVt, F)), h, loop, attributes, opt, ids, keys,
                             kind="tutte", cache=cache)
        except _RETRY as exc:
            third = TriangulationError(f"{patched.message}; in the Tutte map itself: {exc.message}")
    try:  # last: Tutte's map refined by SLIM (flip-free, less distorted than Tutte alone)
        from .parameterize import slim_map
        UVs = slim_map(V, F, hole=loop)
        return _solve_in(V, F, UVs, np.abs(signed_areas(UVs, F)), h, loop, attributes, opt, ids, keys,
                         kind="slim", cache=cache)
    except _RETRY as exc:
        fourth = exc
    patch = None
    try:  # the first patch triangulated in 3D (no flattening), then the LSCM of the ring and it
        patch = rim_patch(V, F, loop, ids, keys, opt)
        UVr, ring = patch_lscm(V, F, None, loop, ids, keys, opt, patch=patch)
        return _solve_in(V, F, UVr, np.abs(signed_areas(UVr, F)), h, loop, attributes, opt, ids, keys,
                         kind="dihedral_lscm", region=ring, cache=cache)
    except (*_RETRY, ResourceError) as exc:
        why = (f"{first.message}; with a planar projection: {second.message}; "
               f"with a Tutte embedding: {third.message}; with SLIM: {fourth.message}; "
               f"with a min-dihedral first patch: {exc.message}")
    if opt.last_resort == "dihedral_patch":
        try:
            return last_resorts(V, F, h, loop, attributes, opt, ids, keys, why, patch, obstacles=obstacles)
        except TriangulationError as exc:
            why = exc.message
    raise type(first)(why) from None


def last_resorts(V, F, h, loop, attributes, opt: FillOptions, ids, keys, why: str,
                 patch: np.ndarray | None = None, obstacles: Obstacles | None = None,
                 leads: tuple[str, str] = ("every DDE attempt failed",
                                           "every DDE attempt and the min-dihedral patch failed")) -> HoleFill:
    """The hole closed without DDE (``why``: what failed before): by the min-dihedral
    patch of its outline (:func:`dihedral_patch_fill`), else by a fan around its centroid
    (:func:`centroid_fan_fill`); ``leads``: the opening words of their reports.  Raises
    :class:`TriangulationError` with ``why`` and both refusals when neither closes it."""
    try:
        return dihedral_patch_fill(V, F, h, loop, attributes, opt, ids, keys, why, leads[0], patch,
                                   obstacles=obstacles)
    except (TriangulationError, ResourceError) as exc:
        why += f"; the min-dihedral patch as the fill: {exc.message}"
    try:
        return centroid_fan_fill(V, F, h, loop, attributes, opt, why, leads[1], obstacles=obstacles, ids=ids, keys=keys)
    except TriangulationError as exc:
        raise TriangulationError(f"{why}; a fan around the outline's centroid: {exc.message}") from None


def _closed_without_dde(V, F, h, loop, points, T, attributes, opt: FillOptions, kind: str, stop_reason: str,
                        fallback, obstacles: Obstacles | None = None, ids=None, keys=None) -> HoleFill:
    """A hole closed by the faces ``T`` over ``[loop positions, new points]`` with nothing
    optimized (the last resorts: :func:`dihedral_patch_fill`, :func:`centroid_fan_fill`).
    Refused with :class:`TriangulationError` when a triangle is degenerate
    (``last_resort_min_angle_deg``) or the faces cross the chart's surface or the
    ``obstacles`` (:func:`surface_crossings`, whatever ``reject_crossings`` says).  ``fallback(min_angle)`` gives the
    report's text; the new points get the mean of the outline's attributes, and the
    parameterization reported is the projection onto the outline's best-fit plane.  With
    ``ids`` and ``keys`` (as for :func:`fill_holes_in_chart`) it is also refused when an
    edge would not be manifold once merged (:func:`_bad_edges`: a chord that is an edge
    already, or one edge made twice through the copies of a pinched vertex)."""
    n, k = V.shape[0], points.shape[0]
    if ids is not None and keys is not None:
        bad = _bad_edges(PolygonTriangulation(points=np.zeros((k, 2)), faces=T), loop, ids, keys)
        if bad.shape[0]:
            raise TriangulationError(f"it would make {bad.shape[0]} edges that are not manifold once merged")
    faces = np.concatenate([loop, n + np.arange(k)])[T]
    X = np.vstack([V, points])
    # the last resorts' own angle guard, below min_new_angle_deg: a sliver of a hole (three
    # nearly collinear outline vertices, a crack the scanner missed at a grazing angle)
    # can only be closed by a sliver triangle, while min_new_angle_deg catches optimized
    # fills whose triangles collapsed
    ang = triangle_min_angles(X, faces)
    if not np.min(ang) >= opt.last_resort_min_angle_deg:
        raise TriangulationError(f"it has degenerate triangles (min angle {np.min(ang):.2g}° < "
                                 f"last_resort_min_angle_deg={opt.last_resort_min_angle_deg})")
    crossing = surface_crossings(V, F, points, faces, obstacles)
    if crossing:
        raise TriangulationError(f"it would cross the surface ({crossing.text()})")
    c = V[loop].mean(axis=0)
    frame = np.linalg.svd(V[loop] - c, full_matrices=False)[2][:2]   # the outline's best-fit plane
    res = OptimizeResult(X=points, method="none", iterations=0, energy_initial=float("nan"),
                         energy_final=float("nan"), converged=True, stop_reason=stop_reason)
    att = None if attributes is None else np.repeat(attributes[loop].mean(axis=0, keepdims=True), k, axis=0)
    return HoleFill(hole=h, points=points, uv=(points - c) @ frame.T, faces=faces, attributes=att,
                    optimizer=res, initial_points=points.copy(), target_area=float("nan"),
                    local_vertices=loop.copy(), local_faces=T, local_uv=(np.vstack([V[loop], points]) - c) @ frame.T,
                    parameterization=kind, fallback=fallback(float(np.min(ang))))


def centroid_fan_fill(V, F, h, loop, attributes, opt: FillOptions, why: str, lead: str,
                      obstacles: Obstacles | None = None, ids=None, keys=None) -> HoleFill:
    """The last resort after :func:`dihedral_patch_fill`: the hole closed by a fan of
    triangles around one new vertex at the centroid of its outline, with nothing
    optimized (``parameterization="centroid_fan"``, ``fallback`` says why).  For the
    small holes where every triangulation of the outline reuses an edge of the mesh (a
    4-edge pocket whose two diagonals are edges already, left by the cleanup of
    non-manifold edges) or crosses the surface, and every DDE fill degenerated: every new
    edge then ends at the new vertex, so none duplicates an existing one.  Refused, and
    the hole left open, as :func:`_closed_without_dde` says; ``lead``: the report's opening words.
    A loop through a vertex twice (``ids``) gets one fan per simple lobe
    (:func:`split_at_repeated_vertices`): one fan would join the new vertex to the pinched
    vertex twice, an edge of four faces."""
    k = loop.size
    parts = [np.arange(k)] if ids is None else split_at_repeated_vertices(np.asarray(ids)[loop])
    # each lobe's outline edges reversed, around its own new vertex
    T = np.vstack([np.stack([np.roll(p, -1), p, np.full(p.size, k + i)], axis=1) for i, p in enumerate(parts)])
    points = np.vstack([V[loop[p]].mean(axis=0, keepdims=True) for p in parts])
    return _closed_without_dde(
        V, F, h, loop, points, T, attributes, opt, "centroid_fan", "nothing optimized",
        lambda ang: f"{lead} ({why}); closed by a fan of {k} triangles "
                    f"around {'one new vertex at the outline' if len(parts) == 1 else f'{len(parts)} new vertices at the lobes'}'s "
                    f"centroid, nothing optimized (min angle {ang:.1f}°)",
        obstacles, ids, keys)


def dihedral_patch_fill(V, F, h, loop, attributes, opt: FillOptions, ids, keys, why: str, lead: str,
                        patch: np.ndarray | None = None, obstacles: Obstacles | None = None) -> HoleFill:
    """The last resort, when every DDE attempt failed (``why``): the hole closed by the
    min-dihedral triangulation of its outline (:func:`rim_patch`), with no new vertex and
    nothing optimized, so the mesh is closed there and the report says how
    (``parameterization="dihedral_patch"``, ``fallback``).  Used for the holes whose
    outline turns back on itself in 3D (a fin of the scan at the rim: every surface that
    spans it folds, see :func:`folded_edges`), where every parameterization's fill folds.
    Refused, and the hole left open, when a triangle is degenerate or the patch crosses
    the chart's surface (:func:`_closed_without_dde`).  ``patch``: the :func:`rim_patch`
    the caller already has (computed here otherwise); ``lead``: the report's opening words."""
    T = rim_patch(V, F, loop, ids, keys, opt) if patch is None else patch
    return _closed_without_dde(
        V, F, h, loop, np.zeros((0, 3)), T, attributes, opt, "dihedral_patch", "no new vertex",
        lambda ang: f"{lead} ({why}); closed by the min-dihedral triangulation of the outline, "
                    f"no new vertex (largest angle between adjacent new normals {_largest_fold_deg(V[loop], T, 0):.0f}°)",
        obstacles, ids, keys)


def _outline_triangulation(V, F, loop, opt: FillOptions, ids=None, keys=None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~dde.triangulate.min_dihedral_triangulation` of a hole's outline with the
    normals of the old faces along it: ``(faces over loop positions, the old face of
    every outline edge)``.  Chords that are already edges of the mesh (``keys``, sorted
    :func:`edge_keys` in the numbering ``ids``), or that join two copies of one pinched
    vertex, are not used: the result would not be edge-manifold."""
    src, dst = halfedges(F)
    base = int(F.max()) + 1
    hk = src * base + dst
    order = np.argsort(hk)
    want = loop * base + np.roll(loop, -1)
    pos = np.minimum(np.searchsorted(hk[order], want), hk.size - 1)
    if not np.array_equal(hk[order][pos], want):
        raise TriangulationError("the outline is not a boundary loop of the chart (no old face on an edge)")
    rim_faces = order[pos] // 3
    if loop.size > opt.max_dihedral_loop:
        raise ResourceError(f"min-dihedral triangulation of {loop.size} outline edges refused "
                            f"(fill.max_dihedral_loop={opt.max_dihedral_loop})")
    g = (np.arange(V.shape[0]) if ids is None else np.asarray(ids))[loop]
    ga, gb = np.minimum.outer(g, g), np.maximum.outer(g, g)
    ban = ga == gb
    if keys is not None and np.size(keys):
        ck = (ga * (1 << 31) + gb).reshape(-1)
        ban |= (keys[np.minimum(np.searchsorted(keys, ck), keys.size - 1)] == ck).reshape(ban.shape)
    N = face_normals(V, F[rim_faces])
    # a loop through a vertex twice: each simple lobe on its own (a position's outline edge
    # starts there in its lobe too), so that no two chords are one edge through the copies
    parts = _simple_lobes(g)
    T = np.vstack([p[min_dihedral_triangulation(V[loop[p]], N[p], max_loop=opt.max_dihedral_loop,
                                                forbidden=ban[np.ix_(p, p)])] for p in parts])
    return T, rim_faces


def rim_patch(V, F, loop, ids, keys, opt: FillOptions) -> np.ndarray:
    """:func:`_outline_triangulation`'s faces (over loop positions), none of whose chords is
    an edge of the mesh already."""
    return _outline_triangulation(V, F, loop, opt, ids, keys)[0]


def _ring_tutte(V, F, loop, rings: int) -> np.ndarray:
    """Tutte's embedding (:func:`tutte_disc_map`) of the faces within ``rings`` of a
    hole alone; ``(n, 2)`` with NaN off them."""
    n = V.shape[0]
    fm = ring_faces(F, n, loop, rings)
    used = np.unique(F[fm].reshape(-1))
    local = np.full(n, -1, dtype=np.int64)
    local[used] = np.arange(used.size)
    UVs = tutte_disc_map(V[used], local[F[fm]], local[loop])
    check_parameterization(UVs, local[F[fm]], what="Tutte embedding of the hole's rings")
    out = np.full((n, 2), np.nan)
    out[used] = UVs
    return out


def patch_lscm(V, F, UV, loop, ids, keys, opt: FillOptions, patch: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """A conformal parameterization of a hole's first ring, from a first patch.

    A flip-free but non-conformal map ``UV`` of the chart (Tutte's embedding) gives the
    hole a simple outline, but the §2.3 energy measures the fill against an affine image
    of its parameterization, so minimizing it in a distorted map distorts the surface
    (folds, needle triangles).  Here ``UV`` only serves to triangulate the hole once
    (steps 3-4) and to place the new vertices harmonically; the first ring of old faces
    plus that patch is a disc, and its LSCM (§2.1) is a conformal map of the surface
    around the hole in which the outline is the boundary of a flip-free patch, hence
    simple.  Returns ``(UV', ring)``: ``(n, 2)`` with NaN off the first ring's vertices,
    and the ring's face mask (the region where ``UV'`` is valid).  Raises
    :class:`ParameterizationError` when that LSCM flips a face.

    ``patch`` (faces over loop positions, no new vertex), when given, is the first patch
    instead, and ``UV`` is not used: :func:`~dde.triangulate.min_dihedral_triangulation`
    of the outline in 3D, for holes where no flattening of the ring is flip-free.
    """
    n = V.shape[0]
    if patch is not None:
        tri = PolygonTriangulation(points=np.zeros((0, 2)), faces=np.asarray(patch, dtype=np.int64))
    else:
        A = np.abs(signed_areas(UV, F))
        fm = ring_faces(F, n, loop, opt.local_rings)
        fm &= np.isfinite(A)
        tri = _triangulate_hole(UV[loop], loop, ids, keys, opt.area_scale * float(np.mean(A[fm])), opt)
    ring = ring_faces(F, n, loop, 1)
    vids = np.unique(np.concatenate([F[ring].reshape(-1), loop]))
    nl, k = vids.size, tri.points.shape[0]
    local = np.full(n, -1, dtype=np.int64)
    local[vids] = np.arange(nl)
    Fn = np.concatenate([local[loop], nl + np.arange(k)])[tri.faces]
    free = np.r_[np.zeros(nl, dtype=bool), np.ones(k, dtype=bool)]
    X = np.vstack([V[vids], np.zeros((k, 3))])
    if k:
        X = harmonic_interpolation(np.vstack([UV[vids], tri.points]), Fn, X, free)
    try:
        UVl = lscm(X, np.vstack([local[F[ring]], Fn]))  # checks every face, the patch's too
    except TopologyError as exc:  # a patch edge twice with the ring's (through a pinched vertex's copies)
        raise TriangulationError(f"the first patch does not join the hole's ring as a surface: {exc.message}") from None
    out = np.full((n, 2), np.nan)
    out[vids] = UVl[:nl]
    return out, ring


def _fill_in_uv(V, F, UV, A, h, loop, attributes, opt: FillOptions, ids, keys, *, kind: str,
                region: np.ndarray | None = None, cache: dict | None = None) -> HoleFill:
    """Steps 3-5 for one hole in the parameterization ``UV``.  ``region`` (a face mask)
    limits the overlap test and the area reference to the faces around the hole, for a
    parameterization that is only valid there."""
    n = V.shape[0]
    P = UV[loop]
    if kind in ("lscm", "lscm_local", "lscm_capped") and polygon_signed_area(P) > 0:
        # the hole is the outer boundary of the chart in parameter space: invert
        UV = invert_uv(UV, F, loop)
        try:
            check_parameterization(UV, F if region is None else F[region], what="inverted LSCM")
        except DDEError as exc:
            raise TriangulationError(f"the hole is the outer boundary of its chart and {exc.message}") from None
        A = np.abs(signed_areas(UV, F))
        P = UV[loop]
        kind = "lscm_inverted"
        if polygon_signed_area(P) > 0:
            raise TriangulationError("the hole is the outer boundary of its chart, also after inversion")
    if polygon_signed_area(P) > 0:
        raise TriangulationError("the hole's outline is counter-clockwise in parameter space")
    # global overlap: no other chart vertex may lie inside the hole's outline
    lo, hi = P.min(0), P.max(0)
    inside_box = np.all((UV >= lo) & (UV <= hi), axis=1)
    if region is not None:
        near_v = np.zeros(n, dtype=bool)
        near_v[F[region].reshape(-1)] = True
        inside_box &= near_v
    cand = np.nonzero(inside_box)[0]
    cand = cand[~np.isin(ids[cand], ids[loop])]  # pinched copies of hole vertices sit on the outline
    if cand.size and np.any(points_in_polygon(UV[cand], P)):
        raise TriangulationError("the hole's outline overlaps the chart in parameter space")
    if region is not None:
        A = np.where(region, A, np.nan)
    # the hole's local rings serve the area reference and step 6's target; the three ring
    # queries share one vertex-face incidence of the chart
    VF = vertex_face_incidence(F, n)
    near = ring_faces(F, n, loop, opt.local_rings, VF)
    if opt.area_reference == "chart":
        ref = float(np.nanmean(A))
    else:
        fm = near & np.isfinite(A)
        ref = float(np.mean(A[fm])) if fm.any() else float(np.nanmean(A))
    target = opt.area_scale * ref
    tri = _triangulate_hole(P, loop, ids, keys, target, opt)
    # The §2.3 stencils that hold a new vertex lie in the new faces and the old faces
    # along the hole, so the optimization runs on that small local system only.
    ring = ring_faces(F, n, loop, 1, VF)
    oldF = F[ring]
    vids = np.unique(np.concatenate([oldF.reshape(-1), loop]))
    nl = vids.size
    local = np.full(n, -1, dtype=np.int64)
    local[vids] = np.arange(nl)
    Fl_old = local[oldF]
    poly_local = local[loop]
    min_kw = minimize_kwargs(opt)

    def system(points_uv, faces_poly):
        """UV, faces and free mask of the local system for one triangulation of the hole."""
        k = points_uv.shape[0]
        Fn = np.concatenate([poly_local, nl + np.arange(k)])[faces_poly]
        free = np.zeros(nl + k, dtype=bool)
        free[nl:] = True
        return np.vstack([UV[vids], points_uv]), Fn, free

    def start_points(UVl, Fn, free, extra=None):
        """Step 4's initial guess of the new vertices (and the attributes' values there):
        harmonic in UV over the new faces, as in the paper; with ``initial_guess:
        biharmonic`` the positions minimize the thin-plate energy in UV over the new faces
        and the old ones along the hole (:func:`~dde.laplacian.biharmonic_interpolation`),
        the attributes stay harmonic (no overshoot of colours)."""
        vals = np.vstack([V[vids], np.zeros((int(free.sum()), 3))])
        if extra is not None:
            vals = np.c_[vals, np.vstack([extra[vids], np.zeros((int(free.sum()), extra.shape[1]))])]
        if not free.any():
            return vals
        if opt.initial_guess == "harmonic":
            return harmonic_interpolation(UVl, Fn, vals, free, backend=opt.backend)
        out = vals if extra is None else harmonic_interpolation(UVl, Fn, vals, free, backend=opt.backend)
        out[:, :3] = biharmonic_interpolation(UVl, np.vstack([Fl_old, Fn]), vals[:, :3], free, backend=opt.backend)
        return out

    UVl, Fn, free = system(tri.points, tri.faces)
    guess0 = start_points(UVl, Fn, free, attributes)
    Xl = guess0[:, :3].copy()
    res = minimize_mes(Xl, UVl, np.vstack([Fl_old, Fn]), free, **min_kw)
    pts_uv, faces_poly, X_pts = tri.points, tri.faces, res.X[nl:]
    # the fold guard once here already, so that a folded first minimum fails the attempt
    # before step 6 and its re-minimization (measured on the 127 fills of bench_accuracy's
    # cut holes and virtual scans: neither ever removed a fold of the first minimum; on
    # the bottom of a virtual scan of pymeshlab's bunny the failing attempts took 3.7 s)
    newF = np.concatenate([loop, n + np.arange(tri.points.shape[0])])[tri.faces]  # in chart ids
    fold_note = _fold_guard(V, F, loop, vids, Fl_old, Fn, poly_local, newF, X_pts, opt, cache)
    skinny = None
    # paper step 6: refine where the new triangles came out large in 3D
    refinements: list = []
    ratio_target = _initial_area_ratio(V, F, A, loop, opt.local_rings, near)
    if (opt.skinny_max_rounds > 0 and X_pts.size and np.isfinite(ratio_target)
            and len(split_at_repeated_vertices(ids[loop])) == 1):
        # paper step 6: refine where the new triangles came out large in 3D, then
        # "re-optimize afterwards": one full minimization of the final mesh.  Optionally a
        # few SQP iterations after each round too (skinny_round_iterations; measured: 30 %
        # slower, RMS to the ground truth within 3 % either way, benchmarks/accuracy.md)
        reopt = None
        if opt.skinny_round_iterations > 0:
            quick = dict(min_kw, method="sqp", warm_start_sqp_iterations=0,
                         convergence=Convergence(rel_decrease=opt.convergence.rel_decrease,
                                                 rel_gradient=opt.convergence.rel_gradient,
                                                 max_iterations=opt.skinny_round_iterations))
            reopt = mes_reoptimizer(UV[vids], V[vids], Fl_old, poly_local, **quick)
        sk = remove_skinny_triangles(
            P, pts_uv, faces_poly, X_pts, V[loop], ratio_target,
            reference_area=target if opt.skinny_score == "area" else None, reoptimize=reopt,
            max_rounds=opt.skinny_max_rounds, max_new_vertices=opt.max_new_vertices,
            min_angle_deg=opt.min_angle_deg, outline_area=opt.outline_area)
        tri2 = type(tri)(points=sk.points_uv, faces=sk.faces)
        X2 = sk.X_points
        if sk.total_inserted and _bad_edges(tri2, loop, ids, keys).shape[0]:
            # the re-triangulation made chords that duplicate mesh edges: split them as in step 3
            try:
                tri2 = _triangulate_hole(P, loop, ids, keys, abs(polygon_signed_area(P)), opt,
                                         interior=sk.points_uv)
                k2 = sk.points_uv.shape[0]
                Xi = interpolate_points(tri2.points[k2:], np.vstack([P, sk.points_uv]),
                                        np.vstack([V[loop], sk.X_points]), sk.faces)
                X2 = np.vstack([sk.X_points, Xi])
                X2 = X2 if reopt is None else reopt(tri2.points, tri2.faces, X2)
            except DDEError:
                tri2 = None
        kept = bool(sk.total_inserted) and tri2 is not None
        if kept:
            pts_uv, faces_poly, X_pts = tri2.points, tri2.faces, X2
        skinny = {"rounds": sk.rounds, "inserted": sk.total_inserted, "kept": kept,
                  "score_initial": sk.score_initial, "score_final": sk.score_final,
                  "target": sk.target, "stop_reason": sk.stop_reason}
        if kept:
            UVl, Fn, free = system(pts_uv, faces_poly)
            r1 = minimize_mes(np.vstack([V[vids], X_pts]), UVl, np.vstack([Fl_old, Fn]), free, **min_kw)
            X_pts = r1.X[nl:]
            refinements.append({"step": "skinny_removal", **r1.summary()})

    def finish(pts_uv, faces_poly, X_pts, fold_note, refinements):
        """The guards on the final triangulation and points, then the fill with its
        ``refinements`` (raises when a guard refuses it)."""
        UVl, Fn = system(pts_uv, faces_poly)[:2]
        newF = np.concatenate([loop, n + np.arange(pts_uv.shape[0])])[faces_poly]  # the new faces in chart ids
        if pts_uv is tri.points and faces_poly is tri.faces:  # steps 6 and §2.4 changed nothing:
            guess = guess0                                    # the fill is the first minimum, guarded above
        else:
            # the start (and the attributes) on the final triangulation: the first one's,
            # interpolated at the final points, instead of a second solve (on a hole of 34k new
            # vertices the biharmonic solve takes about a second)
            guess = np.vstack([guess0[:nl], interpolate_points(pts_uv, np.vstack([P, tri.points]),
                                                               np.vstack([guess0[poly_local], guess0[nl:]]), tri.faces)])
            fold_note = _fold_guard(V, F, loop, vids, Fl_old, Fn, poly_local, newF, X_pts, opt, cache)
        X_init = guess[nl:, :3]
        att_new = guess[nl:, 3:] if attributes is not None else None
        ang = triangle_min_angles(np.vstack([V[vids], X_pts]), Fn)
        if ang.size and not np.min(ang) >= opt.min_new_angle_deg:
            raise TriangulationError(f"the minimized surface has degenerate triangles (min angle "
                                     f"{np.min(ang):.2g}° < min_new_angle_deg={opt.min_new_angle_deg})")
        if opt.reject_crossings and not fold_note:
            # the last guard: the fill must not pass through the surface (a thin part of the
            # scan next to the hole, a leg of the model near a cut); not an optimizer failure,
            # so the next parameterization is tried, not SQP on the same one.  A fill with
            # accepted forced folds (fold_note) was just tested, final points and faces, by
            # _fold_guard
            crossing = surface_crossings(V, F, X_pts, newF, None if cache is None else cache.get("obstacles"))
            if crossing:
                raise TriangulationError(f"the minimized surface crosses the surface ({crossing.text()})")
        return HoleFill(hole=h, points=X_pts, uv=pts_uv, faces=newF, attributes=att_new,
                        optimizer=res, initial_points=X_init, target_area=target,
                        local_vertices=vids, local_faces=np.vstack([Fl_old, Fn]), local_uv=UVl,
                        parameterization=kind, skinny=skinny, refinements=refinements, fold_note=fold_note)

    if not (opt.inner_fairness and X_pts.size):
        return finish(pts_uv, faces_poly, X_pts, fold_note, refinements)
    # §2.4 inner fairness: smooth the triangulation in parameter space, re-minimize.  It
    # refines a fill that stands without it: when a guard refuses the smoothed fill (or its
    # minimization fails), the fill of step 6 is kept, with the reason
    UVl, Fn, free = system(pts_uv, faces_poly)
    try:
        UVs = smooth_parameterization(UVl, Fn, free, iterations=opt.inner_fairness_iterations)
        # "the vertices slide along the surface": each new vertex starts at the point of
        # the minimized surface (the map UVl -> X over the new faces) at its smoothed
        # parameter position, so the re-minimization starts from the same shape; kept at
        # its old 3D position, it would be tied to a parameterization that no longer
        # matches it, and along the normals (dof="normal") it could not slide there
        Xs = interpolate_points(UVs[nl:], UVl, np.vstack([V[vids], X_pts]), Fn)
        r2 = minimize_mes(np.vstack([V[vids], Xs]), UVs, np.vstack([Fl_old, Fn]), free, **min_kw)
        return finish(UVs[nl:], faces_poly, r2.X[nl:], fold_note,
                      refinements + [{"step": "inner_fairness", **r2.summary()}])
    except (TriangulationError, OptimizationError, ParameterizationError) as exc:
        out = finish(pts_uv, faces_poly, X_pts, fold_note, refinements)
        out.fairness_note = f"inner fairness not kept: {exc}"
        return out


def _fold_guard(V, F, loop, vids, Fl_old, Fn, poly_local, newF, X_pts, opt: FillOptions,
                cache: dict | None) -> str:
    """The numerical guard on folds of a minimized fill (``X_pts``, the new vertices; the
    local system ``[Fl_old; Fn]`` over ``vids`` and the new vertices; ``newF`` the new faces
    in chart ids): an :class:`OptimizationError` when it folds over an edge (adjacent
    normals more than ``max_fold_deg`` apart, :func:`folded_edges`), so that Newton / BFGS
    are retried with SQP, unless the outline itself forces the folds
    (:func:`outline_fold_deg`, with ``accept_forced_folds``), they all sit at the outline
    and the fill crosses nothing (:func:`surface_crossings`: the chart, the obstacles);
    then the note that says so ("" without folds)."""
    if opt.max_fold_deg is None:
        return ""
    Xl = np.vstack([V[vids], X_pts])
    Fl = np.vstack([Fl_old, Fn])
    nfold = folded_edges(Xl, Fl, Fl_old.shape[0], opt.max_fold_deg)
    if not nfold:
        return ""
    forced = outline_fold_deg(V, F, loop, opt, cache) if opt.accept_forced_folds else None
    accept = forced is not None and forced > opt.max_fold_deg
    reason = ""  # why folds that the outline forces are still refused
    if accept and folded_edges(Xl, Fl, Fl_old.shape[0], opt.max_fold_deg, exclude_vertices=poly_local):
        # the outline forces folds at the rim only: one away from it is the fill's own
        accept, reason = False, f", and the outline forces a fold of {forced:.0f}° but the fill also folds " \
                                f"away from the outline"
    if accept:
        crossing = surface_crossings(V, F, X_pts, newF, None if cache is None else cache.get("obstacles"))
        if crossing:
            accept, reason = False, f", and the outline forces a fold of {forced:.0f}° but the fill crosses " \
                                    f"the surface ({crossing.text()})"
    if not accept:
        raise OptimizationError(f"the minimized surface folds over {nfold} edges (flipped triangles: "
                                f"adjacent normals more than max_fold_deg={opt.max_fold_deg:g}° apart){reason}")
    return (f"{nfold} folded edges accepted, all at the outline: the outline itself forces adjacent normals "
            f"{forced:.0f}° apart (max_fold_deg={opt.max_fold_deg:g}°), and the fill crosses no triangle")


def outline_fold_deg(V, F, loop, opt: FillOptions, cache: dict | None = None) -> float | None:
    """The fold a hole's outline forces: the largest angle between adjacent normals (the
    old faces along the outline included) of its best triangulation without new vertices
    (:func:`~dde.triangulate.min_dihedral_triangulation`), in degrees; None for an outline
    longer than ``max_dihedral_loop`` or one that is not a boundary loop of the chart (every
    chord is allowed here: the value is a property of the outline's geometry).  A
    value above ``max_fold_deg`` means the rim turns back on itself in 3D (a fin of the
    scan), so that every surface spanning it folds there.  ``cache`` (a dict, per hole)
    keeps the value across the fill's attempts."""
    if cache is not None and "outline_fold_deg" in cache:
        return cache["outline_fold_deg"]
    try:
        T, rim_faces = _outline_triangulation(V, F, loop, opt)   # geometry only: every chord allowed
        rim_faces = np.unique(rim_faces)             # a tooth of the rim has two outline edges
        val = _largest_fold_deg(V, np.vstack([F[rim_faces], loop[T]]), rim_faces.size)
    except DDEError:  # too long, not a boundary loop, or the rim and patch not a surface
        val = None
    if cache is not None:
        cache["outline_fold_deg"] = val
    return val


def _adjacent_normal_cos(X: np.ndarray, F: np.ndarray):
    """The interior edges of ``(X, F)`` (:func:`~dde.topology.interior_edge_stencils`) and
    the cosine of the angle between the unit normals of their two faces."""
    st = interior_edge_stencils(F, X.shape[0])
    N = face_normals(X, F)
    N = N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)
    return st, np.einsum("ij,ij->i", N[st.faces[:, 0]], N[st.faces[:, 1]])


def _largest_fold_deg(X: np.ndarray, F: np.ndarray, first_new: int) -> float:
    """The largest angle (degrees) between adjacent normals over the edges with a face of
    index ``>= first_new`` on either side; 0 without such an edge."""
    st, cos = _adjacent_normal_cos(X, F)
    new = (st.faces >= first_new).any(axis=1)
    return float(np.degrees(np.arccos(np.clip(cos[new].min(initial=1.0), -1.0, 1.0))))


def folded_edges(X: np.ndarray, F: np.ndarray, first_new: int, max_deg: float = 120.0,
                 exclude_vertices: np.ndarray | None = None) -> int:
    """The number of interior edges of ``(X, F)`` with a face of index ``>= first_new`` (a
    new face) on either side whose two face normals are more than ``max_deg`` degrees
    apart: the surface folds back over them (a flipped triangle).  An edge between a new
    face and an old face that is already folded against another old face (a fin or a
    spike of the scan at the hole's rim) is the input's fold, not the fill's, and is not
    counted.  Non-finite positions count as folded.  Edges with an end in
    ``exclude_vertices`` (indices) are not counted either: the folds away from them."""
    st, cos = _adjacent_normal_cos(X, F)
    n_new = (st.faces >= first_new).sum(axis=1)
    if not n_new.any():
        return 0
    folded = ~(cos >= np.cos(np.radians(max_deg)))
    old_folded = np.zeros(F.shape[0], dtype=bool)
    old_folded[st.faces[folded & (n_new == 0)].reshape(-1)] = True
    rim_old = np.where(st.faces[:, 0] < first_new, st.faces[:, 0], st.faces[:, 1])
    inherited = (n_new == 1) & old_folded[rim_old] & np.isfinite(cos)
    count = folded & (n_new > 0) & ~inherited
    if exclude_vertices is not None:
        ex = np.zeros(X.shape[0], dtype=bool)
        ex[np.asarray(exclude_vertices, dtype=np.int64)] = True
        count &= ~(ex[st.ijkl[:, 0]] | ex[st.ijkl[:, 1]])
    return int(np.sum(count))


def _initial_area_ratio(V, F, A, loop, rings, near: np.ndarray | None = None) -> float:
    """Mean 3D-area / parameter-space-area ratio of the initial triangles around a hole
    (paper step 6's target); NaN when no finite ratio is available.  ``near``: the
    :func:`ring_faces` mask of ``rings`` around ``loop`` when the caller has it."""
    near = ring_faces(F, V.shape[0], loop, rings) if near is None else near
    a3 = face_areas(V, F[near])
    with np.errstate(divide="ignore", invalid="ignore"):
        r = a3 / A[near]
    r = r[np.isfinite(r)]
    return float(np.mean(r)) if r.size else float("nan")
