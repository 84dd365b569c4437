"""Peer hole-filling tools behind one interface, for benchmarks (issue 4).

Every peer is optional: nothing here is imported at module level except numpy,
and ``available()`` says why a peer cannot run (missing package, old version).
Install the peers with the ``bench`` extra (see README / pyproject).

    PEERS                   name -> one-line description with the settings used
    available()             name -> None if usable, else the reason
    fill(name, V, F, holes, timeout_s=120) -> PeerResult

``fill`` runs the peer in a child process (``python peers.py --child``, input and
output through a temporary folder) so that a hanging peer (CGAL's O(n^3) fallback)
or a crashing one (segfault) costs a "timeout"/"crashed" error, not the benchmark.
``timeout_s=None`` runs in-process instead (no time limit, no crash protection).
``seconds`` is measured inside the child around the fill call(s) only.

After the peer returns, the parent:
  * puts the n input vertices first when the peer reordered them but kept their
    exact coordinates (matched bit for bit; float32 peers are matched against
    float32(V) and restored to the float64 input), and says so in ``notes``;
  * sets ``keeps_old_vertices`` from the arrays (V[:n] == V exactly and every input
    face present with its orientation), never from what the peer promises;
  * checks each requested hole: a hole still open sets ``error`` (V and F are
    still returned, so the benchmark can look at the partial result), other input
    holes the peer closed too are reported in ``notes``;
  * reports directed edges used twice (inconsistent orientation) and non-finite
    coordinates in ``notes``.
"""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from importlib import metadata

import numpy as np

CGAL_DENSITY = 2 ** 0.5  # CGAL's documented default density_control_factor


@dataclass
class PeerResult:
    V: np.ndarray | None      # (n2, 3) output vertices
    F: np.ndarray | None      # (m2, 3) output faces
    seconds: float            # wall time of the fill call itself (not I/O or conversion)
    keeps_old_vertices: bool  # True when V[:n] == input V exactly and input faces kept (checked)
    error: str | None         # None on success, else a one-line reason
    notes: str = ""           # settings used


PEERS: dict[str, str] = {
    "cgal_c1": "CGAL PMP triangulate_refine_and_fair_hole (Polyhedron_3, PyPI cgal), "
               f"density_control_factor={CGAL_DENSITY:.4f} (sqrt 2, CGAL default), fairing_continuity=1; "
               "one call per requested hole",
    "cgal_c2": "CGAL PMP triangulate_refine_and_fair_hole (Polyhedron_3, PyPI cgal), "
               f"density_control_factor={CGAL_DENSITY:.4f} (sqrt 2, CGAL default), fairing_continuity=2; "
               "one call per requested hole",
    "meshlab": "pymeshlab meshing_close_holes, refinehole=True, refineholeedgelen=mean edge length of the "
               "requested loops (absolute), maxholesize=largest requested loop's edge count + 1, "
               "selected=True with the faces along the requested loops selected, selfintersection=True (default)",
    "libigl_biharmonic": "Triangle 'pYq20a<A>Q' on the loop's best-fit-plane projection (unit box, A = mean "
                         "area of the faces around the hole), then igl.harmonic(V, F, b, bc, k=2) "
                         "(cotangent Laplacian), b = old vertices within 3 rings; one hole at a time",
    "libigl_triharmonic": "Triangle 'pYq20a<A>Q' on the loop's best-fit-plane projection (unit box, A = mean "
                          "area of the faces around the hole), then igl.harmonic(V, F, b, bc, k=3) "
                          "(cotangent Laplacian), b = old vertices within 4 rings; one hole at a time",
    "open3d": "open3d.t.geometry.TriangleMesh.fill_holes(hole_size) (vtkFillHolesFilter, no new vertices), "
              "hole_size = 1.01 x the largest requested loop's radius (loosened to 1.5x, 2x if it stays open); "
              "fills every hole up to that size; "
              "its patches come out reversed and are flipped back (noted)",
    "pymeshfix": "pymeshfix.MeshFix(v, f).repair() with defaults (joincomp=False, "
                 "remove_smallest_components=True): fills all holes, may remove parts and re-index",
    "meshlib": "MeshLib fillHoleNicely per requested hole: triangulateParams.metric=getUniversalMetric, "
               "subdivideSettings.maxEdgeLen=1.5 x mean loop edge length (MeshLib patchMesh's default), maxEdgeSplits=10^7, "
               "smoothCurvature=True, naturalSmooth=False, edgeWeights=Cotan (defaults otherwise)",
}


# --------------------------------------------------------------------------- availability

def _version(*dists: str) -> str | None:
    for d in dists:
        try:
            return metadata.version(d)
        except metadata.PackageNotFoundError:
            continue
    return None


