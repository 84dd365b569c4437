"""An automatic atlas: cut any mesh into disc charts with bounded LSCM distortion.

DDE needs a parameterization, so the paper works on topological discs and asks, in its
"future research", for an automatically generated atlas.  This one:

1. **Seeds** per edge-connected component, ``ceil(faces / target_chart_faces)`` of them,
   by farthest-point sampling of the face centroids (Euclidean, incremental: one
   vectorized distance update per seed).
2. **Growing**: one multi-source Dijkstra on the dual graph (faces joined across their
   edges) with edge costs ``|c_i - c_j| · (1 + normal_weight · (1 - n_i·n_j))``, so charts
   grow along flat regions and stop at creases (in the spirit of variational shape
   approximation); every face joins its nearest seed (scipy's C Dijkstra, run once).
3. **Checks and splits**: a chart must be a topological disc (one component, Euler
   characteristic 1 after its pinched vertices are split, one boundary loop), and its
   LSCM must be finite, flip-free and below ``max_conformal_distortion`` (the p95 of
   σmax/σmin).  A chart that is not is grown again from two seeds (its farthest pair)
   and checked again; a chart too small to split (``2 · min_chart_faces``) whose LSCM
   flips gets a flip-free map instead (Tutte's embedding refined by SLIM on the
   symmetric Dirichlet energy, :func:`dde.parameterize.slim_map`); one that still
   fails is reported with its reason.

Arrays in, arrays out.  Returns per-face chart labels and, per chart, its faces, its
UVs and its distortion; ``atlas_report`` summarizes it (charts, distortion, seam
length, time).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .errors import DDEError
from .metrics import conformal_distortion
from .parameterize import lscm, slim_map
from .topology import face_components, local_chart, unique_edges


@dataclass
class Chart:
    faces: np.ndarray        # (m_c,) face ids
    vertices: np.ndarray     # (n_c,) vertex id of each local vertex (pinched ones repeated)
    F: np.ndarray            # (m_c, 3) local faces
    UV: np.ndarray | None    # (n_c, 2) LSCM, None when it failed
    distortion_p95: float
    distortion_max: float
    reason: str = ""         # why it is not valid ("" when it is)
    method: str = ""         # "lscm" or "slim" (the fallback for a chart too small to split)


@dataclass
class Atlas:
    labels: np.ndarray               # (m,) chart of every face
    charts: list = field(default_factory=list)
    seconds: float = 0.0
    seam_length: float = 0.0         # total length of the edges between two charts, model units
    splits: int = 0


def dual_graph(V: np.ndarray, F: np.ndarray, normal_weight: float) -> sp.csr_matrix:
    """Faces joined across their interior edges, weighted by the centroid distance times
    ``1 + normal_weight (1 - n_i·n_j)``."""
    m = F.shape[0]
    E, counts, he_edge = unique_edges(F)
    inner = np.nonzero(counts == 2)[0]
    order = np.argsort(he_edge, kind="stable")
    he_sorted = order[np.isin(he_edge[order], inner)]
    f = he_sorted // 3
    a, b = f[0::2], f[1::2]  # the two faces of every interior edge (2 half-edges each)
    c = V[F].mean(axis=1)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    w = np.linalg.norm(c[a] - c[b], axis=1) * (1.0 + normal_weight * (1.0 - np.einsum("ij,ij->i", n[a], n[b])))
    w = np.maximum(w, 1e-12)
    G = sp.csr_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(m, m))
    return G


def farthest_seeds(C: np.ndarray, k: int, start: int = 0) -> np.ndarray:
    """``k`` indices of points ``C`` by farthest-point sampling (Euclidean)."""
    k = max(1, min(int(k), C.shape[0]))
    seeds = [int(start)]
    d = np.linalg.norm(C - C[start], axis=1)
    for _ in range(k - 1):  # one vectorized update per seed
        s = int(np.argmax(d))
        seeds.append(s)
        d = np.minimum(d, np.linalg.norm(C - C[s], axis=1))
    return np.asarray(seeds, dtype=np.int64)


def grow(G: sp.csr_matrix, faces: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Label of the nearest seed (by the dual-graph distance) of every face in ``faces``
    (a connected subset), through one multi-source Dijkstra on the induced subgraph."""
    sub = G[faces][:, faces]
    pos = np.searchsorted(faces, seeds)
    _, _, src = dijkstra(sub, directed=False, indices=pos, min_only=True, return_predecessors=True)
    lab = np.searchsorted(pos, src) if np.all(np.diff(pos) > 0) else _rank(pos, src)
    lab[src < 0] = 0  # unreachable (cannot happen in a connected subset)
    return lab


def _rank(pos: np.ndarray, src: np.ndarray) -> np.ndarray:
    order = np.argsort(pos)
    r = np.searchsorted(pos[order], src)
    return order[np.minimum(r, order.size - 1)]


