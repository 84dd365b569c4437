"""Small geometric quantities of triangle meshes, vectorized."""
from __future__ import annotations

import numpy as np


def face_normals(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unnormalized face normals ``(m, 3)``: their length is twice the face area."""
    q = X[F]
    a = q[:, 1] - q[:, 0]
    b = q[:, 2] - q[:, 0]
    # a x b written out (np.cross costs twice as much on these small arrays)
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def face_areas(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unsigned triangle areas ``(m,)``, in squared model units."""
    return 0.5 * np.linalg.norm(face_normals(X, F), axis=1)


def vertex_normals(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals ``(n, 3)`` (zero where undefined)."""
    fn = face_normals(X, F)
    # every face's normal added to its three corners' rows: one bincount over (corner, coordinate)
    idx = (3 * np.asarray(F).reshape(-1, 1) + np.arange(3)).reshape(-1)
    N = np.bincount(idx, weights=np.repeat(fn, 3, axis=0).reshape(-1),
                    minlength=3 * X.shape[0]).reshape(-1, 3)
    nrm = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, nrm, out=np.zeros_like(N), where=nrm > 0)


def flatten_triangles(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Every triangle laid flat isometrically, counter-clockwise: ``(m, 3, 2)`` corner
    coordinates, corner 0 at the origin, corner 1 on the positive x axis, corner 2 above
    it (lengths and angles of the 3D triangle kept).  A per-face parameterization, for
    distortion measures against the 3D triangles themselves."""
    P = np.asarray(X, dtype=np.float64)[np.asarray(F, dtype=np.int64)]
    e1 = P[:, 1] - P[:, 0]
    e2 = P[:, 2] - P[:, 0]
    L = np.linalg.norm(e1, axis=1)
    x = np.einsum("fc,fc->f", e1, e2) / np.maximum(L, 1e-300)
    y = np.sqrt(np.maximum(np.einsum("fc,fc->f", e2, e2) - x ** 2, 0.0))
    out = np.zeros((P.shape[0], 3, 2))
    out[:, 1, 0] = L
    out[:, 2, 0] = x
    out[:, 2, 1] = y
    return out


def segments_cross_triangles(P0: np.ndarray, P1: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray,
                             eps: float = 1e-9) -> np.ndarray:
    """Row-wise: does the segment ``P0 -> P1`` pass through the interior of triangle
    ``ABC``?  (Möller–Trumbore, all arrays ``(p, 3)``; a touch within ``eps`` of the
    triangle's edges or of the segment's ends, relative, does not count, nor does a
    segment in the triangle's plane.)  Returns ``(p,)`` bool."""
    d = P1 - P0
    e1, e2 = B - A, C - A
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    scale = np.linalg.norm(d, axis=1) * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = P0 - A
    u = inv * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = inv * np.einsum("ij,ij->i", d, q)
    t = inv * np.einsum("ij,ij->i", e2, q)
    return ok & (u > eps) & (v > eps) & (u + v < 1 - eps) & (t > eps) & (t < 1 - eps)


def triangle_pairs_intersect(X: np.ndarray, T1: np.ndarray, T2: np.ndarray) -> np.ndarray:
    """Row-wise: do triangles ``T1[p]`` and ``T2[p]`` (vertex indices into ``X``) cross?

    Two non-coplanar triangles cross iff an edge of one passes through the other (the
    ends of their common segment lie on edges).  A pair that shares a vertex touches
    there, so only the edges opposite the shared vertex are tested; a pair that shares
    an edge (two vertices) is never counted.  Returns ``(p,)`` bool."""
    T1 = np.asarray(T1, dtype=np.int64)
    T2 = np.asarray(T2, dtype=np.int64)
    shared1 = (T1[:, :, None] == T2[:, None, :]).any(2)          # (p, 3): vertex of T1 in T2
    shared2 = (T2[:, :, None] == T1[:, None, :]).any(2)
    ns = shared1.sum(1)
    hit = np.zeros(T1.shape[0], dtype=bool)
    for Ta, Tb, sa in ((T1, T2, shared1), (T2, T1, shared2)):  # both directions, three edges each
        for p in range(3):
            a, b = Ta[:, p], Ta[:, (p + 1) % 3]
            use = ~(sa[:, p] | sa[:, (p + 1) % 3])                 # an edge that avoids the shared vertex
            hit |= use & segments_cross_triangles(X[a], X[b], X[Tb[:, 0]], X[Tb[:, 1]], X[Tb[:, 2]])
    return hit & (ns < 2)


def _boxes(X: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)``, the bounding boxes ``(m, 3)`` of the faces ``F`` (elementwise minima of
    the three corners: a reduction over an axis of length 3 costs several times more).
    The corners are gathered with ``np.take``, not ``X[F[:, 0]]``: on 69k faces (the
    bunny_zipper scan) the boxes took 12 ms by fancy indexing, 5-6 ms so."""
    a, b, c = (np.take(X, F[:, i], axis=0) for i in range(3))
    lo = np.minimum(a, b)
    np.minimum(lo, c, out=lo)
    np.maximum(a, b, out=a)
    np.maximum(a, c, out=a)
    return lo, a


def cell_spans(lo, hi, origin, h) -> tuple[np.ndarray, np.ndarray]:
    """``(i0, c)``, both ``(m, 3)``: the first grid cell (of side ``h`` from ``origin``)
    that every box ``[lo, hi]`` overlaps and the number of cells it spans per axis (>= 1);
    ``c.prod(1)`` is the box's row count in :func:`grid_cells`."""
    i0 = np.floor((lo - origin) / h).astype(np.int64)
    return i0, np.floor((hi - origin) / h).astype(np.int64) - i0 + 1


def grid_cells(lo, hi, origin, h):
    """The grid cells (of side ``h`` from ``origin``) that every box ``[lo, hi]`` overlaps:
    ``(box, ix, iy, iz)`` arrays, one row per (box, cell)."""
    i0, c = cell_spans(lo, hi, origin, h)
    tot = c[:, 0] * c[:, 1] * c[:, 2]
    box = np.repeat(np.arange(lo.shape[0]), tot)
    k = np.arange(box.size) - np.repeat(np.cumsum(tot) - tot, tot)  # rank within the box's cells
    cx, cy = c[box, 0], c[box, 1]
    return box, i0[box, 0] + k % cx, i0[box, 1] + (k // cx) % cy, i0[box, 2] + k // (cx * cy)


def cell_keys(ix, iy, iz) -> np.ndarray:
    """One int64 key per grid cell of :func:`grid_cells` (20 bits an axis: the callers keep
    to at most 10⁵ cells per axis)."""
    P = np.int64(1 << 20)
    return (ix * P + iy) * P + iz


# up to this many (first box, second box) pairs they are compared all against all
_DENSE_PAIRS_MAX = 100_000
# the uniform grid holds at most this many (box, cell) rows per box of the two sets; the
# largest boxes beyond it are compared all against all instead (see _overlapping_pairs)
_GRID_ROWS_PER_BOX = 16


def _dense_pairs(lo_n, hi_n, lo_c, hi_c) -> tuple[np.ndarray, np.ndarray]:
    """Every overlapping pair of a box of ``[lo_n, hi_n]`` and one of ``[lo_c, hi_c]``,
    all against all, per axis, in chunks of the first set so that no boolean array
    holds more than about :data:`_DENSE_PAIRS_MAX` pairs."""
    nn, nc = lo_n.shape[0], lo_c.shape[0]
    step = max(1, _DENSE_PAIRS_MAX // max(nc, 1))
    out_a, out_b = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    for s0 in range(0, nn, step):  # chunks of boxes (one when the sets are small)
        sl = slice(s0, s0 + step)
        over = (hi_n[sl, None, 0] >= lo_c[None, :, 0]) & (lo_n[sl, None, 0] <= hi_c[None, :, 0])
        for ax in (1, 2):
            over &= (hi_n[sl, None, ax] >= lo_c[None, :, ax]) & (lo_n[sl, None, ax] <= hi_c[None, :, ax])
        a, b = np.nonzero(over)
        out_a.append(a + s0)
        out_b.append(b)
    return np.concatenate(out_a), np.concatenate(out_b)


def _overlapping_pairs(lo_n, hi_n, lo_c, hi_c) -> tuple[np.ndarray, np.ndarray]:
    """``(a, b)``: every pair of a box ``a`` of ``[lo_n, hi_n]`` and a box ``b`` of
    ``[lo_c, hi_c]`` that overlap (closed boxes), each once: all against all when there
    are few (:data:`_DENSE_PAIRS_MAX`), else through a uniform grid whose cells are
    about the size of the boxes (their 90th percentile extent): the two sets are put in
    the cells they overlap, matched cell by cell by one sort, each pair kept in one cell
    only (the one that holds the corner ``max(lo_a, lo_b)``), then the exact test.

    A box much larger than the cells spans many of them (a stray triangle across a
    scan of small ones: one box of 0.73 among boxes of 0.002 is 5·10⁷ cells, which took
    17 GB).  So the grid holds at most :data:`_GRID_ROWS_PER_BOX` rows per box of the two
    sets, and a box that spans more cells than a sixteenth of the other set's boxes is
    left out of it: those boxes are compared all against all with the other set
    (:func:`_dense_pairs`, memory bounded by chunks), and the grid pairs the rest."""
    nn, nc = lo_n.shape[0], lo_c.shape[0]
    if nn == 0 or nc == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if nn * nc <= _DENSE_PAIRS_MAX:  # small: all against all, per axis
        return _dense_pairs(lo_n, hi_n, lo_c, hi_c)
    ext = np.concatenate([(hi_n - lo_n).max(1), (hi_c - lo_c).max(1)])
    origin = np.minimum(lo_n.min(0), lo_c.min(0))
    h = float(np.quantile(ext, 0.9))
    span = float(np.max(np.maximum(hi_n.max(0), hi_c.max(0)) - origin))
    h = max(h, span / 1e5, 1e-300)   # at most 10⁵ cells per axis: the keys fit in 64 bits
    tot = np.concatenate([cell_spans(lo, hi, origin, h)[1].prod(axis=1) for lo, hi in ((lo_n, hi_n), (lo_c, hi_c))])
    # out of the grid: a box with more cells than 1/16 of the other set's boxes (comparing
    # it with each of them costs less than its grid rows), and then the largest boxes left
    # until the grid holds at most _GRID_ROWS_PER_BOX rows per box (its memory bound)
    k = _GRID_ROWS_PER_BOX
    big = np.concatenate([tot[:nn] > max(k, nc / 16), tot[nn:] > max(k, nn / 16)])
    grid = np.where(big, 0, tot)
    if grid.sum() > k * (nn + nc):
        order = np.argsort(-grid, kind="stable")
        rest = np.append(np.cumsum(grid[order][::-1])[::-1], 0)  # rows of the boxes order[i:]
        big[order[:int(np.argmax(rest <= k * (nn + nc)))]] = True
    big_n, big_c = np.flatnonzero(big[:nn]), np.flatnonzero(big[nn:])
    sn, sc = np.flatnonzero(~big[:nn]), np.flatnonzero(~big[nn:])
    out_a, out_b = [], []
    if big_n.size:  # the large boxes of the first set against the whole second set
        a, b = _dense_pairs(lo_n[big_n], hi_n[big_n], lo_c, hi_c)
        out_a.append(big_n[a])
        out_b.append(b)
    if big_c.size and sn.size:  # the other boxes of the first set against the large of the second
        a, b = _dense_pairs(lo_n[sn], hi_n[sn], lo_c[big_c], hi_c[big_c])
        out_a.append(sn[a])
        out_b.append(big_c[b])
    if big.any():
        lo_n, hi_n, lo_c, hi_c = lo_n[sn], hi_n[sn], lo_c[sc], hi_c[sc]
    if lo_n.shape[0] and lo_c.shape[0]:
        a, b = _grid_pairs(lo_n, hi_n, lo_c, hi_c, origin, h)
        out_a.append(sn[a] if big.any() else a)
        out_b.append(sc[b] if big.any() else b)
    if not out_a:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(out_a), np.concatenate(out_b)


def _grid_pairs(lo_n, hi_n, lo_c, hi_c, origin, h) -> tuple[np.ndarray, np.ndarray]:
    """The overlapping pairs of :func:`_overlapping_pairs` through the uniform grid of
    side ``h`` from ``origin``, each pair once."""
    bn, *gn = grid_cells(lo_n, hi_n, origin, h)
    bc, *gc = grid_cells(lo_c, hi_c, origin, h)
    kn, kc = cell_keys(*gn), cell_keys(*gc)
    order = np.argsort(kc, kind="stable")
    kcs = kc[order]
    start = np.searchsorted(kcs, kn, side="left")
    cnt = np.searchsorted(kcs, kn, side="right") - start
    row = np.repeat(np.arange(kn.size), cnt)
    pos = np.repeat(start, cnt) + np.arange(row.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    a, b = bn[row], bc[order[pos]]
    # the pair's reference cell: the one holding max(lo_a, lo_b); count the pair there only
    # (per axis on contiguous columns: gathers of rows of an (m, 3) array cost several times more)
    keep = np.ones(a.size, dtype=bool)
    for ax in range(3):  # three axes
        la, lb = np.take(np.ascontiguousarray(lo_n[:, ax]), a), np.take(np.ascontiguousarray(lo_c[:, ax]), b)
        keep &= np.take(np.ascontiguousarray(hi_n[:, ax]), a) >= lb
        keep &= la <= np.take(np.ascontiguousarray(hi_c[:, ax]), b)
        keep &= np.floor((np.maximum(la, lb) - origin[ax]) / h).astype(np.int64) == gn[ax][row]
    return a[keep], b[keep]


def _separated(X: np.ndarray, T1: np.ndarray, T2: np.ndarray) -> np.ndarray:
    """Row-wise: does the plane of ``T1[p]`` leave every vertex of ``T2[p]`` on one side
    (up to 1e-9 of the largest distance: a shared vertex lies on it), or that of ``T2[p]``
    every vertex of ``T1[p]``?  Then the two triangles cannot cross: the cheap rejection
    before :func:`triangle_pairs_intersect` (most candidate pairs of a surface are
    neighbours that only touch; coplanar pairs are never counted as crossing there)."""
    out = np.zeros(T1.shape[0], dtype=bool)
    C = [np.ascontiguousarray(X[:, c]) for c in range(3)]   # coordinate columns: cheap gathers
    for Ta, Tb in ((T1, T2), (T2, T1)):  # both planes
        P = [[np.take(C[c], Ta[:, k]) for c in range(3)] for k in range(3)]  # P[corner][coord]
        u = [P[1][c] - P[0][c] for c in range(3)]
        v = [P[2][c] - P[0][c] for c in range(3)]
        n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
        d = [sum((np.take(C[c], Tb[:, k]) - P[0][c]) * n[c] for c in range(3)) for k in range(3)]
        tol = 1e-9 * np.maximum(np.maximum(np.abs(d[0]), np.abs(d[1])), np.abs(d[2]))
        out |= ((d[0] <= tol) & (d[1] <= tol) & (d[2] <= tol)) | ((d[0] >= -tol) & (d[1] >= -tol) & (d[2] >= -tol))
    return out


def new_face_intersections(X: np.ndarray, F_old: np.ndarray, F_new: np.ndarray) -> int:
    """The number of crossing pairs (:func:`triangle_pairs_intersect`) between the faces
    ``F_new`` and those of ``F_old``, and among ``F_new``; candidates by bounding-box
    overlap (:func:`_overlapping_pairs`), pairs that share an edge or lie on one side of
    a plane (:func:`_separated`) dropped, the exact test vectorized over the rest."""
    return int(crossing_pairs(X, F_old, F_new)[0].size)


def crossing_pairs(X: np.ndarray, F_old: np.ndarray, F_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The crossing pairs of :func:`new_face_intersections`, as ``(a, b)``: ``a`` indexes
    ``F_new``, ``b`` indexes ``[F_old; F_new]`` (a pair of two new faces once)."""
    F_old = np.asarray(F_old, dtype=np.int64).reshape(-1, 3)
    F_new = np.asarray(F_new, dtype=np.int64).reshape(-1, 3)
    none = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    if F_new.size == 0:
        return none
    lo_n, hi_n = _boxes(X, F_new)
    blo, bhi = lo_n.min(0), hi_n.max(0)
    lo_o, hi_o = _boxes(X, F_old)
    near = np.nonzero(np.all(hi_o >= blo, axis=1) & np.all(lo_o <= bhi, axis=1))[0]
    cand = np.vstack([F_old[near], F_new])
    cand_id = np.r_[near, F_old.shape[0] + np.arange(F_new.shape[0])]  # row of [F_old; F_new]
    lo_c, hi_c = np.vstack([lo_o[near], lo_n]), np.vstack([hi_o[near], hi_n])
    out_a, out_b = [none[0]], [none[1]]
    step = 250_000  # new faces per chunk: the pair arrays of a chunk hold about 30 pairs per face
    for s0 in range(0, F_new.shape[0], step):  # chunks of new faces bound the pair arrays' memory
        i = np.arange(s0, min(s0 + step, F_new.shape[0]))
        a, b = _overlapping_pairs(lo_n[i], hi_n[i], lo_c, hi_c)
        a = i[a]
        keep = (b < near.size) | (b - near.size > a)          # each new-new pair once, never a face with itself
        a, b = a[keep], b[keep]
        T1, T2 = F_new[a], cand[b]
        apart = ((T1[:, :, None] == T2[:, None, :]).sum(axis=(1, 2))) < 2  # neighbours across an edge never cross
        a, b, T1, T2 = a[apart], b[apart], T1[apart], T2[apart]
        if T1.shape[0] == 0:
            continue
        close = ~_separated(X, T1, T2)
        a, b, T1, T2 = a[close], b[close], T1[close], T2[close]
        for c0 in range(0, T1.shape[0], 1_000_000):  # the exact test in chunks of a million pairs (none: skipped)
            hit = triangle_pairs_intersect(X, T1[c0:c0 + 1_000_000], T2[c0:c0 + 1_000_000])
            out_a.append(a[c0:c0 + 1_000_000][hit])
            out_b.append(cand_id[b[c0:c0 + 1_000_000][hit]])
    return np.concatenate(out_a), np.concatenate(out_b)


class PlacedTriangles:
    """Triangle soups added one at a time (the fills placed so far), queried by box: the
    triangles whose bounding boxes overlap ``[lo, hi]``, each soup's own box tested first."""

    def __init__(self):
        self._T: list = []
        self._lo: list = []
        self._hi: list = []

    def add(self, T: np.ndarray) -> None:
        """Add the ``(t, 3, 3)`` triangles ``T``."""
        T = np.asarray(T, dtype=np.float64).reshape(-1, 3, 3)
        if T.size:
            self._T.append(T)
            self._lo.append(T.min(axis=(0, 1)))
            self._hi.append(T.max(axis=(0, 1)))

    def in_box(self, lo, hi) -> np.ndarray:
        """``(t, 3, 3)``: the added triangles whose bounding boxes overlap ``[lo, hi]``."""
        if not self._T:
            return np.zeros((0, 3, 3))
        blo, bhi = np.asarray(self._lo), np.asarray(self._hi)
        parts = [np.zeros((0, 3, 3))]
        for i in np.flatnonzero(np.all(bhi >= lo, axis=1) & np.all(blo <= hi, axis=1)):  # overlapping soups
            T = self._T[i]
            parts.append(T[np.all(T.max(1) >= lo, axis=1) & np.all(T.min(1) <= hi, axis=1)])
        return np.concatenate(parts)


# a box query scans every face's box (about 5 ms per 10⁶ faces); a mesh with more faces
# than this gets a k-d tree of the boxes' centres when it is to be asked, or has been
# asked, this many times (building it costs about as much as 70 scans: a few holes never
# pay for it)
_INDEX_SCAN_MAX = 400_000
_INDEX_TREE_AFTER = 64


class TriangleIndex:
    """The triangles of a mesh, indexed for box queries: which faces have a bounding box
    that overlaps ``[lo, hi]`` (their boxes computed on the first query; a scan of them,
    or for a large mesh asked many times a k-d tree of their centres and then the exact
    box test).  For
    the guard that a hole's fill does not cross the rest of the mesh
    (:func:`dde.fill.surface_crossings`) and for the self-intersection metric
    (:func:`stages.metrics.self_intersections`)."""

    def __init__(self, X: np.ndarray, F: np.ndarray, expected_queries: int = 0):
        self.X = np.asarray(X, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
        self._lo = self._tree = None
        self.queries = 0
        self.expected_queries = int(expected_queries)  # e.g. the holes to fill: the tree at once
        self.seconds = 0.0  # spent building the boxes and the tree

    def _build(self):
        import time
        t0 = time.perf_counter()
        self._lo, self._hi = _boxes(self.X, self.F)
        self._loc = [np.ascontiguousarray(self._lo[:, ax]) for ax in range(3)]
        self._hic = [np.ascontiguousarray(self._hi[:, ax]) for ax in range(3)]
        self.seconds += time.perf_counter() - t0

    def boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)``, the ``(m, 3)`` bounding boxes of the faces (built on first use)."""
        if self._lo is None:
            self._build()
        return self._lo, self._hi

    @property
    def uses_tree(self) -> bool:
        """Whether the queries go through the k-d tree (else a scan of the boxes)."""
        return self._tree is not None

    def _build_tree(self):
        import time

        from scipy.spatial import cKDTree
        t0 = time.perf_counter()
        self._tree = cKDTree(0.5 * (self._lo + self._hi), balanced_tree=False, compact_nodes=False)  # 3x faster to build
        self._reach = float(0.5 * np.linalg.norm(self._hi - self._lo, axis=1).max())
        self.seconds += time.perf_counter() - t0

    def faces_in_box(self, lo, hi) -> np.ndarray:
        """Ids of the faces whose bounding boxes overlap the box ``[lo, hi]``, sorted."""
        if self.F.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        self.boxes()
        self.queries += 1
        if (self._tree is None and self.F.shape[0] > _INDEX_SCAN_MAX
                and max(self.queries, self.expected_queries) > _INDEX_TREE_AFTER):
            self._build_tree()
        lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        if self._tree is None:  # per axis on contiguous columns (an axis-1 reduction costs more)
            m = (self._hic[0] >= lo[0]) & (self._loc[0] <= hi[0])
            for ax in (1, 2):
                m &= (self._hic[ax] >= lo[ax]) & (self._loc[ax] <= hi[ax])
            return np.flatnonzero(m)
        r = 0.5 * float(np.linalg.norm(hi - lo)) + self._reach
        cand = np.asarray(self._tree.query_ball_point(0.5 * (lo + hi), r * (1 + 1e-9), return_sorted=True),
                          dtype=np.int64)
        keep = np.all(self._hi[cand] >= lo, axis=1) & np.all(self._lo[cand] <= hi, axis=1)
        return cand[keep]
