#!/usr/bin/env python3
"""Scaling of the pipeline: time and peak memory against the mesh size and the hole size.

    python scripts/bench_scale.py [--sizes 10000 100000 1000000] [--holes 100] [--cache DIR]

1. **Mesh size.**  A real scan (default ``maxplanck_closed.obj``, closed, 5k vertices)
   is Loop-subdivided (Open3D ``subdivide_loop``) until it has at least the requested
   vertex count, then (when it overshoots by more than 10 %) decimated with Open3D's
   quadric decimation to about that count.  ``--holes`` small geodesic discs (radius
   ``--hole-radius-edges`` mean edge lengths, so every hole has the same size in
   vertices whatever the mesh size) are cut at centres spread by farthest-point
   sampling, with ONE multi-source Dijkstra (``scipy.sparse.csgraph.dijkstra`` with
   ``indices``, ``min_only=True`` and ``limit``); every hole is checked to be a single
   simple loop.  The full pipeline then runs as a subprocess
   (``dde-pipeline input=... output_dir=...``); its peak memory is the child's own
   high-water mark (``peak_rss_mb`` of its ``report.json``: ``VmHWM``; ``os.wait4``'s max
   RSS also counts this process's memory at the fork), its per-stage seconds come from
   ``report.json``.  The growth exponent
   is the log-log least-squares slope of time against the vertex count.
2. **Hole size.**  One geodesic disc of growing radius is cut into a subdivided scan
   (``--hole-mesh-size`` vertices) and the in-memory stages run
   (:func:`stages.pipeline.repair_arrays`); the dde stage's seconds are fitted against
   the new-vertex count.  The same holed mesh then runs end to end as a subprocess
   (``dde-pipeline``, as in series 1): every stage's seconds and the peak memory against
   the hole size (``--no-hole-process`` skips it).
3. For that series the dde stage is compared with ONE sparse factorization of the same
   free-vertex system: the k x k reduced Newton Hessian and the k x k SQP matrix of the
   final triangulation at its initial guess (``scripts/bench_optimizers.py:floors``,
   the pipeline's backend).
4. Targets (issue 4): a 1M-vertex scan with 100 holes end to end in under 60 s with a
   peak memory under 4 GB; per-hole cost at most n log n.

``--profile`` adds a cProfile of the in-memory stages on the largest mesh (top
functions by cumulative and by own time).  Meshes are cached in ``--cache``.  Writes
``benchmarks/scale.md`` and ``benchmarks/scale.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
SHARED = Path(os.environ.get("DDE_SHARED_DATA", ROOT.parent / "shared" / "data"))

TARGET_SECONDS_1M = 60.0
TARGET_RSS_GB_1M = 4.0
# what the profile found and what was changed (kept here so that the report says it)
NOTES = [
    "Before the fixes of this benchmark's commit the dde stage re-sorted the whole mesh's edge keys "
    "after every hole (`np.union1d` in stages/dde.py:run and dde/fill.py:fill_holes_in_chart): "
    "28.9 of 32.2 s of the dde stage at 100k vertices / 100 holes (total 40.7 s, now ~5 s); "
    "`dde.fill.merge_edge_keys` inserts the few new keys instead (same array).",
    "stages/charts.py:per_hole_charts built a dense (holes x faces) float64 matrix (1.6 GB at 1M "
    "vertices / 100 holes); it is now sparse from the rings' face ids.  dde.topology.ring_faces reads "
    "only the CSR rows of the ring's vertices, and stages/holes.py builds the vertex-face incidence "
    "once instead of once per loop.",
    "cleanup: Open3D's cluster_connected_triangles (7.9 s at 1M) is replaced by "
    "dde.topology.face_components when min_component_area_rel is 0 (the default; same labels).",
    "Outputs are bit-identical before/after on data/bunny_5k_holes.ply and the other scans compared.",
    "dde/skinny.py:locate_points tested every query point against every face (O(k^2) for a hole with k "
    "new vertices: 39 of 57 s of the 33k-vertex hole); it now takes candidates from a k-d tree of face "
    "centroids (the 33k-vertex hole: 55 s -> 17.5 s).  Next on big holes: the Newton factorizations "
    "(their iterations grow from 3 to 7 with the hole) and the rounds of step 6.",
    "stages/metrics.py:self_intersections gave the new faces of a hole and those around them to one "
    "Open3D call, which compares every pair: 34 s for the 68k new faces of the 34k-vertex hole (metrics "
    "42 s); they are now tested by grid cells of about 4,000 faces (same pairs).  points_in_polygon and "
    "distance_to_polygon compared every point with every outline edge (k x L, about n^1.5 for a hole); "
    "they now sort the points by height / query a k-d tree of the edges' midpoints (same answers; the "
    "34k-vertex hole's dde stage 5.3 -> 4.4 s).",
    "At 1M vertices: the metrics stage computes the edges and twins once and the output's curvature "
    "energy from the input's (18.3 -> 11.6 s), the input's topology counts vertices and numbers "
    "components without sorts (load 7.1 -> 4.0 s), cleanup skips Open3D's non-manifold-edge pass "
    "when no edge has 3+ faces (14.9 -> 11.8 s); outputs identical.  The machine's speed moved by up "
    "to 50 % between runs of the same code (the 1M case 35.9 and 53.5 s by the report), so the 1M "
    "case is now the best of 2 runs as well.",
]
STAGES = ("load", "cleanup", "holes", "charts", "dde", "merge", "metrics", "save")


# ---------------------------------------------------------------------------- meshes
def _read(path: Path):
    import open3d as o3d
    m = o3d.io.read_triangle_mesh(str(path), enable_post_processing=False)
    return m


def _arrays(m):
    return np.asarray(m.vertices, dtype=np.float64).copy(), np.asarray(m.triangles, dtype=np.int64).copy()


def _write(path: Path, V, F):
    import open3d as o3d
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F.astype(np.int32)))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.ply")
    if not o3d.io.write_triangle_mesh(str(tmp), m, write_ascii=False, compressed=False,
                                      write_vertex_normals=False, write_vertex_colors=False):
        raise RuntimeError(f"cannot write {path}")
    os.replace(tmp, path)


class BaseUnusable(ValueError):
    """The base mesh cannot give a series (the message names it and says why)."""


def base_problem(base: Path) -> str | None:
    """Why ``base`` cannot be the scan of this benchmark, or ``None``: its holes are cut
    into it and counted, so it must be one closed, edge-manifold, oriented surface.  A
    scan with holes or borders is first closed by the pipeline itself."""
    from dde.errors import InputError
    from dde.topology import boundary_loops, edge_face_counts, face_components
    from stages.cleanup import weld_duplicates
    from stages.io import read_mesh

    try:
        V, F = read_mesh(base)[:2]
    except InputError as exc:
        return str(exc)
    V, F, _ = weld_duplicates(V, F)  # as the preparation welds it (a binary STL reads as a soup)
    used = np.unique(F)
    ec = edge_face_counts(F)
    loops = len(boundary_loops(F, V.shape[0])) if not ec["non_manifold_edges"] else None
    pieces = face_components(F, V.shape[0])[0]
    if ec["non_manifold_edges"] or ec["misoriented_edges"] or loops or pieces != 1:
        return (f"{base}: the scale benchmark cuts its holes into a closed surface and counts them, but this mesh "
                f"has {loops if loops is not None else 'some'} boundary loops, {ec['non_manifold_edges']} non-manifold "
                f"and {ec['misoriented_edges']} misoriented edges, {pieces} pieces ({used.size} vertices).  Close it "
                f"first with the pipeline, e.g. `dde-pipeline input={base} holes.longest_loop_is_border=false "
                f"holes.fill_all=true`, and pass its output as --base")
    return None


def _closed_manifold(V, F) -> bool:
    """One closed, edge-manifold, oriented surface without pinched vertices."""
    from dde.topology import count_pinched_vertices, edge_face_counts

    ec = edge_face_counts(F)
    return (F.shape[0] > 0 and not (ec["boundary_edges"] or ec["non_manifold_edges"] or ec["misoriented_edges"])
            and not count_pinched_vertices(F, V.shape[0]))


def _meshlab_decimated(V, F, faces: int):
    """``(V, F)`` quadric-decimated to ``faces`` by MeshLab, topology preserved, as an
    Open3D mesh."""
    import open3d as o3d
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F.astype(np.int32)))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=faces, preservetopology=True, preservenormal=True,
                                                optimalplacement=True, qualitythr=0.5)
    out = ms.current_mesh()
    d = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(out.vertex_matrix()),
                                  o3d.utility.Vector3iVector(out.face_matrix().astype(np.int32)))
    d.remove_unreferenced_vertices()
    return d


def _cache_stem(base: Path) -> str:
    """The cached meshes' name for ``base``: its stem and the start of its sha256, so that
    two bases of one name (``pig.off`` and ``pig.stl``, two folders' ``scan.ply``) or an
    edited file never share a cached mesh."""
    from stages.io import sha256
    return f"{base.stem}_{sha256(base)[:12]}"


def subdivided(base: Path, n_target: int, cache: Path) -> tuple[np.ndarray, np.ndarray, str]:
    """``base`` (closed, genus 0) Loop-subdivided to about ``n_target`` vertices; cached as PLY.

    A Loop level multiplies the vertex count by about 4 (V + E = 4V - 6), so the base is
    first quadric-decimated (cheap: a few thousand vertices) to ``n_target / 4^k``
    vertices, ``k`` the fewest levels that need no upsampling of the base, then
    subdivided ``k`` times.  (Decimating the big subdivided mesh instead takes minutes.)"""
    import open3d as o3d
    from dde.topology import count_pinched_vertices, split_pinched_vertices
    out = cache / f"{_cache_stem(base)}_{n_target}.ply"
    how_p = out.with_suffix(".how")
    if out.exists() and how_p.exists():
        return (*_arrays(_read(out)), how_p.read_text())
    from stages.cleanup import weld_duplicates
    m = _read(base)
    # coincident border vertices welded as the pipeline's cleanup welds them (Open3D's
    # merge also joins two closed fans that touch, which pinches the surface)
    V0, F0, welded = weld_duplicates(*_arrays(m))
    split = count_pinched_vertices(F0, V0.shape[0])
    if split:  # a vertex where two sheets touch (the pipeline keeps them): one vertex per fan
        F0, origin = split_pinched_vertices(F0, V0.shape[0])
        V0 = V0[origin]
    if welded or split:
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V0), o3d.utility.Vector3iVector(F0.astype(np.int32)))
    n0 = len(m.vertices)
    k = 0
    while n_target / 4**k > n0:
        k += 1
    how = f"{base.name} ({n0:,} vertices{f', {split} pinched vertices split' if split else ''})"
    nb = int(round((n_target + 2 * (4**k - 1)) / 4**k))  # V_k = 4^k (V_0 - 2) + 2
    if nb < n0:
        d = m.simplify_quadric_decimation(target_number_of_triangles=int(2 * nb - 4))
        if not split:  # (a split vertex's copies share a position: they would merge again)
            d.remove_duplicated_vertices()
        d.remove_unreferenced_vertices()
        tool = "quadric-decimated"
        if not _closed_manifold(*_arrays(d)):
            # Open3D's collapse can pinch or tear a scan's thin parts: MeshLab's
            # topology-preserving quadric edge collapse (pymeshlab, a core dependency)
            d = _meshlab_decimated(V0, F0, int(2 * nb - 4))
            tool = "quadric-decimated by MeshLab (preserving the topology)"
        if not _closed_manifold(*_arrays(d)):
            raise BaseUnusable(f"{base}: quadric-decimated to {len(d.vertices):,} vertices it is not a closed "
                             "manifold any more; try a larger --sizes or another base")
        m = d
        how += f" {tool} to {len(m.vertices):,}"
    if k:
        m = m.subdivide_loop(number_of_iterations=k)
        how += f", Loop-subdivided {k}x to {len(m.vertices):,} vertices"
    V, F = _arrays(m)
    _write(out, V, F)
    how_p.write_text(how)
    return V, F, how


def edge_graph(V, F):
    import scipy.sparse as sp
    a = F.reshape(-1)
    b = F[:, [1, 2, 0]].reshape(-1)
    w = np.linalg.norm(V[a] - V[b], axis=1)
    n = V.shape[0]
    G = sp.csr_matrix((w, (a, b)), shape=(n, n))
    return G.maximum(G.T).tocsr(), float(w.mean())


def farthest_points(V, k: int, start: int = 0) -> tuple[np.ndarray, float]:
    """``k`` vertices spread by Euclidean farthest-point sampling (O(k n), vectorized per
    pick), and the smallest distance between two of them."""
    idx = np.empty(k, dtype=np.int64)
    idx[0] = start
    d = np.linalg.norm(V - V[start], axis=1)
    spacing = np.inf
    for i in range(1, k):  # one iteration per centre
        idx[i] = int(np.argmax(d))
        spacing = min(spacing, float(d[idx[i]]))
        np.minimum(d, np.linalg.norm(V - V[idx[i]], axis=1), out=d)
    return idx, spacing


def local_edge_length(V, F, centers) -> np.ndarray:
    """Mean length of the edges of the faces around every centre (its 1-ring)."""
    from dde.topology import vertex_face_incidence
    VF = vertex_face_incidence(F, V.shape[0])[centers].tocsr()
    q = V[F]
    fe = np.linalg.norm(q - q[:, [1, 2, 0]], axis=2).mean(axis=1)  # mean edge per face
    cnt = np.asarray(VF.sum(axis=1)).ravel()
    return np.asarray(VF @ fe).ravel() / np.maximum(cnt, 1)


def cut_holes(V, F, centers: np.ndarray, radius, *, max_rounds: int = 6):
    """Remove, around every centre ``c``, the faces with a vertex closer than
    ``radius[c]`` (Dijkstra along the edges).  All holes come from ONE Dijkstra run from
    a virtual super-source joined to centre ``c`` by an edge of length ``R - radius[c]``
    (``R`` the largest radius), with ``limit``: a vertex is inside a hole exactly when
    its distance is below ``R``.  Kept islands are dropped and a hole whose boundary
    touches itself (a pinched vertex) is grown by the faces of that vertex, until every
    hole is one simple loop.

    Returns ``(V2, F2, info)``; raises ``ValueError`` when the holes are not
    ``len(centers)`` separate simple loops."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra
    from dde.topology import boundary_loops, face_components, vertex_fans

    t0 = time.perf_counter()
    n = V.shape[0]
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), centers.shape)
    R = float(radius.max())
    G, _ = edge_graph(V, F)
    G = G.tocoo()
    off = R - radius + 1e-12 * R  # csgraph drops explicit zeros: keep every super-edge positive
    S = sp.csr_matrix((np.r_[G.data, off], (np.r_[G.row, np.full(centers.size, n)], np.r_[G.col, centers])),
                      shape=(n + 1, n + 1))
    d = dijkstra(S, directed=True, indices=n, limit=R * (1 + 1e-9))[:n]
    gone = (d < R * (1 + 1e-12))[F].any(axis=1)
    for _ in range(max_rounds):  # a few repair rounds, each vectorized
        keep = ~gone
        nck, labk = face_components(F[keep], n)
        if nck > 1:  # islands enclosed by a cut
            big = np.argmax(np.bincount(labk))
            idx = np.nonzero(keep)[0]
            gone[idx[labk != big]] = True
            keep = ~gone
        _, fan_vertex = vertex_fans(F[keep], n)
        pinched = np.nonzero(np.bincount(fan_vertex, minlength=n) > 1)[0]
        if pinched.size == 0:
            break
        bad = np.zeros(n, dtype=bool)
        bad[pinched] = True
        gone |= bad[F].any(axis=1)
    else:
        raise ValueError("could not make every hole a simple loop")
    Fk = F[~gone]
    used, inv = np.unique(Fk.reshape(-1), return_inverse=True)
    V2, F2 = V[used], inv.reshape(-1, 3)
    loops = boundary_loops(F2, V2.shape[0])
    if len(loops) != len(centers):
        raise ValueError(f"{len(loops)} boundary loops for {len(centers)} holes (holes merged or lost)")
    if any(np.unique(L.vertices).size != L.vertices.size for L in loops):
        raise ValueError("a hole's loop is not simple")
    info = {"holes": len(loops), "radius_min": float(radius.min()), "radius_max": R,
            "removed_faces": int(gone.sum()), "removed_vertices": int(n - used.size),
            "hole_edges_min": int(min(L.vertices.size for L in loops)),
            "hole_edges_max": int(max(L.vertices.size for L in loops)),
            "seconds_cut": time.perf_counter() - t0}
    return V2, F2, info