def _why_not(name: str) -> str | None:
    """None when the peer can run here, else a one-line reason."""
    try:
        if name.startswith("cgal"):
            from CGAL import CGAL_Polygon_mesh_processing as PMP  # noqa: F401
            from CGAL.CGAL_Polyhedron_3 import Polyhedron_3, Polyhedron_modifier  # noqa: F401
            if not hasattr(PMP, "triangulate_refine_and_fair_hole"):
                return f"cgal {_version('cgal')} has no triangulate_refine_and_fair_hole"
        elif name == "meshlab":
            import pymeshlab
            if not hasattr(pymeshlab.MeshSet, "meshing_close_holes"):
                return f"pymeshlab {_version('pymeshlab')} has no meshing_close_holes (needs >= 2022.2)"
        elif name.startswith("libigl"):
            import igl
            import triangle  # noqa: F401
            if not hasattr(igl, "harmonic"):
                return f"libigl {_version('libigl')} has no igl.harmonic"
        elif name == "open3d":
            import open3d as o3d
            if not hasattr(o3d.t.geometry.TriangleMesh, "fill_holes"):
                return f"open3d {o3d.__version__} has no t.geometry.TriangleMesh.fill_holes (needs >= 0.16)"
        elif name == "pymeshfix":
            import pymeshfix  # noqa: F401
        elif name == "meshlib":
            import meshlib.mrmeshnumpy  # noqa: F401
            import meshlib.mrmeshpy as mr
            if not hasattr(mr, "fillHoleNicely"):
                return f"meshlib {_version('meshlib')} has no fillHoleNicely"
        else:
            return f"unknown peer {name!r}"
    except Exception as e:  # ImportError, OSError (missing .so), ...
        return f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}".strip()
    return None


def versions() -> dict[str, str | None]:
    """Installed versions of the peers' packages (None when not installed)."""
    return {
        "cgal": _version("cgal"), "pymeshlab": _version("pymeshlab"), "libigl": _version("libigl"),
        "triangle": _version("triangle"), "open3d": _version("open3d", "open3d-cpu"),
        "pymeshfix": _version("pymeshfix"), "meshlib": _version("meshlib"),
    }


def available() -> dict[str, str | None]:
    """name -> None if usable, else why not (import error, version)."""
    return {name: _why_not(name) for name in PEERS}


# --------------------------------------------------------------------------- mesh helpers

def _directed_edges(F: np.ndarray) -> np.ndarray:
    F = np.asarray(F, np.int64)
    return np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])


def _keys(E: np.ndarray, n: int) -> np.ndarray:
    return E[:, 0].astype(np.int64) * np.int64(n) + E[:, 1]


def _loop_edges(loop: np.ndarray) -> np.ndarray:
    loop = np.asarray(loop, np.int64)
    return np.c_[loop, np.roll(loop, -1)]


def _boundary_edges(F: np.ndarray, n: int) -> np.ndarray:
    """Directed edges (a, b) of faces whose reverse (b, a) is in no face."""
    E = _directed_edges(F)
    k = _keys(E, n)
    rk = _keys(E[:, ::-1], n)
    return E[~np.isin(k, rk)]


