"""Surface blending: one minimal-energy surface across the gaps between scan fragments
(Lévy 2003, §1.2 "surface blending" and Figure 6, the "jigsaw" column of Table 1).

The paper's third operator builds "a surface that smoothly connects an existing set of
patches": the patches are parameterized, arranged in one parameter space, the gaps
between them are triangulated there (constrained Delaunay), and the new vertices are
moved to minimize the §2.3 MES energy, the old ones fixed.  Here:

1. Every fragment (an edge-connected component, a topological disc possibly with holes)
   gets its own LSCM map (§2.1; a capped LSCM, then Tutte + SLIM, when LSCM flips).  A
   fragment whose outer loop lies all along a gap while another of its loops is free is
   mapped with that free loop outside, so the gap is one of its holes (a body whose head
   was cut off).  The fragments' relative orientation comes from their border tangents
   across the gap (two consistently oriented fragments run their borders in opposite
   directions there); a reversed fragment is reported and its faces reversed.
2. Common parameter space.  Each fragment's map is placed by the 2D similarity
   ``uv' = a·uv + b`` (``a`` a complex number: scale and rotation, no reflection) that
   best fits, in the weighted least-squares sense, its vertices' projection on a smooth
   proxy of the whole group: the plane of its principal axes, the normal turned like the
   largest fragment's faces; the weights favour the vertices near the other fragments.
   The placements are then refined on the gap: for the pairs of border vertices across
   it, the placed offset must be the 3D offset seen through the map's Jacobian (a linear
   least-squares problem in complex numbers), so the borders face each other like jigsaw
   pieces.  When the placed maps still overlap, one LSCM of all the fragments is solved,
   coupled by "bridging" triangles across the gap (the LSCM of a coarse bridging mesh),
   copies of a vertex that fragments share being one unknown; when that flips too, the
   proxy projection itself is tried (flip-free for height fields, such as range maps).
   A ``manual`` placement gives the similarities instead (the paper's user arranges the
   patches by hand).
3. The gap region is ``closing(U) − U``, ``U`` the union of the fragments' regions (outer
   outline minus the inner loops, so a fragment in another's hole is handled)
   and the closing (dilation then erosion, shapely) of radius ``closing_uv`` closing
   every gap narrower than twice that radius; only its parts that touch two fragments or
   more are kept, so a fragment's border that faces away from the gaps stays open.  Its
   outline is rebuilt exactly: along the fragments it is their border vertices (no point
   is added on an old edge, Triangle's ``-Y``), across the gaps the closing's curve,
   resampled at the border's own spacing.  The region is triangulated (constrained
   Delaunay, refined to the mean parameter-space area of the fragments' triangles along
   the gap: step 4).
4. The new vertices start from a gradient-domain interpolation (the fragments'
   Jacobians extended harmonically, :func:`dde.extrapolate.poisson_extrapolation`) and
   minimize the MES energy with every old vertex fixed (step 5; the outline across the
   gap is free, a natural boundary).  Triangles that join two copies of one vertex (two
   fragments touching at a point, apart in parameter space) are dropped; a new vertex
   in no edge's stencil carries no energy term and stays at its initial position.

Arrays in, arrays out (``stages/blend.py`` is the glue).  Not handled: a fragment that is
not a disc with holes (a closed or higher-genus part); a closed surface cut into discs
only (a tube or a sphere cut across: every fragment's only loop faces the gap, so no
planar arrangement exists without inverting one map); fragments whose maps overlap in
every arrangement tried.  These raise typed errors the caller reports.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError, ParameterizationError, TopologyError, TriangulationError
from .extrapolate import capped_lscm, poisson_extrapolation, resample_closed, vertex_jacobians
from .geometry import vertex_normals
from .laplacian import harmonic_interpolation
from .metrics import conformal_distortion, summarize, triangle_min_angles
from .optimize import OptimizeResult, OptimizerSettings, minimize_kwargs, minimize_mes
from .parameterize import check_parameterization, lscm, lscm_matrix, lscm_pinned_solve, signed_areas, slim_map
from .topology import checked_mesh, interior_edge_stencils, local_chart, ring_faces
from .triangulate import _run_triangle, point_inside, polygon_self_intersections, polygon_signed_area


@dataclass(frozen=True, kw_only=True)
class BlendOptions(OptimizerSettings):
    """Parameters of one blend; units are given with each one."""

    max_gap: float                     # fragments whose borders come this close are joined, model units
    closing_scale: float = 0.75        # closing radius = closing_scale × max_gap (uv ≈ model units)
    gap_weight_scale: float = 2.0      # placement weights exp(-d / (gap_weight_scale × max_gap)), d in model units
    area_scale: float = 1.0            # target area = area_scale × mean uv area of the fragments' faces along the gap
    local_rings: int = 3               # face rings along the gap for that mean (a count)
    min_angle_deg: float = 20.0        # Triangle's quality bound, degrees
    max_new_vertices: int = 200_000    # resource guard per blend, a count of vertices
    spacing_scale: float = 1.0         # outline spacing across the gaps = × median uv edge of the gap's old border
    margin_rel_spacing: float = 0.3    # closing-curve points nearer than this × spacing to a fragment are dropped
    min_new_angle_deg: float = 0.5     # guard: a blend whose new 3D triangles have a smaller angle fails


@dataclass
class Similarity:
    """``uv' = scale · R(rotation) · uv + translation`` (no reflection)."""

    scale: float
    rotation_deg: float
    translation: tuple

    @classmethod
    def from_complex(cls, a: complex, b: complex) -> "Similarity":
        return cls(float(abs(a)), float(np.degrees(np.angle(a))), (float(b.real), float(b.imag)))

    def apply(self, UV: np.ndarray) -> np.ndarray:
        a = self.scale * np.exp(1j * np.radians(self.rotation_deg))
        z = a * (UV[:, 0] + 1j * UV[:, 1]) + complex(*self.translation)
        return np.c_[z.real, z.imag]

    def as_dict(self) -> dict:
        return {"scale": self.scale, "rotation_deg": self.rotation_deg, "translation": list(self.translation)}