def holed_mesh(base: Path, n_target: int, holes: int, radius_edges: float, cache: Path) -> dict:
    out = cache / f"{_cache_stem(base)}_{n_target}_h{holes}_r{radius_edges:g}.ply"
    meta_p = out.with_suffix(".json")
    if out.exists() and meta_p.exists():
        return json.loads(meta_p.read_text())
    V, F, how = subdivided(base, n_target, cache)
    _, h = edge_graph(V, F)
    t0 = time.perf_counter()
    centers, spacing = farthest_points(V, holes)
    t_fps = time.perf_counter() - t0
    # the radius in local edge lengths, capped so that neighbouring holes stay apart
    radius = np.minimum(radius_edges * local_edge_length(V, F, centers), 0.25 * spacing)
    for shrink in range(4):  # a few tries at most
        try:
            V2, F2, info = cut_holes(V, F, centers, radius * 0.75**shrink)
            break
        except ValueError as exc:  # two holes merged (a thin part), or a loop that stays pinched
            if shrink == 3:
                raise BaseUnusable(f"{base}: cannot cut {holes} separate simple holes at {n_target:,} vertices "
                                 f"({exc}), also with the radius shrunk to {0.75**shrink:.2f}x") from None
    info["radius_shrunk"] = 0.75**shrink
    info["seconds_fps"] = t_fps
    _write(out, V2, F2)
    meta = {"path": str(out), "how": how, "vertices_before_cut": int(V.shape[0]),
            "vertices": int(V2.shape[0]), "faces": int(F2.shape[0]), "mean_edge": h,
            "radius_edges": radius_edges, **info}
    meta_p.write_text(json.dumps(meta, indent=2))
    return meta


