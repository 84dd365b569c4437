"""Combinatorics of triangle meshes, vectorized with numpy and scipy.sparse.

Conventions
-----------
``F`` is an ``(m, 3)`` integer array of vertex indices.  Half-edge ``h = 3*f + p``
goes from ``F[f, p]`` to ``F[f, (p + 1) % 3]``; its successor inside the face
is ``3*f + (p + 1) % 3``.  A *boundary* half-edge has no twin.

Every function here works on arrays only (no Open3D) and has no Python loop
over vertices, edges or faces: loops run over fan depth or list-ranking
rounds, which are logarithmic or bounded by the vertex valence.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import InvalidMeshError, TopologyError


def halfedges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Source and destination vertex of every half-edge.

    Returns
    -------
    src, dst : (3m,) int arrays, half-edge ``3*f + p`` is ``F[f,p] -> F[f,(p+1)%3]``.
    """
    F = np.asarray(F, dtype=np.int64)
    src = F.reshape(-1)
    dst = F[:, [1, 2, 0]].reshape(-1)
    return src, dst


def next_halfedge(h: np.ndarray) -> np.ndarray:
    """Successor of half-edge ``h`` inside its face."""
    return 3 * (h // 3) + (h % 3 + 1) % 3


def checked_mesh(V, F, where: str, dim: int = 3, *, values: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(V, F)`` as float64 ``(n, dim)`` and int64 ``(m, 3)`` arrays, or
    :class:`~dde.errors.InvalidMeshError` saying, for the function ``where``, what is
    wrong: a shape that is not ``(n, dim)`` / ``(m, 3)``, non-finite positions, face
    indices that are not integers or name no vertex.  The library's entry points call
    it first: libigl's LSCM crashed the process on a negative face index, and numpy
    indexing reads a negative one as counted from the end.  ``values``: more per-vertex
    arrays to check, ``{name: (array, columns)}`` (``UV``: ``(n, 2)``).  O(n + m)."""
    def bad(msg):
        return InvalidMeshError(f"{where}: {msg}" if where else msg)
    try:
        V = np.asarray(V, dtype=np.float64)
        Fa = np.asarray(F)
    except (TypeError, ValueError):
        raise bad("V and F must be arrays of numbers") from None
    if V.ndim != 2 or V.shape[1] != dim:
        raise bad(f"V must be an (n, {dim}) array, got shape {V.shape}")
    if Fa.ndim != 2 or Fa.shape[1] != 3:
        raise bad(f"F must be an (m, 3) array of triangles, got shape {Fa.shape}"
                  + ("; split the polygons into triangles first" if Fa.ndim == 2 and Fa.shape[1] > 3 else ""))
    if Fa.size and not np.issubdtype(Fa.dtype, np.integer):
        if not (np.issubdtype(Fa.dtype, np.number) and np.isfinite(Fa).all() and np.all(Fa == np.round(Fa))):
            raise bad("F must hold integer vertex indices")
    F = Fa.astype(np.int64, copy=False)
    if F.size and (F.min() < 0 or F.max() >= V.shape[0]):
        raise bad(f"{int(np.sum((F < 0) | (F >= V.shape[0])))} face indices name no vertex "
                  f"(range [0, {V.shape[0] - 1}], got {int(F.min())} to {int(F.max())})")
    if not np.isfinite(V).all():
        raise bad(f"{int((~np.isfinite(V).all(axis=1)).sum())} vertices have NaN or Inf coordinates")
    for name, (a, cols) in (values or {}).items():
        if a is None:
            continue
        a = np.asarray(a)
        if a.shape != (V.shape[0], cols):
            raise bad(f"{name} must be an ({V.shape[0]}, {cols}) array, one row per vertex, got shape {a.shape}")
    return V, F


def checked_loop(h, n: int, where: str, what: str = "a hole") -> np.ndarray:
    """A boundary loop (``what``: a hole, the border) as an int64 array of at least three
    vertex indices in ``[0, n)``, or :class:`~dde.errors.InvalidMeshError` naming the
    function ``where`` (the companion of :func:`checked_mesh`)."""
    try:
        a = np.asarray(h)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim != 1 or a.size < 3 or not np.issubdtype(a.dtype, np.integer):
        raise InvalidMeshError(f"{where}: {what} must be a loop of at least 3 integer vertex indices, got "
                               f"{'shape ' + str(a.shape) + ' of ' + str(a.dtype) if a is not None else type(h).__name__}")
    if a.min() < 0 or a.max() >= n:
        raise InvalidMeshError(f"{where}: {what}'s loop names vertices that do not exist "
                               f"({int(a.min())} to {int(a.max())}; the chart has 0 to {n - 1})")
    return a.astype(np.int64, copy=False)


# from this many half-edges on, unique_edges and twins group the half-edges by counting
# sorts in scipy.sparse instead of numpy's comparison sorts (measured crossover: about
# 3,000 faces; at 2M faces unique_edges 5x and twins 3x faster, at 338 faces 3x slower)
SPARSE_EDGES_MIN_HALFEDGES = 20_000


def twins(F: np.ndarray, n_vertices: int | None = None, edges: tuple | None = None) -> np.ndarray:
    """Twin of every half-edge, ``-1`` where there is none.

    A half-edge ``a -> b`` is paired with the half-edge ``b -> a``.  Where a
    directed half-edge occurs more than once (inconsistent orientation or a
    non-manifold edge), :class:`TopologyError` is raised: call
    :func:`edge_face_counts` first to diagnose such meshes.

    The half-edges are grouped by undirected edge: on a large mesh by
    :func:`unique_edges` (no sort) and paired within each group (:func:`_edge_halves`),
    on a small one (below :data:`SPARSE_EDGES_MIN_HALFEDGES`) sorted by edge key, twins
    then neighbours; both give the same twins.  ``edges``: the :func:`unique_edges` of
    ``F`` when the caller has them (then paired from them, whatever the size).  A
    directed half-edge occurs twice exactly when an undirected edge has three or more
    half-edges, or two that start at the same vertex.  ``n_vertices`` only sizes the
    sort keys of the small path; the result does not depend on it.
    """
    src, dst = halfedges(F)
    if src.size == 0:
        return np.full(0, -1, dtype=np.int64)
    if edges is None and src.size < SPARSE_EDGES_MIN_HALFEDGES:  # small: sorted keys, twins are neighbours
        n = int(n_vertices if n_vertices is not None else F.max() + 1)
        key = np.minimum(src, dst) * n + np.maximum(src, dst)
        order = np.argsort(key)
        skey = key[order]
        pair = skey[1:] == skey[:-1]  # order[t] and order[t + 1] are the same undirected edge
        a, b = order[:-1][pair], order[1:][pair]
        if np.any(pair[1:] & pair[:-1]) or np.any(src[a] == src[b]):
            raise TopologyError(
                "a directed edge is used by two faces (inconsistent orientation or non-manifold edge)")
        tw = np.full(src.shape[0], -1, dtype=np.int64)
        tw[a] = b
        tw[b] = a
        return tw
    E, counts, he_edge = unique_edges(F) if edges is None else edges
    if np.any(counts > 2):
        raise TopologyError(
            "a directed edge is used by two faces (inconsistent orientation or non-manifold edge)")
    first, second = _edge_halves(he_edge, E.shape[0])
    two = second >= 0
    if np.any(src[first[two]] == src[second[two]]):
        raise TopologyError(
            "a directed edge is used by two faces (inconsistent orientation or non-manifold edge)")
    h = np.arange(src.size, dtype=np.int64)
    f = first[he_edge]
    return np.where(f == h, second[he_edge], f)


def _edge_halves(he_edge: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Two half-edges of every undirected edge: ``first`` ``(k,)`` (one of its half-edges)
    and ``second`` ``(k,)`` (another one, ``-1`` on a boundary edge), from the edge of
    every half-edge, by two scatters instead of a sort (on 6M half-edges: 0.3 s, where
    the argsort took 1.1 s).  Which of an edge's half-edges is ``first`` is the one
    numpy's scatter keeps (deterministic); on an edge with three or more, ``second`` is
    one of the others."""
    h = np.arange(he_edge.size, dtype=np.int64)
    first = np.empty(k, dtype=np.int64)
    first[he_edge] = h
    other = first[he_edge] != h
    second = np.full(k, -1, dtype=np.int64)
    second[he_edge[other]] = h[other]
    return first, second


def unique_edges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undirected edges and how many faces use each.

    Returns
    -------
    E : (k, 2) int array, sorted vertex pairs ``E[:,0] < E[:,1]``, in lexicographic order.
    counts : (k,) int array, number of faces using each edge.
    he_edge : (3m,) int array, the undirected edge of every half-edge.

    The pairs are counted in a sparse ``(n, n)`` matrix (scipy's COO to CSR conversion is
    a counting sort, rows then columns within a row: no comparison sort), and every
    half-edge finds its edge's position by a lookup in it: on the 2M faces of a
    1M-vertex scan 0.24 s, where ``np.unique`` of the edge keys took 1.27 s (same result).
    Below :data:`SPARSE_EDGES_MIN_HALFEDGES` half-edges ``np.unique`` is used (scipy's
    per-call cost dominates there: 190 µs against 58 µs on 338 faces).
    """
    src, dst = halfedges(F)
    if src.size == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    a = np.minimum(src, dst)
    b = np.maximum(src, dst)
    n = int(b.max()) + 1
    if a.size < SPARSE_EDGES_MIN_HALFEDGES:  # small: np.unique of 1-D keys costs less
        key, inv, counts = np.unique(a * n + b, return_inverse=True, return_counts=True)
        return np.stack([key // n, key % n], 1), counts, inv.reshape(-1)
    idx = np.int32 if max(n, a.size) < np.iinfo(np.int32).max else np.int64
    ai, bi = a.astype(idx), b.astype(idx)
    M = sp.csr_matrix((np.ones(a.size, dtype=np.int64), (ai, bi)), shape=(n, n))
    M.sum_duplicates()  # canonical: sorted indices, one entry per edge holding its count
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(M.indptr))
    E = np.stack([rows, M.indices.astype(np.int64)], 1)
    pos = sp.csr_matrix((np.arange(1, M.nnz + 1, dtype=np.int64), M.indices, M.indptr), shape=(n, n))
    he_edge = np.asarray(pos[ai, bi]).reshape(-1) - 1
    return E, M.data.astype(np.int64), he_edge


def edge_face_counts(F: np.ndarray, edges: tuple | None = None) -> dict:
    """Counts that describe how manifold a mesh is.

    Returns a dict with ``boundary_edges`` (used by one face), ``interior_edges`` (two
    faces with opposite orientation), ``non_manifold_edges`` (three or more faces) and
    ``misoriented_edges`` (two faces that traverse the edge in the same direction).
    ``edges``: the :func:`unique_edges` of ``F`` when the caller already has them.
    """
    E, counts, he_edge = unique_edges(F) if edges is None else edges
    two = counts == 2
    mis = misoriented_edges(F, (E, counts, he_edge))
    return {
        "edges": int(E.shape[0]),
        "boundary_edges": int(np.sum(counts == 1)),
        "interior_edges": int(np.sum(two & ~mis)),
        "non_manifold_edges": int(np.sum(counts > 2)),
        "misoriented_edges": int(np.sum(mis)),
    }


def misoriented_edges(F: np.ndarray, edges: tuple | None = None) -> np.ndarray:
    """Per edge of :func:`unique_edges` (``edges``, when the caller has them): True where
    the edge has two faces that traverse it in the same direction."""
    E, counts, he_edge = unique_edges(F) if edges is None else edges
    src, _ = halfedges(F)
    # an edge with 2 faces is well oriented iff its two half-edges start at different vertices
    first, second = _edge_halves(he_edge, E.shape[0])
    two = counts == 2
    out = np.zeros(E.shape[0], dtype=bool)
    out[two] = src[first[two]] == src[second[two]]
    return out


def is_edge_manifold(F: np.ndarray) -> bool:
    """True when every edge has one or two faces and the orientation is consistent."""
    if len(F) == 0:
        return True
    c = edge_face_counts(F)
    return c["non_manifold_edges"] == 0 and c["misoriented_edges"] == 0


@dataclass(frozen=True)
class EdgeStencils:
    """The interior edges of a mesh with the two triangles around each.

    For edge ``e``, ``T = faces[e,0]`` holds the half-edge ``i -> j`` and
    ``T' = faces[e,1]`` holds ``j -> i``; ``k`` and ``l`` are the vertices opposite
    the edge in ``T`` and ``T'`` (paper, Figure 5).
    """

    ijkl: np.ndarray   # (E, 4) int: i, j, k, l
    faces: np.ndarray  # (E, 2) int: T, T'
    corner: np.ndarray  # (E, 2) int: local index p in T of i, and in T' of j


def interior_edge_stencils(F: np.ndarray, n_vertices: int | None = None) -> EdgeStencils:
    """Interior edges (two faces, consistent orientation) as 4-vertex stencils."""
    F = np.asarray(F, dtype=np.int64)
    tw = twins(F, n_vertices)
    h = np.nonzero(tw > np.arange(tw.size))[0]  # each interior edge once
    t = tw[h]
    fT, pT = np.divmod(h, 3)
    fU, pU = np.divmod(t, 3)
    # on the flat corners, half-edge 3f + p -> its successor and predecessor in the face
    Ff = F.reshape(-1)
    nxt, prv = np.array([1, 1, -2]), np.array([2, -1, -1])
    ijkl = np.empty((h.size, 4), dtype=np.int64)
    ijkl[:, 0] = Ff[h]
    ijkl[:, 1] = Ff[h + nxt[pT]]
    ijkl[:, 2] = Ff[h + prv[pT]]
    ijkl[:, 3] = Ff[t + prv[pU]]
    return EdgeStencils(
        ijkl=ijkl,
        faces=np.stack([fT, fU], 1),
        corner=np.stack([pT, pU], 1),
    )


@dataclass(frozen=True)
class BoundaryLoop:
    """One closed boundary curve, its vertices in the order of the faces' orientation
    (the faces are on the left, the hole on the right)."""

    vertices: np.ndarray   # (L,) int, may repeat a vertex for a figure-eight loop
    halfedges: np.ndarray  # (L,) int, half-edge vertices[t] -> vertices[t+1]


def boundary_loops(F: np.ndarray, n_vertices: int | None = None, tw: np.ndarray | None = None) -> list[BoundaryLoop]:
    """All boundary loops, robust to pinched (non-manifold) vertices.

    At a vertex where several boundary loops meet (a pinched vertex, where two
    fans of faces touch in one point), the outgoing edge is chosen by walking
    around the vertex inside the fan of the incoming edge, so a pinched vertex
    neither merges two loops into one nor splits one loop into several (libigl's
    ``boundary_loop_all`` over-counts there).

    Loops are sorted by decreasing number of edges, ties by smallest vertex index.
    ``tw``: the :func:`twins` of ``F`` when the caller already has them.

    Raises
    ------
    TopologyError
        if the mesh has non-manifold or misoriented edges (clean it first).
    """
    F = np.asarray(F, dtype=np.int64)
    if F.shape[0] == 0:
        return []
    tw = twins(F, n_vertices) if tw is None else tw
    bh = np.nonzero(tw < 0)[0]
    if bh.size == 0:
        return []
    src, dst = halfedges(F)
    # fan walk: succ(i->j) = first boundary half-edge leaving j, rotating from i->j's face
    cur = next_halfedge(bh)
    active = np.ones(bh.size, dtype=bool)
    for _ in range(F.shape[0] + 1):
        t = tw[cur]
        active = t >= 0
        if not active.any():
            break
        cur = np.where(active, next_halfedge(np.where(active, t, 0)), cur)
    else:  # pragma: no cover - a walk cannot be longer than the number of faces
        raise TopologyError("boundary walk did not terminate (corrupt connectivity)")
    loc = np.full(tw.size, -1, dtype=np.int64)
    loc[bh] = np.arange(bh.size)
    succ = loc[cur]
    if np.any(succ < 0):
        raise TopologyError("boundary walk left the boundary (corrupt connectivity)")
    nb = bh.size
    pred = np.empty(nb, dtype=np.int64)
    pred[succ] = np.arange(nb)
    g = sp.csr_matrix((np.ones(nb), (np.arange(nb), succ)), shape=(nb, nb))
    ncomp, lab = connected_components(g, directed=True, connection="weak")
    rep = np.full(ncomp, nb, dtype=np.int64)
    np.minimum.at(rep, lab, np.arange(nb))
    is_rep = np.zeros(nb, dtype=bool)
    is_rep[rep] = True
    # Wyllie list ranking: distance of every element from its loop's representative
    p = np.where(is_rep, np.arange(nb), pred)
    d = np.where(is_rep, 0, 1).astype(np.int64)
    for _ in range(int(np.ceil(np.log2(nb + 1))) + 1):
        d = d + d[p]  # a representative points to itself with d = 0
        p = p[p]
    order = np.lexsort((d, lab))
    lab_sorted = lab[order]
    cuts = np.nonzero(np.diff(lab_sorted))[0] + 1
    loops = []
    for chunk in np.split(order, cuts):  # one iteration per loop
        he = bh[chunk]
        loops.append(BoundaryLoop(vertices=src[he], halfedges=he))
    loops.sort(key=lambda L: (-L.vertices.size, int(L.vertices.min())))
    return loops


def face_components(F: np.ndarray, n_vertices: int | None = None, edges: tuple | None = None) -> tuple[int, np.ndarray]:
    """Edge-connected components of the faces; ``edges``: the :func:`unique_edges` of
    ``F`` when the caller already has them.

    Returns ``(count, labels)`` with ``labels`` an ``(m,)`` int array.
    """
    F = np.asarray(F, dtype=np.int64)
    m = F.shape[0]
    if m == 0:
        return 0, np.zeros(0, dtype=np.int64)
    E, counts, he_edge = unique_edges(F) if edges is None else edges
    f = np.arange(3 * m) // 3
    # bipartite graph: every face joined to the nodes of its three edges
    g = sp.csr_matrix((np.ones(3 * m), (f, m + he_edge)), shape=(m + E.shape[0], m + E.shape[0]))
    n, lab = connected_components(g, directed=False)
    lab = lab[:m]
    present = np.zeros(n, dtype=bool)  # number the face components 0..k-1, in the order of their labels
    present[lab] = True
    remap = np.cumsum(present) - 1
    return int(remap[-1]) + 1, remap[lab].astype(np.int64)


def vertex_fans(F: np.ndarray, n_vertices: int, tw: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Split the corners of every vertex into fans (edge-connected umbrellas).

    Two corners of the same vertex belong to one fan when their faces share an
    edge incident to that vertex.  A manifold vertex has one fan; a pinched
    vertex has two or more.

    Returns
    -------
    fan : (3m,) int array, fan id of corner ``3*f + p`` (a corner is ``F[f,p]``).
    fan_vertex : (n_fans,) int array, the vertex of each fan.
    """
    F = np.asarray(F, dtype=np.int64)
    m = F.shape[0]
    tw = twins(F, n_vertices) if tw is None else tw  # or the caller's
    h = np.arange(3 * m)
    # corner at the source of half-edge h is corner h. Its twin t = (dst -> src):
    # the corner of src in t's face is next(t).
    has = tw >= 0
    a = h[has]
    b = next_halfedge(tw[has])
    g = sp.csr_matrix((np.ones(a.size), (a, b)), shape=(3 * m, 3 * m))
    nf, fan = connected_components(g, directed=False)
    fan_vertex = np.zeros(nf, dtype=np.int64)
    fan_vertex[fan] = F.reshape(-1)
    return fan.astype(np.int64), fan_vertex


def split_pinched_vertices(F: np.ndarray, n_vertices: int, tw: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Give every fan of a pinched vertex its own vertex.

    Returns
    -------
    F2 : (m, 3) int array over the new vertices.
    origin : (n2,) int array, the original vertex of every new vertex; the first
        ``n_vertices`` entries are the identity (unreferenced vertices kept).
    """
    F = np.asarray(F, dtype=np.int64)
    if F.shape[0] == 0:
        return F.copy(), np.arange(n_vertices)
    fan, fan_vertex = vertex_fans(F, n_vertices, tw)
    nf = fan_vertex.size
    # the first fan of each vertex (smallest fan id) keeps the vertex index
    first = np.full(n_vertices, nf, dtype=np.int64)
    np.minimum.at(first, fan_vertex, np.arange(nf))
    extra = np.nonzero(first[fan_vertex] != np.arange(nf))[0]
    new_id = fan_vertex.copy()
    new_id[extra] = n_vertices + np.arange(extra.size)
    F2 = new_id[fan].reshape(-1, 3)
    origin = np.concatenate([np.arange(n_vertices), fan_vertex[extra]])
    return F2, origin


@dataclass(frozen=True)
class LocalChart:
    """A face subset as its own mesh: pinched vertices split, with its topology."""

    F: np.ndarray          # (m_c, 3) local faces
    vertices: np.ndarray   # (n_c,) global vertex of each local vertex (pinched ones repeated)
    components: int
    loops: list            # boundary loops (local ids)
    euler: int             # V - E + F


def local_chart(F: np.ndarray, faces: np.ndarray) -> LocalChart:
    """The faces ``faces`` of ``F`` renumbered locally, pinched vertices split (one copy
    per fan), with their components, boundary loops and Euler characteristic: what a
    chart check needs (a disc: one component, χ = 1, one loop; a disc with holes:
    χ = 2 - loops)."""
    Fs = np.asarray(F)[faces]
    top = int(Fs.max()) + 1 if Fs.size else 0
    if 3 * Fs.shape[0] >= top // 4:  # most of the mesh: a count per vertex, not a sort
        used = np.flatnonzero(np.bincount(Fs.reshape(-1), minlength=top)).astype(Fs.dtype)
        remap = np.empty(top, dtype=np.int64)
        remap[used] = np.arange(used.size)
        Fi = remap[Fs]
    else:  # a small chart of a large mesh: O(chart), the same numbering
        used, inv = np.unique(Fs.reshape(-1), return_inverse=True)
        Fi = inv.reshape(-1, 3).astype(np.int64)
    # splitting a pinched vertex keeps every twin pair (the two faces of an edge are in
    # one fan at both ends), so one twins() serves the split and the boundary loops
    tw = twins(Fi, used.size)
    F2, origin = split_pinched_vertices(Fi, used.size, tw)
    nv = origin.size
    # twins() raised unless every undirected edge has one or two half-edges, so the edges
    # are the twin pairs plus the unpaired half-edges, and two faces share an edge exactly
    # when they hold twin half-edges: the counts of unique_edges() and face_components()
    # without their sort
    m = F2.shape[0]
    paired = np.nonzero(tw >= 0)[0]
    n_edges = (3 * m + int(np.sum(tw < 0))) // 2
    g = sp.csr_matrix((np.ones(paired.size), (paired // 3, tw[paired] // 3)), shape=(m, m))
    ncomp = connected_components(g, directed=False)[0] if m else 0
    return LocalChart(F=F2, vertices=used[origin], components=int(ncomp), loops=boundary_loops(F2, nv, tw),
                      euler=int(nv - n_edges + m))


def pinched_vertices(F: np.ndarray, n_vertices: int) -> np.ndarray:
    """The sorted ids of the vertices with more than one fan."""
    if len(F) == 0:
        return np.zeros(0, dtype=np.int64)
    _, fan_vertex = vertex_fans(F, n_vertices)
    return np.flatnonzero(np.bincount(fan_vertex, minlength=n_vertices) > 1)


def count_pinched_vertices(F: np.ndarray, n_vertices: int) -> int:
    """Number of vertices with more than one fan."""
    return int(pinched_vertices(F, n_vertices).size)


def vertex_face_incidence(F: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Sparse ``(n, m)`` 0/1 matrix, entry ``(v, f)`` set when face ``f`` uses vertex ``v``."""
    F = np.asarray(F, dtype=np.int64)
    m = F.shape[0]
    return sp.csr_matrix(
        (np.ones(3 * m), (F.reshape(-1), np.repeat(np.arange(m), 3))), shape=(n_vertices, m))


def ring_face_ids(F: np.ndarray, n_vertices: int, seeds: np.ndarray, rings: int,
                  VF: sp.csr_matrix | None = None) -> np.ndarray:
    """The sorted ids of the faces within ``rings`` face-rings of the seed vertices (a
    count of edges): ring 1 is every face that uses a seed vertex; ring k+1 adds every
    face that uses a vertex of ring k.

    Only the CSR rows of the current ring's vertices are read (a face is in the next ring
    iff one of its vertices is) and only the ring's faces are indexed, so the cost is that
    of the rings, not of the whole mesh (no mask over every face per ring: 100 holes in a
    2M-face scan made 5 rings x 2 passes over 2M faces each).
    """
    VF = vertex_face_incidence(F, n_vertices) if VF is None else VF.tocsr()
    vidx = np.unique(np.asarray(seeds, dtype=np.int64))
    faces = np.zeros(0, dtype=np.int64)
    for r in range(max(int(rings), 0)):
        starts, ends = VF.indptr[vidx], VF.indptr[vidx + 1]
        cnt = ends - starts
        pos = np.repeat(ends - np.cumsum(cnt), cnt) + np.arange(int(cnt.sum()))
        faces = np.unique(VF.indices[pos[VF.data[pos] != 0]]).astype(np.int64, copy=False)
        if r + 1 < rings:
            vidx = np.unique(F[faces].reshape(-1))
    return faces


def edge_connected_part(F: np.ndarray, faces: np.ndarray, seed_faces: np.ndarray) -> np.ndarray:
    """The faces of ``faces`` (sorted unique ids) that are edge-connected to a face of
    ``seed_faces`` through faces of ``faces``, sorted.

    A face ring taken by vertices (:func:`ring_face_ids`) also holds the faces of every
    other sheet that touches a ring vertex at a pinched vertex (ball-pivoting and
    other raw reconstructions have hundreds of them); those sheets meet the hole's own
    faces at a vertex only, never across an edge, and this drops them.  When the ring
    is one edge-connected piece it is returned unchanged (:func:`face_components` of the
    ring's faces)."""
    faces = np.asarray(faces, dtype=np.int64)
    if faces.size == 0:
        return faces
    ncomp, lab = face_components(np.asarray(F)[faces])
    if ncomp == 1:
        return faces
    m = faces.size
    sf = np.asarray(seed_faces, dtype=np.int64)
    seeds = np.searchsorted(faces, sf)
    seeds = seeds[(seeds < m) & (faces[np.minimum(seeds, m - 1)] == sf)]  # the seeds in the ring
    keep = np.zeros(ncomp, dtype=bool)
    keep[lab[seeds]] = True
    return faces[keep[lab]]


def ring_faces(F: np.ndarray, n_vertices: int, seeds: np.ndarray, rings: int,
               VF: sp.csr_matrix | None = None) -> np.ndarray:
    """:func:`ring_face_ids` as a boolean ``(m,)`` mask; same mask as iterating
    ``(VF.T @ vmask) > 0``."""
    fmask = np.zeros(np.asarray(F).shape[0], dtype=bool)
    fmask[ring_face_ids(F, n_vertices, seeds, rings, VF)] = True
    return fmask


@dataclass(frozen=True)
class TopologySummary:
    """Counts for a report: components, loops, Euler characteristic and genus."""

    vertices: int
    faces: int
    components: int
    boundary_loops: int
    euler_characteristic: int
    genus: int | None
    edge_manifold: bool
    pinched_vertices: int

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def topology_summary(F: np.ndarray, n_vertices: int) -> TopologySummary:
    """Topology of a mesh, with the genus computed after splitting pinched vertices.

    ``genus`` is ``None`` when the mesh is not edge-manifold (it is then not defined).
    Unreferenced vertices are not counted.
    """
    F = np.asarray(F, dtype=np.int64)
    if F.shape[0] == 0:
        return TopologySummary(0, 0, 0, 0, 0, None, True, 0)
    used = np.flatnonzero(np.bincount(F.reshape(-1), minlength=n_vertices))  # the referenced vertices
    edges = unique_edges(F)  # shared by the counts and the components, the twins by the loops and fans
    counts = edge_face_counts(F, edges)
    manifold = counts["non_manifold_edges"] == 0 and counts["misoriented_edges"] == 0
    ncomp, _ = face_components(F, n_vertices, edges)
    chi = int(used.size - counts["edges"] + F.shape[0])
    if not manifold:
        return TopologySummary(int(used.size), int(F.shape[0]), ncomp, -1, chi, None, False, 0)
    tw = twins(F, n_vertices, edges)
    loops = boundary_loops(F, n_vertices, tw)
    F2, origin = split_pinched_vertices(F, n_vertices, tw)
    pinched = int(np.unique(origin[n_vertices:]).size)
    chi2 = chi + int(origin.size - n_vertices)
    # sum over components of (2 - 2g - b) = chi2
    g2 = 2 * ncomp - len(loops) - chi2
    genus = g2 // 2 if g2 >= 0 and g2 % 2 == 0 else None
    return TopologySummary(int(used.size), int(F.shape[0]), ncomp, len(loops), chi, genus, True, pinched)


def unique_faces(F: np.ndarray) -> np.ndarray:
    """Mask keeping the first of every set of faces with the same three vertices,
    whatever their order or orientation."""
    F = np.asarray(F, dtype=np.int64)
    if F.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    S = np.sort(F, axis=1)
    n = int(S.max()) + 1
    _, first = np.unique((S[:, 0] * n + S[:, 1]) * n + S[:, 2], return_index=True)
    keep = np.zeros(F.shape[0], dtype=bool)
    keep[first] = True
    return keep


def orient_faces(F: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Orient the faces of an edge-manifold mesh consistently, per component.

    Orientation is propagated along a breadth-first spanning tree of the dual graph
    (faces adjacent across an edge); the parity of every face relative to its root is
    computed by pointer jumping, so there is no Python loop over faces.  The root of
    each component keeps its orientation.

    Returns
    -------
    F2 : (m, 3) int array, faces flipped where needed.
    conflicts : (c, 2) int array of face pairs that still disagree across their shared
        edge; empty exactly when the mesh is orientable.
    """
    from scipy.sparse.csgraph import breadth_first_order

    F = np.asarray(F, dtype=np.int64)
    m = F.shape[0]
    if m == 0:
        return F.copy(), np.zeros((0, 2), dtype=np.int64)
    E, counts, he_edge = unique_edges(F)
    if np.any(counts > 2):
        raise TopologyError("orient_faces needs an edge-manifold mesh")
    src, _ = halfedges(F)
    first, second = _edge_halves(he_edge, E.shape[0])  # no sort
    two = np.nonzero(counts == 2)[0]
    h1 = np.minimum(first[two], second[two])  # the two half-edges of every interior edge, in order
    h2 = np.maximum(first[two], second[two])
    f1, f2 = h1 // 3, h2 // 3
    if two.size == 0:  # no interior edge: every face is its own component, nothing to orient
        return F.copy(), np.zeros((0, 2), dtype=np.int64)
    flip = (src[h1] == src[h2]).astype(np.int8)  # same direction: orientations disagree
    # a super-root (node m) joined to one face per component makes one BFS
    ncomp, lab = face_components(F, n_vertices, (E, counts, he_edge))
    roots = np.full(ncomp, m, dtype=np.int64)
    np.minimum.at(roots, lab, np.arange(m))
    rows = np.concatenate([f1, f2, np.full(ncomp, m), roots])
    cols = np.concatenate([f2, f1, roots, np.full(ncomp, m)])
    g = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(m + 1, m + 1))
    _, pred = breadth_first_order(g, m, directed=False, return_predecessors=True)
    pred = pred.astype(np.int64)
    # flip value of the tree edge (f, pred f); the roots' edge to the super-root is 0
    # looked up in a sparse (m, m) table of the face pairs (a counting sort, not an argsort)
    lo, hi = np.minimum(f1, f2), np.maximum(f1, f2)
    table = sp.csr_matrix((np.arange(1, lo.size + 1, dtype=np.int64), (lo, hi)), shape=(m, m))
    par = pred[:m]
    is_root = par == m
    other = np.where(is_root, 0, par)
    ar = np.arange(m)
    at = np.asarray(table[np.minimum(ar, other), np.maximum(ar, other)]).reshape(-1) - 1
    x = np.where(is_root, 0, flip[np.maximum(at, 0)]).astype(np.int8)
    p = np.where(is_root, np.arange(m), par)
    for _ in range(int(np.ceil(np.log2(m + 1))) + 1):  # pointer jumping to the roots
        x = x ^ x[p]
        p = p[p]
    F2 = np.where(x[:, None] == 1, F[:, [0, 2, 1]], F)
    bad = flip ^ x[f1] ^ x[f2]
    conflicts = np.stack([f1[bad == 1], f2[bad == 1]], 1)
    return F2, conflicts