def _canonical_faces(F: np.ndarray) -> np.ndarray:
    """Rotate each face so its smallest index comes first (keeps the orientation)."""
    F = np.asarray(F, np.int64)
    r = np.argmin(F, axis=1)
    idx = (r[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(F, idx, axis=1)


def _faces_contained(Fin: np.ndarray, Fout: np.ndarray) -> bool:
    if len(Fin) == 0:
        return True
    if len(Fout) < len(Fin):
        return False
    a = np.ascontiguousarray(_canonical_faces(Fin))
    b = np.ascontiguousarray(_canonical_faces(Fout))
    dt = np.dtype((np.void, 3 * 8))
    return bool(np.isin(a.view(dt).ravel(), b.view(dt).ravel()).all())


def _mean_loop_edge(V: np.ndarray, holes: list[np.ndarray]) -> float:
    E = np.concatenate([_loop_edges(h) for h in holes])
    return float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())


def _rows_as_void(X: np.ndarray) -> np.ndarray:
    X = np.ascontiguousarray(X)
    return X.view(np.dtype((np.void, X.dtype.itemsize * X.shape[1]))).ravel()


def _match_vertices(Vin: np.ndarray, Vout: np.ndarray, float32: bool) -> np.ndarray:
    """For each output vertex, the input vertex with bit-identical coordinates, else -1.

    Input vertices with duplicated coordinates are never matched (ambiguous)."""
    a = Vin.astype(np.float32) if float32 else Vin.astype(np.float64)
    b = Vout.astype(np.float32) if float32 else Vout.astype(np.float64)
    a = a + 0.0  # -0.0 -> 0.0, so that byte comparison equals value comparison
    b = b + 0.0
    ka, kb = _rows_as_void(a), _rows_as_void(b)
    order = np.argsort(ka, kind="stable")
    ks = ka[order]
    uniq = np.ones(len(ks), bool)
    if len(ks) > 1:
        dup = ks[1:] == ks[:-1]
        uniq[1:] &= ~dup
        uniq[:-1] &= ~dup
    pos = np.searchsorted(ks, kb)
    pos = np.clip(pos, 0, max(len(ks) - 1, 0))
    out = -np.ones(len(b), np.int64)
    if len(ks):
        hit = (ks[pos] == kb) & uniq[pos]
        out[hit] = order[pos[hit]]
    return out


def _is_bijective(match: np.ndarray, n: int) -> bool:
    """Does every input vertex 0..n-1 appear exactly once in ``match`` (output -> input or -1)?"""
    hit = match[match >= 0]
    return len(hit) == n and bool((np.bincount(hit, minlength=n) == 1).all())


def _match_near(Vin: np.ndarray, Vout: np.ndarray, tol: float) -> tuple[np.ndarray, float]:
    """Output -> input vertex within ``tol`` (nearest, one-to-one), else -1; and the largest distance."""
    from scipy.spatial import cKDTree

    out = -np.ones(len(Vout), np.int64)
    if not len(Vout) or not len(Vin) or not np.isfinite(Vout).all():
        return out, float("inf")
    d, j = cKDTree(Vout).query(Vin)
    ok = d <= tol
    if len(np.unique(j[ok])) != int(ok.sum()):
        return out, float("inf")
    out[j[ok]] = np.flatnonzero(ok)
    return out, float(d[ok].max()) if ok.any() else float("inf")



def _match_near_partial(Vin: np.ndarray, Vout: np.ndarray, tol: float) -> np.ndarray:
    """Output -> input vertex within ``tol`` where the nearest pair is mutual, else -1."""
    from scipy.spatial import cKDTree

    out = -np.ones(len(Vout), np.int64)
    if not len(Vout) or not len(Vin) or not np.isfinite(Vout).all():
        return out
    d, j = cKDTree(Vout).query(Vin)
    d2, i2 = cKDTree(Vin).query(Vout)
    ok = (d <= tol) & (i2[j] == np.arange(len(Vin)))
    out[j[ok]] = np.flatnonzero(ok)
    return out


# --------------------------------------------------------------------------- peers (run in the child)
# Each returns (V2, F2, seconds, notes, float32) and may raise.

def _fill_cgal(V, F, holes, continuity):
    from CGAL import CGAL_Polygon_mesh_processing as PMP
    from CGAL.CGAL_Kernel import Point_3
    from CGAL.CGAL_Polyhedron_3 import Polyhedron_3, Polyhedron_modifier

    n, m = len(V), len(F)
    mod = Polyhedron_modifier()
    mod.begin_surface(n, m)
    for p in V:
        mod.add_vertex(Point_3(float(p[0]), float(p[1]), float(p[2])))
    for f in F:
        mod.begin_facet()
        for i in f:
            mod.add_vertex_to_facet(int(i))
        mod.end_facet()
    mod.end_surface()
    P = Polyhedron_3()
    P.delegate(mod)
    if P.size_of_vertices() != n or P.size_of_facets() != m or not P.is_valid():
        raise RuntimeError(f"Polyhedron_3 builder rejected the mesh ({P.size_of_vertices()}/{n} vertices, "
                           f"{P.size_of_facets()}/{m} faces; non-manifold or inconsistently oriented?)")
    for i, v in enumerate(P.vertices()):
        v.set_id(i)
    border = {}
    for h in P.halfedges():
        if h.is_border():
            border[(h.opposite().vertex().id(), h.vertex().id())] = h  # (source, target)
    hs = []
    for k, loop in enumerate(holes):
        a, b = int(loop[0]), int(loop[1])
        h = border.get((b, a))  # the face edge is a->b, its border twin b->a
        if h is None:
            raise ValueError(f"hole {k}: edge ({a},{b}) is not a border edge of the Polyhedron_3")
        hs.append(h)
    seconds, added, failed = 0.0, [], []
    for k, h in enumerate(hs):
        fo, vo = [], []
        t0 = time.perf_counter()
        PMP.triangulate_refine_and_fair_hole(P, h, fo, vo, CGAL_DENSITY, int(continuity))
        seconds += time.perf_counter() - t0
        added.append((len(fo), len(vo)))
        if not fo:
            failed.append(k)
    verts = list(P.vertices())
    ids = [v.id() for v in verts[:n]]
    if ids != list(range(n)):
        raise RuntimeError("CGAL reordered the old vertices")
    for i, v in enumerate(verts):
        v.set_id(i)
    V2 = np.array([[v.point().x(), v.point().y(), v.point().z()] for v in verts], float)
    F2 = []
    for f in P.facets():
        h = f.halfedge()
        F2.append((h.vertex().id(), h.next().vertex().id(), h.next().next().vertex().id()))
        if h.next().next().next() != h:
            raise RuntimeError("CGAL produced a non-triangle facet")
    F2 = np.array(F2, np.int64).reshape(-1, 3)
    notes = (f"density={CGAL_DENSITY:.6g}, continuity={continuity}; new (faces, vertices) per hole: {added}; "
             "the binding returns None, not CGAL's fairing success flag, so a failed fairing is not detectable")
    if failed:
        notes += f"; CGAL added no face to holes {failed}"
    return V2, F2, seconds, notes, False


def _fill_meshlab(V, F, holes):
    import pymeshlab as ml

    m = len(F)
    n = len(V)
    fe = _keys(_directed_edges(F), n)
    he = np.concatenate([_keys(_loop_edges(h), n) for h in holes])
    on_hole = np.isin(fe, he).reshape(3, m).any(axis=0)
    maxsize = int(max(len(h) for h in holes)) + 1
    edge = _mean_loop_edge(V, holes)
    ms = ml.MeshSet()
    ms.add_mesh(ml.Mesh(vertex_matrix=np.asarray(V, np.float64), face_matrix=np.asarray(F, np.int32),
                        f_scalar_array=on_hole.astype(np.float64)))
    ms.compute_selection_by_condition_per_face(condselect="fq > 0.5")
    t0 = time.perf_counter()
    ms.meshing_close_holes(maxholesize=maxsize, selected=True, newfaceselected=True, selfintersection=True,
                           refinehole=True, refineholeedgelen=ml.PureValue(edge))
    seconds = time.perf_counter() - t0
    cm = ms.current_mesh()
    notes = (f"maxholesize={maxsize}, selected=True ({int(on_hole.sum())} faces along the requested loops), "
             f"refinehole=True, refineholeedgelen={edge:.6g} (absolute), selfintersection=True; "
             "MeshLab fills by size: every hole with <= maxholesize edges that touches a selected face; "
             "no fairing (flat patches)")
    return (np.array(cm.vertex_matrix(), np.float64, copy=True), np.array(cm.face_matrix(), np.int64, copy=True),
            seconds, notes, False)


def _segments_cross(P: np.ndarray) -> bool:
    """Does the closed polygon P (L, 2) self-intersect (non-adjacent edges crossing/touching)?"""
    L = len(P)
    if L < 4:
        return False
    A, B = P, np.roll(P, -1, axis=0)
    idx = np.arange(L)
    chunk = max(1, 4_000_000 // L)
    for s in range(0, L, chunk):
        i = idx[s:s + chunk, None]
        j = idx[None, :]
        ok = (j > i) & ((j - i) % L != 1) & ((i - j) % L != 1)
        a, b = A[s:s + chunk, None, :], B[s:s + chunk, None, :]
        c, d = A[None, :, :], B[None, :, :]

        def orient(p, q, r):
            return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

        o1, o2 = orient(a, b, c), orient(a, b, d)
        o3, o4 = orient(c, d, a), orient(c, d, b)
        hit = (o1 * o2 <= 0) & (o3 * o4 <= 0) & ok
        if hit.any():
            return True
    return False


def _project_loop(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """A planar frame (c, E (3, 2)) in which the loop X (L, 3) projects to a simple polygon."""
    c = X.mean(axis=0)
    Y = X - c
    frames = []
    nrm = np.cross(Y, np.roll(Y, -1, axis=0)).sum(axis=0)  # Newell: the loop's vector area
    if np.linalg.norm(nrm) > 0:
        nrm = nrm / np.linalg.norm(nrm)
        t = np.eye(3)[np.argmin(np.abs(nrm))]
        e1 = np.cross(nrm, t)
        e1 /= np.linalg.norm(e1)
        frames.append((np.c_[e1, np.cross(nrm, e1)], "Newell normal"))
    _, _, Vt = np.linalg.svd(Y, full_matrices=False)
    frames.append((Vt[:2].T, "PCA plane"))
    for E, what in frames:
        uv = Y @ E
        if not _segments_cross(uv):
            return c, E, uv, what
    raise ValueError("the loop's projection on its Newell and PCA planes self-intersects")


def _rings(F: np.ndarray, seed: np.ndarray, rings: int, n: int) -> np.ndarray:
    """Faces within `rings` vertex rings of the seed vertices."""
    mark = np.zeros(n, bool)
    mark[seed] = True
    fm = np.zeros(len(F), bool)
    for _ in range(rings):
        fm = mark[F].any(axis=1)
        mark[F[fm].ravel()] = True
    return np.flatnonzero(fm)


def _fill_libigl(V, F, holes, k):
    import igl
    import triangle as tr

    Vc = np.asarray(V, np.float64).copy()
    Fc = np.asarray(F, np.int64).copy()
    n0 = len(Vc)
    seconds, info = 0.0, []
    for hi, loop in enumerate(holes):
        t0 = time.perf_counter()
        loop = np.asarray(loop, np.int64)
        L = len(loop)
        n = len(Vc)
        c, E, uv, frame = _project_loop(Vc[loop])
        lo = uv.min(axis=0)
        s = float((uv.max(axis=0) - lo).max())
        uvn = (uv - lo) / s
        around = _rings(Fc, loop, 2, n)
        a3 = np.linalg.norm(np.cross(Vc[Fc[around, 1]] - Vc[Fc[around, 0]],
                                     Vc[Fc[around, 2]] - Vc[Fc[around, 0]]), axis=1).mean() / 2
        area = a3 / s ** 2
        digits = max(12, int(-np.floor(np.log10(area))) + 8)
        opts = f"pYq20a{area:.{digits}f}Q"  # fixed-point: Triangle's switch parser reads no exponent
        seg = np.c_[np.arange(L), (np.arange(L) + 1) % L]
        out = tr.triangulate({"vertices": uvn, "segments": seg}, opts)
        P2 = np.asarray(out["vertices"], float)
        T = np.asarray(out["triangles"], np.int64)
        if len(P2) < L or not np.allclose(P2[:L], uvn, atol=1e-12):
            raise RuntimeError(f"hole {hi}: Triangle moved or dropped loop vertices")
        # orient the patch against the loop: the loop has the mesh on its left
        loop_area = 0.5 * np.sum(uvn[:, 0] * np.roll(uvn[:, 1], -1) - np.roll(uvn[:, 0], -1) * uvn[:, 1])
        q = P2[T]
        tri_area = (q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1]) - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0])
        flip = np.sign(tri_area) == np.sign(loop_area)
        T[flip] = T[flip][:, ::-1]
        new_uv = P2[L:] * s + lo
        new3 = c + new_uv @ E.T  # initial positions on the plane (for the cotangent weights)
        mp = np.r_[loop, n + np.arange(len(new3))]
        Fnew = mp[T]
        Vc = np.vstack([Vc, new3])
        Fc = np.vstack([Fc, Fnew])
        nv = len(Vc)
        # k-harmonic solve on the hole's neighbourhood; old vertices fixed
        sub = _rings(Fc, np.r_[loop, n + np.arange(len(new3))], k + 1, nv)
        Fs = Fc[sub]
        used = np.unique(Fs)
        loc = -np.ones(nv, np.int64)
        loc[used] = np.arange(len(used))
        b = np.flatnonzero(used < n)
        if len(new3):
            W = igl.harmonic(Vc[used], loc[Fs], b, Vc[used[b]], int(k))
            free = used >= n
            Vc[used[free]] = W[free]
        seconds += time.perf_counter() - t0
        info.append(f"hole {hi}: L={L}, {len(new3)} new vertices, {frame}, '{opts}', {len(used)} local vertices")
    notes = (f"k={k}, Triangle 'pYq20a<A>Q' (unit box, fixed-point A), b = old vertices within {k + 1} rings; "
             + "; ".join(info))
    assert np.array_equal(Vc[:n0], V)
    return Vc, Fc, seconds, notes, False