# ---------------------------------------------------------------------------- series 1
def run_child(mesh: Path, out_dir: Path, overrides=()) -> dict:
    """``dde-pipeline`` as a subprocess; its report, wall time and peak memory."""
    exe = ROOT / ".venv" / "bin" / "dde-pipeline"
    cmd = [str(exe) if exe.exists() else "dde-pipeline", f"input={mesh}", f"output_dir={out_dir}", *overrides]
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    # read pipes first so the child never blocks on a full pipe, then reap it with its rusage
    out, err = p.stdout.read(), p.stderr.read()
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    rep_p = out_dir / "report.json"
    rep = json.loads(rep_p.read_text()) if rep_p.exists() else {}
    if p.returncode != 0:
        print(err.decode()[-2000:], file=sys.stderr)
    # the child's own peak (its report's peak_rss_mb, VmHWM of its address space): the rusage
    # of wait4 keeps the peak before exec too, which is this process's resident memory at
    # the fork (a parent holding the hole series' meshes made a 0.6 GB run read 1.8 GB)
    own = rep.get("peak_rss_mb")
    return {"returncode": p.returncode, "wall_seconds": wall,
            "max_rss_bytes": float(own) * 2**20 if own else ru.ru_maxrss * 1024,
            "max_rss_wait4_bytes": ru.ru_maxrss * 1024, "report": rep, "stdout": out.decode()[-500:]}


