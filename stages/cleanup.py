"""Stage *cleanup*: make the scan an oriented, edge-manifold triangle mesh (Open3D).

Steps, each counted in the report:
merge (near-)duplicated vertices, remove degenerate and duplicated triangles,
non-manifold edges, tiny components and unreferenced vertices, then orient the
triangles consistently.  Thresholds are in the config with their units.
"""
from __future__ import annotations

import numpy as np

from dde.errors import EmptyMeshError, TopologyError
from dde.topology import edge_face_counts, face_components, orient_faces, unique_faces
from .io import from_o3d, to_o3d
from .state import MeshState


def duplicate_merge_map(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, int] | None:
    """Where :func:`_merge_duplicated_vertices` sends every vertex: ``(target, kept_apart)``,
    ``target[v]`` the vertex that ``v`` becomes (itself when kept), or ``None`` when no two
    vertices have the same position.

    Vertices at exactly the same position are merged when each is on a border (an edge
    of one face) or used by no face: the seams of a mesh exported face by face (STL) or
    chart by chart.  A vertex whose fan is closed is kept apart (``kept_apart`` counts
    those that have a twin position): two such vertices at one point are two sheets of a
    closed surface that touch there (a thin part: CGAL's ``diplodocus.off`` has four),
    and merging them pinches the surface into non-manifold edges whose faces the next
    step drops, opening holes in a mesh that had none.  Each merged group goes to its
    lowest-numbered member.
    """
    n = V.shape[0]
    order = np.lexsort((V[:, 2], V[:, 1], V[:, 0]))
    Vs = V[order]
    same = np.all(Vs[1:] == Vs[:-1], axis=1)
    if not same.any():
        return None
    gid = np.empty(n, dtype=np.int64)
    gid[order] = np.cumsum(np.r_[True, ~same]) - 1  # one id per position
    used = np.zeros(n, dtype=bool)
    used[F.reshape(-1)] = True
    dup = used & (np.bincount(gid, weights=used)[gid] > 1)  # shares its position with another used vertex
    shared = np.bincount(gid)[gid] > 1
    # border edges at the shared positions: every face of an edge with a shared end is
    # among the faces that touch one, so their edges are counted whole there
    Fs = F[shared[F].any(axis=1)]
    e = np.sort(Fs[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    key, cnt = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    mergeable = ~used  # unreferenced vertices: merged too (removed later anyway)
    b = np.r_[key[cnt == 1] // n, key[cnt == 1] % n]
    mergeable[b[shared[b]]] = True
    rep = np.full(gid.max() + 1, n, dtype=np.int64)
    m = np.flatnonzero(mergeable)
    np.minimum.at(rep, gid[m], m)
    target = np.arange(n)
    target[m] = rep[gid[m]]
    return target, int(np.count_nonzero(dup & ~mergeable))


def _welded(V: np.ndarray, F: np.ndarray):
    """``(keep, F', kept_apart)`` of :func:`duplicate_merge_map`: the vertices kept (in
    their order) and ``F`` re-indexed onto them; ``None`` when no two vertices coincide."""
    got = duplicate_merge_map(V, F)
    if got is None:
        return None
    target, kept_apart = got
    keep = target == np.arange(V.shape[0])
    return keep, (np.cumsum(keep) - 1)[target[F]], kept_apart


def weld_duplicates(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """``(V, F, merged)``: the vertices of ``V`` merged by :func:`duplicate_merge_map`
    (coincident border or unused vertices; the kept ones in their order) and ``F``
    re-indexed, for tools that take a mesh as it is without the cleanup stage (the
    benchmarks' complete meshes: a binary STL read face by face is a soup otherwise)."""
    got = _welded(V, F)
    if got is None:
        return V, F, 0
    keep, F2, _ = got
    return V[keep], F2, int(V.shape[0] - keep.sum())


def _merge_duplicated_vertices(mesh):
    """``(mesh, kept_apart)``: Open3D's ``remove_duplicated_vertices`` but for the vertices
    of closed fans, kept apart (:func:`duplicate_merge_map`); colours and normals of a
    merged group are its kept vertex's."""
    V = np.asarray(mesh.vertices)
    got = _welded(V, np.asarray(mesh.triangles).astype(np.int64))
    if got is None:
        return mesh, 0
    keep, F2, kept_apart = got
    colors = np.asarray(mesh.vertex_colors)[keep] if mesh.has_vertex_colors() else None
    normals = np.asarray(mesh.vertex_normals)[keep] if mesh.has_vertex_normals() else None
    return to_o3d(V[keep], F2, colors, normals), kept_apart


def run(state: MeshState, cfg) -> MeshState:
    V0, F0 = state.V, state.F
    mesh = to_o3d(state.V, state.F, state.colors, state.normals)
    counts: dict = {}

    def step(name, fn):
        nv, nf = len(mesh.vertices), len(mesh.triangles)
        fn()
        counts[name] = {"vertices_removed": nv - len(mesh.vertices), "faces_removed": nf - len(mesh.triangles)}

    diag = state.diag
    if cfg.merge_distance_rel_diag and cfg.merge_distance_rel_diag > 0:
        step("merge_close_vertices", lambda: mesh.merge_close_vertices(cfg.merge_distance_rel_diag * diag))
    if cfg.remove_duplicated_vertices:
        kept_apart = {}

        def duplicated():
            nonlocal mesh
            mesh, kept_apart["n"] = _merge_duplicated_vertices(mesh)
        step("duplicated_vertices", duplicated)
        counts["duplicated_vertices"]["interior_kept_apart"] = kept_apart["n"]
    if cfg.remove_degenerate_triangles:
        step("degenerate_triangles", mesh.remove_degenerate_triangles)
    if cfg.remove_duplicated_triangles:
        step("duplicated_triangles", mesh.remove_duplicated_triangles)

        def any_orientation():  # Open3D keeps (a,b,c) and (a,c,b) as distinct faces
            keep = unique_faces(np.asarray(mesh.triangles))
            mesh.remove_triangles_by_mask(~keep)
        step("duplicated_triangles_any_orientation", any_orientation)
    if cfg.remove_non_manifold_edges:
        def non_manifold():  # Open3D's pass costs 5 s on 2M faces: skipped when no edge has 3+ faces
            if edge_face_counts(np.asarray(mesh.triangles).astype(np.int64))["non_manifold_edges"]:
                mesh.remove_non_manifold_edges()
        step("non_manifold_edges", non_manifold)
    if cfg.orient:
        def orient():
            removed = 0
            flipped = 0
            for _ in range(int(cfg.max_orient_rounds)):  # rounds, each vectorized
                F = np.asarray(mesh.triangles).astype(np.int64)
                F2, conflicts = orient_faces(F, len(mesh.vertices))
                flipped += int(np.sum(np.any(F2 != F, axis=1)))
                mesh.triangles = type(mesh.triangles)(F2.astype(np.int32))
                if conflicts.shape[0] == 0:
                    break
                # a non-orientable fold: drop the smaller face of every conflicting pair
                V = np.asarray(mesh.vertices)
                q = V[F2]
                area = 0.5 * np.linalg.norm(np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), axis=1)
                a, b = conflicts[:, 0], conflicts[:, 1]
                drop = np.where(area[a] <= area[b], a, b)
                mask = np.zeros(F2.shape[0], dtype=bool)
                mask[drop] = True
                removed += int(mask.sum())
                mesh.remove_triangles_by_mask(mask)
            counts["orientation"] = {"faces_flipped": flipped, "faces_removed_non_orientable": removed}
        step("orient", orient)
    if cfg.min_component_faces > 0 or cfg.min_component_area_rel > 0:
        def tiny():
            if cfg.min_component_area_rel > 0:
                labels, nfaces, areas = mesh.cluster_connected_triangles()
                labels = np.asarray(labels)
                nfaces = np.asarray(nfaces)
                areas = np.asarray(areas)
            else:
                # the same edge-connected clusters, numbered in the same order (of their
                # first face), 8x faster than Open3D's on 2M faces; the areas are not
                # needed when min_component_area_rel is 0 (areas < 0 never holds)
                Fm = np.asarray(mesh.triangles).astype(np.int64)
                nc, labels = face_components(Fm, len(mesh.vertices))
                nfaces = np.bincount(labels, minlength=nc)
                areas = np.zeros(nc)
            total = float(areas.sum()) if areas.size else 0.0
            small = (nfaces < cfg.min_component_faces) | (areas < cfg.min_component_area_rel * total)
            if small.all() and small.size:  # never remove everything: keep the largest
                small[np.argmax(nfaces)] = False
            mesh.remove_triangles_by_mask(small[labels])
            counts["tiny_components_found"] = int(small.sum())
        step("tiny_components", tiny)
    step("unreferenced_vertices", mesh.remove_unreferenced_vertices)
    V, F, colors, normals = from_o3d(mesh)
    if F.shape[0] == 0:
        raise EmptyMeshError("no faces are left after cleanup", str(state.path))
    ec = edge_face_counts(F)
    if ec["non_manifold_edges"] or ec["misoriented_edges"]:
        raise TopologyError(f"cleanup left {ec['non_manifold_edges']} non-manifold and "
                            f"{ec['misoriented_edges']} misoriented edges (enable cleanup.orient and "
                            "cleanup.remove_non_manifold_edges)", str(state.path))
    untracked = 0
    if state.texture is not None:  # Open3D does not keep triangle_uvs in step: follow the faces
        from .texture import track_faces
        tol = float(cfg.merge_distance_rel_diag or 0.0) * diag
        src, corner = track_faces(V0, F0, V, F, tol=tol)
        untracked = int(np.sum(src < 0))
        tex = state.texture.take(np.maximum(src, 0))
        tex.uv = np.take_along_axis(tex.uv, corner[:, :, None], axis=1)
        state.texture = tex
    from scipy.spatial import cKDTree
    dmap, vmap = cKDTree(V).query(V0)  # input vertex -> cleaned vertex (merged ones share one)
    tol = float(cfg.merge_distance_rel_diag or 0.0) * diag
    state.input_vertex_map = np.where(dmap <= tol + 1e-12 * max(diag, 1.0), vmap, -1).astype(np.int64)
    state.V, state.F, state.colors, state.normals = V, F, colors, normals
    state.clean_V, state.clean_F = V.copy(), F.copy()
    state.report["cleanup"] = {
        "counts": counts,
        "vertices": int(V.shape[0]),
        "faces": int(F.shape[0]),
        "vertices_removed": int(V0.shape[0] - V.shape[0]),
        "faces_removed": int(F0.shape[0] - F.shape[0]),
        "texture_faces_untracked": untracked,
    }
    return state