def _chart(V: np.ndarray, F: np.ndarray, faces: np.ndarray, max_distortion: float,
           fallback: bool = False) -> Chart:
    lc = local_chart(F, faces)
    F2, verts, ncomp, loops, chi = lc.F, lc.vertices, lc.components, lc.loops, lc.euler
    ch = Chart(faces=faces, vertices=verts, F=F2, UV=None, distortion_p95=np.inf, distortion_max=np.inf)
    if ncomp != 1 or chi != 1 or len(loops) != 1:
        ch.reason = f"not a disc (components {ncomp}, χ {chi}, boundary loops {len(loops)})"
        return ch
    try:
        UV = lscm(V[verts], F2)
        ch.method = "lscm"
    except DDEError as exc:
        if not fallback:
            ch.reason = f"LSCM: {exc.message}"
            return ch
        try:  # the chart cannot get smaller: a flip-free map
            UV = slim_map(V[verts], F2)
            ch.method = "slim"
        except DDEError as exc2:
            ch.reason = f"LSCM: {exc.message}; {exc2.message}"
            return ch
    d = conformal_distortion(V[verts], UV, F2)
    d = d[np.isfinite(d)]
    ch.UV = UV
    ch.distortion_p95 = float(np.percentile(d, 95)) if d.size else np.inf
    ch.distortion_max = float(d.max()) if d.size else np.inf
    if ch.distortion_p95 > max_distortion:
        ch.reason = f"distortion p95 {ch.distortion_p95:.3g} > max_conformal_distortion={max_distortion:g}"
    return ch


def build_atlas(V: np.ndarray, F: np.ndarray, *, target_chart_faces: int = 20000, normal_weight: float = 4.0,
                max_conformal_distortion: float = 4.0, min_chart_faces: int = 50,
                max_splits: int = 10000) -> Atlas:
    """Cut ``(V, F)`` into disc charts (see the module docstring).  Every face gets a
    chart; charts that are still not valid at ``min_chart_faces`` keep their reason."""
    t0 = time.perf_counter()
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    m = F.shape[0]
    G = dual_graph(V, F, normal_weight)
    C = V[F].mean(axis=1)
    ncomp, comp = face_components(F, V.shape[0])
    labels = np.full(m, -1, dtype=np.int64)
    queue = []
    for k in range(ncomp):  # one iteration per component
        faces = np.nonzero(comp == k)[0]
        s = farthest_seeds(C[faces], int(np.ceil(faces.size / max(target_chart_faces, 1))))
        lab = grow(G, faces, faces[s]) if s.size > 1 else np.zeros(faces.size, dtype=np.int64)
        for j in range(s.size):  # one iteration per chart of the component
            queue.append(faces[lab == j])
    charts, splits = [], 0
    while queue:  # check every chart; split the bad ones in two and check the halves
        faces = np.sort(queue.pop())
        if faces.size == 0:
            continue
        can_split = faces.size >= 2 * min_chart_faces and splits < max_splits
        ch = _chart(V, F, faces, max_conformal_distortion, fallback=not can_split)
        if ch.reason.startswith("not a disc") and faces.size >= 4 and splits < max_splits:
            can_split = True  # the topology must be fixed, whatever the size
        if ch.reason and can_split:
            c = C[faces]
            a = int(np.argmax(np.linalg.norm(c - c.mean(axis=0), axis=1)))
            b = int(np.argmax(np.linalg.norm(c - c[a], axis=1)))
            nc, sub = face_components(F[faces], V.shape[0])
            if nc > 1:  # a disconnected region: its pieces first
                queue += [faces[sub == i] for i in range(nc)]
            else:
                lab = grow(G, faces, faces[np.array([a, b])])
                if lab.min() == lab.max():  # cannot split (a degenerate region): keep it
                    charts.append(ch)
                    continue
                queue += [faces[lab == 0], faces[lab == 1]]
            splits += 1
            continue
        charts.append(ch)
    for i, ch in enumerate(charts):  # final numbering
        labels[ch.faces] = i
    # seam length: edges whose two faces lie in different charts
    E, counts, he_edge = unique_edges(F)
    fa = np.full(E.shape[0], -1, dtype=np.int64)
    fb = np.full(E.shape[0], -1, dtype=np.int64)
    f = np.arange(3 * m) // 3
    fa[he_edge[::-1]] = f[::-1]
    fb[he_edge] = f
    seam = (counts == 2) & (labels[fa] != labels[fb])
    length = float(np.linalg.norm(V[E[seam, 0]] - V[E[seam, 1]], axis=1).sum())
    return Atlas(labels=labels, charts=charts, seconds=time.perf_counter() - t0, seam_length=length,
                 splits=splits)