def fit_exponent(n, t) -> float | None:
    n, t = np.asarray(n, float), np.asarray(t, float)
    ok = (n > 0) & (t > 0)
    if ok.sum() < 2:
        return None
    return float(np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)[0])


def size_series(args, cache: Path, work: Path) -> list[dict]:
    rows = []
    for n in args.sizes:  # one iteration per mesh size
        meta = holed_mesh(args.base, n, args.holes, args.hole_radius_edges, cache)
        print(f"[size {n:,}] {meta['how']}; {meta['holes']} holes cut in {meta['seconds_cut']:.2f} s "
              f"(+ {meta['seconds_fps']:.2f} s FPS), {meta['vertices']:,} vertices", flush=True)
        runs = []
        for r in range(args.repeat):  # best of --repeat
            runs.append(run_child(Path(meta["path"]), work / f"size_{n}_{r}"))
            if runs[-1]["wall_seconds"] > 120:  # the 1M-vertex run too: one run of it moved by 50 % with the machine
                break
        best = min(runs, key=lambda x: x["report"].get("seconds_total", np.inf))
        rep = best["report"]
        st = {s["name"]: s["seconds"] for s in rep.get("stages", [])}
        holes = rep.get("holes", [])
        rows.append({"target_vertices": n, "vertices": meta["vertices"], "faces": meta["faces"], "mesh": meta,
                     "status": rep.get("status"), "returncode": best["returncode"],
                     "holes": len(holes), "holes_filled": int(sum(h["filled"] for h in holes)),
                     "new_vertices": int(sum(h.get("new_vertices", 0) for h in holes)),
                     "stages": st, "seconds_total": rep.get("seconds_total"),
                     "wall_seconds": best["wall_seconds"], "max_rss_bytes": max(x["max_rss_bytes"] for x in runs),
                     "runs": len(runs)})
        r = rows[-1]
        print(f"  total {r['seconds_total']:.2f} s (process {r['wall_seconds']:.2f} s), peak RSS "
              f"{r['max_rss_bytes'] / 2**30:.2f} GB, filled {r['holes_filled']}/{r['holes']}", flush=True)
    return rows