@dataclass
class Fragment:
    """One fragment in the common parameter space (local ids of :func:`local_chart`)."""

    component: int
    faces: np.ndarray          # (m_f,) global face ids
    vertices: np.ndarray       # (n_f,) global vertex of each local vertex
    F: np.ndarray              # (m_f, 3) local faces (oriented like the group)
    uv_own: np.ndarray         # (n_f, 2) its own map, before the placement
    uv: np.ndarray             # (n_f, 2) placed in the common parameter space
    outer: np.ndarray          # (L,) local vertices of its outer boundary loop
    loops: list                # every boundary loop (local vertices), the outer one included
    parameterization: str      # lscm | lscm_capped | slim | proxy
    placement: Similarity
    flipped: bool              # its faces were reversed to agree with the group


@dataclass
class BlendResult:
    """The new geometry of one blend in global vertex ids.

    ``faces`` index into ``[mesh vertices (0..n-1), new vertices (n..n+k-1)]`` and are
    oriented like the fragments; ``flip_faces`` are the global faces of fragments whose
    orientation was reversed to agree with the others (the caller reverses them).
    """

    components: list
    points: np.ndarray          # (k, 3)
    uv: np.ndarray              # (k, 2) in the common parameter space
    faces: np.ndarray           # (t, 3) global ids
    flip_faces: np.ndarray      # (f,) global face ids
    fragments: list             # Fragment, for the report and the plot
    gap_rim: np.ndarray         # (r,) global vertices of the fragments on the gap's rim
    optimizer: OptimizeResult
    initial_points: np.ndarray  # (k, 3) the initial guess
    target_area: float          # uv units²
    outline_uv: list            # the gap outlines, (p, 2) each (old and new vertices)
    local_uv: np.ndarray        # (s + k, 2): the placed uv of every fragment vertex, then the new ones
    local_faces: np.ndarray     # (q, 3): all fragments' faces then the new ones, in the local ids of local_uv
    local_vertices: np.ndarray  # (s + k,) global vertex of each local vertex (new ones: n + i)
    info: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------- grouping
def border_vertices(F: np.ndarray, n: int) -> np.ndarray:
    """Vertices on a boundary edge (an edge of one face)."""
    from .topology import unique_edges
    E, counts, _ = unique_edges(F)
    return np.unique(E[counts == 1].reshape(-1)) if E.size else np.zeros(0, dtype=np.int64)


def fragment_groups(V: np.ndarray, F: np.ndarray, labels: np.ndarray, max_gap: float,
                    min_faces: int = 1) -> tuple[list[list[int]], dict]:
    """Groups of components whose borders come within ``max_gap`` (model units) of each
    other: the connected components of the "close" graph (a k-d tree over the border
    vertices).  Components with fewer than ``min_faces`` faces take no part.  Returns the
    groups of two or more components, in increasing order, and the smallest border
    distance between every close pair ``{(a, b): d}``."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = V.shape[0]
    ncomp = int(labels.max()) + 1 if labels.size else 0
    size = np.bincount(labels, minlength=ncomp)
    bv = border_vertices(F, n)
    vcomp = np.full(n, -1, dtype=np.int64)
    vcomp[F.reshape(-1)] = np.repeat(labels, 3)
    bv = bv[size[vcomp[bv]] >= min_faces]
    if bv.size == 0 or ncomp < 2:
        return [], {}
    tree = cKDTree(V[bv])
    pairs = tree.query_pairs(float(max_gap), output_type="ndarray")
    if pairs.size == 0:
        return [], {}
    ca, cb = vcomp[bv[pairs[:, 0]]], vcomp[bv[pairs[:, 1]]]
    cross = ca != cb
    ca, cb, pr = ca[cross], cb[cross], pairs[cross]
    if ca.size == 0:
        return [], {}
    d = np.linalg.norm(V[bv[pr[:, 0]]] - V[bv[pr[:, 1]]], axis=1)
    lo, hi = np.minimum(ca, cb), np.maximum(ca, cb)
    key = lo * ncomp + hi
    uk, inv = np.unique(key, return_inverse=True)
    dmin = np.full(uk.size, np.inf)
    np.minimum.at(dmin, inv, d)
    close = {(int(k // ncomp), int(k % ncomp)): float(x) for k, x in zip(uk, dmin)}
    g = sp.csr_matrix((np.ones(uk.size), (uk // ncomp, uk % ncomp)), shape=(ncomp, ncomp))
    _, lab = connected_components(g, directed=False)
    members = np.unique(np.r_[uk // ncomp, uk % ncomp])
    groups = [sorted(int(c) for c in members[lab[members] == L]) for L in np.unique(lab[members])]
    return sorted(groups), close


# ----------------------------------------------------------------------------- charts
def fragment_map(Vf: np.ndarray, Ff: np.ndarray, loops: list) -> tuple[np.ndarray, str]:
    """A flip-free map of one fragment: LSCM with natural boundaries, else LSCM with the
    inner loops capped (the longest loop left open), else Tutte + SLIM."""
    errors = []
    try:
        return lscm(Vf, Ff), "lscm"
    except ParameterizationError as exc:
        errors.append(f"lscm: {exc.message}")
    longest = max(loops, key=lambda L: L.vertices.size).vertices
    try:
        UV = capped_lscm(Vf, Ff, longest)
        if np.sum(signed_areas(UV, Ff)) < 0:
            UV[:, 1] = -UV[:, 1]
        check_parameterization(UV, Ff, what="capped LSCM")
        return UV, "lscm_capped"
    except ParameterizationError as exc:
        errors.append(f"lscm_capped: {exc.message}")
    try:
        return slim_map(Vf, Ff), "slim"
    except ParameterizationError as exc:
        errors.append(f"slim: {exc.message}")
    raise ParameterizationError("no flip-free map of the fragment (" + "; ".join(errors) + ")")


def proxy_frame(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The proxy plane of a group of faces: centroid ``c`` and an orthonormal frame
    ``(e1, e2, n)`` of the vertices' principal axes, ``n`` turned to agree with the
    area-weighted face normals (so ``e1 × e2 = n`` maps well-oriented faces
    counter-clockwise)."""
    used = np.unique(F.reshape(-1))
    P = V[used]
    c = P.mean(axis=0)
    _, _, Wt = np.linalg.svd(P - c, full_matrices=False)
    q = V[F]
    s = np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]).sum(axis=0)
    nrm = Wt[2] if float(s @ Wt[2]) >= 0 else -Wt[2]
    e1 = Wt[0]
    e2 = np.cross(nrm, e1)
    return c, np.stack([e1, e2, nrm]), s