def atlas_report(atlas: Atlas, diag: float) -> dict:
    valid = [c for c in atlas.charts if not c.reason]
    d95 = np.array([c.distortion_p95 for c in valid]) if valid else np.zeros(0)
    return {"charts": len(atlas.charts), "valid_charts": len(valid),
            "slim_charts": sum(c.method == "slim" for c in atlas.charts),
            "invalid": [{"faces": int(c.faces.size), "reason": c.reason} for c in atlas.charts if c.reason][:20],
            "distortion_p95_max": float(d95.max()) if d95.size else None,
            "distortion_p95_median": float(np.median(d95)) if d95.size else None,
            "distortion_max": float(max(c.distortion_max for c in valid)) if valid else None,
            "chart_faces_min": int(min(c.faces.size for c in atlas.charts)) if atlas.charts else 0,
            "chart_faces_max": int(max(c.faces.size for c in atlas.charts)) if atlas.charts else 0,
            "seam_length": atlas.seam_length, "seam_length_rel_diag": atlas.seam_length / max(diag, 1e-300),
            "splits": atlas.splits, "seconds": atlas.seconds}


def atlas_energy(V: np.ndarray, F: np.ndarray, labels: np.ndarray, corner_uv: np.ndarray, *,
                 weighting: str = "consistent", free: np.ndarray | None = None):
    """The §2.3 energy of a whole mesh cut into charts, continuous across the seams.

    Every interior edge ``(i, j)`` with its triangles ``T = (i, j, k)`` and
    ``T' = (j, i, l)`` gets a 2D configuration of its four stencil vertices: the
    chart's parameterization when ``T`` and ``T'`` lie in one chart (``corner_uv``,
    ``(m, 3, 2)``, the uv of every face corner in its chart), and a local unfolding of
    the two 3D triangles when they lie in two (the edge on the x axis, ``k`` above and
    ``l`` below, lengths kept): the continuity condition across a seam.  The energy of
    each edge is then the paper's, on its own configuration, so all charts are
    optimized jointly and a seam costs what any other edge costs.  Returns an
    :class:`~dde.energy.MESEnergy` over the global vertices (edges with a free vertex
    only, when ``free`` is given) and the number of seam edges.
    """
    from .energy import MESEnergy, as_mask
    from .topology import interior_edge_stencils

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    st = interior_edge_stencils(F, V.shape[0])
    ijkl, faces, corner = st.ijkl, st.faces, st.corner
    if free is not None:
        fm = as_mask(free, V.shape[0])
        keep = fm[ijkl].any(axis=1)
        ijkl, faces, corner = ijkl[keep], faces[keep], corner[keep]
    E = ijkl.shape[0]
    fT, fU = faces[:, 0], faces[:, 1]
    pT, pU = corner[:, 0], corner[:, 1]
    seam = labels[fT] != labels[fU]
    P = np.zeros((E, 4, 2))
    # same chart: the chart's uv of i, j, k (from T) and l (from T')
    P[:, 0] = corner_uv[fT, pT]
    P[:, 1] = corner_uv[fT, (pT + 1) % 3]
    P[:, 2] = corner_uv[fT, (pT + 2) % 3]
    P[:, 3] = corner_uv[fU, (pU + 2) % 3]
    if seam.any():  # a local isometric unfolding of the two triangles
        s = np.nonzero(seam)[0]
        Xi, Xj, Xk, Xl = (V[ijkl[s, c]] for c in range(4))
        L = np.linalg.norm(Xj - Xi, axis=1)

        def apex(X):
            a = np.linalg.norm(X - Xi, axis=1)
            b = np.linalg.norm(X - Xj, axis=1)
            x = (L ** 2 + a ** 2 - b ** 2) / (2 * np.maximum(L, 1e-300))
            return x, np.sqrt(np.maximum(a ** 2 - x ** 2, 0.0))
        xk, yk = apex(Xk)
        xl, yl = apex(Xl)
        P[s, 0] = 0.0
        P[s, 1] = np.c_[L, np.zeros(s.size)]
        P[s, 2] = np.c_[xk, yk]
        P[s, 3] = np.c_[xl, -yl]
    # one little two-triangle mesh per edge; its only interior edge is the edge itself
    Fm = np.stack([np.c_[4 * np.arange(E), 4 * np.arange(E) + 1, 4 * np.arange(E) + 2],
                   np.c_[4 * np.arange(E) + 1, 4 * np.arange(E), 4 * np.arange(E) + 3]], 1).reshape(-1, 3)
    en = MESEnergy.build(P.reshape(-1, 2), Fm, weighting=weighting)
    g = ijkl.reshape(-1)  # mini vertex 4e + c is global vertex ijkl[e, c]
    en.stencils = g[en.stencils]
    en.n_vertices = V.shape[0]
    return en, int(seam.sum())