# ---------------------------------------------------------------------------- series 2
def hole_series(args, cache: Path) -> dict:
    from types import SimpleNamespace
    from bench_optimizers import floors
    from stages.pipeline import repair_arrays
    sys.path.insert(0, str(ROOT / "tests"))
    from conftest import compose

    V, F, how = subdivided(args.base, args.hole_mesh_size, cache)
    G, h = edge_graph(V, F)
    center = int(farthest_points(V, 2)[0][1])
    cfg = compose(["input=unused"] + list(args.hole_overrides))
    rows = []
    print(f"[hole size] {how}; mean edge {h:.4g}", flush=True)
    cuts = {}
    for re_ in args.hole_radii_edges:  # one iteration per radius
        try:
            cuts[re_] = cut_holes(V, F, np.array([center]), re_ * h)
        except ValueError as exc:
            print(f"  radius {re_:g} edges: {exc}", flush=True)
    # best of --hole-repeat, the repeats in rounds over all the radii: the machine's speed
    # drifts over minutes, and consecutive repeats of one size would put each size's best
    # at another moment of that drift, which bends the fitted exponent
    bests: dict = {}
    for _ in range(args.hole_repeat):
        for re_, (V2, F2, _info) in cuts.items():  # one iteration per radius
            if re_ in bests and bests[re_][1]["dde"] > 20:
                continue  # a run over 20 s is not repeated
            state, rep = repair_arrays(V2, F2, cfg, name=f"hole_r{re_:g}")
            st = {s["name"]: s["seconds"] for s in rep["stages"]}
            if re_ not in bests or st["dde"] < bests[re_][1]["dde"]:
                bests[re_] = (state, st, rep)
    for re_, (V2, F2, info) in cuts.items():  # one iteration per radius
        state, st, rep = bests[re_]
        if not state.fills:
            why = [L.reason for L in state.loops]
            print(f"  radius {re_:g} edges: not filled: {why}", flush=True)
            continue
        chart, hid, fill = state.fills[0]
        k = int(fill.points.shape[0])
        X0 = np.vstack([state.V[chart.vertices[fill.local_vertices]], fill.initial_points])
        free = np.zeros(X0.shape[0], dtype=bool)
        free[fill.local_vertices.size:] = True
        sysm = SimpleNamespace(X0=X0, UV=fill.local_uv, F=fill.local_faces, free=free)
        fl = floors(sysm, str(cfg.optimize.weighting), 3)
        hr = rep["holes"][0]
        opt = hr["optimizer"]
        rows.append({"radius_edges": re_, "hole_edges": int(state.loops[hid].edges),
                     "removed_vertices": info["removed_vertices"], "new_vertices": k,
                     "new_faces": int(fill.faces.shape[0]), "chart_vertices": int(chart.vertices.size),
                     "dde_seconds": st["dde"], "stages": st,
                     # the crossing guard's face index (dde.geometry.TriangleIndex): built once per
                     # mesh, not per hole, so the per-hole cost is the dde stage's time less it
                     "index_seconds": float((rep.get("crossing_index") or {}).get("seconds", 0.0)),
                     "newton_iterations": opt.get("iterations"), "optimizer_seconds": opt.get("seconds"),
                     "refinements": [{"step": r["step"], "iterations": r.get("iterations"),
                                      "seconds": r.get("seconds")} for r in hr.get("refinements", [])],
                     "skinny": {k2: hr["skinny_removal"].get(k2) for k2 in ("rounds", "inserted", "kept")}
                     if hr.get("skinny_removal") else None,
                     **fl, "dde_over_floor_newton": st["dde"] / fl["floor_newton"],
                     "dde_over_floor_sqp": st["dde"] / fl["floor_sqp"]})
        r = rows[-1]
        print(f"  radius {re_:g} edges: {k:,} new vertices, dde {r['dde_seconds']:.3f} s, "
              f"1 factorization {r['floor_newton'] * 1e3:.1f} ms (ratio {r['dde_over_floor_newton']:.0f})", flush=True)
        if args.hole_process:  # the whole pipeline on the same holed mesh, in a child: its time and peak memory
            with tempfile.TemporaryDirectory(prefix="dde_scale_hole_") as d:
                mesh_p = Path(d) / f"hole_r{re_:g}.ply"
                _write(mesh_p, V2, F2)
                ch = run_child(mesh_p, Path(d) / "out", list(args.hole_overrides))
            crep = ch["report"]
            r["process"] = {"returncode": ch["returncode"], "wall_seconds": ch["wall_seconds"],
                            "max_rss_bytes": ch["max_rss_bytes"], "seconds_total": crep.get("seconds_total"),
                            "stages": {x["name"]: x["seconds"] for x in crep.get("stages", [])},
                            "index_seconds": float((crep.get("crossing_index") or {}).get("seconds", 0.0)),
                            "holes_filled": int(sum(h["filled"] for h in crep.get("holes", [])))}
            print(f"    pipeline {r['process']['seconds_total'] or float('nan'):.2f} s (process "
                  f"{ch['wall_seconds']:.2f} s), peak RSS {_gb(ch['max_rss_bytes']):.2f} GB", flush=True)
    out = {"mesh": how, "mesh_vertices": int(V.shape[0]), "mean_edge": h, "rows": rows}
    if args.profile and rows:  # cProfile of the in-memory stages on the largest hole
        import cProfile, io, pstats
        V2, F2, _ = cut_holes(V, F, np.array([center]), rows[-1]["radius_edges"] * h)
        pr = cProfile.Profile()
        pr.enable()
        _, rep = repair_arrays(V2, F2, cfg, name="profile")
        pr.disable()
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(25)
        out["profile"] = {"radius_edges": rows[-1]["radius_edges"], "stages": {x["name"]: x["seconds"] for x in rep["stages"]},
                          "tottime": s.getvalue()}
        print(s.getvalue()[:4000], flush=True)
    return out


# ---------------------------------------------------------------------------- profile
def profile_run(mesh: Path, top: int = 25) -> dict:
    import cProfile
    import io
    import pstats
    from stages import load
    from stages.pipeline import repair_arrays
    sys.path.insert(0, str(ROOT / "tests"))
    from conftest import compose

    cfg = compose([f"input={mesh}"])
    st = load.run(None, cfg.get("load"), path=str(mesh))
    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    _, rep = repair_arrays(st.V, st.F, cfg, name=str(mesh))
    pr.disable()
    wall = time.perf_counter() - t0
    out = {}
    for key in ("cumulative", "tottime"):
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats(key).print_stats(top)
        out[key] = s.getvalue()
    return {"mesh": str(mesh), "seconds_profiled": wall,
            "stages": {s["name"]: s["seconds"] for s in rep["stages"]}, **out}


# ---------------------------------------------------------------------------- report
def _gb(b):
    return b / 2**30