def fit_similarity(UV: np.ndarray, Q: np.ndarray, w: np.ndarray) -> Similarity:
    """The similarity (no reflection) ``a·z + b`` minimizing ``Σ w |a z + b - q|²``,
    ``z = u + iv`` the map's points and ``q`` their targets (closed form)."""
    z = UV[:, 0] + 1j * UV[:, 1]
    q = Q[:, 0] + 1j * Q[:, 1]
    w = w / w.sum()
    zm, qm = np.sum(w * z), np.sum(w * q)
    zc, qc = z - zm, q - qm
    den = float(np.sum(w * np.abs(zc) ** 2))
    if not den > 0:
        raise ParameterizationError("the fragment's map is degenerate (zero spread)")
    a = np.sum(w * np.conj(zc) * qc) / den
    if abs(a) == 0:
        raise ParameterizationError("the placement similarity is degenerate (zero scale)")
    return Similarity.from_complex(a, qm - a * zm)


def relative_orientations(V: np.ndarray, charts: list, max_gap: float) -> np.ndarray:
    """Orientation of every fragment relative to the largest one, ``(k,)`` in {+1, -1, 0}
    (0: no pair across a gap decides).  Across a gap, the borders of two consistently
    oriented fragments run in opposite directions (each has its faces on its left), so
    the sum of the dot products of their unit border tangents at the pairs of nearest
    border vertices within ``max_gap`` (weighted by ``1 / (d + h)²``, ``h`` the median
    border edge) is negative; positive means one of them is reversed; below 0.3 of the
    weights in magnitude it decides nothing.
    Unlike a comparison of normals, this holds on a closed surface cut in two."""
    from scipy.spatial import cKDTree

    k = len(charts)
    tang, pos = [], []
    for ch in charts:  # a few fragments
        P, T = [], []
        for L in ch.loops:
            v = L.vertices
            X = V[ch.vertices[v]]
            P.append(X)
            t = np.roll(X, -1, axis=0) - np.roll(X, 1, axis=0)
            T.append(t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300))
        pos.append(np.vstack(P))
        tang.append(np.vstack(T))
    h = float(np.median(np.concatenate([np.linalg.norm(np.diff(P, axis=0), axis=1) for P in pos])))
    trees = [cKDTree(P) for P in pos]
    S, W = np.zeros((k, k)), np.zeros((k, k))
    for i in range(k):  # pairs of a few fragments
        for j in range(k):
            if i != j:
                d, idx = trees[j].query(pos[i], distance_upper_bound=max_gap)
                ok = np.isfinite(d)
                w = 1.0 / (d[ok] + h) ** 2  # the pairs nearest across the gap decide
                S[i, j] = float(np.sum(w * np.einsum("ij,ij->i", tang[i][ok], tang[j][idx[ok]])))
                W[i, j] = float(w.sum())
    S, W = S + S.T, W + W.T
    S[np.abs(S) < 0.3 * W] = 0.0  # undecided: the borders do not run along each other
    sign = np.zeros(k, dtype=np.int64)
    sign[int(np.argmax([ch.F.shape[0] for ch in charts]))] = 1
    for _ in range(k):  # propagate from the decided fragments (a few rounds)
        for i in np.nonzero(sign == 0)[0]:
            j = [j for j in np.nonzero(sign)[0] if S[i, j] != 0]
            if j:
                jj = max(j, key=lambda t: abs(S[i, t]))
                sign[i] = -sign[jj] if S[i, jj] > 0 else sign[jj]
    return sign


def _face_the_gap(f: dict, d: np.ndarray, max_gap: float, share: float = 0.8) -> None:
    """When a fragment's outer loop in parameter space lies almost all along a gap (more
    than ``share`` of its vertices within ``max_gap`` of another fragment, ``d`` the
    distances) and another of its loops lies away from every gap (less than ``1 - share``),
    the fragment is mapped again with that loop outside (LSCM with the other loops
    capped; Tutte + SLIM with that loop on the circle when LSCM flips): the gap's side
    becomes a hole of the fragment, into which the other
    fragments are placed (the bottom of a bust whose head was cut off).  In place."""
    outer = _outer_loop(f["UV"], f["loops"])
    near = lambda L: float(np.mean(d[L] <= max_gap))
    if len(f["loops"]) < 2 or near(outer) <= share:
        return
    free = [L.vertices for L in f["loops"] if near(L.vertices) < 1.0 - share]
    if not free:
        return
    border = max(free, key=lambda L: L.size)
    for kind in ("lscm_gap_inside", "slim_gap_inside"):  # LSCM with caps, else Tutte + SLIM (flip-free)
        try:
            if kind == "lscm_gap_inside":
                UV = capped_lscm(f["V"], f["F"], border)
                if np.sum(signed_areas(UV, f["F"])) < 0:
                    UV[:, 1] = -UV[:, 1]
                check_parameterization(UV, f["F"], what="capped LSCM")
            else:
                UV = slim_map(f["V"], f["F"], hole=outer)
        except ParameterizationError:
            continue
        if _outer_loop(UV, f["loops"]) is border:
            f["UV"], f["kind"] = UV, kind
            return


def _outer_loop(UV: np.ndarray, loops: list) -> np.ndarray:
    """The loop with the largest signed (counter-clockwise) area in parameter space."""
    return max(loops, key=lambda L: polygon_signed_area(UV[L.vertices])).vertices