def _fill_open3d(V, F, holes):
    import open3d as o3d

    n, m = len(V), len(F)
    # vtkFillHolesFilter fills a hole when its (approximate) bounding-sphere radius is <= hole_size:
    # start tight (max distance to the loop's centroid) and loosen only if a requested hole stayed open
    tight = max(float(np.linalg.norm(V[h] - V[h].mean(axis=0), axis=1).max()) for h in holes)
    tm = o3d.t.geometry.TriangleMesh()
    tm.vertex.positions = o3d.core.Tensor(np.asarray(V, np.float64), o3d.core.float64)
    tm.triangle.indices = o3d.core.Tensor(np.asarray(F, np.int64), o3d.core.int64)
    tries = []
    for size in (1.01 * tight, 1.5 * tight, 2.0 * tight):
        t0 = time.perf_counter()
        out = tm.fill_holes(hole_size=size)
        seconds = time.perf_counter() - t0
        tries.append(size)
        Fo = out.triangle.indices.numpy()
        bd = _boundary_edges(Fo, max(len(V), int(Fo.max()) + 1)) if len(Fo) else np.zeros((0, 2), np.int64)
        onb = np.zeros(max(len(V), int(bd.max()) + 1 if len(bd) else 0), bool)
        onb[bd.ravel()] = True
        if not any(onb[h].any() for h in holes):
            break
    V2 = np.array(out.vertex.positions.numpy(), np.float64, copy=True)  # numpy() is a view into `out`
    F2 = np.array(out.triangle.indices.numpy(), np.int64, copy=True)
    notes = (f"hole_size={size:.6g} (tried {', '.join(f'{x:.4g}' for x in tries)}: from 1.01 x the largest requested "
             "loop's max distance to its centroid; vtkFillHolesFilter fills every hole whose bounding-sphere radius "
             "is below it, so smaller holes are filled too); seconds = the last call; no new vertices")
    # Open3D's patches come out reversed: flip each new-face component whose edges
    # run the same way as an input face's.
    if len(F2) > m and np.array_equal(F2[:m], F) and len(V2) >= n:
        new = F2[m:]
        comp = _face_components(new, len(V2))
        old_keys = _keys(_directed_edges(F), len(V2))
        nk = _keys(_directed_edges(new), len(V2)).reshape(3, -1)
        same = np.isin(nk, old_keys).any(axis=0)
        bad = np.unique(comp[same])
        fl = np.isin(comp, bad)
        new[fl] = new[fl][:, ::-1]
        F2[m:] = new
        notes += f"; reoriented {int(fl.sum())} faces (of {len(new)} new: Open3D's patches come out reversed)"
    return V2, F2, seconds, notes, False