def markdown(res: dict) -> str:
    meta = res["meta"]
    L = ["# Scaling: pipeline time and memory against mesh size and hole size", "",
         f"Produced by `{meta['command']}` on {meta['platform']} ({meta['cpus']} CPUs, "
         f"{meta['memory_gb']:.0f} GB), {meta['date']}.", ""]
    if meta.get("load_average_1min"):
        a, b = meta["load_average_1min"]
        L += [f"Machine load (1-minute load average) at the start and the end of the run: {a:.1f} and {b:.1f} "
              f"on {meta['cpus']} CPUs; with other processes running, every time here is inflated.", ""]
    rows = res.get("size_series", [])
    if rows:
        L += ["## 1. Mesh size (full `dde-pipeline` run in a subprocess)", "",
              f"Base scan `{meta['base']}`; {meta['holes']} geodesic discs of radius "
              f"{meta['hole_radius_edges']:g} mean edge lengths, centres by farthest-point sampling.  "
              "Seconds from report.json (best of the runs), peak memory = the child's own high-water mark (VmHWM, its report's `peak_rss_mb`).", "",
              "| vertices | faces | holes filled | new vertices | " + " | ".join(STAGES)
              + " | total s | process s | peak RSS GB |",
              "|" + "---|" * (len(STAGES) + 7)]
        for r in rows:
            L.append(f"| {r['vertices']:,} | {r['faces']:,} | {r['holes_filled']}/{r['holes']} | {r['new_vertices']:,} | "
                     + " | ".join(f"{r['stages'].get(s, float('nan')):.2f}" for s in STAGES)
                     + f" | {r['seconds_total']:.2f} | {r['wall_seconds']:.2f} | {_gb(r['max_rss_bytes']):.2f} |")
        ex = {k: v for k, v in res["exponents"].items() if v is not None}
        L += ["", ("Growth exponents (log-log least squares of seconds against vertices): "
                   + ", ".join(f"{k} {v:.2f}" for k, v in ex.items())) if ex else
              "No growth exponent: it needs two mesh sizes or more (`--sizes`).", ""]
        L += ["Mesh preparation (not timed in the pipeline): "
              + "; ".join(f"{r['vertices']:,} v: {r['mesh']['how']}, cut {r['mesh']['holes']} holes in "
                          f"{r['mesh']['seconds_cut']:.2f} s (+{r['mesh']['seconds_fps']:.2f} s FPS), "
                          f"hole loops {r['mesh']['hole_edges_min']}-{r['mesh']['hole_edges_max']} edges"
                          + (f" (radius shrunk to {r['mesh']['radius_shrunk']:.2f}x: at full size two holes merged)"
                             if r['mesh'].get('radius_shrunk', 1.0) != 1.0 else "")
                          for r in rows), ""]
    hs = res.get("hole_series")
    if hs and hs["rows"]:
        L += ["## 2-3. Hole size (one hole, in-memory stages, `repair_arrays`)", "",
              f"Mesh: {hs['mesh']} ({hs['mesh_vertices']:,} vertices).  The floor is ONE factorization "
              "(pipeline backend) of the free-vertex system of the final triangulation at its harmonic "
              "guess: the k x k reduced Newton Hessian (dof=normal) and the k x k SQP matrix.", "",
              "| radius (edges) | hole edges | new vertices | dde s | index s | first min. s | Newton iters | re-min. s | step-6 rounds | rest s | 1 fact. H (ms) | 1 fact. SQP (ms) | dde / fact. H | dde / fact. SQP | dde µs per n log2 n |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in hs["rows"]:
            n = r["new_vertices"]
            ref = _refine_seconds(r)
            opt = r["optimizer_seconds"] or 0.0
            ix = r.get("index_seconds", 0.0)
            L.append(f"| {r['radius_edges']:g} | {r['hole_edges']} | {n:,} | {r['dde_seconds']:.3f} | {ix:.3f} | {opt:.3f} | "
                     f"{r['newton_iterations']} | {ref:.3f} | {(r.get('skinny') or {}).get('rounds')} | "
                     f"{r['dde_seconds'] - ix - opt - ref:.3f} | {r['floor_newton'] * 1e3:.2f} | {r['floor_sqp'] * 1e3:.2f} | "
                     f"{r['dde_over_floor_newton']:.0f} | {r['dde_over_floor_sqp']:.0f} | "
                     f"{1e6 * r['dde_seconds'] / (n * np.log2(max(n, 2))):.2f} |")
        if res.get("hole_exponent_tail") is not None:
            L += ["", f"Over the holes with >= 1000 new vertices: exponent {res['hole_exponent_tail']:.2f} "
                  f"(n log n: {res['nlogn_exponent_tail']:.2f}); between the two largest: "
                  f"{res['hole_exponent_last']:.2f} (n log n: {res['nlogn_exponent_last']:.2f})."]
            pe = res.get("part_exponents_tail") or {}
            if pe:
                L += ["", "Where the growth comes from, each part fitted over the same holes: "
                      + "; ".join(f"{k} {v:.2f}" for k, v in pe.items() if v is not None)
                      + f"; Newton iterations of the first minimization {res['newton_iterations_tail']}, "
                        f"step-6 rounds {res['skinny_rounds_tail']}.  \"first min.\": step 5 on the first "
                        "triangulation; \"re-min.\": the full re-minimization after step 6; \"index\": the "
                        "crossing guard's face index of the whole mesh (`fill.reject_crossings`), built once per "
                        "mesh; \"rest\": the dde stage's time less those three.  The exponents are fitted to "
                        "the per-hole cost, the dde stage's time less the index."]
        pr = [r for r in hs["rows"] if r.get("process")]
        if pr:
            L += ["", "End to end on the same holed meshes (`dde-pipeline` in a subprocess, the overrides of the "
                  "series): seconds from report.json, peak memory = the child's own high-water mark (VmHWM, its report's `peak_rss_mb`).  \"per hole\": "
                  "dde (less the face index) + merge, the stages that work on the hole; load, cleanup, holes "
                  "and most of metrics (curvature, distances over every face) are costs of the mesh.  A "
                  "child's dde stage also pays the process's first calls (imports, first factorization), "
                  "so its small holes cost more than in the series above and its fit is flatter: the "
                  "target is judged on the in-memory series.", "",
                  "| radius (edges) | new vertices | filled | " + " | ".join(STAGES)
                  + " | per hole s | total s | process s | peak RSS GB |",
                  "|" + "---|" * (len(STAGES) + 7)]
            for r in pr:
                p = r["process"]
                L.append(f"| {r['radius_edges']:g} | {r['new_vertices']:,} | {p['holes_filled']} | "
                         + " | ".join(f"{p['stages'].get(s, float('nan')):.2f}" for s in STAGES)
                         + f" | {_per_hole_pipeline(p):.2f} | {p['seconds_total'] or float('nan'):.2f} | "
                           f"{p['wall_seconds']:.2f} | {_gb(p['max_rss_bytes']):.2f} |")
            if res.get("pipeline_exponent_tail") is not None:
                L += ["", f"Per-hole pipeline cost over the holes with >= 1000 new vertices: exponent "
                      f"{res['pipeline_exponent_tail']:.2f} (n log n: {res['nlogn_exponent_tail']:.2f}); metrics "
                      f"{res['metrics_exponent_tail']:.2f} (its self-intersection test of the new faces runs by "
                      f"cells: one Open3D call over the 68k new faces of the largest hole took 34 s); "
                      f"peak RSS {res['rss_exponent_tail']:.2f}."]
        if res.get("hole_exponent") is not None:
            L += ["", f"Fitted exponent of the dde stage against new vertices: {res['hole_exponent']:.2f} "
                  f"(n log n over the same range: {res['nlogn_exponent']:.2f}); of one factorization: "
                  f"{res['floor_exponent']:.2f}.", ""]
        else:  # a single hole size (or one that filled): nothing to fit
            L += ["", "No growth exponent: it needs holes of two sizes or more (`--hole-radii-edges`).", ""]
    L += ["## 4. Targets", "", "| target | measured | met |", "|---|---|---|"]
    for t in res["targets"]:
        L.append(f"| {t['target']} | {t['measured']} | {'yes' if t['met'] else '**no**' if t['met'] is not None else 'n/a'} |")
    if hs and hs.get("profile"):
        p = hs["profile"]
        L += ["", f"## 5b. Profile of the largest hole (radius {p['radius_edges']:g} edges)", "",
              "Stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in p["stages"].items()), "", "```",
              p["tottime"][:5000], "```"]
    if res.get("profile"):
        p = res["profile"]
        L += ["", "## 5. Profile", "", f"cProfile of `repair_arrays` on `{Path(p['mesh']).name}` "
              f"({p['seconds_profiled']:.1f} s under the profiler).", "", "```", p["tottime"][:6000], "```"]
    res.setdefault("notes", NOTES)
    if res.get("notes"):
        L += ["", "## Notes", ""] + [f"- {n}" for n in res["notes"]]
    return "\n".join(L) + "\n"


def tail_exponents(res: dict) -> None:
    """The whole-series fit is flattened by the dde stage's fixed costs (the mesh-wide edge
    keys; the crossing guard's face index, ``index_seconds``, ~0.1 s on 300k vertices), so
    the verdict uses the per-hole cost (the dde stage less the index) of the holes with
    >= 1000 new vertices and the last pair of points (the local exponent at the largest
    size)."""
    rows = res["hole_series"]["rows"]
    big = [r for r in rows if r["new_vertices"] >= 1000]
    n = np.array([r["new_vertices"] for r in big], float)
    if n.size >= 2:
        per_hole = [r["dde_seconds"] - r.get("index_seconds", 0.0) for r in big]
        res["hole_exponent_tail"] = fit_exponent(n, per_hole)
        res["nlogn_exponent_tail"] = fit_exponent(n, n * np.log(n))
        res["hole_exponent_last"] = fit_exponent(n[-2:], per_hole[-2:])
        res["nlogn_exponent_last"] = fit_exponent(n[-2:], n[-2:] * np.log(n[-2:]))
        # where the growth comes from: each part of the dde stage fitted over the same holes
        parts = {"first minimization": [r["optimizer_seconds"] for r in big],
                 "re-minimizations": [_refine_seconds(r) for r in big],
                 "rest (step-6 rounds, triangulation, initial guesses, chart)":
                     [r["dde_seconds"] - r.get("index_seconds", 0.0) - (r["optimizer_seconds"] or 0) - _refine_seconds(r)
                      for r in big],
                 "one factorization": [r["floor_newton"] for r in big]}
        res["part_exponents_tail"] = {k: fit_exponent(n, v) for k, v in parts.items()}
        pbig = [r for r in big if r.get("process") and r["process"]["stages"]]
        if len(pbig) >= 2:
            m = np.array([r["new_vertices"] for r in pbig], float)
            res["pipeline_exponent_tail"] = fit_exponent(m, [_per_hole_pipeline(r["process"]) for r in pbig])
            res["metrics_exponent_tail"] = fit_exponent(m, [r["process"]["stages"].get("metrics", 0) for r in pbig])
            res["rss_exponent_tail"] = fit_exponent(m, [r["process"]["max_rss_bytes"] for r in pbig])
        res["newton_iterations_tail"] = [r["newton_iterations"] for r in big]
        res["skinny_rounds_tail"] = [(r.get("skinny") or {}).get("rounds") for r in big]


def _per_hole_pipeline(p: dict) -> float:
    """The stages of one end-to-end run that work on the hole: dde (less the crossing
    guard's face index, a cost of the mesh) and merge."""
    return float(sum(p["stages"].get(s, 0.0) for s in ("dde", "merge")) - p.get("index_seconds", 0.0))


def _refine_seconds(r: dict) -> float:
    """Seconds of the re-minimizations after step 6 and §2.4 of one hole row."""
    return float(sum(x.get("seconds") or 0.0 for x in r.get("refinements", [])))


def targets(res: dict) -> list[dict]:
    out = []
    rows = res.get("size_series", [])
    big = [r for r in rows if r["vertices"] >= 0.9e6]
    if big:
        r = max(big, key=lambda r: r["vertices"])
        ok = r["status"] == "ok" and r["holes_filled"] == r["holes"]
        out.append({"target": f"{r['vertices']:,} vertices, {r['holes']} holes, end to end < {TARGET_SECONDS_1M:g} s",
                    "measured": f"{r['seconds_total']:.1f} s (report), {r['wall_seconds']:.1f} s (process incl. "
                                f"start-up); {r['holes_filled']}/{r['holes']} filled",
                    "met": bool(ok and r["wall_seconds"] < TARGET_SECONDS_1M)})
        out.append({"target": f"peak memory < {TARGET_RSS_GB_1M:g} GB",
                    "measured": f"{_gb(r['max_rss_bytes']):.2f} GB", "met": bool(_gb(r['max_rss_bytes']) < TARGET_RSS_GB_1M)})
    else:
        out.append({"target": "1M vertices, 100 holes < 60 s, < 4 GB", "measured": "not run", "met": None})
    if res.get("hole_exponent_tail") is not None:
        out.append({"target": "per-hole cost at most n log n (fitted exponent over holes >= 1000 new "
                              "vertices, and between the two largest, <= that of n log n)",
                    "measured": f"exponent {res['hole_exponent_tail']:.2f} vs {res['nlogn_exponent_tail']:.2f}; "
                                f"largest pair {res['hole_exponent_last']:.2f} vs {res['nlogn_exponent_last']:.2f} "
                                f"(whole series {res['hole_exponent']:.2f}, flattened by the stage's fixed cost)",
                    "met": bool(res["hole_exponent_tail"] <= res["nlogn_exponent_tail"] + 0.02
                                and res["hole_exponent_last"] <= res["nlogn_exponent_last"] + 0.02)})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--base", type=Path, default=SHARED / "maxplanck_closed.obj", help="scan to subdivide")
    ap.add_argument("--sizes", type=int, nargs="*", default=[10_000, 100_000, 1_000_000],
                    help="target vertex counts of the mesh-size series (none: skip it)")
    ap.add_argument("--holes", type=int, default=100, help="holes cut into each mesh (default 100)")
    ap.add_argument("--hole-radius-edges", type=float, default=2.0,
                    help="geodesic radius of those holes, in mean edge lengths (default 2: loops of about "
                         "15-25 edges, like the natural holes of the scans; 100 of them cover ~15 %% of a 10k mesh)")
    ap.add_argument("--hole-mesh-size", type=int, default=300_000,
                    help="vertex count of the mesh of the hole-size series (default 300000)")
    ap.add_argument("--hole-radii-edges", type=float, nargs="*",
                    default=[4, 8, 16, 32, 64, 100, 132],
                    help="radii of the single hole, in mean edge lengths (none: skip the series)")
    ap.add_argument("--hole-overrides", nargs="*", default=["holes.longest_loop_is_border=false"],
                    help="config overrides for the hole series (default: the one loop is a hole even when it "
                         "covers more than 10 %% of the closed surface, which `auto` would call a border)")
    ap.add_argument("--repeat", type=int, default=2, help="runs per point, best kept (one for runs > 120 s, and for holes > 20 s)")
    ap.add_argument("--hole-repeat", type=int, default=1,
                    help="runs per hole size, best dde time kept (default 1: each run re-runs every stage)")
    ap.add_argument("--no-hole-process", dest="hole_process", action="store_false",
                    help="skip the end-to-end subprocess run of each holed mesh (its time and peak memory)")
    ap.add_argument("--profile", action="store_true", help="cProfile the in-memory stages on the largest mesh")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "dde_scale_cache")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks", help="folder for scale.{md,json}")
    ap.add_argument("--report-only", action="store_true", help="rewrite scale.md from scale.json in --out")
    args = ap.parse_args(argv)
    if args.report_only:
        res = json.loads((args.out / "scale.json").read_text())
        if res.get("hole_series", {}).get("rows"):
            tail_exponents(res)
        res["targets"] = targets(res)
        res["notes"] = NOTES
        (args.out / "scale.md").write_text(markdown(res))
        (args.out / "scale.json").write_text(json.dumps(res, indent=2, default=float))
        print(markdown(res))
        return 0
    from bench_optimizers import resolve_mesh_path
    args.base = resolve_mesh_path(args.base)  # a path, or pymeshlab:<sample>
    if not args.base.exists():
        print(f"{args.base} is not available", file=sys.stderr)
        return 2
    why = base_problem(args.base)
    if why:
        print(why, file=sys.stderr)
        return 2
    import open3d  # noqa: F401
    args.cache.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    load0 = os.getloadavg()[0]  # other processes on the machine inflate every timing: recorded
    res: dict = {}
    try:
        res = _run(args, res)
    except BaseUnusable as exc:  # the base cannot give the series (named in the message)
        print(exc, file=sys.stderr)
        return 2
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError):
        mem = float("nan")
    res["meta"] = {"command": "python scripts/bench_scale.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                   "platform": platform.platform(), "cpus": os.cpu_count(), "memory_gb": mem,
                   "date": time.strftime("%Y-%m-%d %H:%M"), "base": args.base.name, "holes": args.holes,
                   "hole_radius_edges": args.hole_radius_edges, "seconds_benchmark": time.perf_counter() - t_all,
                   "load_average_1min": [load0, os.getloadavg()[0]]}
    md = markdown(res)
    print()
    print(md)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "scale.md").write_text(md)
    (args.out / "scale.json").write_text(json.dumps(res, indent=2, default=float))
    print("wrote", args.out / "scale.md", "and", args.out / "scale.json")
    return 0