def build_fragments(V: np.ndarray, F: np.ndarray, labels: np.ndarray, comps: list, max_gap: float,
                    options: BlendOptions, placements: dict | None = None,
                    cache: dict | None = None) -> tuple[list, dict]:
    """The fragments of one group, each mapped and placed in the common parameter space
    (auto: fit to the proxy plane; manual: the given similarities ``{component: Similarity}``).
    ``cache``: a dict that keeps each fragment's own map between calls on the same mesh
    (keyed by its faces and orientation), so that retrying a fragment in another group does
    not solve its LSCM again."""
    from scipy.spatial import cKDTree

    faces_of = [np.nonzero(labels == c)[0] for c in comps]
    charts = []
    for comp, fi in zip(comps, faces_of):  # one iteration per fragment (a few)
        ch = local_chart(F, fi)
        if ch.components != 1 or ch.euler != 2 - len(ch.loops) or not ch.loops:
            raise TopologyError(f"component {comp} is not a disc with holes (Euler characteristic "
                                f"{ch.euler}, {len(ch.loops)} boundary loops)")
        charts.append(ch)
    sign = relative_orientations(V, charts, max_gap)
    ref = int(np.argmax([fi.size for fi in faces_of]))
    # the proxy plane, its normal turned like the largest fragment's faces
    allf = np.concatenate(faces_of)
    c0, frame, _ = proxy_frame(V, F[allf])
    q = V[F[faces_of[ref]]]
    if float(np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]).sum(axis=0) @ frame[2]) < 0:
        frame = np.stack([frame[1], frame[0], -frame[2]])
    info: dict = {"proxy": "plane", "proxy_normal": frame[2].tolist()}
    frs = []
    for comp, fi, ch, sg in zip(comps, faces_of, charts, sign):  # one iteration per fragment (a few)
        Vf = V[ch.vertices]
        q = Vf[ch.F]
        if sg == 0:  # no pair across a gap decides: the proxy's normal does
            sg = 1 if float(np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]).sum(axis=0) @ frame[2]) >= 0 else -1
        flipped = bool(sg * sign[ref] < 0) if sign[ref] != 0 else bool(sg < 0)
        Ff = ch.F[:, [0, 2, 1]] if flipped else ch.F
        loops = ch.loops if not flipped else local_chart(Ff, np.arange(Ff.shape[0])).loops
        ck = (int(fi[0]), int(fi[-1]), int(fi.size), flipped)
        if cache is not None and ck in cache:
            UV, kind = cache[ck]
        else:
            UV, kind = fragment_map(Vf, Ff, loops)
            if cache is not None:
                cache[ck] = (UV, kind)
        frs.append(dict(comp=comp, faces=fi, vertices=ch.vertices, F=Ff, UV=UV, kind=kind, loops=loops,
                        flipped=flipped, V=Vf))
    # distance of every fragment vertex to the other fragments (placement weights)
    trees = [cKDTree(f["V"]) for f in frs]
    out = []
    for i, f in enumerate(frs):  # a few fragments
        d = np.full(f["V"].shape[0], np.inf)
        for j, t in enumerate(trees):
            if j != i:
                d = np.minimum(d, t.query(f["V"])[0])
        _face_the_gap(f, d, max_gap)
        if placements is not None:
            if f["comp"] not in placements:
                raise ConfigError(f"the manual placement gives no similarity for component {f['comp']}")
            sim = placements[f["comp"]]
        else:
            Q = (f["V"] - c0) @ frame[:2].T
            w = np.exp(-d / (options.gap_weight_scale * max_gap)) + 1e-6
            sim = fit_similarity(f["UV"], Q, w)
        out.append(Fragment(component=f["comp"], faces=f["faces"], vertices=f["vertices"], F=f["F"],
                            uv_own=f["UV"], uv=sim.apply(f["UV"]), outer=_outer_loop(f["UV"], f["loops"]),
                            loops=[L.vertices for L in f["loops"]],
                            parameterization=f["kind"], placement=sim, flipped=f["flipped"]))
    if placements is None and len(out) > 1:
        refine_placements(V, out, max_gap)
        info["placement"] = "fitted to the proxy plane, refined on the gap pairs"
    if placements is None and _overlap(out):
        # the placed maps overlap: one LSCM of all the fragments, coupled across the gaps
        try:
            joint_lscm(V, out, max_gap, backend=options.backend)
            info["placement"] = "joint LSCM of the fragments and bridging triangles across the gaps"
        except ParameterizationError as exc:
            info["joint_lscm"] = exc.message
    if placements is None and _overlap(out):
        # still overlapping: the proxy projection as the fragments' map (height fields)
        try:
            proj = []
            for fr in out:  # a few fragments
                Q = (V[fr.vertices] - c0) @ frame[:2].T
                check_parameterization(Q, fr.F, what="the proxy projection")
                proj.append(Q)
        except ParameterizationError as exc:
            raise TriangulationError("the fragments overlap in the common parameter space and the proxy "
                                     f"projection folds ({exc.message})") from None
        for fr, Q in zip(out, proj):
            fr.uv = Q
            fr.uv_own = Q
            fr.parameterization = "proxy"
            fr.placement = Similarity(1.0, 0.0, (0.0, 0.0))
        info["fallback"] = "proxy projection (the placed LSCM maps overlapped)"
    if _overlap(out):
        raise TriangulationError("the fragments overlap in the common parameter space")
    return out, info


def _border(f) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every boundary vertex of a fragment (local ids), the next one along its loop, and
    its loop's index."""
    v = np.concatenate(f.loops)
    nxt = np.concatenate([np.roll(L, -1) for L in f.loops])
    lid = np.concatenate([np.full(L.size, k) for k, L in enumerate(f.loops)])
    return v, nxt, lid