def _face_components(F: np.ndarray, n: int) -> np.ndarray:
    """Edge-connected components of faces."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    E = np.sort(_directed_edges(F), axis=1)
    k = _keys(E, n)
    fid = np.tile(np.arange(len(F)), 3)
    _, inv = np.unique(k, return_inverse=True)
    A = sp.coo_matrix((np.ones(len(fid)), (fid, inv)), shape=(len(F), inv.max() + 1)).tocsr()
    _, lab = connected_components(A @ A.T, directed=False)
    return lab


def _fill_pymeshfix(V, F, holes):
    import pymeshfix

    mf = pymeshfix.MeshFix(np.asarray(V, np.float64), np.asarray(F, np.int32))
    t0 = time.perf_counter()
    mf.repair()
    seconds = time.perf_counter() - t0
    notes = ("MeshFix(v, f).repair() defaults (joincomp=False, remove_smallest_components=True): "
             "fills all holes, removes all but the largest component, may move/remove vertices near defects; "
             "MeshFix moves every input vertex by ~1e-6 relative (a ~7-significant-digit round trip)")
    return (np.array(mf.points, np.float64, copy=True), np.array(mf.faces, np.int64, copy=True),
            seconds, notes, False)


def _fill_meshlib(V, F, holes):
    import meshlib.mrmeshnumpy as mrn
    import meshlib.mrmeshpy as mr

    n = len(V)
    mesh = mrn.meshFromFacesVerts(np.asarray(F, np.int32), np.asarray(V, np.float64))
    if mesh.topology.numValidVerts() != n or mesh.topology.numValidFaces() != len(F):
        raise RuntimeError("MeshLib dropped vertices or faces when building the mesh")
    top = mesh.topology
    edges = []
    for k, loop in enumerate(holes):
        a, b = int(loop[0]), int(loop[1])
        e = top.findEdge(mr.VertId(b), mr.VertId(a))
        if not e.valid():
            raise ValueError(f"hole {k}: no edge ({b},{a}) in MeshLib's topology")
        if top.left(e).valid():
            e = e.sym()
        if top.left(e).valid():
            raise ValueError(f"hole {k}: edge ({a},{b}) is not a boundary edge in MeshLib's topology")
        edges.append(e)
    seconds, added = 0.0, []
    for k, (e, loop) in enumerate(zip(edges, holes)):
        s = mr.FillHoleNicelySettings()
        s.triangulateParams.metric = mr.getUniversalMetric(mesh)
        s.subdivideSettings.maxEdgeLen = 1.5 * _mean_loop_edge(V, [loop])  # MeshLib's patchMesh default
        s.subdivideSettings.maxEdgeSplits = 10_000_000
        s.smoothCurvature = True
        t0 = time.perf_counter()
        nf = mr.fillHoleNicely(mesh, e, s)
        seconds += time.perf_counter() - t0
        added.append(int(nf.count()))
    V2 = np.array(mrn.getNumpyVerts(mesh), np.float64, copy=True)
    F2 = np.array(mrn.getNumpyFaces(mesh.topology), np.int64, copy=True)
    if top.numValidVerts() != len(V2) or top.numValidFaces() != len(F2):
        notes_gap = "; MeshLib's ids have gaps (invalid elements)"
    else:
        notes_gap = ""
    notes = ("fillHoleNicely: metric=getUniversalMetric, maxEdgeLen=1.5 x mean edge length of each loop (patchMesh's default), "
             "maxEdgeSplits=1e7, smoothCurvature=True, naturalSmooth=False, edgeWeights=Cotan, vmass=Unit; "
             f"new faces per hole: {added}; MeshLib stores float32 coordinates; its subdivision may split "
             f"loop edges (then the old faces along the hole are split){notes_gap}")
    return V2, F2, seconds, notes, True


_FILLERS = {
    "cgal_c1": lambda V, F, H: _fill_cgal(V, F, H, 1),
    "cgal_c2": lambda V, F, H: _fill_cgal(V, F, H, 2),
    "meshlab": _fill_meshlab,
    "libigl_biharmonic": lambda V, F, H: _fill_libigl(V, F, H, 2),
    "libigl_triharmonic": lambda V, F, H: _fill_libigl(V, F, H, 3),
    "open3d": _fill_open3d,
    "pymeshfix": _fill_pymeshfix,
    "meshlib": _fill_meshlib,
}


def _run_local(name, V, F, holes) -> dict:
    """Run a peer in this process; returns a plain dict (picklable)."""
    why = _why_not(name)
    if why is not None:
        return {"error": f"unavailable: {why}"}
    try:
        V2, F2, seconds, notes, f32 = _FILLERS[name](V, F, holes)
    except Exception as e:
        msg = str(e).strip().splitlines()
        return {"error": f"{type(e).__name__}: {msg[0] if msg else ''}".strip(),
                "traceback": traceback.format_exc()}
    if V2 is None or F2 is None:
        return {"error": "returned None"}
    return {"V": V2, "F": F2, "seconds": seconds, "notes": notes, "float32": f32}


def _child_main(folder: str) -> None:
    with open(os.path.join(folder, "in.pkl"), "rb") as fh:
        name, V, F, holes = pickle.load(fh)
    res = _run_local(name, V, F, holes)
    with open(os.path.join(folder, "out.pkl.tmp"), "wb") as fh:
        pickle.dump(res, fh, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(os.path.join(folder, "out.pkl.tmp"), os.path.join(folder, "out.pkl"))


def _run_child(name, V, F, holes, timeout_s: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="peer_") as folder:
        with open(os.path.join(folder, "in.pkl"), "wb") as fh:
            pickle.dump((name, V, F, holes), fh, protocol=pickle.HIGHEST_PROTOCOL)
        err_path = os.path.join(folder, "stderr.txt")
        with open(err_path, "wb") as err, open(os.devnull, "wb") as devnull:
            proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--child", folder],
                                    stdin=subprocess.DEVNULL, stdout=devnull, stderr=err)
            try:
                rc = proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
                return {"error": "timeout", "notes": f"killed after {timeout_s:g} s"}
        out = os.path.join(folder, "out.pkl")
        if not os.path.exists(out):
            with open(err_path, "rb") as fh:
                tail = [ln for ln in fh.read().decode("utf-8", "replace").splitlines() if ln.strip()]
            why = f"signal {-rc}" if rc < 0 else f"exit code {rc}"
            last = f": {tail[-1][:200]}" if tail else ""
            return {"error": f"crashed ({why}){last}"}
        with open(out, "rb") as fh:
            return pickle.load(fh)


# --------------------------------------------------------------------------- post-processing

def _postprocess(V, F, holes, res: dict) -> PeerResult:
    notes = [res.get("notes", "")] if res.get("notes") else []
    if "V" not in res:
        return PeerResult(None, None, float(res.get("seconds", 0.0)), False, res.get("error", "failed"),
                          "; ".join(notes))
    V2 = np.asarray(res["V"], np.float64).reshape(-1, 3)
    F2 = np.asarray(res["F"], np.int64).reshape(-1, 3)
    f32 = bool(res.get("float32"))
    n = len(V)
    error = None
    if len(F2) and (F2.min() < 0 or F2.max() >= len(V2)):
        return PeerResult(V2, F2, res["seconds"], False, "output faces index outside the vertex array",
                          "; ".join(notes))
    # put the input vertices first when the peer re-indexed them: matched bit for bit
    # (float32 peers: against float32(V), then restored), else within 1e-5 of the bbox
    # diagonal (moved vertices are *not* restored, so keeps_old_vertices stays False)
    to_out = np.arange(n) if (len(V2) >= n and np.array_equal(V2[:n], V)) else None
    if to_out is None:
        match = _match_vertices(V, V2, f32)
        how = "exact coordinate match"
        if not _is_bijective(match, n):
            tol = 1e-5 * float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
            match2, dmax = _match_near(V, V2, tol)
            if _is_bijective(match2, n):
                match, how = match2, f"nearest vertex: input vertices moved by up to {dmax:.3g}, not restored"
                f32 = False
        if _is_bijective(match, n):
            hit = match >= 0
            identity = np.array_equal(match[:n], np.arange(n))
            where = np.empty(n, np.int64)
            where[match[hit]] = np.flatnonzero(hit)  # output index of each input vertex
            perm = np.r_[where, np.flatnonzero(~hit)]
            inv = np.empty(len(V2), np.int64)
            inv[perm] = np.arange(len(V2))
            V2, F2 = V2[perm], inv[F2]
            if f32 and not np.array_equal(V2[:n], V):
                V2[:n] = V
                notes.append("old vertices came back equal to float32(V) and were restored to the float64 input")
            if not identity or not how.startswith("exact"):
                notes.append(f"output re-indexed to put the n input vertices first ({how})")
            to_out = np.arange(n)
        else:
            tol = 1e-5 * float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
            near = _match_near_partial(V, V2, tol)
            if (near >= 0).sum() > (match >= 0).sum():
                match = near
            hit = match >= 0
            to_out = -np.ones(n, np.int64)
            to_out[match[hit]] = np.flatnonzero(hit)
            notes.append(f"{n - int(len(np.unique(match[hit])))} of {n} input vertices not found in the output")
    kept_faces = _faces_contained(F, F2)
    keeps = len(V2) >= n and np.array_equal(V2[:n], V) and kept_faces
    if not kept_faces:
        notes.append("input faces not all kept (with their orientation)")
    if not np.isfinite(V2).all():
        notes.append(f"{int((~np.isfinite(V2)).any(axis=1).sum())} non-finite vertices")
    N = max(len(V2), 1)
    out_keys = _keys(_directed_edges(F2), N) if len(F2) else np.zeros(0, np.int64)
    on_bd = np.zeros(N, bool)  # output vertices on an output boundary edge
    if len(F2):
        on_bd[_boundary_edges(F2, N).ravel()] = True
    # a hole is closed when none of its vertices is on a boundary edge of the output
    # (loop edges may have been split, so the loop's own edges are not required)
    open_holes, lost_holes = [], []
    req = np.zeros(n, bool)
    for k, h in enumerate(holes):
        req[h] = True
        o = to_out[h]
        if (o < 0).any():
            lost_holes.append(k)
        elif on_bd[o].any():
            open_holes.append(k)
    if open_holes or lost_holes:
        parts = []
        if open_holes:
            parts.append(f"{len(open_holes)} of {len(holes)} requested holes left open: "
                         f"{open_holes[:10]}{' ...' if len(open_holes) > 10 else ''}")
        if lost_holes:
            parts.append(f"{len(lost_holes)} requested holes not checkable (loop vertices moved or removed): "
                         f"{lost_holes[:10]}{' ...' if len(lost_holes) > 10 else ''}")
        error = "; ".join(parts)
    # other input boundary loops (not requested): how many did the peer close as well?
    other = _boundary_edges(F, n)
    other = other[~(req[other[:, 0]] | req[other[:, 1]])]
    if len(other):
        import scipy.sparse as sp
        from scipy.sparse.csgraph import connected_components

        vs, inv = np.unique(other, return_inverse=True)
        inv = inv.reshape(-1, 2)
        A = sp.coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(len(vs), len(vs)))
        nl, lab = connected_components(A, directed=False)
        o = to_out[vs]
        still = (o < 0) | on_bd[np.maximum(o, 0)]
        closed = nl - len(np.unique(lab[still]))
        if closed:
            notes.append(f"also closed {closed} of {nl} boundary loops not requested")
    if len(F2):
        k2 = np.sort(out_keys)
        dup = int((k2[1:] == k2[:-1]).sum())
        if dup:
            notes.append(f"{dup} directed edges used twice (inconsistent orientation or non-manifold)")
    return PeerResult(V2, F2, float(res["seconds"]), bool(keeps), error, "; ".join(notes))


def fill(name: str, V: np.ndarray, F: np.ndarray, holes: list[np.ndarray],
         timeout_s: float | None = 120.0) -> PeerResult:
    """Fill exactly ``holes`` (boundary loops, faces on their left) of (V, F) with peer ``name``.

    Never raises. ``timeout_s=None`` runs in this process (no time limit)."""
    try:
        if name not in PEERS:
            return PeerResult(None, None, 0.0, False, f"unknown peer {name!r}; known: {sorted(PEERS)}")
        V = np.ascontiguousarray(V, np.float64).reshape(-1, 3)
        F = np.ascontiguousarray(F, np.int64).reshape(-1, 3)
        holes = [np.ascontiguousarray(h, np.int64).ravel() for h in holes]
        if not holes:
            return PeerResult(None, None, 0.0, False, "no holes given")
        if any(len(h) < 3 for h in holes):
            return PeerResult(None, None, 0.0, False, "a hole has fewer than 3 vertices")
        if timeout_s is None:
            res = _run_local(name, V, F, holes)
        else:
            res = _run_child(name, V, F, holes, float(timeout_s))
        return _postprocess(V, F, holes, res)
    except Exception as e:  # never raise
        return PeerResult(None, None, 0.0, False, f"{type(e).__name__}: {e}".splitlines()[0])


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--child":
        _child_main(sys.argv[2])
    else:
        for k, why in available().items():
            print(f"{k:20s} {'ok' if why is None else why}")
        print(versions())