def _run(args, res: dict) -> dict:
    """The series and targets of :func:`main` into ``res``."""
    with tempfile.TemporaryDirectory(prefix="dde_scale_") as d:
        if args.sizes:
            rows = size_series(args, args.cache, Path(d))
            res["size_series"] = rows
            n = [r["vertices"] for r in rows]
            res["exponents"] = {"total": fit_exponent(n, [r["seconds_total"] for r in rows]),
                                **{s: fit_exponent(n, [r["stages"].get(s, 0) for r in rows]) for s in STAGES},
                                "peak_rss": fit_exponent(n, [r["max_rss_bytes"] for r in rows])}
    if args.hole_radii_edges:
        hs = hole_series(args, args.cache)
        res["hole_series"] = hs
        n = np.array([r["new_vertices"] for r in hs["rows"]], float)
        if n.size >= 2:
            res["hole_exponent"] = fit_exponent(n, [r["dde_seconds"] for r in hs["rows"]])
            res["nlogn_exponent"] = fit_exponent(n, n * np.log(n))
            res["floor_exponent"] = fit_exponent(n, [r["floor_newton"] for r in hs["rows"]])
        tail_exponents(res)
    if args.profile and args.sizes:
        big = max(res["size_series"], key=lambda r: r["vertices"])
        print(f"[profile] {big['mesh']['path']}", flush=True)
        res["profile"] = profile_run(Path(big["mesh"]["path"]))
    res["targets"] = targets(res)
    return res


if __name__ == "__main__":
    sys.exit(main())