def _facing(V: np.ndarray, f, tree, lid: np.ndarray, loop_of_p: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Mask of the points ``Q`` (3D) whose nearest boundary vertex of ``f`` (``tree`` over
    its border, loop indices ``lid``) lies on the loop ``loop_of_p``: the pair faces the
    gap from that loop (not across the fragment from another of its loops)."""
    return lid[tree.query(Q)[1]] == loop_of_p


def gap_pairs(V: np.ndarray, frs: list, max_gap: float) -> list:
    """Pairs across the gaps: every boundary vertex of a fragment within ``max_gap``
    (model units) of another fragment's boundary, with its nearest vertex there, when
    that vertex's nearest boundary vertex of the first fragment is on the same loop.
    Returns ``[(i, j, a, b)]``, local vertex arrays ``a`` of fragment ``i`` and ``b`` of ``j``."""
    from scipy.spatial import cKDTree

    out = []
    bords = [_border(f) for f in frs]
    trees = [cKDTree(V[f.vertices[b[0]]]) for f, b in zip(frs, bords)]
    for i, f in enumerate(frs):  # a few fragments
        bv, _, lid = bords[i]
        P = V[f.vertices[bv]]
        for j, t in enumerate(trees):
            if j == i:
                continue
            d, idx = t.query(P, distance_upper_bound=max_gap)
            ok = np.nonzero(np.isfinite(d))[0]
            if ok.size:
                q = bords[j][0][idx[ok]]
                ok = ok[_facing(V, f, trees[i], lid, lid[ok], V[frs[j].vertices[q]])]
                if ok.size:
                    out.append((i, j, bv[ok], bords[j][0][idx[ok]]))
    return out


def refine_placements(V: np.ndarray, frs: list, max_gap: float) -> None:
    """Refine the placements on the gaps (in place): the similarities ``(a_i, b_i)`` of all
    fragments but the largest (kept as fitted: the gauge) minimize, over the pairs
    ``(p ∈ i, q ∈ j)`` across the gaps, ``|a_j z_q + b_j - a_i (z_p + δ_p) - b_i|²`` with
    ``δ_p = J_p⁺ (x_q - x_p)`` the 3D offset across the gap in ``i``'s own parameter
    space (``J_p`` the map's Jacobian at ``p``).  The borders then face each other as in
    3D, at the gap's width, like jigsaw pieces; linear least squares in complex
    numbers."""
    pairs = gap_pairs(V, frs, max_gap)
    if not pairs:
        return
    nf = len(frs)
    g = int(np.argmax([f.faces.size for f in frs]))
    coef = [np.exp(1j * np.radians(f.placement.rotation_deg)) * f.placement.scale for f in frs]
    rows_a, rows_b, rows_c, rows_d = [], [], [], []  # per pair: unknown columns and coefficients
    J = [vertex_jacobians(V[f.vertices], f.uv_own, f.F) for f in frs]
    for i, j, p, q in pairs:  # a few fragment pairs, vectorized over the vertex pairs
        Jp = J[i][p]                                             # (r, 3, 2)
        d = V[frs[j].vertices[q]] - V[frs[i].vertices[p]]        # (r, 3)
        JtJ = np.einsum("rki,rkj->rij", Jp, Jp)
        rhs = np.einsum("rki,rk->ri", Jp, d)
        delta = np.linalg.solve(JtJ + 1e-12 * np.eye(2), rhs[..., None])[..., 0]
        zq = frs[j].uv_own[q] @ np.array([1.0, 1j])
        zp = (frs[i].uv_own[p] + delta) @ np.array([1.0, 1j])
        rows_a.append(np.full(p.size, i))
        rows_b.append(np.full(p.size, j))
        rows_c.append(zp)
        rows_d.append(zq)
    I, Jj = np.concatenate(rows_a), np.concatenate(rows_b)
    zp, zq = np.concatenate(rows_c), np.concatenate(rows_d)
    r = I.size
    M = np.zeros((r, 2 * nf), dtype=np.complex128)
    ar = np.arange(r)
    M[ar, 2 * Jj] = zq
    M[ar, 2 * Jj + 1] = 1.0
    M[ar, 2 * I] -= zp
    M[ar, 2 * I + 1] -= 1.0
    x_g = np.array([coef[g], complex(*frs[g].placement.translation)])
    cols = np.r_[0:2 * g, 2 * g + 2:2 * nf]
    rhs = -M[:, 2 * g:2 * g + 2] @ x_g
    sol = np.linalg.lstsq(M[:, cols], rhs, rcond=None)[0]
    x = np.zeros(2 * nf, dtype=np.complex128)
    x[cols] = sol
    x[2 * g:2 * g + 2] = x_g
    for k, f in enumerate(frs):  # a few fragments
        if k == g or abs(x[2 * k]) == 0:
            continue
        f.placement = Similarity.from_complex(x[2 * k], x[2 * k + 1])
        f.uv = f.placement.apply(f.uv_own)


def bridging_triangles(V: np.ndarray, frs: list, max_gap: float, off: np.ndarray) -> np.ndarray:
    """Triangles across the gaps, in stacked ids (fragment ``i``'s local vertex ``j`` is
    ``off[i] + j``): for every outer-border edge ``p -> p'`` of a fragment within
    ``max_gap`` (model units) of another fragment, ``(p', p, q)`` with ``q`` the other
    fragments' outer-border vertex nearest to the edge's midpoint.  They lie on the
    gap's side of the edge, oriented like the fragments' faces; they overlap each
    other (they only couple the fragments' maps, see :func:`joint_lscm`)."""
    from scipy.spatial import cKDTree

    out = []
    bords = [_border(f) for f in frs]
    for i, f in enumerate(frs):  # a few fragments
        others = [j for j in range(len(frs)) if j != i]
        ids = np.concatenate([off[j] + bords[j][0] for j in others])
        gv = np.concatenate([frs[j].vertices[bords[j][0]] for j in others])
        p, p2, lid = bords[i]
        mid = 0.5 * (V[f.vertices[p]] + V[f.vertices[p2]])
        d, k = cKDTree(V[gv]).query(mid, distance_upper_bound=max_gap)
        ok = np.isfinite(d)
        ok[ok] = _facing(V, f, cKDTree(V[f.vertices[p]]), lid, lid[ok], V[gv[k[ok]]])
        T = np.c_[p2[ok], p[ok]]
        Q = gv[k[ok]]
        # only the triangles that lie on the gap's side, facing like the fragment
        Nv = vertex_normals(V[f.vertices], f.F)
        nt = np.cross(V[f.vertices[T[:, 1]]] - V[f.vertices[T[:, 0]]], V[Q] - V[f.vertices[T[:, 0]]])
        nt /= np.maximum(np.linalg.norm(nt, axis=1, keepdims=True), 1e-300)
        good = np.einsum("ij,ij->i", nt, Nv[T[:, 0]] + Nv[T[:, 1]]) > 0.5 * np.linalg.norm(
            Nv[T[:, 0]] + Nv[T[:, 1]], axis=1)
        out.append(np.c_[off[i] + T[good], ids[k[ok]][good]])
    return np.vstack(out) if out else np.zeros((0, 3), dtype=np.int64)


def joint_lscm(V: np.ndarray, frs: list, max_gap: float, backend: str = "superlu",
               bridge_weight: float = 1.0) -> None:
    """One LSCM map of all the fragments of a group (in place): the conformal energy of
    their faces plus that of the :func:`bridging_triangles` across the gaps, with two
    far-apart border vertices of the largest fragment pinned where its placement put
    them; the bridge's terms weigh ``bridge_weight`` times a face's, so the gap keeps its
    3D shape where the fragments' maps would rather bend into it.  The bridge stands for the missing surface, so the fragments come out
    arranged as in 3D: the "LSCM of a coarse bridging mesh" proxy.  Raises
    :class:`ParameterizationError` when a fragment's faces flip."""
    from .parameterize import farthest_boundary_pair

    off = np.r_[0, np.cumsum([f.vertices.size for f in frs])]
    gv = np.concatenate([f.vertices for f in frs])
    # the copies of one mesh vertex (fragments that share it, a pinched vertex) are one
    # unknown: the fragments touch there in the common parameter space too
    uniq, inv = np.unique(gv, return_inverse=True)
    S = int(uniq.size)
    Xs = V[uniq]
    Fs = inv[np.vstack([f.F + off[i] for i, f in enumerate(frs)])]
    B = bridging_triangles(V, frs, max_gap, off)
    if B.shape[0] == 0:
        raise ParameterizationError("no bridging triangle across the gaps")
    M = lscm_matrix(Xs, np.vstack([Fs, inv[B]]), S, weights=np.r_[np.ones(Fs.shape[0]),
                                                                   np.full(B.shape[0], float(bridge_weight))]).tocsc()
    g = int(np.argmax([f.faces.size for f in frs]))
    a, b = farthest_boundary_pair(V[frs[g].vertices], frs[g].outer)
    pins = inv[np.array([off[g] + a, off[g] + b])]
    if pins[0] == pins[1]:
        raise ParameterizationError("the joint LSCM's two pinned vertices are one")
    UV = lscm_pinned_solve(M, pins, frs[g].uv[[a, b]], backend=backend)[inv]
    for i, f in enumerate(frs):  # a few fragments
        uv = UV[off[i]:off[i + 1]]
        check_parameterization(uv, f.F, what=f"the joint LSCM of component {f.component}")
        f.uv = uv
        f.placement = fit_similarity(f.uv_own, uv, np.ones(uv.shape[0]))
        f.parameterization = "joint_lscm"


def fragment_polygon(f):
    """The fragment's region in the common parameter space: its outer loop with its inner
    loops as holes (so a fragment can lie in another's hole), or the outer loop alone
    when the loops overlap there.  Returns ``(polygon, loops used)``."""
    import shapely
    inner = [L for L in f.loops if L is not f.outer and not np.array_equal(L, f.outer)]
    if inner:
        poly = shapely.Polygon(f.uv[f.outer], [f.uv[L] for L in inner if L.size >= 3])
        if poly.is_valid:
            return poly, [f.outer] + [L for L in inner if L.size >= 3]
    poly = shapely.Polygon(f.uv[f.outer])
    if not poly.is_valid:  # an outline that touches itself (at a pinched vertex's copies)
        poly = shapely.union_all([g for g in getattr(shapely.make_valid(poly), "geoms", [shapely.make_valid(poly)])
                                  if g.geom_type in ("Polygon", "MultiPolygon")])
    return poly, [f.outer]


def _overlap(frs: list) -> bool:
    polys = [fragment_polygon(f)[0] for f in frs]
    if not all(p.is_valid for p in polys):
        return True
    for i in range(len(polys)):  # pairs of a few fragments
        for j in range(i + 1, len(polys)):
            inter = polys[i].intersection(polys[j]).area
            if inter > 1e-9 * min(polys[i].area, polys[j].area):
                return True
    return False


# ----------------------------------------------------------------------------- gap region
def _resample_open(P: np.ndarray, spacing: float) -> np.ndarray:
    """Interior points at equal arc length ``≈ spacing`` along the open polyline ``P``
    (its two ends excluded)."""
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    cum = np.r_[0.0, np.cumsum(seg)]
    total = float(cum[-1])
    m = max(int(np.round(total / spacing)), 1)
    t = np.arange(1, m) * (total / m)
    return np.c_[np.interp(t, cum, P[:, 0]), np.interp(t, cum, P[:, 1])]


def gap_outlines(frs: list, closing_uv: float, spacing: float, margin: float) -> list:
    """The gap regions between the placed fragments: the parts of ``closing(U) − U``
    that touch two fragments or more, each as a list of rings (exterior first), every
    ring a list of ``(fragment, local vertex)`` pairs for old vertices and ``(u, v)``
    arrays for new ones, in order."""
    import shapely
    from scipy.spatial import cKDTree

    pr = [fragment_polygon(f) for f in frs]
    polys = [p for p, _ in pr]
    U = shapely.union_all(polys)
    C = shapely.union(U.buffer(closing_uv, quad_segs=16).buffer(-closing_uv, quad_segs=16), U)
    G = shapely.difference(C, U)
    parts = list(G.geoms) if hasattr(G, "geoms") else [G]
    rings_used = [np.concatenate(r) for _, r in pr]
    P_all = np.vstack([f.uv[r] for f, r in zip(frs, rings_used)])
    owner = np.concatenate([np.full(r.size, i) for i, r in enumerate(rings_used)])
    local = np.concatenate(rings_used)
    tree = cKDTree(P_all)
    span = float(np.max(P_all.max(0) - P_all.min(0)))
    tol = 1e-9 * span
    boundary = U.boundary
    out = []
    for g in parts:  # the gap regions (a few)
        if g.is_empty or g.geom_type != "Polygon" or g.area <= 1e-9 * U.area:
            continue
        rings = []
        touched = set()
        for ring in [g.exterior] + list(g.interiors):  # exterior then holes
            X = np.asarray(ring.coords, dtype=np.float64)[:-1]
            d, idx = tree.query(X)
            old = d <= tol
            touched.update(owner[idx[old]].tolist())
            near = ~old & (shapely.distance(shapely.points(X), boundary) < margin)
            keep = old | ~near
            X, old, idx = X[keep], old[keep], idx[keep]
            if not old.any():  # a ring that touches no fragment: resample it whole
                rings.append([("new", p) for p in resample_closed(X, spacing)])
                continue
            s = int(np.argmax(old))  # start at an old vertex
            X, old, idx = np.roll(X, -s, axis=0), np.roll(old, -s), np.roll(idx, -s)
            seq = []
            i, L = 0, X.shape[0]
            while i < L:  # walks the ring's runs of old and new points (a few runs)
                if old[i]:
                    seq.append(("old", (int(owner[idx[i]]), int(local[idx[i]]))))
                    i += 1
                    continue
                j = i
                while j < L and not old[j]:
                    j += 1
                a = X[i - 1]
                b = X[j % L] if j < L else X[0]
                run = np.vstack([a, X[i:j], b])
                for p in _resample_open(run, spacing):
                    seq.append(("new", p))
                i = j
            rings.append(seq)
        if len(touched) >= 2:
            out.append({"rings": rings, "fragments": sorted(touched), "area": float(g.area)})
    return out


# ----------------------------------------------------------------------------- operator
def blend_group(V: np.ndarray, F: np.ndarray, labels: np.ndarray, comps: list, *,
                options: BlendOptions, placements: dict | None = None,
                attributes: np.ndarray | None = None, cache: dict | None = None) -> BlendResult:
    """Blend the fragments ``comps`` (component labels ``labels`` of the faces ``F``) into
    one surface.  See the module docstring.  ``placements``: the manual similarities
    ``{component: Similarity}`` (default: fitted).  ``attributes``: optional ``(n, d)``
    per-vertex values (colours) that the new vertices get harmonically.  ``cache``: see
    :func:`build_fragments` (the fragments' own maps, reused between calls on one mesh).

    Raises TopologyError, ParameterizationError, TriangulationError, OptimizationError.
    """
    V, F = checked_mesh(V, F, "blend_group")
    n = V.shape[0]
    if not (options.max_gap > 0 and np.isfinite(options.max_gap)):
        raise ConfigError(f"the blend's max gap must be positive, got {options.max_gap!r}")
    frs, info = build_fragments(V, F, labels, comps, options.max_gap, options, placements, cache)
    # stacked local ids: fragment i's local vertex j is off[i] + j
    off = np.r_[0, np.cumsum([f.vertices.size for f in frs])]
    S = int(off[-1])
    UVs = np.vstack([f.uv for f in frs])
    Xs = V[np.concatenate([f.vertices for f in frs])]
    Fs = np.vstack([f.F + off[i] for i, f in enumerate(frs)])
    gvert = np.concatenate([f.vertices for f in frs])
    # the spacing: the median uv edge of the outer borders
    edges = np.concatenate([np.linalg.norm(f.uv[f.outer] - f.uv[np.roll(f.outer, -1)], axis=1) for f in frs])
    h = options.spacing_scale * float(np.median(edges))
    scale = float(np.median([f.placement.scale for f in frs]))  # uv units per model unit (LSCM: ~1)
    closing = options.closing_scale * options.max_gap * scale
    gaps = gap_outlines(frs, closing, h, options.margin_rel_spacing * h)
    if not gaps:
        raise TriangulationError(f"no gap region between components {comps} in the common parameter space "
                                 f"(closing radius {closing:.3g} uv)")
    pts_old, pts_new, segs, holes, outlines = [], [], [], [], []
    seen: dict = {}
    tol_uv = 1e-9 * float(np.max(UVs.max(0) - UVs.min(0)))
    frag_touch = set()
    nseg_base = 0
    rings_all = []
    for gp in gaps:  # the gap regions (a few)
        frag_touch.update(gp["fragments"])
        for r_i, ring in enumerate(gp["rings"]):
            ids = []
            for kind, val in ring:  # the ring's vertices
                if kind == "old":
                    sid = int(off[val[0]] + val[1])
                    # one outline point per mesh vertex where its copies coincide in uv
                    # (fragments that touch there); copies apart in uv stay apart
                    key = (int(gvert[sid]), tuple(np.round(UVs[sid] / tol_uv).astype(np.int64)))
                    if key not in seen:
                        seen[key] = len(pts_old)
                        pts_old.append(sid)
                    ids.append(("o", seen[key]))
                else:
                    pts_new.append(val)
                    ids.append(("n", len(pts_new) - 1))
            rings_all.append(ids)
            if r_i > 0:
                ring_uv = np.array([UVs[pts_old[i]] if k == "o" else pts_new[i] for k, i in ids])
                holes.append(point_inside(ring_uv))
    n_old = len(pts_old)
    old_sid = np.asarray(pts_old, dtype=np.int64)
    new_uv = np.asarray(pts_new, dtype=np.float64).reshape(-1, 2)
    pts = np.vstack([UVs[old_sid], new_uv])
    for ids in rings_all:  # rings (a few)
        g = np.array([i if k == "o" else n_old + i for k, i in ids], dtype=np.int64)
        if g.size < 3:
            raise TriangulationError("a gap outline has fewer than 3 vertices")
        P = pts[g]
        if polygon_self_intersections(P):
            raise TriangulationError("a gap outline intersects itself in the common parameter space")
        segs.append(np.c_[g, np.roll(g, -1)])
        outlines.append(P)
        nseg_base += g.size
    seg = np.vstack(segs)
    # target area: the fragments' faces along the gap (paper step 4)
    near = ring_faces(Fs, S, old_sid, options.local_rings)
    A = np.abs(signed_areas(UVs, Fs))
    target = options.area_scale * float(np.mean(A[near]))
    frame = np.vstack(outlines)
    est = sum(abs(polygon_signed_area(o)) for o in outlines) / max(target, 1e-300) / 2.0
    if est > options.max_new_vertices:
        raise TriangulationError(f"the blend would get about {int(est)} new vertices, above "
                                 f"max_new_vertices={options.max_new_vertices}")
    Vout, T = _run_triangle(pts, seg, frame, target, options.min_angle_deg,
                            hole=np.asarray(holes) if holes else None)
    used = np.zeros(Vout.shape[0], dtype=bool)
    used[T.reshape(-1)] = True
    if not used[:pts.shape[0]].all():
        raise TriangulationError("the gap's triangulation misses outline vertices")
    # fragments that share a vertex (vertex-connected, or a pinched vertex split into
    # copies) put two copies of it on the outline: triangles joining copies of one vertex
    # are degenerate in 3D and are dropped, with the new vertices only they used
    gpre = np.r_[gvert[old_sid], -1 - np.arange(Vout.shape[0] - n_old)]
    G3 = np.sort(gpre[T], axis=1)
    deg = (G3[:, 0] == G3[:, 1]) | (G3[:, 1] == G3[:, 2])
    dropped = int(deg.sum())
    if dropped:
        T = T[~deg]
        keep = np.zeros(Vout.shape[0], dtype=bool)
        keep[:n_old] = True
        keep[T.reshape(-1)] = True
        remap = np.cumsum(keep) - 1
        T, Vout = remap[T], Vout[keep]
    k = Vout.shape[0] - n_old
    # local system: stacked fragment vertices (0..S-1), then the new ones (S..S+k-1)
    lid = np.r_[old_sid, S + np.arange(k)]
    Tl = lid[T]
    UVl = np.vstack([UVs, Vout[n_old:]])
    # gap faces with three old vertices of one fragment that already form one of its faces
    # would duplicate it; the triangulation lies outside the fragments, so this is a check
    allold = np.all(Tl < S, axis=1)
    if allold.any():
        key = lambda T3: (lambda s: (s[:, 0] * S + s[:, 1]) * S + s[:, 2])(np.sort(T3, axis=1))
        if np.isin(key(Tl[allold]), key(Fs[ring_faces(Fs, S, old_sid, 1)])).any():
            raise TriangulationError("the gap's triangulation repeats a fragment face")
    # initial guess: gradient-domain interpolation from the fragments' Jacobians
    Jv = np.vstack([vertex_jacobians(V[f.vertices], f.uv, f.F) for f in frs])
    Xb = np.zeros((n_old + k, 3))
    Xb[:n_old] = Xs[old_sid]
    Jb = np.zeros((n_old + k, 3, 2))
    Jb[:n_old] = Jv[old_sid]
    fixed = np.r_[np.ones(n_old, dtype=bool), np.zeros(k, dtype=bool)]
    X0 = poisson_extrapolation(Vout, T, Xb, Jb, fixed, backend=options.backend)[n_old:]
    # the MES system: the fragments' faces along the gap (fixed vertices) and the gap
    ring = ring_faces(Fs, S, old_sid, 1)
    oldF = Fs[ring]
    vids = np.unique(np.concatenate([oldF.reshape(-1), old_sid]))
    nl = vids.size
    lmap = np.full(S + k, -1, dtype=np.int64)
    lmap[vids] = np.arange(nl)
    lmap[S:] = nl + np.arange(k)
    Fsys = np.vstack([lmap[oldF], lmap[Tl]])
    Xsys = np.vstack([Xs[vids], X0])
    Usys = np.vstack([UVs[vids], Vout[n_old:]])
    free = np.r_[np.zeros(nl, dtype=bool), np.ones(k, dtype=bool)]
    if free.sum() == 0:
        raise TriangulationError("the gap's triangulation has no inner vertex to optimize")
    # a new vertex in no interior edge's stencil (a triangle hanging at a corner of the
    # outline) carries no energy term: it stays at the initial guess
    covered = np.zeros(Xsys.shape[0], dtype=bool)
    covered[interior_edge_stencils(Fsys, Xsys.shape[0]).ijkl.reshape(-1)] = True
    free &= covered
    res = minimize_mes(Xsys, Usys, Fsys, free, **minimize_kwargs(options))
    X = res.X[nl:]
    ang = triangle_min_angles(np.vstack([Xs, X]), Tl)
    if ang.size and not np.min(ang) >= options.min_new_angle_deg:
        raise TriangulationError(f"the blended surface has degenerate triangles (min angle {np.min(ang):.2g}° "
                                 f"< min_new_angle_deg={options.min_new_angle_deg})")
    gmap = np.r_[gvert, n + np.arange(k)]
    faces = gmap[Tl]
    # report figures
    rim = np.unique(gvert[old_sid])
    d_gap = _gap_widths(V, frs, old_sid, off)
    XU = np.vstack([Xs, X])
    dist_new = conformal_distortion(XU, UVl, Tl)
    dist_frag = conformal_distortion(Xs, UVs, Fs)
    flipped_uv = int(np.sum(signed_areas(UVl, np.vstack([Fs, Tl])) <= 0))
    info.update({
        "fragments_in_gaps": sorted(int(frs[i].component) for i in frag_touch),
        "gap_regions": len(gaps), "gap_holes": len(holes), "dropped_degenerate_triangles": dropped,
        "gap_width": d_gap, "spacing_uv": h, "closing_radius_uv": closing,
        "new_vertices": int(k), "new_faces": int(faces.shape[0]),
        "outline_new_vertices": int(new_uv.shape[0]),
        "energy_initial": float(res.energy_initial), "energy_final": float(res.energy_final),
        "conformal_distortion_new_faces": summarize(dist_new),
        "conformal_distortion_fragments": summarize(dist_frag),
        "flipped_uv_triangles": flipped_uv,
        "new_triangle_min_angle_deg": summarize(ang),
        "flipped_fragments": [int(f.component) for f in frs if f.flipped],
    })
    att = None
    if attributes is not None:
        vals = np.zeros((n_old + k, attributes.shape[1]))
        vals[:n_old] = np.asarray(attributes, float)[gvert[old_sid]]
        att = harmonic_interpolation(Vout, T, vals, ~fixed)[n_old:]
    info["attributes"] = att
    flip = np.concatenate([f.faces for f in frs if f.flipped]) if any(f.flipped for f in frs) \
        else np.zeros(0, dtype=np.int64)
    return BlendResult(components=[int(c) for c in comps], points=X, uv=Vout[n_old:], faces=faces,
                       flip_faces=flip, fragments=frs, gap_rim=rim, optimizer=res, initial_points=X0,
                       target_area=target, outline_uv=outlines, local_uv=UVl,
                       local_faces=np.vstack([Fs, Tl]), local_vertices=gmap, info=info)


def _gap_widths(V: np.ndarray, frs: list, old_sid: np.ndarray, off: np.ndarray) -> dict:
    """3D distance from every rim vertex of the gap to the nearest boundary vertex of
    another fragment: the gap's width, model units."""
    from scipy.spatial import cKDTree

    which = np.searchsorted(off, old_sid, side="right") - 1
    gl = np.concatenate([f.vertices for f in frs])[old_sid]
    d = np.full(old_sid.size, np.inf)
    for i, f in enumerate(frs):  # a few fragments
        mine = which == i
        others = [g for j, g in enumerate(frs) if j != i]
        if not mine.any() or not others:
            continue
        P = V[np.concatenate([g.vertices[_border(g)[0]] for g in others])]
        d[mine] = cKDTree(P).query(V[gl[mine]])[0]
    d = d[np.isfinite(d)]
    if d.size == 0:
        return {"min": None, "median": None, "max": None}
    return {"min": float(d.min()), "median": float(np.median(d)), "max": float(d.max())}
